"""The hybrid's switch parameters as a :class:`harness.tune.tunable.Tunable` (``tune=hybrid_switch``).

Each worker builds one :class:`HybridController` (its SQP phase compiles or loads its solver
once, its policy loads once); a candidate only replaces the switch fields of the controller's
config (read at every tick). The export is a ``# @package controller`` YAML of the tuned
values (``name: hybrid_tuned``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.hybrid import HybridConfig
from controllers.hybrid.controller import HybridController
from harness.records import atomic_write_text
from harness.tune.space import ParamSpace, SpaceError, field_space
from harness.tune.tunable import tuned_yaml

# name -> (low, high, log scale)
BOUNDS: dict[str, tuple[float, float, bool]] = {
    "switch_time_s": (0.0, 0.4, False),
    "switch_distance_m": (0.05, 1.5, False),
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
                                          fixed={"switch_rule": self.controller.switch_rule}))
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        return {}

    def with_arrays(self, arrays: dict[str, np.ndarray]) -> "HybridSwitchTunable":
        return self
