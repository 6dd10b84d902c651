"""SQP's and the cradle's parameters as a :class:`harness.tune.tunable.Tunable`.

Tunable fields of :class:`~controllers.sqp.config.SQPConfig` (bounds are defaults; a preset may
narrow them with ``bounds: {name: [low, high]}``):

* cost weights ``w_p``, ``w_v``, ``lam``, ``v_c`` — NLP *parameters*
  (:class:`~controllers.sqp.problem.CostWeights`): a candidate sets new values in the one
  compiled solver of its worker, nothing is rebuilt or compiled;
* timing ``command_lead_s`` (PD-lag pre-compensation) and ``replan_stop_s`` (no re-plans this
  close to the catch);
* the cradle's ``cradle_t_s``, ``cradle_k_v``, ``cradle_k_w``, ``cradle_damping``.

Each worker builds one :class:`SQPController` from the run's ``controller`` config
(:meth:`SQPTunable.bind`); :func:`retune` moves it to a candidate's values (a validated
``SQPConfig``). The export is a Hydra config of the tuned values under ``# @package controller``
(and ``name: <name>_tuned``); committed copies live in ``conf/tune/tuned/`` and apply as::

    python -m harness controller=sqp +tune/tuned=sqp_cma
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.sqp.config import SQPConfig
from controllers.sqp.controller import SQPController, cradle_params
from controllers.sqp.parameters import CostWeights
from harness.records import atomic_write_text
from harness.tune.space import ParamSpace, SpaceError, field_space
from harness.tune.tunable import tuned_yaml

# name -> (low, high, log scale): the default search box of each tunable field
BOUNDS: dict[str, tuple[float, float, bool]] = {
    "w_p": (1.0, 1000.0, True),
    "w_v": (0.01, 100.0, True),
    "lam": (0.1, 20.0, True),
    "v_c": (0.0, 2.0, False),
    "command_lead_s": (0.0, 0.05, False),
    "replan_stop_s": (0.01, 0.3, False),
    "cradle_t_s": (0.05, 1.0, True),
    "cradle_k_v": (2.0, 100.0, True),
    "cradle_k_w": (2.0, 100.0, True),
    "cradle_damping": (0.01, 0.5, True),
}
WEIGHTS = CostWeights.NAMES


def retune(ctrl: SQPController, cfg: SQPConfig) -> None:
    """Move ``ctrl`` to the validated ``cfg`` that differs from its own only in tunable fields:
    new cost weights go into the NLP parameters (no rebuild), timing and cradle gains into the
    controller's config and cradle. Call between trials (before ``reset``), or within one before
    its first plan request (contextual SQP)."""
    changed = {f.name for f in dataclasses.fields(cfg) if getattr(cfg, f.name) != getattr(ctrl.config, f.name)}
    fixed = changed - set(BOUNDS)
    if fixed:
        raise ValueError(f"retune changes only tunable fields, got {sorted(fixed)}")
    if changed & set(WEIGHTS):
        ctrl.planner.set_cost_weights(CostWeights(cfg.w_p, cfg.w_v, cfg.lam, cfg.v_c))
    ctrl.config = cfg
    ctrl.cradle.params = cradle_params(cfg)


@dataclass
class _SQPFactory:
    base: SQPConfig
    names: tuple[str, ...]
    ctrl: SQPController

    def config_for(self, x: np.ndarray) -> SQPConfig:
        values = {n: float(v) for n, v in zip(self.names, np.asarray(x, float))}
        return dataclasses.replace(self.base, **values)  # validates (controller.<field> ranges)

    def controller(self, x: np.ndarray) -> SQPController:
        retune(self.ctrl, self.config_for(x))
        return self.ctrl

    def close(self) -> None:
        self.ctrl.close()


@dataclass(frozen=True)
class SQPTunable:
    """``params`` of the run's SQP ``controller`` config (see the module docstring)."""

    controller: SQPConfig
    params: tuple[str, ...] = ("w_p", "w_v", "lam", "v_c", "command_lead_s", "replan_stop_s")
    bounds: dict = field(default_factory=dict)
    prefix: str = "tune.tunable"

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", tuple(self.params))
        if not isinstance(self.controller, SQPConfig):
            raise SpaceError(f"{self.prefix}: SQPTunable tunes controller=sqp, got {type(self.controller).__name__}")
        field_space(self.controller, self.params, BOUNDS, self.bounds, self.prefix)  # validates

    @property
    def name(self) -> str:
        return self.controller.name

    def space(self) -> ParamSpace:
        return field_space(self.controller, self.params, BOUNDS, self.bounds, self.prefix)

    def bind(self, robot: Any, predictor: Any) -> _SQPFactory:
        return _SQPFactory(self.controller, self.params, SQPController(self.controller, robot, predictor))

    def export(self, path: Path, x: np.ndarray, metadata: dict) -> Path:
        out = Path(path).with_suffix(".yaml")
        values = self.space().as_dict(x)
        atomic_write_text(out, tuned_yaml(f"{self.controller.name}_tuned", values, metadata))
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        return {}

    def with_arrays(self, arrays: dict[str, np.ndarray]) -> "SQPTunable":
        return self


__all__ = ["BOUNDS", "SQPTunable", "retune"]
