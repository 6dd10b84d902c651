"""What can be tuned: a parameter space and a way to build a controller from a point in it.

A :class:`Tunable` is a small picklable object (it travels to every worker process). In a
worker it is *bound* once to that worker's robot model and predictor (:meth:`Tunable.bind`),
which may build expensive things once — SQP's compiled solver, a policy network — and the
resulting :class:`CandidateFactory` then turns each candidate's natural values into a ready
controller cheaply (SQP: new NLP parameter values, no rebuild). Adapters live with the
controllers they tune (``controllers/*/tunable.py``); the tuner only sees this protocol.

``Tunable.export`` writes what a run produced (a controller checkpoint, a tuned-parameter file)
for the current or best point; ``Tunable.arrays`` / ``restore`` carry run-fixed data that is not
a parameter (e.g. the BGS policy's observation normaliser) through the tuner's checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from harness.protocols import Controller
from harness.tune.space import ParamSpace


class CandidateFactory(Protocol):
    def controller(self, x: np.ndarray) -> Controller:
        """A controller for the natural parameter values ``x`` (d,), ready for ``reset``."""

    def close(self) -> None: ...


class Tunable(Protocol):
    name: str

    def space(self) -> ParamSpace: ...

    def bind(self, robot: Any, predictor: Any) -> CandidateFactory: ...

    def export(self, path: Path, x: np.ndarray, metadata: dict) -> Path:
        """Write the tuned result for ``x`` at ``path`` (without suffix); returns the file."""

    def arrays(self) -> dict[str, np.ndarray]:
        """Run-fixed data for the tuner's checkpoint (may be empty)."""


@dataclass(frozen=True)
class Rollout:
    """One episode of one candidate: the objective value, the catch, the closest approach."""

    objective: float  # NaN: the episode failed (a crash, a controller error)
    caught: bool
    closest_distance_m: float
    error: str = ""


def tuned_yaml(name: str, values: dict[str, float], metadata: dict, fixed: dict[str, str] | None = None) -> str:
    """A ``# @package controller`` Hydra config that sets ``values`` and ``name`` (the export of
    a tunable over config fields; append it to a run with ``+tune/tuned=<file stem>`` when it
    lives in ``conf/tune/tuned/``). ``fixed``: non-tuned settings the values only make sense with."""
    facts = ", ".join(f"{k}={metadata[k]}" for k in sorted(metadata) if isinstance(metadata[k], (int, float, str)))
    lines = ["# @package controller", f"# Tuned by python -m harness.tune; {facts}", f"name: {name}"]
    lines += [f"{k}: {v}" for k, v in (fixed or {}).items()]  # settings the values were tuned under
    lines += [f"{k}: {float(v)!r}" for k, v in values.items()]
    return "\n".join(lines) + "\n"
