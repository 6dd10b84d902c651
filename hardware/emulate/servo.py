"""The emulated IRC5 joint servo: reference -> dead time -> second-order tracking -> joints.

Per joint, the loop ``qdd = wn^2 (q_ref - q) + 2 zeta wn (qd_ref - qd)`` (position loop with
velocity feed-forward; ``wn = 2 pi bandwidth_hz``) tracks a first-order-hold reference, in fixed
1 ms sub-steps (independent of the EGM period). The reference the servo sees is the newest one
received at least ``dead_time_s`` earlier.

Two ways the joint follows the loop:

* ``jerk_max`` None (the default): the loop itself, its acceleration and velocity clamped to
  the joint's limits, integrated semi-implicitly.
* ``jerk_max`` given (the parity configuration, ``backend.emulator.jerk_limit_scale > 0``): the
  drive model ``sim.servo`` documents, written here from that description: the linear loop is a
  reference model (critically damped: stepped in closed form), the joint takes the model's
  acceleration while that is within the limits and otherwise falls behind and is pulled back by a
  critically damped correction at ``min(wn, jerk_max / qdd_max)``; the acceleration is clamped
  (with the approach to the velocity limit ramped at the jerk limit), its change per sub-step
  jerk-limited, the velocity and the position (URDF) clamped.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

SUBSTEP_S = 0.001
_ON_MODEL = 1e-7  # rad | m (and per s): the joint is on the model's motion within this


@dataclass(frozen=True)
class ServoParams:
    bandwidth_hz: float
    damping: float
    dead_time_s: float
    qd_max: np.ndarray  # (7,)
    qdd_max: np.ndarray  # (7,)
    jerk_max: np.ndarray | None = None  # (7,): model following with a jerk limit (module docstring)
    q_min: np.ndarray | None = None  # (7,) position limits (with jerk_max)
    q_max: np.ndarray | None = None


@dataclass
class ServoState:
    """The joint (q, qd) (7,) and, when following a model, the model's motion and the joint's
    last acceleration (for the jerk limit)."""

    q: np.ndarray
    qd: np.ndarray
    model_q: np.ndarray | None = None
    model_qd: np.ndarray | None = None
    acc: np.ndarray | None = None

    @classmethod
    def at_rest(cls, q: np.ndarray) -> ServoState:
        q = np.asarray(q, dtype=float).copy()
        return cls(q, np.zeros_like(q), q.copy(), np.zeros_like(q), np.zeros_like(q))

    def rest_here(self) -> None:
        """Brakes or a stop: at rest where it is (the model too)."""
        self.qd = np.zeros_like(self.q)
        self.model_q, self.model_qd, self.acc = self.q.copy(), np.zeros_like(self.q), np.zeros_like(self.q)


def servo_advance(q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray, span_s: float,
                  p: ServoParams) -> tuple[np.ndarray, np.ndarray]:
    """Joint state after ``span_s`` s of the clamped loop tracking a first-order-hold reference
    (its position advances along ``qd_ref``) (``jerk_max`` None)."""
    wn = 2.0 * math.pi * p.bandwidth_hz
    n = max(1, int(math.ceil(span_s / SUBSTEP_S - 1e-9)))
    h = span_s / n
    q, qd, q_ref = q.copy(), qd.copy(), q_ref.copy()
    for _ in range(n):
        a = wn * wn * (q_ref - q) + 2.0 * p.damping * wn * (qd_ref - qd)
        a = np.clip(a, -p.qdd_max, p.qdd_max)
        qd = np.clip(qd + h * a, -p.qd_max, p.qd_max)
        q = q + h * qd
        q_ref = q_ref + h * qd_ref
    return q, qd


def follow_advance(s: ServoState, q_ref: np.ndarray, qd_ref: np.ndarray, span_s: float, p: ServoParams) -> None:
    """Advance ``s`` by ``span_s`` s along the first-order-hold reference (``q_ref`` at the
    span's start, slope ``qd_ref``), model following with the jerk limit (``jerk_max`` given;
    the model is critically damped: ``damping`` is 1, as the configuration requires)."""
    w = 2.0 * math.pi * p.bandwidth_hz
    n = max(1, int(math.ceil(span_s / SUBSTEP_S - 1e-9)))
    h = span_s / n
    decay = math.exp(-w * h)
    w_c = np.minimum(w, p.jerk_max / p.qdd_max)
    da_max = p.jerk_max * h
    r = np.asarray(q_ref, dtype=float).copy()
    for _ in range(n):
        rd = np.asarray(qd_ref, dtype=float)
        r_c = np.clip(r, p.q_min, p.q_max)
        rd_c = np.where(r_c != r, 0.0, rd)  # a reference held at a position limit stands still
        # the model: e = r - q_m obeys e'' + 2 w e' + w^2 e = 0 over the step (a ramp reference)
        e0, ed0 = r_c - s.model_q, rd_c - s.model_qd
        c = ed0 + w * e0
        e1 = (e0 + c * h) * decay
        ed1 = (ed0 - w * c * h) * decay
        qm1, vm1 = r_c + rd_c * h - e1, rd_c - ed1
        q, v, a_prev = s.q, s.qd, s.acc
        a = (vm1 - s.model_qd) / h  # the model's mean acceleration over the step
        off = (np.abs(q - s.model_q) > _ON_MODEL) | (np.abs(v - s.model_qd) > _ON_MODEL)
        a = a + np.where(off, w_c * w_c * (s.model_q - q) + 2.0 * w_c * (s.model_qd - v), 0.0)
        a_cap = np.sqrt(p.jerk_max * np.maximum(p.qd_max - np.abs(v), 0.0))  # ramp into the speed limit
        a = np.where(v >= 0.0, np.minimum(np.clip(a, -p.qdd_max, p.qdd_max), a_cap),
                     np.maximum(np.clip(a, -p.qdd_max, p.qdd_max), -a_cap))
        a_lim = np.clip(a, a_prev - da_max, a_prev + da_max)
        v1 = v + a_lim * h
        over = np.abs(v1) > p.qd_max
        v1 = np.where(over, np.sign(v1) * p.qd_max, v1)
        a_lim = np.where(over, (v1 - v) / h, a_lim)
        q1 = q + (v + v1) * 0.5 * h
        on = ~off & (a_lim == a) & (qm1 >= p.q_min) & (qm1 <= p.q_max)
        q1, v1 = np.where(on, qm1, q1), np.where(on, vm1, v1)
        hit = (q1 > p.q_max) | (q1 < p.q_min)
        q1, v1 = np.clip(q1, p.q_min, p.q_max), np.where(hit & ~on, 0.0, v1)
        s.q, s.qd, s.acc = q1, v1, a_lim
        s.model_q, s.model_qd = qm1, vm1
        r = r + rd * h


class DeadTime:
    """References stamped on arrival; ``current(now)`` is the newest at least ``delay_s`` old."""

    def __init__(self, delay_s: float, initial: tuple[np.ndarray, np.ndarray]):
        self.delay_s = delay_s
        self._queue: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self._active = (initial[0].copy(), initial[1].copy(), 0.0)

    def push(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        self._queue.append((t, q, qd))

    def reset(self, q: np.ndarray, qd: np.ndarray, t: float) -> None:
        self._queue.clear()
        self._active = (q.copy(), qd.copy(), t)

    def current(self, now: float) -> tuple[np.ndarray, np.ndarray, float]:
        """(q_ref, qd_ref, t_ref): the reference and the time it took effect (for its hold)."""
        while self._queue and self._queue[0][0] <= now - self.delay_s:
            t, q, qd = self._queue.popleft()
            self._active = (q, qd, t + self.delay_s)
        return self._active
