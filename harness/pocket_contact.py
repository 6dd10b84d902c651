"""The compliant mesh pocket's contact law, one source for both backends: ``sim`` applies it in
PyBullet (:class:`sim.net.PocketPhysics`), the emulated cell integrates its ball with it
(hardware/emulate/world.py, ``backend.emulator.pocket_model=mesh``). Pure maths on plain floats
(the sub-step loop compiled with numba); the geometry is :class:`harness.pocket_geometry.PocketGeometry`.

Mesh model (head frame: origin at the mouth centre, y into the pocket, x toward the scoop)
    Rest shape: over the frame opening ``x_min < x < x_max``, ``z_min < z < z_max`` the mesh
    hangs from the tie line (the frame boxes' lower edge, y = ``tie_depth_m``) to ``depth_m``
    at the centre: ``y_rest = tie + (depth - tie) (1 - xi^2) (1 - zeta^2)`` with xi, zeta the
    opening's normalised coordinates in [-1, 1].
    Stiffness: two families of tensioned strings, each spanning the opening. A string of length
    L under tension is stiffer toward its ends, k(s) = T L / (s (L - s)); normalised to the
    centre and the two families in parallel,
    ``k = k_centre / 2 * (1 / (1 - xi^2) + 1 / (1 - zeta^2))``, capped at
    ``edge_stiffness_max_ratio * k_centre``. At the rim the ball therefore rebounds livelier.
    Normal force along the local surface normal n, penetration delta of the ball into the rest
    surface and its rate: ``F_n = max(0, k delta (1 + s delta^2) + (c + lam delta) delta_rate)``:
    a spring that stiffens as the strings straighten (s), linear damping (c) and a
    Hunt-Crossley-type term (lam delta delta_rate) whose share of the energy grows with impact
    speed, so restitution falls with speed; because c and lam do not scale with k, the stiffer
    rim is also less damped. The mesh never pulls (F_n >= 0). The ball may meet the mesh from
    the front or (passing behind the head) from the back; the side is latched while in contact.
    Tangential: Coulomb friction (``friction``) at the contact point on the ball's surface,
    regularised below ``friction * F_n / slip_damping`` by viscous slip damping, with the ball's
    spin in the slip velocity (a ball rolls to the bottom of the pocket), and a rolling
    resistance torque ``rolling_resistance * r * F_n`` against the ball's rotation relative to
    the head.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from numba import njit

from harness.pocket_geometry import PocketGeometry
from harness.validation import require_choice, require_ranges

NET_MODELS = ("rigid", "mesh")
SOLID_SPHERE_INERTIA = 0.4  # I = 0.4 m r^2 (PyBullet's sphere; a lacrosse ball is solid rubber)


# Python's own min / max in compiled code (the first argument unless the second is strictly
# smaller / larger: signed zeros and NaN as the interpreted law has them); sim.compiled uses these
@njit(cache=True, inline="always")
def pymin(a, b):
    return b if b < a else a


@njit(cache=True, inline="always")
def pymax(a, b):
    return b if b > a else a

@dataclass(frozen=True)
class NetConfig:
    """Hydra schema ``backend.net``: the pocket model and the mesh's material (the geometry is
    the robot's: ``harness/assets/robot.urdf`` frame link + ``robot.yaml`` ``pocket_mesh``).
    Sources and assumptions per value in ``conf/backend/sim.yaml``."""

    KEY: ClassVar[str] = "backend.net"  # the config path its errors name (a subclass may move it)

    model: str = "mesh"  # "mesh" (default) | "rigid" (the legacy dead bucket)
    stiffness_n_per_m: float = 2000.0  # normal stiffness at the pocket centre
    stiffening_per_m2: float = 625.0  # s in k delta (1 + s delta^2): doubles at 40 mm
    damping_n_s_per_m: float = 3.0  # c, linear normal damping
    hunt_crossley_n_s_per_m2: float = 3000.0  # lam, Hunt-Crossley-type damping lam delta rate (calibrated: sim.yaml)
    edge_stiffness_max_ratio: float = 20.0  # cap of k / k_centre near the tie line
    friction: float = 0.6  # Coulomb coefficient ball rubber on nylon mesh
    slip_damping_n_s_per_m: float = 30.0  # viscous regularisation of sticking
    rolling_resistance: float = 0.1  # rolling-resistance coefficient (torque / (r F_n))
    spin_damping_n_m_s: float = 0.01  # viscous regularisation of the rolling resistance
    frame_restitution: float = 0.7  # ball on the moulded frame (Bullet multiplies: ball's is 1)
    frame_friction: float = 0.5
    substep_hz: float = 4800.0  # internal integration rate of the mesh contact

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        require_choice(f"{self.KEY}.model", self.model, NET_MODELS)
        ranges = {
            "stiffness_n_per_m": (1.0, 1e6),
            "stiffening_per_m2": (0.0, 1e6),
            "damping_n_s_per_m": (0.0, 1e3),
            "hunt_crossley_n_s_per_m2": (0.0, 1e6),
            "edge_stiffness_max_ratio": (1.0, 1e3),
            "friction": (0.0, 2.0),
            "slip_damping_n_s_per_m": (0.0, 1e3),
            "rolling_resistance": (0.0, 1.0),
            "spin_damping_n_m_s": (0.0, 1.0),
            "frame_restitution": (0.0, 1.0),
            "frame_friction": (0.0, 2.0),
            "substep_hz": (600.0, 100_000.0),
        }
        require_ranges(self.KEY, self, ranges)


# ------------------------------------------------------------------------------------------
# Pure model (plain floats: it runs at the sub-step rate)
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SurfacePoint:
    """The rest surface under a point (x, z) of the opening, head frame."""

    y: float  # m, rest depth
    normal: tuple[float, float, float]  # unit normal, pointing deeper (+y side)
    stiffness_n_per_m: float


def rest_surface(x: float, z: float, geom: PocketGeometry, cfg: NetConfig) -> SurfacePoint | None:
    """Rest depth, normal and local stiffness under (x, z); None outside the opening."""
    inside, y, nx, ny, nz, k = _surface(x, z, _law(geom, cfg))
    return SurfacePoint(y, (nx, ny, nz), k) if inside else None


def normal_force(delta: float, delta_rate: float, stiffness: float, cfg: NetConfig) -> float:
    """Normal mesh force (N) for penetration ``delta`` (m) > 0 and its rate (m/s); >= 0."""
    return _normal(delta, delta_rate, stiffness, cfg.stiffening_per_m2, cfg.damping_n_s_per_m,
                   cfg.hunt_crossley_n_s_per_m2)


def linear_restitution(stiffness: float, damping: float, mass: float) -> float:
    """Closed-form restitution of a mass on a linear spring-damper that cannot pull.

    With zeta = c / (2 sqrt(k m)) < 1 the contact ends when the force k x + c x' reaches zero,
    at omega_d t = pi - 2 asin(zeta), where the speed is exactly exp(-zeta omega t) times the
    impact speed: e = exp(-zeta (pi - 2 asin zeta) / sqrt(1 - zeta^2)). (The textbook
    exp(-zeta pi / sqrt(1 - zeta^2)) ends the contact at x = 0 with the spring pulling.)
    """
    zeta = damping / (2.0 * math.sqrt(stiffness * mass))
    if zeta >= 1.0:
        return 0.0
    return math.exp(-zeta * (math.pi - 2.0 * math.asin(zeta)) / math.sqrt(1.0 - zeta * zeta))


@dataclass(frozen=True)
class ContactStep:
    """One physics step of the ball against the mesh, head frame (frozen over the step)."""

    position: tuple[float, float, float]  # ball centre at the end, m
    velocity: tuple[float, float, float]  # ball velocity relative to the head point, m/s
    spin: tuple[float, float, float]  # ball angular velocity, rad/s
    impulse: tuple[float, float, float]  # mesh impulse on the ball over the step, N s
    angular_impulse: tuple[float, float, float]  # mesh angular impulse about the centre, N m s
    touched: bool  # the mesh pushed at some sub-step
    max_deflection_m: float  # largest penetration of the rest surface during the step


def integrate_contact(
    position: tuple[float, float, float],
    velocity: tuple[float, float, float],
    spin: tuple[float, float, float],
    head_spin: tuple[float, float, float],
    accel: tuple[float, float, float],
    side: int,
    dt: float,
    n_sub: int,
    geom: PocketGeometry,
    cfg: NetConfig,
    mass: float,
    radius: float,
) -> ContactStep:
    """Explicit-midpoint integration of the ball against the mesh over ``dt`` in ``n_sub`` steps.

    position / velocity: ball centre and its velocity relative to the head's material point,
    head frame; spin / head_spin: ball and head angular velocity (head frame); accel: the other
    accelerations (gravity + aerodynamic force / m, head frame); side +1: the ball is in front
    of the mesh (in the pocket), -1 behind it.
    """
    r = _integrate(*position, *velocity, *spin, *head_spin, *accel, side, dt, n_sub, _law(geom, cfg),
                   SOLID_SPHERE_INERTIA * mass * radius * radius, mass, radius)
    return ContactStep(r[0:3], r[3:6], r[6:9], r[9:12], r[12:15], r[15], r[16])


@njit(cache=True)
def _integrate(x, y, z, ux, uy, uz, wx, wy, wz, hx, hy, hz, ax, ay, az, side, dt, n_sub, law, inertia, mass,
               radius):
    """The sub-step loop of :func:`integrate_contact`, compiled; plain-float operations in the
    order of the model's Python form (tests/test_net.py checks it against its interpreted self)."""
    h = dt / n_sub
    jx = jy = jz = lx = ly = lz = 0.0
    touched = False
    dmax = 0.0
    im, ii, hh = 1.0 / mass, 1.0 / inertia, 0.5 * h
    for _ in range(n_sub):
        hit, fx, fy, fz, tx, ty, tz, d = _wrench(x, y, z, ux, uy, uz, wx - hx, wy - hy, wz - hz, side, radius, law)
        xm, ym, zm = x + hh * ux, y + hh * uy, z + hh * uz
        uxm, uym, uzm = ux + hh * (ax + fx * im), uy + hh * (ay + fy * im), uz + hh * (az + fz * im)
        wxm, wym, wzm = wx + hh * tx * ii, wy + hh * ty * ii, wz + hh * tz * ii
        hit, fx, fy, fz, tx, ty, tz, d = _wrench(xm, ym, zm, uxm, uym, uzm, wxm - hx, wym - hy, wzm - hz, side,
                                                 radius, law)
        if hit:
            touched = True
            dmax = pymax(dmax, d)
        x, y, z = x + h * uxm, y + h * uym, z + h * uzm
        ux, uy, uz = ux + h * (ax + fx * im), uy + h * (ay + fy * im), uz + h * (az + fz * im)
        wx, wy, wz = wx + h * tx * ii, wy + h * ty * ii, wz + h * tz * ii
        jx, jy, jz = jx + h * fx, jy + h * fy, jz + h * fz
        lx, ly, lz = lx + h * tx, ly + h * ty, lz + h * tz
    return (x, y, z, ux, uy, uz, wx, wy, wz, jx, jy, jz, lx, ly, lz, touched, dmax)


