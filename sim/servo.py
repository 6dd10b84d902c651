"""Industrial servo actuator (an ABB arm under EGM joint guidance), converged in the time step.

The chain, per joint, all times in seconds on the backend clock:

1. **Reference**: the 75 Hz command ``(q_c, qd_c)`` issued at ``t_i`` (the control period's
   start plus the controller's compute time), held to first order: ``r(t) = q_c + qd_c (t - t_e)``,
   ``r'(t) = qd_c``, clipped into the URDF position limits (``r' = 0`` where clipped).
2. **Dead time**: the command takes effect at ``t_e = t_i + dead_time_s`` (transport, the
   controller's EGM cycle and path filter). EGM users report 40-80 ms from reference to feedback
   end to end; the default 40 ms is an **assumption** (no figure for this cell is published) at
   the low end of that range, with the servo's own lag and the joint sensor's latency
   (``sim.sensors``) on top. Sweep it.
3. **Servo dynamics**: a critically damped tracking loop with velocity feed-forward,
   ``qdd = w^2 (r - q) + 2 w (k_ff r' - qd)``, ``w = 2 pi bandwidth_hz`` (both closed-loop poles at
   ``-w``; with ``k_ff = 1`` the error ``e = r - q`` obeys ``e'' + 2 w e' + w^2 e = r''``, so a step
   of size ``D`` is followed as ``D (1 - (1 + w t) exp(-w t))`` and a ramp without lag). Default
   10 Hz: an **assumption** (industrial position loops are 5-20 Hz; ABB's EGM low-pass filter
   defaults to 20 Hz).
4. **Limits**: the joint follows that loop's motion within the velocity (URDF), acceleration
   and jerk limits (robot.yaml, times ``*_limit_scale``) and the position limits (URDF). This is
   model following: the linear loop is the reference model, the joint's acceleration is the
   model's plus a correction ``w_c^2 (q_m - q) + 2 w_c (qd_m - qd)`` toward the model
   (``w_c = min(w, jerk_max / qdd_max)`` per joint: no faster than the drive ramps its
   acceleration), and the limits clip that acceleration and its change per tick. Where the model's
   motion is within the limits the joint moves exactly with it (correction zero); where it is
   not, the joint falls behind and the correction brings it back. The limits never act inside
   the linear loop, so a saturation cannot wind it up. (A 10 Hz loop with its acceleration
   rate-limited at robot.yaml's jerk limits, whose full-acceleration ramp takes 0.1 s, limit-
   cycles; so does a correction faster than ``jerk_max / qdd_max``.)
5. **Joint state**: the backend writes (q, qd) into PyBullet with ``resetJointStatesMultiDof``
   every physics step (the default velocity motors disabled), so the arm is driven
   kinematically: a 150 g ball cannot deflect it, as it cannot deflect a geared industrial arm.

Integration: on a fixed servo tick ``tick_hz`` (default 1 kHz), independent of the physics rate.
The linear loop is integrated in closed form over each tick (exact for the first-order-hold
reference, whatever the tick). The joint has one constant acceleration per tick (the jerk limit
bounds its change from tick to tick): on the model it takes the model's mean acceleration over
the tick and lands on the model's state; off it, the corrected and clipped acceleration. Between
ticks the joint state is the exact constant-acceleration motion. A command's effect starts at
the first tick at or after ``t_e``. So the joint trajectory for a given command stream is the
same function of time at every physics rate: the physics step only decides where it is sampled
(tests/test_servo.py).

Cost: ~30 float operations per joint per tick in plain Python (numpy's per-call overhead on
7-vectors would dominate), ~1.7 ticks per physics step at 600 Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from harness.validation import require_choice, require_ranges

ACTUATOR_MODELS = ("pd", "servo")
_EPS_T = 1e-9  # s, tolerance when comparing event times with the tick grid
_ON_MODEL = 1e-7  # rad | m (and per s): the joint is "on" the loop's motion within this


@dataclass(frozen=True)
class ActuatorConfig:
    """Hydra schema ``backend.actuator``.

    ``model="pd"`` keeps the PyBullet POSITION_CONTROL motors of ``sim.backend`` (gains per
    physics step: stiffness changes with the rate); ``"servo"`` is this module's model.
    """

    model: str = "servo"  # "servo" (this module, default) | "pd" (legacy PyBullet position motors)
    dead_time_s: float = 0.040  # s, command -> servo (assumption, see the module docstring)
    bandwidth_hz: float = 10.0  # Hz, w / 2 pi of the critically damped loop (assumption)
    velocity_feedforward: float = 1.0  # k_ff: 1 = EGM speed reference used in full, 0 = none
    tick_hz: float = 1000.0  # Hz, the servo's own integration tick (independent of physics)
    acceleration_limit_scale: float = 1.0  # x robot.yaml acceleration limits
    jerk_limit_scale: float = 1.0  # x robot.yaml jerk limits
    contact_mass_scale: float = 100.0  # x link masses in PyBullet (impacts only; see the backend)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        require_choice("backend.actuator.model", self.model, ACTUATOR_MODELS)
        ranges = {
            "dead_time_s": (0.0, 0.5),
            "bandwidth_hz": (0.1, 200.0),
            "velocity_feedforward": (0.0, 1.0),
            "tick_hz": (50.0, 20_000.0),
            "acceleration_limit_scale": (0.01, 100.0),
            "jerk_limit_scale": (0.01, 1000.0),
            "contact_mass_scale": (1.0, 10_000.0),
        }
        require_ranges("backend.actuator", self, ranges)


@dataclass(frozen=True)
class ServoLimits:
    """Per-joint limits as plain float tuples (7,): m | rad, /s, /s^2, /s^3."""

    q_min: tuple[float, ...]
    q_max: tuple[float, ...]
    qd_max: tuple[float, ...]
    qdd_max: tuple[float, ...]
    jerk_max: tuple[float, ...]

    @classmethod
    def from_robot(cls, robot, acceleration_scale: float = 1.0, jerk_scale: float = 1.0) -> ServoLimits:
        """From ``harness.robot.RobotModel`` (URDF position/velocity, robot.yaml acc./jerk)."""
        return cls(
            q_min=tuple(float(x) for x in robot.q_min),
            q_max=tuple(float(x) for x in robot.q_max),
            qd_max=tuple(float(x) for x in robot.qd_max),
            qdd_max=tuple(float(x) * acceleration_scale for x in robot.qdd_max),
            jerk_max=tuple(float(x) * jerk_scale for x in robot.jerk_max),
        )


@dataclass(frozen=True)
class JointState:
    """Joint positions (7,) and velocities (7,) at time ``t`` (s)."""

    t: float
    q: tuple[float, ...]
    qd: tuple[float, ...]


@dataclass(frozen=True)
class ServoCounts:
    """Per-trial servo facts: ticks integrated, and ticks on which a limit held the joint off
    the loop's motion."""

    ticks: int
    limited_ticks: int


