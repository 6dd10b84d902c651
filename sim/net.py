"""The lacrosse pocket: a compliant string mesh tied to the head's rigid frame.

Two models, picked by ``backend.net.model``:

* ``rigid`` (legacy, the world before issue 9): the URDF ``head`` link's dead
  bucket, a floor and four 72 mm walls, with the restitution drawn per trial. PyBullet does all
  of it; this module only reports which part the ball touched.
* ``mesh``: the head link's bucket is switched off for the ball; the ball meets the rigid frame
  (link ``lacrosse_frame`` of ``harness/assets/robot.urdf``: scoop, two sidewalls, throat and
  shaft stub, 12 mm boxes, PyBullet rigid contact with ``frame_restitution``) and the pocket,
  which is no collision shape but a force computed here every physics step.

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

Integration, converged in the time step
    The ball's motion relative to the head, with gravity, the aerodynamic force of the physics
    step and the mesh force, is integrated inside each physics step with explicit-midpoint
    sub-steps of ~1 / ``substep_hz`` or shorter (:func:`contact_substeps`: stable for stiffer or
    more damped materials too), the head translating at its point velocity with its rotation
    frozen over one physics step. The mesh impulse / dt (and the angular impulse / dt as a torque) is
    applied to the ball with ``applyExternalForce`` so PyBullet's velocity after the step equals
    the sub-stepped one exactly; PyBullet's semi-implicit Euler position update would then lag
    (an O(dt) energy error that made a 600 Hz drop rebound 15 % low in a prototype), so after
    the step the ball is moved by the difference between the sub-stepped position and PyBullet's
    prediction of its own update (a correction under ~1 mm, applied on top of whatever rigid
    contact did in the same step). The reaction force acts on the head link at
    the contact point (the rolling-resistance torque's reaction, < 5 mN m, is left out).

Cost
    Nothing is computed while the ball is farther than ``GATE_M`` from the head (the head pose
    is refreshed once per control period then); near the head, one ``getLinkState`` and one
    ``getContactPoints`` per physics step, plus the sub-steps while in contact (compiled with
    numba: the model's float operations in its order; ~6 us per physics step).

Contacts (for the failure taxonomy, :mod:`harness.metrics`)
    Per physics step the module records whether the ball touched the inside of the pocket
    (``net``: mesh force > 0 from the front; rigid model: a head-link contact deeper than the
    tie line with the ball's centre inside the bucket) or the rest of the head (``frame``:
    PyBullet contact points on the frame link, the mesh pushed from behind; rigid: every other
    head-link contact, e.g. the rim or the bucket's outside), accumulated until the backend
    takes them for the tick's ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pybullet as p
from numba import njit

from harness.ball import GRAVITY
# the head's geometry, shared with the emulated cell (re-exported here for sim's modules)
from harness.pocket_geometry import FRAME_BOXES, PocketGeometry, load_pocket_geometry  # noqa: F401
from harness.validation import require_choice, require_ranges
from sim.compiled import pymax, pymin

NET_MODELS = ("rigid", "mesh")
GATE_M = 0.45  # m, ball-to-head distance under which the pocket is evaluated every physics step
GRAVITY_XYZ = tuple(float(g) for g in GRAVITY)  # the world PyBullet is given (sim/backend.py)
SOLID_SPHERE_INERTIA = 0.4  # I = 0.4 m r^2 (PyBullet's sphere; a lacrosse ball is solid rubber)


@dataclass(frozen=True)
class NetConfig:
    """Hydra schema ``backend.net``: the pocket model and the mesh's material (the geometry is
    the robot's: ``harness/assets/robot.urdf`` frame link + ``robot.yaml`` ``pocket_mesh``).
    Sources and assumptions per value in ``conf/backend/sim.yaml``."""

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
        require_choice("backend.net.model", self.model, NET_MODELS)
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
        require_ranges("backend.net", self, ranges)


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


# ------------------------------------------------------------------------------------------
# PyBullet shell: one per backend, re-attached to every new world
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PocketContacts:
    """What the ball touched since the last call of :meth:`PocketPhysics.take_contacts`."""

    frame: bool  # the head but not the pocket's inside: frame, shaft stub, back of the pocket
    net: bool  # the inside of the pocket (mesh, or the rigid bucket below the tie line)


def _mat(quat) -> tuple:
    return p.getMatrixFromQuaternion(quat)  # row-major 3x3: R[i][j] = m[3 i + j]


def _to_local(m, v):
    return (m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
            m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
            m[2] * v[0] + m[5] * v[1] + m[8] * v[2])


def _to_world(m, v):
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
            m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


class PocketPhysics:
    """The pocket in one PyBullet world: mesh forces (``mesh``) and contact bookkeeping (both).

    Lifecycle: :meth:`attach` after the world is built (sets the collision filters and the
    frame's contact material); per physics step :meth:`before_step` (before ``stepSimulation``,
    with the ball state and the other external force applied this step) and :meth:`after_step`;
    per tick :meth:`take_contacts`.
    """

    def __init__(self, cfg: NetConfig, geom: PocketGeometry, mass: float, radius: float,
                 dt: float, refresh_steps: int):
        self.cfg = cfg
        self.geom = geom
        self.mass = mass
        self.radius = radius
        self.dt = dt
        self.n_sub = contact_substeps(cfg, mass, radius, dt)
        self.refresh_steps = max(1, refresh_steps)
        self.mesh = cfg.model == "mesh"
        self.touch_box = touch_box(geom, radius)
        # a ball nearer than this to the rest surface's y range cannot cross it within a step
        # without being pushed (the box is thicker than a step's travel, see _clear_of_mesh)
        self._touch_dy = geom.tie_depth_m - self.touch_box[0][1]

    def attach(self, client: int, robot_id: int, ball_id: int, head_link: int, frame_link: int) -> None:
        self.c, self.robot, self.ball = client, robot_id, ball_id
        self.head_link, self.frame_link = head_link, frame_link
        if self.mesh:  # the bucket off for the ball; the frame is the head's rigid part
            p.setCollisionFilterPair(robot_id, ball_id, head_link, -1, 0, physicsClientId=client)
            p.changeDynamics(robot_id, frame_link, restitution=self.cfg.frame_restitution,
                             lateralFriction=self.cfg.frame_friction, physicsClientId=client)
        else:  # the frame boxes lie inside the bucket's walls: leave the bucket alone
            p.setCollisionFilterPair(robot_id, ball_id, frame_link, -1, 0, physicsClientId=client)
        self.contact_link = frame_link if self.mesh else head_link
        self._head = None  # (position, rotation, linear velocity, angular velocity) of the frame
        self._since_refresh = self.refresh_steps
        self._near = False
        self._side = 1
        self._in_contact = False
        self._correction = None
        self._touched_frame = self._touched_net = False
        self.max_deflection_m = 0.0
        self.contact_steps = 0

    def _refresh_head(self) -> None:
        s = p.getLinkState(self.robot, self.frame_link, computeLinkVelocity=1,
                           computeForwardKinematics=1, physicsClientId=self.c)
        self._head = (s[0], _mat(s[1]), s[6], s[7])  # inertial origin = link frame (URDF)
        self._since_refresh = 0

    def forget_head(self) -> None:
        """The cached head pose is out of date (physics steps ran without :meth:`before_step`,
        as the backend's ``fast_flight`` does): the next gate samples it afresh."""
        self._head = None

    def _gate(self, ball_pos) -> bool:
        self._since_refresh += 1
        if self._head is None or self._since_refresh >= self.refresh_steps:
            self._refresh_head()
        hp = self._head[0]
        dx, dy, dz = ball_pos[0] - hp[0], ball_pos[1] - hp[1], ball_pos[2] - hp[2]
        near = dx * dx + dy * dy + dz * dz < GATE_M * GATE_M
        if near and self._since_refresh:
            self._refresh_head()
        return near

    def before_step(self, ball_pos, ball_vel, ball_spin, other_force) -> None:
        """Apply this step's mesh force (``mesh``); ``other_force`` (N, world): what else acts
        on the ball this step besides gravity (the aerodynamic force)."""
        self._near = self._gate(ball_pos)
        self._correction = None
        if not (self.mesh and self._near):
            return
        hp, m, hv, hw = self._head
        rel = (ball_pos[0] - hp[0], ball_pos[1] - hp[1], ball_pos[2] - hp[2])
        # velocity of the head's material point under the ball centre
        vp = (hv[0] + hw[1] * rel[2] - hw[2] * rel[1],
              hv[1] + hw[2] * rel[0] - hw[0] * rel[2],
              hv[2] + hw[0] * rel[1] - hw[1] * rel[0])
        r0 = _to_local(m, rel)
        g = GRAVITY_XYZ
        acc_w = (other_force[0] / self.mass + g[0], other_force[1] / self.mass + g[1],
                 other_force[2] / self.mass + g[2])
        if not self._in_contact:
            self._side = front_side(r0, self.geom)
            if self._clear_of_mesh(r0, (ball_vel[0] - vp[0], ball_vel[1] - vp[1], ball_vel[2] - vp[2]), acc_w):
                return  # what integrate_contact would find: no push, still not in contact
        step = integrate_contact(
            r0, _to_local(m, (ball_vel[0] - vp[0], ball_vel[1] - vp[1], ball_vel[2] - vp[2])),
            _to_local(m, ball_spin), _to_local(m, hw), _to_local(m, acc_w), self._side,
            self.dt, self.n_sub, self.geom, self.cfg, self.mass, self.radius,
        )
        self._in_contact = step.touched
        if not step.touched:
            return
        if self._side > 0:
            self._touched_net = True
        else:
            self._touched_frame = True  # the back of the pocket: the head's outside
        self.contact_steps += 1
        self.max_deflection_m = max(self.max_deflection_m, step.max_deflection_m)
        dt = self.dt
        jw = _to_world(m, step.impulse)
        force = (jw[0] / dt, jw[1] / dt, jw[2] / dt)
        lw = _to_world(m, step.angular_impulse)
        c = self.c
        p.applyExternalForce(self.ball, -1, force, ball_pos, p.WORLD_FRAME, physicsClientId=c)
        p.applyExternalTorque(self.ball, -1, (lw[0] / dt, lw[1] / dt, lw[2] / dt), p.WORLD_FRAME,
                              physicsClientId=c)
        # reaction on the head at the contact point (ball surface toward the mesh)
        s = _surface(r0[0], r0[2], _law(self.geom, self.cfg))
        n = _to_world(m, (s[2], s[3], s[4]) if s[0] else (0.0, 1.0, 0.0))
        k = self._side * self.radius
        point = (ball_pos[0] + k * n[0], ball_pos[1] + k * n[1], ball_pos[2] + k * n[2])
        p.applyExternalForce(self.robot, self.head_link, (-force[0], -force[1], -force[2]), point,
                             p.WORLD_FRAME, physicsClientId=c)
        # position correction: sub-stepped end position minus PyBullet's own update
        dr = _to_world(m, (step.position[0] - r0[0], step.position[1] - r0[1], step.position[2] - r0[2]))
        v1 = [ball_vel[i] + (acc_w[i] + force[i] / self.mass) * dt for i in range(3)]
        self._correction = tuple(vp[i] * dt + dr[i] - v1[i] * dt for i in range(3))

    def _clear_of_mesh(self, r0, rel_vel, accel) -> bool:
        """True only when the ball centre at ``r0`` (the pocket's frame), moving at ``rel_vel`` relative
        to the head's material point with ``accel`` besides the mesh (m/s, m/s^2, world or head
        frame: only their norms count), stays outside :attr:`touch_box` over the step: farther
        from it than its travel ``|v| dt + |a| dt^2``, which is shorter than the box's margin
        about the surface (so the side the step starts with holds). Then
        :func:`integrate_contact` pushes nowhere: skipping it changes no bit."""
        dt = self.dt
        travel = (math.sqrt(rel_vel[0] ** 2 + rel_vel[1] ** 2 + rel_vel[2] ** 2) * dt
                  + math.sqrt(accel[0] ** 2 + accel[1] ** 2 + accel[2] ** 2) * dt * dt)
        if not travel < 0.5 * self._touch_dy:
            return False
        (lx, ly, lz), (hx, hy, hz) = self.touch_box
        x, y, z = r0
        dx, dy, dz = max(lx - x, 0.0, x - hx), max(ly - y, 0.0, y - hy), max(lz - z, 0.0, z - hz)
        return dx * dx + dy * dy + dz * dz > (travel + 1e-9) ** 2

    def after_step(self) -> None:
        """Apply the position correction of the mesh contact; record the rigid contacts."""
        if not self._near:
            return
        c = self.c
        if self._correction is not None:
            pos, orn = p.getBasePositionAndOrientation(self.ball, physicsClientId=c)
            lin, ang = p.getBaseVelocity(self.ball, physicsClientId=c)
            d = self._correction
            p.resetBasePositionAndOrientation(self.ball, (pos[0] + d[0], pos[1] + d[1], pos[2] + d[2]),
                                              orn, physicsClientId=c)
            p.resetBaseVelocity(self.ball, lin, ang, physicsClientId=c)
        head = None
        for cp in p.getContactPoints(bodyA=self.ball, bodyB=self.robot, physicsClientId=c):
            if cp[4] != self.contact_link or cp[9] <= 0.0:
                continue
            if self.mesh:
                self._touched_frame = True
                continue
            if head is None:  # rigid bucket: see the module docstring
                s = p.getLinkState(self.robot, self.frame_link, computeForwardKinematics=1, physicsClientId=c)
                hp, m = s[0], _mat(s[1])
                ball = p.getBasePositionAndOrientation(self.ball, physicsClientId=c)[0]
                head = (hp, m, _to_local(m, (ball[0] - hp[0], ball[1] - hp[1], ball[2] - hp[2])))
            hp, m, (bx, by, bz) = head
            pt = cp[6]
            depth = _to_local(m, (pt[0] - hp[0], pt[1] - hp[1], pt[2] - hp[2]))[1]
            g = self.geom
            inside = g.x_min < bx < g.x_max and g.z_min < bz < g.z_max and by < g.depth_m
            if depth > g.tie_depth_m and inside:
                self._touched_net = True
            else:
                self._touched_frame = True

    def take_contacts(self) -> PocketContacts:
        out = PocketContacts(frame=self._touched_frame, net=self._touched_net)
        self._touched_frame = self._touched_net = False
        return out

    def diagnostics(self) -> dict:
        return {"model": self.cfg.model, "max_deflection_m": self.max_deflection_m if self.mesh else float("nan"),
                "mesh_contact_steps": self.contact_steps}
