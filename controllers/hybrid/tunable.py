"""The hybrid as a :class:`harness.tune.tunable.Tunable`: its switch, or its policy in its role.

* :class:`HybridSwitchTunable` (``tune=hybrid_switch``): each worker builds one
  :class:`HybridController` (its SQP phase compiles or loads its solver once, its policy loads
  once); a candidate only replaces the switch fields of the controller's config (read at every
  tick): the switch thresholds and the cradle's lead ``cradle_lead_s``. Export: a
  ``# @package controller`` YAML of the tuned values (``name: hybrid_tuned``).
* :class:`HybridPolicyTunable` (``tune=hybrid_policy``): the policy phase's own parameters,
  trained where the hybrid uses them — after SQP's hand-over, for the final approach (and the
  cradle with ``cradle_on: never``; the paper's "limits the complexity of the BB policy to just capturing the correct
  cradling behavior"). It composes the policy plugin's tunable, named by ``policy_tunable``'s
  ``_target_`` (e.g. ``controllers.bgs.tunable.policy_from_checkpoint``, called with the policy
  phase's validated config), so this package imports no other plugin. Export: the policy
  tunable's (a checkpoint for ``controller.checkpoint``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.hybrid import HybridConfig
from controllers.hybrid.controller import HybridController, phase_config
from harness.records import atomic_write_text
from harness.tune.space import ParamSpace, SpaceError, field_space
from harness.tune.tunable import tuned_yaml

# name -> (low, high, log scale)
BOUNDS: dict[str, tuple[float, float, bool]] = {
    "switch_time_s": (0.0, 0.4, False),
    "switch_distance_m": (0.05, 1.5, False),
    "cradle_lead_s": (0.0, 0.1, False),
}


@dataclass
class _HybridFactory:
    base: HybridConfig
    names: tuple[str, ...]
    ctrl: HybridController

    def controller(self, x: np.ndarray) -> HybridController:
        values = {n: float(v) for n, v in zip(self.names, np.asarray(x, float))}
        self.ctrl.config = dataclasses.replace(self.base, **values)  # validated
        return self.ctrl

    def close(self) -> None:
        self.ctrl.close()


@dataclass(frozen=True)
class HybridSwitchTunable:
    controller: HybridConfig
    params: tuple[str, ...] = ("switch_time_s",)
    bounds: dict = field(default_factory=dict)
    prefix: str = "tune.tunable"

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", tuple(self.params))
        if not isinstance(self.controller, HybridConfig):
            raise SpaceError(f"{self.prefix}: HybridSwitchTunable tunes controller=hybrid, "
                             f"got {type(self.controller).__name__}")
        self.space()  # validates

    @property
    def name(self) -> str:
        return self.controller.name

    def space(self) -> ParamSpace:
        return field_space(self.controller, self.params, BOUNDS, self.bounds, self.prefix)

    def bind(self, robot: Any, predictor: Any) -> _HybridFactory:
        return _HybridFactory(self.controller, self.params, HybridController(self.controller, robot, predictor))

    def export(self, path: Path, x: np.ndarray, metadata: dict) -> Path:
        out = Path(path).with_suffix(".yaml")
        atomic_write_text(out, tuned_yaml(f"{self.controller.name}_tuned", self.space().as_dict(x), metadata,
                                          fixed={"switch_rule": self.controller.switch_rule,
                                                 "cradle_on": self.controller.cradle_on}))
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        return {}

    def with_arrays(self, arrays: dict[str, np.ndarray]) -> "HybridSwitchTunable":
        return self


@dataclass
class _HybridPolicyFactory:
    hybrid: HybridController
    policy_factory: Any

    def controller(self, x: np.ndarray) -> HybridController:
        self.hybrid.policy = self.policy_factory.controller(x)
        return self.hybrid

    def close(self) -> None:
        self.policy_factory.close()
        self.hybrid.close()


@dataclass(frozen=True)
class HybridPolicyTunable:
    controller: HybridConfig
    policy_tunable: dict = field(default_factory=lambda: {"_target_": "controllers.bgs.tunable.policy_from_checkpoint"})
    prefix: str = "tune.tunable"
    inner: Any = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.controller, HybridConfig):
            raise SpaceError(f"{self.prefix}: HybridPolicyTunable tunes controller=hybrid, "
                             f"got {type(self.controller).__name__}")
        if self.inner is None:
            from hydra.utils import get_method

            target = dict(self.policy_tunable).get("_target_")
            if not isinstance(target, str):
                raise SpaceError(f"{self.prefix}.policy_tunable needs a _target_, got {self.policy_tunable!r}")
            _, policy_cfg = phase_config(self.controller.policy, "controller.policy")
            object.__setattr__(self, "inner", get_method(target)(controller=policy_cfg, prefix=f"{self.prefix}.policy_tunable"))

    @property
    def name(self) -> str:
        return self.controller.name

    def space(self) -> ParamSpace:
        return self.inner.space()

    def bind(self, robot: Any, predictor: Any) -> _HybridPolicyFactory:
        return _HybridPolicyFactory(HybridController(self.controller, robot, predictor), self.inner.bind(robot, predictor))

    def export(self, path: Path, x: np.ndarray, metadata: dict) -> Path:
        return self.inner.export(path, x, metadata)

    def arrays(self) -> dict[str, np.ndarray]:
        return self.inner.arrays()

    def with_arrays(self, arrays: dict[str, np.ndarray]) -> "HybridPolicyTunable":
        return dataclasses.replace(self, inner=self.inner.with_arrays(arrays))