def contact_substeps(cfg: NetConfig, mass: float, radius: float, dt: float) -> int:
    """Sub-steps per physics step ``dt``: at least ``substep_hz``, and small enough for the
    explicit midpoint rule to stay stable and accurate with stiffer or more damped materials
    than the defaults (which these bounds leave at ``substep_hz``): a quarter radian of the
    stiffest normal oscillation reachable by a ball (k up to 3 k_centre, 50 mm deep), and half the
    time constants of the normal damping and of the slip and spin regularisation."""
    inertia = SOLID_SPHERE_INERTIA * mass * radius * radius
    m_slip = 1.0 / (1.0 / mass + radius * radius / inertia)  # effective mass of contact-point slip
    k = 3.0 * cfg.stiffness_n_per_m * (1.0 + 3.0 * cfg.stiffening_per_m2 * 0.05**2)
    bounds = [1.0 / cfg.substep_hz, 0.25 * math.sqrt(mass / k)]
    for c, m in ((cfg.damping_n_s_per_m + 0.05 * cfg.hunt_crossley_n_s_per_m2, mass),
                 (cfg.slip_damping_n_s_per_m, m_slip), (cfg.spin_damping_n_m_s, inertia)):
        if c > 0.0:
            bounds.append(0.5 * m / c)
    return max(1, math.ceil(dt / min(bounds) - 1e-9))