def loop_step(e0: float, ed0: float, rd: float, w: float, k_ff: float, h: float, decay: float) -> tuple[float, float, float]:
    """Exact step of the linear loop over ``h`` with a constant reference slope ``rd``.

    ``e = r - q``, ``ed = r' - qd`` at the tick start; ``decay = exp(-w h)``. Returns the error,
    its rate and the joint acceleration ``qdd`` at the tick's end. (Internal to this module.)
    """
    e_p = 2.0 * (1.0 - k_ff) * rd / w  # steady error on a ramp without full feed-forward
    d0 = e0 - e_p
    c = ed0 + w * d0
    e1 = e_p + (d0 + c * h) * decay
    ed1 = (ed0 - w * c * h) * decay
    a1 = (w * c + w * ed0 - w * w * c * h) * decay
    return e1, ed1, a1


class Servo:
    """The per-trial servo state: a command queue, the loop's motion and the joint's.

    ``command`` / ``issue`` queue a reference by its effective time; ``advance(t)`` runs every
    tick before ``t``; ``state_at(t)`` evaluates the joint trajectory at any time from the
    trial's start to the latest tick's end.
    """

    def __init__(self, cfg: ActuatorConfig, limits: ServoLimits):
        self.cfg = cfg
        self.limits = limits
        n = len(limits.q_min)
        self.n = n
        self.h = 1.0 / cfg.tick_hz
        self._w = 2.0 * math.pi * cfg.bandwidth_hz
        self._decay = math.exp(-self._w * self.h)
        self._rows = tuple(zip(limits.q_min, limits.q_max, limits.qd_max, limits.qdd_max,
                               (j * self.h for j in limits.jerk_max)))
        # the correction toward the model, critically damped at w_c = min(w, jerk_max / qdd_max)
        # per joint: no faster than the drive can ramp its acceleration (1 / w_c >= the time to
        # full acceleration), else the correction and the jerk limit limit-cycle
        w_c = [min(self._w, j / a) for j, a in zip(limits.jerk_max, limits.qdd_max)]
        self._rows = tuple((*row, wc * wc, 2.0 * wc) for row, wc in zip(self._rows, w_c))
        self.reset([0.0] * n)

    def reset(self, q0, t0: float = 0.0) -> None:
        """Robot at rest at ``q0`` (7,), holding ``q0``; the tick grid starts at ``t0``."""
        q0 = [float(x) for x in q0]
        zeros = [0.0] * self.n
        self.t0 = float(t0)
        self._pending: list[tuple[float, list[float], list[float]]] = []
        self._ref = (self.t0, q0, zeros)  # (t_e, q_c, qd_c) in force
        self._model_q, self._model_qd = list(q0), list(zeros)  # the linear loop's motion
        # the joint, per tick k: its state at t_k and its acceleration over [t_k, t_k + h]
        self._q, self._qd = [q0], [zeros]
        self._qdd: list[list[float]] = []
        self._a_prev = zeros
        self._limited = 0

    # -- input ---------------------------------------------------------------------------------
    def command(self, t_effective: float, q, qd) -> None:
        """Queue the reference ``(q, qd)`` (7,) taking effect at ``t_effective`` (s)."""
        item = (float(t_effective), [float(x) for x in q], [float(x) for x in qd])
        i = len(self._pending)
        while i > 0 and self._pending[i - 1][0] > item[0]:
            i -= 1
        self._pending.insert(i, item)

    def issue(self, t_issue: float, q, qd) -> float:
        """Queue a command issued at ``t_issue``; returns its effective time (+ dead time)."""
        t_e = float(t_issue) + self.cfg.dead_time_s
        self.command(t_e, q, qd)
        return t_e

    # -- integration ---------------------------------------------------------------------------
    def counts(self) -> ServoCounts:
        return ServoCounts(ticks=len(self._qdd), limited_ticks=self._limited)

    def advance(self, t: float) -> None:
        """Integrate every tick that starts before ``t``, so that :meth:`state_at` can answer
        for ``t``. A tick starting exactly at ``t`` is left for later: a command that takes
        effect at ``t`` may still be queued."""
        h, t0 = self.h, self.t0
        while t0 + len(self._qdd) * h < t - _EPS_T:
            self._tick(t0 + len(self._qdd) * h)

    def _tick(self, t_k: float) -> None:
        pending = self._pending
        while pending and pending[0][0] <= t_k + _EPS_T:
            self._ref = pending.pop(0)
        t_e, q_c, qd_c = self._ref
        dt_ref = t_k - t_e
        h, w, decay, k_ff = self.h, self._w, self._decay, self.cfg.velocity_feedforward
        q0, qd0, a_prev = self._q[-1], self._qd[-1], self._a_prev
        mq, mqd = self._model_q, self._model_qd
        q_next, qd_next, acc = [], [], []
        limited = False
        for i, (lo, hi, v_max, a_max, da_max, c_p, c_d) in enumerate(self._rows):
            rd = qd_c[i]
            r = q_c[i] + rd * dt_ref
            if r > hi:
                r, rd = hi, 0.0
            elif r < lo:
                r, rd = lo, 0.0
            qm0, vm0 = mq[i], mqd[i]
            e1, ed1, _ = loop_step(r - qm0, rd - vm0, rd, w, k_ff, h, decay)
            qm1, vm1 = r + rd * h - e1, rd - ed1
            mq[i], mqd[i] = qm1, vm1
            q, v = q0[i], qd0[i]
            a = (vm1 - vm0) / h  # the model's mean acceleration over the tick
            on_model = abs(q - qm0) <= _ON_MODEL and abs(v - vm0) <= _ON_MODEL
            if not on_model:
                a += c_p * (qm0 - q) + c_d * (vm0 - v)
            # approach the velocity limit with the acceleration ramping to zero at half the jerk
            # limit (|a| <= sqrt(jerk_max (qd_max - |qd|)) while it pushes |qd| up; the other
            # half is the discrete tick's margin), then the jerk limit on the change per tick
            a_cap = math.sqrt((da_max / h) * max(v_max - abs(v), 0.0))
            if v >= 0.0:
                a = min(max(a, -a_max), a_max, a_cap)
            else:
                a = min(max(a, -a_max, -a_cap), a_max)
            a_lim = min(max(a, a_prev[i] - da_max), a_prev[i] + da_max)
            v1 = v + a_lim * h
            if v1 > v_max:
                a_lim, v1 = (v_max - v) / h, v_max
            elif v1 < -v_max:
                a_lim, v1 = (-v_max - v) / h, -v_max
            q1 = q + (v + v1) * 0.5 * h
            if on_model and a_lim == a and lo <= qm1 <= hi:
                q1, v1 = qm1, vm1  # on the model: stay on it exactly
            else:
                limited = True
                if q1 > hi:
                    q1, v1 = hi, 0.0
                elif q1 < lo:
                    q1, v1 = lo, 0.0
            q_next.append(q1)
            qd_next.append(v1)
            acc.append(a_lim)
        self._limited += limited
        self._qdd.append(acc)
        self._a_prev = acc
        self._q.append(q_next)
        self._qd.append(qd_next)

    # -- output --------------------------------------------------------------------------------
    def state_at(self, t: float) -> JointState:
        """Joint state at ``t`` (within the integrated span; call :meth:`advance` first)."""
        k = int(math.floor((t - self.t0) / self.h + _EPS_T))
        n = len(self._qdd)
        if k < 0:
            return JointState(t, tuple(self._q[0]), tuple(self._qd[0]))
        if k >= n:
            if k == n and abs(t - (self.t0 + n * self.h)) <= _EPS_T:
                return JointState(t, tuple(self._q[n]), tuple(self._qd[n]))
            raise ValueError(f"servo state at t={t} s requested beyond the integrated span (advance first)")
        tau = t - (self.t0 + k * self.h)
        q, v, a = self._q[k], self._qd[k], self._qdd[k]
        t2 = 0.5 * tau * tau
        return JointState(
            t,
            tuple(q[i] + v[i] * tau + a[i] * t2 for i in range(self.n)),
            tuple(v[i] + a[i] * tau for i in range(self.n)),
        )
