"""The cradling primitive after the catch (paper Sec. 3.2, "Cradling"): a framework piece.

Any controller can hand over to it at the catch time t_f with the commanded state there (the SQP
controller after its plan's t_f; a hybrid after its switch). Its parameters have no defaults
here: each controller's config is their one source (e.g. ``controllers.sqp.config.SQPConfig``'s
``cradle_*`` fields).

For t >= t_f the commanded (q, qd) follow an open-loop 2nd-order ODE q'' = u_c(t, q, qd):

    nu(t)   = min((t - t_f) / t_s, 1)
    v_d     = v_c (1 - nu) cos(pi nu) y_h          (slow down along the pocket normal)
    w_d     = -pi (y_h x e3)                        (turn the net to face up)
    v_h+    = v_h + dt k_v (v_d - v_h)              (one Euler step of eq. vel_lpf)
    w_h+    = w_h + dt k_w (w_d - w_h)
    qd+     = J^T (J J^T + mu^2 I)^-1 [v_h+; w_h+]   (damped least squares)
    u_c     = (qd+ - qd) / dt, scaled down uniformly until |u_c| <= qdd_a
    (q, qd) <- zero-order hold of u_c over dt

Sign convention (worked out): with angular velocity w, the head's y axis moves as
``dy/dt = w x y = -pi (y x e3) x y = -pi (e3 - (y.e3) y)``, i.e. y_h turns toward **-z**. y_h
points *into* the pocket (the ball enters along +y_h), so y_h = -z means the pocket floor is
below the ball and its mouth faces up: the ball rests in the net. y_h = -e3 is the stable
equilibrium of this flow (y_h = +e3 is the unstable one), and the ball at the catch already
moves ~35 deg downward, so y_h starts in the right half-sphere.

The DLS inverse gives the minimum-norm joint velocity for the desired twist, so any motion in
the arm's 1-D null space (mostly the rail sliding with the arm compensating) is braked too,
within the acceleration limits. Extra safety beyond the paper: joint velocities are clipped to
qd_max and to the braking envelope ``|qd| <= sqrt(2 qdd_a d)`` (d = distance to the position
limit ahead), so a limit is never hit, and positions are clipped into the limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.limits import JointLimits
from harness.protocols import CONTROL_PERIOD_S, Command
from harness.validation import require_range

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class CradleParams:
    """The primitive's parameters (paper Sec. 3.2)."""

    t_s: float  # s, slow-down time
    k_v: float  # 1/s, translational velocity gain
    k_w: float  # 1/s, rotational velocity gain
    v_c: float  # m/s, catching speed along head y (the SQP's v_c)
    damping: float  # DLS damping mu (m/s | rad/s scale)

    def __post_init__(self) -> None:
        for name in ("t_s", "k_v", "k_w"):
            require_range(f"cradle.{name}", getattr(self, name), lo=0.0, lo_open=True)
        require_range("cradle.v_c", self.v_c)
        require_range("cradle.damping", self.damping, lo=0.0)


@dataclass(frozen=True)
class Twist:
    """The head's desired twist in the world frame: ``linear`` (3,) m/s, ``angular`` (3,) rad/s."""

    linear: np.ndarray
    angular: np.ndarray


def desired_twist(y_h: np.ndarray, t: float, t_f: float, params: CradleParams) -> Twist:
    """The paper's (v_d, w_d) at time t (s) for the head's y axis y_h (3,) (world)."""
    nu = min(max((t - t_f) / params.t_s, 0.0), 1.0)
    v_d = params.v_c * (1.0 - nu) * math.cos(math.pi * nu) * y_h
    w_d = -math.pi * np.cross(y_h, E3)
    return Twist(linear=v_d, angular=w_d)


