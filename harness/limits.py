"""Joint limits as plain arrays, and the limit-respecting integration of a joint-velocity command.

Shared by every controller that commands joint velocities (the BGS policy today, a learned
cradle or a hybrid later) and by the rewards, so none of them needs the robot model itself:
:meth:`JointLimits.from_robot` reads ``harness.robot.RobotModel``'s limit attributes once.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from harness.protocols import N_JOINTS, Command


@dataclass(frozen=True)
class JointLimits:
    """(7,) arrays: position bounds, and symmetric velocity / acceleration / jerk limits (> 0).

    Units per joint: m, m/s, m/s^2, m/s^3 for the rail; rad, rad/s, rad/s^2, rad/s^3 for A1..A6.
    """

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    jerk_max: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q_min", "q_max", "qd_max", "qdd_max", "jerk_max"):
            a = np.array(getattr(self, name), dtype=float).reshape(-1)
            if a.shape != (N_JOINTS,):
                raise ValueError(f"limits.{name} must have shape ({N_JOINTS},), got {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if not np.all(self.q_max > self.q_min):
            raise ValueError("limits.q_max must exceed limits.q_min for every joint")
        for name in ("qd_max", "qdd_max", "jerk_max"):
            if not np.all(getattr(self, name) > 0):
                raise ValueError(f"limits.{name} must be > 0 for every joint")

    @classmethod
    def from_robot(cls, robot: Any) -> JointLimits:
        """From anything with the RobotModel limit attributes (``harness.robot.load_robot()``)."""
        return cls(robot.q_min, robot.q_max, robot.qd_max, robot.qdd_max, robot.jerk_max)

    def with_acceleration_scale(self, scale: float) -> JointLimits:
        """The same limits with ``qdd_max`` multiplied by ``scale`` (in (0, 1]: a margin)."""
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"acceleration scale must be in (0, 1], got {scale}")
        return replace(self, qdd_max=self.qdd_max * scale)


def _clip(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """np.clip without its dispatch overhead (~1 µs instead of ~2.5 µs per call at this size)."""
    return np.minimum(np.maximum(x, lo), hi)


def integrate_velocity(previous: Command, qd_desired: np.ndarray, limits: JointLimits, dt: float) -> Command:
    """The next command (q, q̇) from the previous one and a desired joint velocity (7,).

    q̇ is clipped to ±qd_max, then rate-limited against the previous command's velocity
    (|q̇ - q̇_prev| <= qdd_max dt), integrated over ``dt`` (s) and clipped into [q_min, q_max];
    the commanded velocity is the realised step (q_new - q_prev) / dt, so a joint that reaches
    a position bound stops there. Pure: returns new arrays.
    """
    dv = limits.qdd_max * dt
    qd = _clip(qd_desired, -limits.qd_max, limits.qd_max)
    qd = _clip(qd, previous.qd - dv, previous.qd + dv)
    q = _clip(previous.q + qd * dt, limits.q_min, limits.q_max)
    return Command(q=q, qd=(q - previous.q) / dt)
