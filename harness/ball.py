"""Ball flight: gravity, quadratic drag and Magnus lift, and the predictor F_o_hat(t; theta_o).

One source of truth for the ball model: the simulator applies :func:`aero_force` to its PyBullet
ball, the Kalman filter's process model and the drag predictor integrate :func:`acceleration`,
and the Newtonian predictor (the paper's default) is :func:`ballistic`.

Forces (parameters.md): F_d = -1/2 rho A C_D |v| v;  F_m = 1/2 rho A C_L |v|^2 (w_hat x v_hat),
with the published spin-ratio fit C_L = 1 / (2.022 + 0.981 / S), S = r |w| / |v|.
Spin is assumed constant over a < 1.5 s flight (its decay time is several seconds).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from harness.validation import require_choice, require_range, require_ranges

GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s^2


@dataclass(frozen=True)
class BallPath:
    """Ball states at a sequence of times: ``position`` (T, 3) m and ``velocity`` (T, 3) m/s
    (shape (3,) each where a function says it takes a scalar time)."""

    position: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True)
class AeroVariation:
    """Ball-to-ball and throw-to-throw spread of the aerodynamics the *world's* ball gets
    (:func:`draw_trial_ball`); the estimator and predictor use the nominal values. Uniform draws.
    Defaults: a lacrosse ball (parameters.md: C_D ~0.47-0.5; the C_L fit is a tennis-ball fit,
    so its scale for a smooth rubber ball is an assumption: +-50 %)."""

    drag_coefficient_min: float = 0.47
    drag_coefficient_max: float = 0.50
    lift_scale_min: float = 0.5
    lift_scale_max: float = 1.5

    def __post_init__(self) -> None:
        for key, hi in (("drag_coefficient", 2.0), ("lift_scale", 5.0)):
            lo_v = getattr(self, f"{key}_min")
            require_range(f"ball.variation.{key}_min", lo_v, 0.0, hi)
            require_range(f"ball.variation.{key}_max", getattr(self, f"{key}_max"), lo_v, hi)


@dataclass(frozen=True)
class BallParams:
    """Physical ball: nominal catalogue values (what an estimator knows) and ``variation``, the
    spread the world's ball is drawn from per trial. Defaults: a lacrosse ball (parameters.md)."""

    name: str = "lacrosse"
    mass_kg: float = 0.145
    radius_m: float = 0.0318
    drag_coefficient: float = 0.48
    lift_scale: float = 1.0  # multiplies the C_L fit (0 disables Magnus)
    air_density: float = 1.2  # kg/m^3
    restitution: float = 0.80  # ball-floor coefficient of restitution
    variation: AeroVariation = field(default_factory=AeroVariation)

    def __post_init__(self) -> None:
        require_ranges("ball", self, {
            "mass_kg": (1e-3, 10.0),
            "radius_m": (1e-3, 0.5),
            "drag_coefficient": (0.0, 2.0),
            "lift_scale": (0.0, 5.0),
            "air_density": (0.0, 2.0),
            "restitution": (0.0, 1.0),
        })

    @property
    def area_m2(self) -> float:
        return float(np.pi * self.radius_m**2)

    @property
    def drag_k(self) -> float:
        """k such that a_drag = -k |v| v (1/m)."""
        return 0.5 * self.air_density * self.area_m2 * self.drag_coefficient / self.mass_kg


LACROSSE = BallParams()
TENNIS = BallParams(
    name="tennis", mass_kg=0.058, radius_m=0.0335, drag_coefficient=0.507, restitution=0.75,
    variation=AeroVariation(0.483, 0.531, 0.8, 1.2),  # C_D 0.507 +- 0.024; C_L fit +-20 % (assumption)
)


# the harness.throws.trial_rng stream every world (the simulator, the hardware emulator's ball)
# draws its trial ball from, so that one (seed, thrower, trial) meets the same ball everywhere
STREAM_BALL_AERO = 105


def draw_trial_ball(nominal: BallParams, rng: np.random.Generator) -> BallParams:
    """The world's ball for one trial: C_D and the lift scale drawn uniformly from
    ``nominal.variation`` (always two uniforms, in that order, so the stream stays aligned);
    mass, radius and restitution stay nominal. The result carries a zero-width variation."""
    var = nominal.variation
    cd = float(rng.uniform(var.drag_coefficient_min, var.drag_coefficient_max))
    lift = float(rng.uniform(var.lift_scale_min, var.lift_scale_max))
    return dataclasses.replace(
        nominal, drag_coefficient=cd, lift_scale=lift, variation=AeroVariation(cd, cd, lift, lift)
    )