def touch_box(geom: PocketGeometry, radius: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """Box (lo (3,), hi (3,), m) in the pocket's frame (the frame link's, as :class:`PocketGeometry`)
    holding every ball centre the mesh can push (with the side :func:`front_side` gives a ball not
    in contact): :func:`_wrench` pushes only over the
    opening (x, z) and nearer than ``radius`` to the rest surface along its normal; the surface
    spans y in [tie, depth] with normals no flatter than at its steepest slope (the opening's
    edges), so the centre is within ``radius / ny_min`` of that y range
    (tests/test_sim_fast_flight.py samples it)."""
    sag = geom.depth_m - geom.tie_depth_m
    gx, gz = 2.0 * sag / (0.5 * (geom.x_max - geom.x_min)), 2.0 * sag / (0.5 * (geom.z_max - geom.z_min))
    dy = radius * math.sqrt(1.0 + gx * gx + gz * gz)
    return (geom.x_min, geom.tie_depth_m - dy, geom.z_min), (geom.x_max, geom.depth_m + dy, geom.z_max)


def front_side(position: tuple[float, float, float], geom: PocketGeometry) -> int:
    """+1 when the ball centre is in front of the rest surface (the pocket side), else -1; the
    surface is extended beyond the opening at its edge value."""
    x, y, z = position
    xi = (2.0 * min(max(x, geom.x_min), geom.x_max) - geom.x_min - geom.x_max) / (geom.x_max - geom.x_min)
    ze = (2.0 * min(max(z, geom.z_min), geom.z_max) - geom.z_min - geom.z_max) / (geom.z_max - geom.z_min)
    y_rest = geom.tie_depth_m + (geom.depth_m - geom.tie_depth_m) * (1 - xi * xi) * (1 - ze * ze)
    return 1 if y < y_rest else -1


# Plain-float constants of the mesh law (derived once per config), a tuple for the kernels
(_XC, _ZC, _AX, _AZ, _XMIN, _XMAX, _ZMIN, _ZMAX, _TIE, _SAG, _K0, _KMAX, _STIFF, _C, _LAM, _MU, _CSLIP, _MUROLL,
 _CROLL) = range(19)  # xc, zc: opening centre; ax, az: its half-extents; sag = depth - tie
_LAW_CACHE: dict[tuple, tuple[float, ...]] = {}


def _law(geom: PocketGeometry, cfg: NetConfig) -> tuple[float, ...]:
    key = (geom, cfg)
    law = _LAW_CACHE.get(key)
    if law is None:
        law = tuple(float(v) for v in (
            0.5 * (geom.x_min + geom.x_max), 0.5 * (geom.z_min + geom.z_max),
            0.5 * (geom.x_max - geom.x_min), 0.5 * (geom.z_max - geom.z_min),
            geom.x_min, geom.x_max, geom.z_min, geom.z_max,
            geom.tie_depth_m, geom.depth_m - geom.tie_depth_m,
            cfg.stiffness_n_per_m, cfg.edge_stiffness_max_ratio * cfg.stiffness_n_per_m,
            cfg.stiffening_per_m2, cfg.damping_n_s_per_m, cfg.hunt_crossley_n_s_per_m2,
            cfg.friction, cfg.slip_damping_n_s_per_m, cfg.rolling_resistance, cfg.spin_damping_n_m_s,
        ))
        if len(_LAW_CACHE) > 64:
            _LAW_CACHE.clear()
        _LAW_CACHE[key] = law
    return law


@njit(cache=True)
def _surface(x, z, L):
    """(inside, y_rest, nx, ny, nz, k) under (x, z); inside False outside the opening."""
    if not (L[_XMIN] < x < L[_XMAX] and L[_ZMIN] < z < L[_ZMAX]):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0
    xi = (x - L[_XC]) / L[_AX]
    ze = (z - L[_ZC]) / L[_AZ]
    sx = 1.0 - xi * xi
    sz = 1.0 - ze * ze
    y_rest = L[_TIE] + L[_SAG] * sx * sz
    gx = -2.0 * L[_SAG] * xi * sz / L[_AX]  # d y_rest / dx
    gz = -2.0 * L[_SAG] * ze * sx / L[_AZ]
    inv = 1.0 / math.sqrt(1.0 + gx * gx + gz * gz)
    k = pymin(0.5 * L[_K0] * (1.0 / sx + 1.0 / sz), L[_KMAX])
    return True, y_rest, -gx * inv, inv, -gz * inv, k


@njit(cache=True)
def _normal(delta, rate, k, stiffening, c, lam):
    return pymax(0.0, k * delta * (1.0 + stiffening * delta * delta) + (c + lam * delta) * rate)


@njit(cache=True)
def _wrench(x, y, z, ux, uy, uz, wx, wy, wz, side, radius, L):
    """(hit, mesh force and torque on the ball (head frame), penetration); hit False: no contact.
    (ux, uy, uz): ball velocity relative to the head; (wx, wy, wz): spin relative to the head."""
    inside, y_rest, nx, ny, nz, k = _surface(x, z, L)
    if not inside:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    dist = (y_rest - y) * ny  # centre's distance in front of the surface (ny = cos of the slope)
    delta = radius - side * dist
    if delta <= 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    rate = side * (ux * nx + uy * ny + uz * nz)
    fn = _normal(delta, rate, k, L[_STIFF], L[_C], L[_LAM])
    # contact point offset from the centre, toward the mesh: rho = side * radius * n
    rx, ry, rz = side * radius * nx, side * radius * ny, side * radius * nz
    # slip velocity of the ball's surface at the contact point, tangential part
    vx = ux + wy * rz - wz * ry
    vy = uy + wz * rx - wx * rz
    vz = uz + wx * ry - wy * rx
    vn = vx * nx + vy * ny + vz * nz
    vx, vy, vz = vx - vn * nx, vy - vn * ny, vz - vn * nz
    slip = math.sqrt(vx * vx + vy * vy + vz * vz)
    gain = L[_CSLIP]
    if slip * gain > L[_MU] * fn:
        gain = L[_MU] * fn / slip
    ftx, fty, ftz = -gain * vx, -gain * vy, -gain * vz
    spin = math.sqrt(wx * wx + wy * wy + wz * wz)
    roll = L[_CROLL]
    if spin * roll > L[_MUROLL] * radius * fn:
        roll = L[_MUROLL] * radius * fn / spin
    fnx = -side * fn
    return (
        True,
        fnx * nx + ftx, fnx * ny + fty, fnx * nz + ftz,
        ry * ftz - rz * fty - roll * wx, rz * ftx - rx * ftz - roll * wy, rx * fty - ry * ftx - roll * wz,
        delta,
    )
