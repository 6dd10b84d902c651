"""The hybrid switch-over controller: SQP intercept, learned final approach and cradle.

* :mod:`.controller` — :class:`HybridController` (phases built through the plugin registry,
  then the framework's cradle), the switch signals and rule;
* :mod:`.tunable` — the switch thresholds as a :class:`harness.tune.tunable.Tunable`.

Entry point ``agile_catching.plugins: hybrid`` (pyproject.toml) -> :func:`register`;
``conf/controller/hybrid.yaml`` composes the phases from ``conf/controller/sqp.yaml`` and
``conf/controller/bgs.yaml``. This package imports only ``harness``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from controllers.hybrid.controller import CRADLE_ON, PHASES, SWITCH_RULES, HybridController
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
    # the catch: the cradle primitive (harness.cradle) takes over from the policy ("never": the policy cradles)
    cradle_on: str = "contact"  # "contact" | "never"
    cradle_lead_s: float = 0.04  # s (the servo dead time), ... at the pocket sensor's first reading or this long before the predicted closest approach
    # its parameters: the YAML takes the intercept phase's (conf/controller/sqp.yaml's cradle_*, v_c, acc_scale)
    cradle_t_s: float = 0.3  # s, slow-down time
    cradle_k_v: float = 20.0  # 1/s
    cradle_k_w: float = 20.0  # 1/s
    cradle_v_c: float = 0.5  # m/s, catching speed along head y the cradle slows down from
    cradle_damping: float = 0.05  # DLS damping
    cradle_acc_scale: float = 1.0  # fraction of the joint acceleration limits the cradle may use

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
        if self.cradle_on not in CRADLE_ON:
            raise bad("cradle_on", f"one of {list(CRADLE_ON)}")
        if not (math.isfinite(self.cradle_lead_s) and 0.0 <= self.cradle_lead_s <= 0.5):
            raise bad("cradle_lead_s", "in [0, 0.5] s")
        for name, hi in (("cradle_t_s", 5.0), ("cradle_k_v", 1e4), ("cradle_k_w", 1e4)):
            if not (math.isfinite(getattr(self, name)) and 0.0 < getattr(self, name) <= hi):
                raise bad(name, f"in (0, {hi:g}]")
        if not (math.isfinite(self.cradle_v_c) and 0.0 <= self.cradle_v_c <= 5.0):
            raise bad("cradle_v_c", "in [0, 5] m/s")
        if not (math.isfinite(self.cradle_damping) and 0.0 <= self.cradle_damping <= 10.0):
            raise bad("cradle_damping", "in [0, 10]")
        if not (math.isfinite(self.cradle_acc_scale) and 0.0 < self.cradle_acc_scale <= 1.0):
            raise bad("cradle_acc_scale", "in (0, 1]")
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