def lift_coefficient(speed: np.ndarray, spin_rate: np.ndarray, params: BallParams) -> np.ndarray:
    """C_L from the spin ratio S = r|w|/|v| (dimensionless); 0 where there is no spin."""
    speed = np.asarray(speed, dtype=float)
    spin_rate = np.asarray(spin_rate, dtype=float)
    s = params.radius_m * spin_rate / np.maximum(speed, 1e-9)
    with np.errstate(divide="ignore"):
        cl = np.where(s > 1e-12, 1.0 / (2.022 + 0.981 / np.maximum(s, 1e-12)), 0.0)
    return params.lift_scale * cl


def aero_force(vel: np.ndarray, spin: np.ndarray, params: BallParams) -> np.ndarray:
    """Drag + Magnus force (N), shape (..., 3), for velocity (..., 3) m/s and spin (..., 3) rad/s."""
    vel = np.asarray(vel, dtype=float)
    spin = np.asarray(spin, dtype=float)
    speed = np.linalg.norm(vel, axis=-1, keepdims=True)
    spin_rate = np.linalg.norm(spin, axis=-1, keepdims=True)
    q = 0.5 * params.air_density * params.area_m2  # N / (m/s)^2 per unit coefficient
    drag = -q * params.drag_coefficient * speed * vel
    cl = lift_coefficient(speed, spin_rate, params)
    # |v|^2 (w_hat x v_hat) = |v| (w x v) / |w|
    magnus = q * cl * speed * np.cross(spin, vel) / np.maximum(spin_rate, 1e-12)
    return drag + magnus


def aero_force_point(vel, spin, params: BallParams) -> tuple[float, float, float]:
    """:func:`aero_force` for one ball, in scalar arithmetic (~20x faster than the array path
    for a single 3-vector; the simulator calls it every physics step). Returns (Fx, Fy, Fz) N."""
    vx, vy, vz = vel
    wx, wy, wz = spin
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    spin_rate = math.sqrt(wx * wx + wy * wy + wz * wz)
    q = 0.5 * params.air_density * params.area_m2
    kd = -q * params.drag_coefficient * speed
    fx, fy, fz = kd * vx, kd * vy, kd * vz
    if spin_rate > 1e-12 and speed > 1e-9:
        s = params.radius_m * spin_rate / speed
        cl = params.lift_scale / (2.022 + 0.981 / s)
        km = q * cl * speed / spin_rate
        fx += km * (wy * vz - wz * vy)
        fy += km * (wz * vx - wx * vz)
        fz += km * (wx * vy - wy * vx)
    return fx, fy, fz


def acceleration(vel: np.ndarray, spin: np.ndarray, params: BallParams) -> np.ndarray:
    """Total acceleration (m/s^2): gravity + (drag + Magnus) / m. Shapes (..., 3)."""
    return GRAVITY + aero_force(vel, spin, params) / params.mass_kg


def ballistic(p0: np.ndarray, v0: np.ndarray, t: np.ndarray | float) -> BallPath:
    """Closed-form gravity-only flight from (p0, v0) (3,) at ``t`` s (scalar or (T,)); the path's
    arrays are (3,) or (T, 3)."""
    t = np.asarray(t, dtype=float)
    tt = t[..., None]
    p = np.asarray(p0) + np.asarray(v0) * tt + 0.5 * GRAVITY * tt**2
    v = np.asarray(v0) + GRAVITY * tt
    return BallPath(position=p, velocity=v)


def rk4_step(
    p: np.ndarray, v: np.ndarray, spin: np.ndarray, dt: float, params: BallParams
) -> tuple[np.ndarray, np.ndarray]:
    """One classical Runge-Kutta step of (p, v); broadcasts over leading dims."""
    a1 = acceleration(v, spin, params)
    v2 = v + 0.5 * dt * a1
    a2 = acceleration(v2, spin, params)
    v3 = v + 0.5 * dt * a2
    a3 = acceleration(v3, spin, params)
    v4 = v + dt * a3
    a4 = acceleration(v4, spin, params)
    p_next = p + dt / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
    v_next = v + dt / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    return p_next, v_next


