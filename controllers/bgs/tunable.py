"""The BGS policy's weights as a :class:`harness.tune.tunable.Tunable` (the paper's training).

The space is the flat θ (3,255 for the default architecture), unbounded; the observation
normaliser is run-fixed data (it rides in the tuner's checkpoint via :meth:`arrays`), so every
rollout is a pure function of (θ, throw). A worker builds one ``BGSController`` per candidate
from θ in memory (cheap: no file, no compile). Exports are controller checkpoints (``.npz``)
that ``controller=bgs controller.checkpoint=...`` loads.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.bgs import normaliser as nz
from controllers.bgs.controller import BGSController, save_checkpoint
from controllers.bgs.policy import PolicyArch
from harness.tune.space import ParamSpace


@dataclass(frozen=True)
class _PolicyFactory:
    tunable: "BGSPolicyTunable"
    robot: Any
    predictor: Any

    def controller(self, x: np.ndarray) -> BGSController:
        t = self.tunable
        return BGSController.from_params(np.asarray(x, np.float32), t.normaliser, t.arch, self.robot, self.predictor,
                                         name=t.name)

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class BGSPolicyTunable:
    """θ of a ``PolicyArch`` with a fixed normaliser; ``theta0`` is the starting point."""

    arch: PolicyArch
    normaliser: nz.Normaliser
    theta0: np.ndarray
    name: str = "bgs"
    _space: ParamSpace = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta0", np.asarray(self.theta0, np.float32).ravel())
        object.__setattr__(self, "_space", ParamSpace.unbounded(self.theta0))

    def space(self) -> ParamSpace:
        return self._space

    def bind(self, robot: Any, predictor: Any) -> _PolicyFactory:
        return _PolicyFactory(self, robot, predictor)

    def export(self, path: Path, x: np.ndarray, metadata: dict) -> Path:
        out = Path(path).with_suffix(".npz")
        save_checkpoint(out, np.asarray(x, np.float32), self.normaliser, self.arch, metadata)
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        return nz.to_arrays(self.normaliser)

    def with_arrays(self, arrays: dict[str, np.ndarray]) -> "BGSPolicyTunable":
        """This tunable with the normaliser of a checkpointed run."""
        return BGSPolicyTunable(self.arch, nz.from_arrays(arrays), self.theta0, self.name)

    @staticmethod
    def restore(arch: PolicyArch, arrays: dict[str, np.ndarray], theta0: np.ndarray, name: str = "bgs") -> "BGSPolicyTunable":
        """The tunable of a checkpointed run (normaliser from the tuner's state arrays)."""
        return BGSPolicyTunable(arch, nz.from_arrays(arrays), theta0, name)


def policy_from_checkpoint(controller: Any, prefix: str = "tune.tunable") -> BGSPolicyTunable:
    """The tunable of a ``controller=bgs`` config's checkpoint: θ0 and the normaliser from the
    file (fine-tuning through ``python -m harness.tune``, or the policy phase of a hybrid)."""
    from controllers.bgs.controller import load_checkpoint, resolve_checkpoint

    arch = controller.arch()
    ck = load_checkpoint(resolve_checkpoint(controller.checkpoint))
    if ck.arch != arch:
        raise ValueError(f"{prefix}: the checkpoint's architecture {ck.arch} differs from the config's {arch}")
    return BGSPolicyTunable(arch, ck.normaliser, ck.theta, controller.name)
