"""Joint limits as plain arrays, so the pure BGS functions never need the robot model itself."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.protocols import N_JOINTS


@dataclass(frozen=True)
class JointLimits:
    """(7,) arrays: position bounds, and symmetric velocity / acceleration / jerk limits (> 0)."""

    q_min: np.ndarray
    q_max: np.ndarray
    qd_max: np.ndarray
    qdd_max: np.ndarray
    jerk_max: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q_min", "q_max", "qd_max", "qdd_max", "jerk_max"):
            a = np.asarray(getattr(self, name), dtype=float).reshape(-1)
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
