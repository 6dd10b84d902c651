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

Cost: ~30 float operations per joint per tick, ~1.7 ticks per physics step at 600 Hz, in
kernels compiled with numba over one preallocated buffer (the same operations in the same order
as in Python: tests/test_sim_speed_paths.py runs them interpreted and compiled, bit for bit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from harness.validation import require_choice, require_ranges
from sim.compiled import pymax as _pymax
from sim.compiled import pymin as _pymin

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


@njit(cache=True)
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


# -- compiled kernels -------------------------------------------------------------------------
# The servo's whole state lives in one float64 buffer (numba's per-argument call overhead is
# ~0.3 us, so one array argument instead of a dozen); layout, with n joints:
#   header (_HEADER floats, indices _T0 ..), then
#   joints  n x 9: lo, hi, qd_max, qdd_max, jerk_max h, w_c^2, 2 w_c, model q, model qd
#   out     2 x n: the joint state written by _state (q row, qd row)
#   cmds    cap_cmd x (1 + 2 n): t_e, q_c, qd_c, sorted by t_e; rows < _NEXT are applied
#   hist    (cap_ticks + 1) x 3 n: per tick k the joint's q, qd at t_k and its qdd over the tick
_T0, _H, _W, _DECAY, _KFF, _NCMD, _NEXT, _REF, _NTICK, _LIMITED, _CAPT, _CAPC, _N = range(13)
_HEADER = 16
_JCOLS = 9


@njit(cache=True)
def _views(buf):
    n = int(buf[_N])
    cap_c, cap_t = int(buf[_CAPC]), int(buf[_CAPT])
    o = _HEADER
    joints = buf[o:o + n * _JCOLS].reshape(n, _JCOLS)
    o += n * _JCOLS
    out = buf[o:o + 2 * n].reshape(2, n)
    o += 2 * n
    cmds = buf[o:o + cap_c * (1 + 2 * n)].reshape(cap_c, 1 + 2 * n)
    o += cap_c * (1 + 2 * n)
    hist = buf[o:o + (cap_t + 1) * 3 * n].reshape(cap_t + 1, 3 * n)
    return n, joints, out, cmds, hist


@njit(cache=True)
def _tick(buf, joints, cmds, hist, n, k):
    """Integrate tick ``k`` (see the module docstring); the same float operations, in the same
    order, as the plain-Python model this replaced (tests/test_servo.py checks the compiled
    kernel against its interpreted self bit for bit)."""
    t0, h, w, decay, k_ff = buf[_T0], buf[_H], buf[_W], buf[_DECAY], buf[_KFF]
    t_k = t0 + k * h
    n_cmd, nxt, ref = int(buf[_NCMD]), int(buf[_NEXT]), int(buf[_REF])
    while nxt < n_cmd and cmds[nxt, 0] <= t_k + _EPS_T:
        ref = nxt
        nxt += 1
    buf[_NEXT], buf[_REF] = nxt, ref
    t_e = cmds[ref, 0]
    dt_ref = t_k - t_e
    limited = False
    for i in range(n):
        lo, hi, v_max, a_max, da_max, c_p, c_d = (joints[i, 0], joints[i, 1], joints[i, 2], joints[i, 3],
                                                  joints[i, 4], joints[i, 5], joints[i, 6])
        a_prev = hist[k - 1, 2 * n + i] if k > 0 else 0.0
        rd = cmds[ref, 1 + n + i]
        r = cmds[ref, 1 + i] + rd * dt_ref
        if r > hi:
            r, rd = hi, 0.0
        elif r < lo:
            r, rd = lo, 0.0
        qm0, vm0 = joints[i, 7], joints[i, 8]
        e1, ed1, _ = loop_step(r - qm0, rd - vm0, rd, w, k_ff, h, decay)
        qm1, vm1 = r + rd * h - e1, rd - ed1
        joints[i, 7], joints[i, 8] = qm1, vm1
        q, v = hist[k, i], hist[k, n + i]
        a = (vm1 - vm0) / h  # the model's mean acceleration over the tick
        on_model = abs(q - qm0) <= _ON_MODEL and abs(v - vm0) <= _ON_MODEL
        if not on_model:
            a += c_p * (qm0 - q) + c_d * (vm0 - v)
        # approach the velocity limit with the acceleration ramping to zero at half the jerk
        # limit (|a| <= sqrt(jerk_max (qd_max - |qd|)) while it pushes |qd| up; the other
        # half is the discrete tick's margin), then the jerk limit on the change per tick
        a_cap = math.sqrt((da_max / h) * _pymax(v_max - abs(v), 0.0))
        if v >= 0.0:
            a = _pymin(_pymin(_pymax(a, -a_max), a_max), a_cap)
        else:
            a = _pymin(_pymax(_pymax(a, -a_max), -a_cap), a_max)
        a_lim = _pymin(_pymax(a, a_prev - da_max), a_prev + da_max)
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
        hist[k + 1, i] = q1
        hist[k + 1, n + i] = v1
        hist[k, 2 * n + i] = a_lim
    if limited:
        buf[_LIMITED] += 1.0


@njit(cache=True)
def _advance(buf, t):
    """Integrate every tick that starts before ``t`` (capacity checked by the caller)."""
    n, joints, out, cmds, hist = _views(buf)
    t0, h = buf[_T0], buf[_H]
    k = int(buf[_NTICK])
    while t0 + k * h < t - _EPS_T:
        _tick(buf, joints, cmds, hist, n, k)
        k += 1
        buf[_NTICK] = k


@njit(cache=True)
def _state(buf, t):
    """Joint state at ``t`` into the buffer's out rows; False beyond the integrated span."""
    n, joints, out, cmds, hist = _views(buf)
    t0, h = buf[_T0], buf[_H]
    k = int(math.floor((t - t0) / h + _EPS_T))
    m = int(buf[_NTICK])
    if k < 0 or k >= m:
        if k < 0:
            j = 0
        elif k == m and abs(t - (t0 + m * h)) <= _EPS_T:
            j = m
        else:
            return False
        for i in range(n):
            out[0, i] = hist[j, i]
            out[1, i] = hist[j, n + i]
        return True
    tau = t - (t0 + k * h)
    t2 = 0.5 * tau * tau
    for i in range(n):
        q, v, a = hist[k, i], hist[k, n + i], hist[k, 2 * n + i]
        out[0, i] = q + v * tau + a * t2
        out[1, i] = v + a * tau
    return True


@njit(cache=True)
def _queue(buf, t_e, q, qd):
    """Queue the command ``(q, qd)`` (n,) effective at ``t_e`` (s) by its effective time, after
    any queued command of the same time (capacity checked by the caller)."""
    n, joints, out, cmds, hist = _views(buf)
    n_cmd, nxt = int(buf[_NCMD]), int(buf[_NEXT])
    i = n_cmd
    while i > nxt and cmds[i - 1, 0] > t_e:
        i -= 1
    for k in range(n_cmd, i, -1):
        cmds[k, :] = cmds[k - 1, :]
    cmds[i, 0] = t_e
    cmds[i, 1:1 + n] = q
    cmds[i, 1 + n:] = qd
    buf[_NCMD] = n_cmd + 1


@njit(cache=True)
def _advance_state(buf, t):
    _advance(buf, t)
    return _state(buf, t)


class Servo:
    """The per-trial servo state: a command queue, the loop's motion and the joint's.

    ``command`` / ``issue`` queue a reference by its effective time; ``advance(t)`` runs every
    tick before ``t``; ``state_at(t)`` evaluates the joint trajectory at any time from the
    trial's start to the latest tick's end; ``sample(t)`` does both and returns the state as
    plain-float lists without building a :class:`JointState` (the backend's per-step path).
    The integration runs in compiled kernels (numba) over one preallocated buffer.
    """

    def __init__(self, cfg: ActuatorConfig, limits: ServoLimits):
        self.cfg = cfg
        self.limits = limits
        n = len(limits.q_min)
        self.n = n
        self.h = 1.0 / cfg.tick_hz
        w = 2.0 * math.pi * cfg.bandwidth_hz
        # the correction toward the model, critically damped at w_c = min(w, jerk_max / qdd_max)
        # per joint: no faster than the drive can ramp its acceleration (1 / w_c >= the time to
        # full acceleration), else the correction and the jerk limit limit-cycle
        w_c = [min(w, j / a) for j, a in zip(limits.jerk_max, limits.qdd_max)]
        self._joint_table = [
            [lo, hi, v, a, j * self.h, wc * wc, 2.0 * wc]
            for lo, hi, v, a, j, wc in zip(limits.q_min, limits.q_max, limits.qd_max, limits.qdd_max,
                                           limits.jerk_max, w_c)
        ]
        self._params = (self.h, w, math.exp(-w * self.h), cfg.velocity_feedforward)
        self._allocate(cap_ticks=4096, cap_cmds=256)
        self.reset([0.0] * n)

    def _allocate(self, cap_ticks: int, cap_cmds: int) -> None:
        """(Re)allocate the state buffer, keeping the header, joints, commands and history."""
        n = self.n
        size = _HEADER + n * _JCOLS + 2 * n + cap_cmds * (1 + 2 * n) + (cap_ticks + 1) * 3 * n
        buf = np.zeros(size)
        old = getattr(self, "_buf", None)
        buf[_N], buf[_CAPT], buf[_CAPC] = n, cap_ticks, cap_cmds
        if old is not None:
            buf[:_CAPT] = old[:_CAPT]  # the header up to the capacities
        self._buf = buf
        _, joints, out, cmds, hist = _views(buf)
        if old is not None:
            _, o_joints, _, o_cmds, o_hist = _views(old)
            joints[:] = o_joints
            cmds[: len(o_cmds)] = o_cmds
            hist[: len(o_hist)] = o_hist
        self._joints, self._out, self._cmds, self._hist = joints, out, cmds, hist
        self._out_columns = out.reshape(2, -1, 1)  # a view: per row, the joints as (n, 1)
        self._cap_ticks, self._cap_cmds = cap_ticks, cap_cmds
        self._t_limit = buf[_T0] + (cap_ticks - 2) * self.h

    def reset(self, q0, t0: float = 0.0) -> None:
        """Robot at rest at ``q0`` (7,), holding ``q0``; the tick grid starts at ``t0``."""
        q0 = [float(x) for x in q0]
        n, buf = self.n, self._buf
        self.t0 = float(t0)
        buf[_T0] = self.t0
        buf[_H], buf[_W], buf[_DECAY], buf[_KFF] = self._params
        buf[_NCMD], buf[_NEXT], buf[_REF], buf[_NTICK], buf[_LIMITED] = 1, 1, 0, 0, 0
        self._t_limit = self.t0 + (self._cap_ticks - 2) * self.h
        self._joints[:, :7] = self._joint_table
        self._joints[:, 7] = q0  # the linear loop's motion starts at rest on q0
        self._joints[:, 8] = 0.0
        self._cmds[0, 0] = self.t0  # the reference in force: hold q0
        self._cmds[0, 1:1 + n] = q0
        self._cmds[0, 1 + n:] = 0.0
        self._hist[0, :n] = q0
        self._hist[0, n:] = 0.0

    # -- input ---------------------------------------------------------------------------------
    def command(self, t_effective: float, q, qd) -> None:
        """Queue the reference ``(q, qd)`` (7,) taking effect at ``t_effective`` (s)."""
        if np.shape(q) != (self.n,) or np.shape(qd) != (self.n,):
            raise ValueError(f"servo command q and qd must be ({self.n},), got {np.shape(q)} and {np.shape(qd)}")
        if self._buf[_NCMD] == self._cap_cmds:
            self._allocate(self._cap_ticks, 2 * self._cap_cmds)
        # (float64 arrays: each element converted as float() did)
        _queue(self._buf, float(t_effective), np.asarray(q, dtype=float), np.asarray(qd, dtype=float))

    def issue(self, t_issue: float, q, qd) -> float:
        """Queue a command issued at ``t_issue``; returns its effective time (+ dead time)."""
        t_e = float(t_issue) + self.cfg.dead_time_s
        self.command(t_e, q, qd)
        return t_e

    # -- integration ---------------------------------------------------------------------------
    def counts(self) -> ServoCounts:
        return ServoCounts(ticks=int(self._buf[_NTICK]), limited_ticks=int(self._buf[_LIMITED]))

    def _reserve(self, t: float) -> None:
        cap = self._cap_ticks
        while self.t0 + (cap - 2) * self.h < t:
            cap *= 2
        self._allocate(cap, self._cap_cmds)

    def advance(self, t: float) -> None:
        """Integrate every tick that starts before ``t``, so that :meth:`state_at` can answer
        for ``t``. A tick starting exactly at ``t`` is left for later: a command that takes
        effect at ``t`` may still be queued."""
        if t > self._t_limit:
            self._reserve(t)
        _advance(self._buf, t)

    def sample(self, t: float) -> tuple[list[float], list[float]]:
        """:meth:`advance` to ``t``, then the joint state at ``t``: (q, qd) as float lists (7,)."""
        if t > self._t_limit:
            self._reserve(t)
        if not _advance_state(self._buf, t):
            raise ValueError(f"servo state at t={t} s outside the integrated span")
        out = self._out
        return out[0].tolist(), out[1].tolist()

    def sample_arrays(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`sample` as views (7,) of the servo's output row (the same floats), valid until
        the next ``sample*`` call: no lists built."""
        if t > self._t_limit:
            self._reserve(t)
        if not _advance_state(self._buf, t):
            raise ValueError(f"servo state at t={t} s outside the integrated span")
        out = self._out
        return out[0], out[1]

    def near_tick(self, t: float) -> bool:
        """True when ``t`` (s) is the trial's start or earlier, or lies within a few
        ``_EPS_T`` of a tick boundary: there the state :meth:`sample` returns depends on whether
        the tick starting at that boundary has been integrated yet. Elsewhere the state at a past
        ``t`` is the same bits whenever it is asked (the integrated ticks never change)."""
        x = (t - self.t0) / self.h
        return t <= self.t0 or abs(x - round(x)) * self.h <= 4 * _EPS_T

    def sample_columns(self, t: float) -> tuple[list[list[float]], list[list[float]]]:
        """:meth:`sample` as one-element lists per joint ([[q0], [q1], ...]: PyBullet's
        multi-DOF joint state form), the same floats."""
        if t > self._t_limit:
            self._reserve(t)
        if not _advance_state(self._buf, t):
            raise ValueError(f"servo state at t={t} s outside the integrated span")
        return self._out_columns[0].tolist(), self._out_columns[1].tolist()

    # -- output --------------------------------------------------------------------------------
    def state_at(self, t: float) -> JointState:
        """Joint state at ``t`` (within the integrated span; call :meth:`advance` first)."""
        if not _state(self._buf, t):
            raise ValueError(f"servo state at t={t} s requested beyond the integrated span (advance first)")
        return JointState(t, tuple(self._out[0].tolist()), tuple(self._out[1].tolist()))

    @property
    def history(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of the integrated ticks: q, qd at each tick start (m+1, 7), qdd over each (m, 7)."""
        m, n = int(self._buf[_NTICK]), self.n
        hist = self._hist
        return hist[: m + 1, :n].copy(), hist[: m + 1, n:2 * n].copy(), hist[:m, 2 * n:].copy()
