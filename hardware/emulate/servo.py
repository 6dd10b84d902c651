"""The emulated IRC5 joint servo: reference -> dead time -> second-order tracking -> joints.

Per joint, ``qdd = wn^2 (q_ref - q) + 2 zeta wn (qd_ref - qd)`` (position loop with velocity
feed-forward; ``wn = 2 pi bandwidth_hz``), clamped to the joint's acceleration and velocity
limits, integrated semi-implicitly in fixed 1 ms sub-steps (independent of the EGM period).
The reference the servo sees is the newest one received at least ``dead_time_s`` earlier.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

SUBSTEP_S = 0.001


@dataclass(frozen=True)
class ServoParams:
    bandwidth_hz: float
    damping: float
    dead_time_s: float
    qd_max: np.ndarray  # (7,)
    qdd_max: np.ndarray  # (7,)


def servo_advance(q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray, span_s: float,
                  p: ServoParams) -> tuple[np.ndarray, np.ndarray]:
    """Joint state after ``span_s`` s tracking a constant (q_ref, qd_ref) (the reference's
    position advances along its velocity: a first-order hold)."""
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
