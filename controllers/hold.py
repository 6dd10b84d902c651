"""The "hold" baseline: keep the robot at its home pose. A floor for every comparison."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.plugins import CONTROLLER, Registry
from harness.protocols import Command, ControllerStats, Observation


@dataclass(frozen=True)
class HoldConfig:
    """Hydra schema ``controller=hold``."""

    name: str = "hold"


class HoldController:
    """Commands the first observed joint state for the whole trial."""

    def __init__(self, config: HoldConfig = HoldConfig(), robot: Any = None, predictor: Any = None):
        self.config = config
        self.name = config.name
        self._q = np.zeros(7)
        self._stats = ControllerStats()

    def reset(self, first: Observation) -> None:
        self._q = np.asarray(first.q, dtype=float).copy()
        self._stats = ControllerStats(mode="hold")

    def act(self, obs: Observation) -> Command:
        self._stats.count("ok")
        return Command(q=self._q, qd=np.zeros(7))

    def stats(self) -> ControllerStats:
        return self._stats

    def close(self) -> None:
        pass


def register(registry: Registry) -> None:
    """Entry point ``agile_catching.plugins: hold``."""
    registry.add(CONTROLLER, "hold", target="controllers.hold.HoldController", schema=HoldConfig)