def cradle_step(
    robot: Any,
    q: np.ndarray,
    qd: np.ndarray,
    t: float,
    dt: float,
    t_f: float,
    params: CradleParams,
    limits: JointLimits,
) -> Command:
    """One control step of the cradle from the commanded state (q, qd) (7,) at time t (pure).

    ``robot`` provides ``fk`` and ``jacobian`` (``harness.robot.RobotModel``); ``limits``'
    ``qdd_max`` is the acceleration the primitive may use. Returns the commanded state at t + dt.
    """
    q = np.asarray(q, float)
    qd = np.asarray(qd, float)
    if dt <= 0.0:
        return Command(q=q.copy(), qd=qd.copy())
    _, R = robot.fk(q)
    J = robot.jacobian(q)
    y_h = R[:, 1]
    v_h = J[:3] @ qd
    w_h = J[3:] @ qd
    target = desired_twist(y_h, t, t_f, params)
    a_v = min(dt * params.k_v, 1.0)  # Euler step, never overshooting the target twist
    a_w = min(dt * params.k_w, 1.0)
    v_new = v_h + a_v * (target.linear - v_h)
    w_new = w_h + a_w * (target.angular - w_h)
    twist = np.concatenate([v_new, w_new])
    mu2 = params.damping**2
    qd_plus = J.T @ np.linalg.solve(J @ J.T + mu2 * np.eye(6), twist)
    # limits on the target velocity: speed limits and the braking envelope before a stop
    a = limits.qdd_max
    room_up = np.maximum(limits.q_max - q, 0.0)
    room_dn = np.maximum(q - limits.q_min, 0.0)
    qd_plus = np.clip(qd_plus, -np.minimum(limits.qd_max, np.sqrt(2 * a * room_dn)), np.minimum(limits.qd_max, np.sqrt(2 * a * room_up)))
    u = (qd_plus - qd) / dt
    # clip to the acceleration limits by scaling the whole step (keeps the twist's direction;
    # per-joint clipping would bend it, e.g. let the rotation eat the translation)
    excess = float(np.max(np.abs(u) / a))
    if excess > 1.0:
        u = u / excess
    # a joint that, after this step, could no longer brake to rest (at qdd_max, with one step of
    # slack) before its limit brakes at full deceleration now, whatever the twist asks: the
    # common scaling above can otherwise carry it into the limit at speed
    q_t = q + qd * dt + 0.5 * u * dt * dt
    qd_t = qd + u * dt
    reach = qd_t * np.abs(qd_t) / (2 * a) + qd_t * dt
    brake_up = (qd_t > 0) & (q_t + reach > limits.q_max)
    brake_dn = (qd_t < 0) & (q_t + reach < limits.q_min)
    u = np.where(brake_up, -a, np.where(brake_dn, a, u))
    q_next = q + qd * dt + 0.5 * u * dt * dt
    qd_next = qd + u * dt
    q_next = np.clip(q_next, limits.q_min, limits.q_max)
    qd_next = np.clip(qd_next, -limits.qd_max, limits.qd_max)
    at_hi = (q_next >= limits.q_max) & (qd_next > 0)
    at_lo = (q_next <= limits.q_min) & (qd_next < 0)
    qd_next = np.where(at_hi | at_lo, 0.0, qd_next)
    return Command(q=q_next, qd=qd_next)


class Cradle:
    """Stateful wrapper: integrates the primitive tick by tick from the state at t_f."""

    def __init__(self, robot: Any, params: CradleParams, limits: JointLimits, max_substep_s: float = CONTROL_PERIOD_S):
        self.robot = robot
        self.params = params
        self.limits = limits
        self.max_substep_s = max_substep_s
        self.t_f = math.nan
        self.t = math.nan
        self._state = Command(q=np.zeros(0), qd=np.zeros(0))

    @property
    def active(self) -> bool:
        return math.isfinite(self.t_f)

    def start(self, t_f: float, q_f: np.ndarray, qd_f: np.ndarray) -> None:
        """Hand over at t_f (s) with the commanded state (q_f, qd_f) (7,) there."""
        self.t_f = float(t_f)
        self.t = float(t_f)
        self._state = Command(q=np.asarray(q_f, float).copy(), qd=np.asarray(qd_f, float).copy())

    def advance(self, t: float) -> Command:
        """Commanded (q, qd) at time t >= the last one (ZOH steps of at most one tick)."""
        while self.t < t - 1e-12:
            h = min(self.max_substep_s, t - self.t)
            s = self._state
            self._state = cradle_step(self.robot, s.q, s.qd, self.t, h, self.t_f, self.params, self.limits)
            self.t += h
        return Command(q=self._state.q.copy(), qd=self._state.qd.copy())

    def reset(self) -> None:
        self.t_f = math.nan
        self.t = math.nan
