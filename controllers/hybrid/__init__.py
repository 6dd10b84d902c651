"""The hybrid switch-over controller: SQP intercept, learned final approach and cradle.

* :mod:`.controller` — :class:`HybridController` (phases built through the plugin registry),
  the switch signals and rule;
* :mod:`.tunable` — the switch thresholds as a :class:`harness.tune.tunable.Tunable`.

Entry point ``agile_catching.plugins: hybrid`` (pyproject.toml) -> :func:`register`;
``conf/controller/hybrid.yaml`` composes the phases from ``conf/controller/sqp.yaml`` and
``conf/controller/bgs.yaml``. This package imports only ``harness``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from controllers.hybrid.controller import PHASES, SWITCH_RULES, HybridController
from harness.plugins import CONTROLLER, Registry

DEFAULT_CHECKPOINT = "controllers/bgs/checkpoints/bgs_sim.npz"


@dataclass(frozen=True)
class HybridConfig:
    """Hydra schema of ``controller=hybrid`` (errors name ``controller.<field>``)."""

    name: str = "hybrid"
    checkpoint: str = DEFAULT_CHECKPOINT  # the policy phase's checkpoint (its contents enter the config hash)
    # the phases: controller config nodes (_target_ + fields; the YAML composes sqp.yaml / bgs.yaml)
    intercept: Any = field(default_factory=lambda: {"_target_": "controllers.sqp.SQPController"})
    policy: Any = field(default_factory=lambda: {"_target_": "controllers.bgs.BGSController",
                                                 "checkpoint": DEFAULT_CHECKPOINT})  # needs take_over()
    switch_rule: str = "time"  # "time" | "distance" | "either" | "both"
    switch_time_s: float = 0.05  # s, switch once the predicted closest approach is this close (docs/tuning.md)
    switch_distance_m: float = 0.5  # m, ... or the ball this close to the head
    require_plan: bool = True  # switch only after the intercept phase adopted a plan
    min_measurements: int = 5  # ball measurements before the signals count
    signal_horizon_s: float = 1.0  # s, how far ahead the closest approach is searched

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        def bad(name: str, allowed: str) -> ValueError:
            return ValueError(f"controller.{name} must be {allowed}, got {getattr(self, name)!r}")

        if self.switch_rule not in SWITCH_RULES:
            raise bad("switch_rule", f"one of {list(SWITCH_RULES)}")
        if not (math.isfinite(self.switch_time_s) and 0.0 <= self.switch_time_s <= 2.0):
            raise bad("switch_time_s", "in [0, 2] s")
        if not (math.isfinite(self.switch_distance_m) and 0.0 <= self.switch_distance_m <= 5.0):
            raise bad("switch_distance_m", "in [0, 5] m")
        if not (isinstance(self.min_measurements, int) and 1 <= self.min_measurements <= 10_000):
            raise bad("min_measurements", "an int in [1, 10000]")
        if not (math.isfinite(self.signal_horizon_s) and 0.05 <= self.signal_horizon_s <= 5.0):
            raise bad("signal_horizon_s", "in [0.05, 5] s")
        for phase in PHASES:
            node = getattr(self, phase)
            if not (isinstance(node, dict) and isinstance(node.get("_target_"), str)):
                raise ValueError(f"controller.{phase} must be a controller config with a _target_, got {node!r}")
        if self.policy.get("checkpoint", self.checkpoint) != self.checkpoint:
            raise ValueError(f"controller.policy.checkpoint ({self.policy.get('checkpoint')!r}) must equal "
                             f"controller.checkpoint ({self.checkpoint!r}): set controller.checkpoint")
        if not str(self.checkpoint).endswith(".npz"):
            raise bad("checkpoint", "a path to a .npz policy checkpoint")


def register(registry: Registry) -> None:
    """Add ``controller=hybrid`` (schema :class:`HybridConfig`)."""
    registry.add(CONTROLLER, "hybrid", target="controllers.hybrid.HybridController", schema=HybridConfig)


__all__ = ["HybridConfig", "HybridController", "register"]