def rk4_step_point(p: np.ndarray, v: np.ndarray, spin: np.ndarray, dt: float,
                   ball: BallParams) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rk4_step` for one ball ((p, v) (3,) after ``dt`` s, ``spin`` (3,) rad/s held), its
    stages in plain floats on :func:`aero_force_point`: ~22 us a step against the numpy path's
    ~0.5 ms (the emulated world's 2 ms real-time step, ``hardware/emulate/world.py``)."""
    gx, gy, gz = (float(g) for g in GRAVITY)
    im = 1.0 / ball.mass_kg
    w = (float(spin[0]), float(spin[1]), float(spin[2]))
    v1 = (float(v[0]), float(v[1]), float(v[2]))

    def accel(u):
        f = aero_force_point(u, w, ball)
        return (gx + f[0] * im, gy + f[1] * im, gz + f[2] * im)

    a1 = accel(v1)
    v2 = tuple(v1[i] + 0.5 * dt * a1[i] for i in range(3))
    a2 = accel(v2)
    v3 = tuple(v1[i] + 0.5 * dt * a2[i] for i in range(3))
    a3 = accel(v3)
    v4 = tuple(v1[i] + dt * a3[i] for i in range(3))
    a4 = accel(v4)
    p_next = np.array([p[i] + dt / 6.0 * (v1[i] + 2 * v2[i] + 2 * v3[i] + v4[i]) for i in range(3)])
    v_next = np.array([v1[i] + dt / 6.0 * (a1[i] + 2 * a2[i] + 2 * a3[i] + a4[i]) for i in range(3)])
    return p_next, v_next


def integrate(
    p0: np.ndarray,
    v0: np.ndarray,
    spin: np.ndarray,
    times: np.ndarray,
    params: BallParams,
    max_dt: float = 1.0 / 600.0,
) -> BallPath:
    """The flight's states (T, 3) at ``times`` (T,) s, relative to the state at 0, visited in
    turn (increasing for a flight; a negative time integrates backwards, e.g. a tracked ball
    flown back to its release).

    RK4 with sub-steps no longer than ``max_dt``.
    """
    times = np.asarray(times, dtype=float)
    p = np.asarray(p0, dtype=float).copy()
    v = np.asarray(v0, dtype=float).copy()
    spin = np.asarray(spin, dtype=float)
    out_p = np.empty((len(times), 3))
    out_v = np.empty((len(times), 3))
    t = 0.0
    for i, target in enumerate(times):
        span = target - t
        if span != 0:
            n = max(1, int(np.ceil(abs(span) / max_dt - 1e-9)))  # >= 1: a tiny span must not divide by 0
            h = span / n
            for _ in range(n):
                p, v = rk4_step(p, v, spin, h, params)
            t = target
        out_p[i] = p
        out_v[i] = v
    return BallPath(position=out_p, velocity=out_v)


@dataclass(frozen=True)
class Predictor:
    """F_o_hat(t; theta_o): predicted ball position and velocity at absolute times.

    ``model="ballistic"`` is the paper's Newtonian predictor; ``"drag"`` integrates
    :func:`acceleration` (no spin: perception does not observe it).
    """

    model: str = "ballistic"
    ball: BallParams = LACROSSE
    max_dt: float = 1.0 / 150.0

    def __post_init__(self) -> None:
        require_choice("predictor.model", self.model, ("ballistic", "drag"))

    def predict(
        self, position: np.ndarray, velocity: np.ndarray, stamp: float, times: np.ndarray
    ) -> BallPath:
        """The predicted path, arrays (T, 3), at absolute ``times`` (T,) s (a scalar is one time)
        from the state (``position`` m, ``velocity`` m/s, (3,)) at ``stamp`` s."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        rel = times - stamp
        if self.model == "ballistic":
            return ballistic(position, velocity, rel)
        order = np.argsort(rel)
        path = integrate(position, velocity, np.zeros(3), np.maximum(rel[order], 0.0), self.ball, self.max_dt)
        out_p = np.empty_like(path.position)
        out_v = np.empty_like(path.velocity)
        out_p[order] = path.position
        out_v[order] = path.velocity
        return BallPath(position=out_p, velocity=out_v)
