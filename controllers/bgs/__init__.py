"""Blackbox Gradient Sensing agent: two-tower CNN policy, its controller and pre-training.

* :mod:`.policy` — the 3,255-parameter network (pure JAX) and its numpy inference twin;
* :mod:`.normaliser` — running observation statistics (Welford/Chan);
* :mod:`.controller` — :class:`BGSController` (75 Hz adapter) and atomic checkpoints;
* :mod:`.pretrain` — batched JAX kinematic pre-training.

Framework pieces it uses (shared with any other learned controller or tuner): observation
assembly (:mod:`harness.policy_inputs`), joint limits and their integration
(:mod:`harness.limits`), episode rewards (:mod:`harness.rewards`).

Entry point ``agile_catching.plugins: bgs`` (pyproject.toml) -> :func:`register`: the composition
root builds :class:`BGSController` from ``conf/controller/bgs.yaml`` (schema
:class:`BGSControllerConfig`) and passes ``robot`` and ``predictor``. A relative checkpoint path
is read from the working directory, else from the repository root.
"""

from __future__ import annotations

from dataclasses import dataclass

from controllers.bgs.arch import PolicyArch
from harness.plugins import CONTROLLER, Registry

INFERENCE = ("numpy", "jax")  # controller.inference: the engine that evaluates the network
_CONTROLLER_EXPORTS = ("BGSController", "Checkpoint", "load_checkpoint", "save_checkpoint")
DEFAULT_CHECKPOINT = "controllers/bgs/checkpoints/bgs_sim.npz"
_ARCH = PolicyArch()  # the one source of the architecture's defaults


@dataclass(frozen=True)
class BGSControllerConfig:
    """Hydra schema of ``controller=bgs``: the checkpoint, its architecture (defaults:
    :class:`PolicyArch`'s) and the inference engine. Registered by :func:`register`."""

    name: str = "bgs"
    checkpoint: str = DEFAULT_CHECKPOINT
    n_hist: int = _ARCH.n_hist
    n_pred: int = _ARCH.n_pred
    pred_horizon_s: float = _ARCH.pred_horizon_s
    hist_channels: tuple[int, ...] = _ARCH.hist_channels
    ball_channels: tuple[int, ...] = _ARCH.ball_channels
    kernel_size: int = _ARCH.kernel_size
    hidden: int = _ARCH.hidden
    qd_scale: float = _ARCH.qd_scale
    obs_clip: float = _ARCH.obs_clip
    inference: str = "numpy"  # "numpy" | "jax"

    def __post_init__(self) -> None:
        object.__setattr__(self, "hist_channels", tuple(int(c) for c in self.hist_channels))
        object.__setattr__(self, "ball_channels", tuple(int(c) for c in self.ball_channels))
        self.validate()

    def arch(self) -> PolicyArch:
        return PolicyArch(
            n_hist=self.n_hist,
            n_pred=self.n_pred,
            pred_horizon_s=self.pred_horizon_s,
            hist_channels=self.hist_channels,
            ball_channels=self.ball_channels,
            kernel_size=self.kernel_size,
            hidden=self.hidden,
            qd_scale=self.qd_scale,
            obs_clip=self.obs_clip,
        )

    def validate(self) -> None:
        if not self.checkpoint or not str(self.checkpoint).endswith(".npz"):
            raise ValueError(f"controller.checkpoint must be a path to a .npz file, got {self.checkpoint!r}")
        if self.inference not in INFERENCE:
            raise ValueError(f"controller.inference must be one of {INFERENCE}, got {self.inference!r}")
        self.arch().validate(prefix="controller")


def __getattr__(name: str):
    """The controller's names, imported on first use: the schema above needs no JAX, so discovering
    the plugins and composing a config do not pay JAX's ~1.4 s import (PEP 562)."""
    if name in _CONTROLLER_EXPORTS:
        from controllers.bgs import controller

        return getattr(controller, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def register(registry: Registry) -> None:
    """Add ``controller=bgs`` (schema :class:`BGSControllerConfig`)."""
    registry.add(CONTROLLER, "bgs", target="controllers.bgs.BGSController", schema=BGSControllerConfig)


__all__ = [
    "BGSController",
    "BGSControllerConfig",
    "Checkpoint",
    "PolicyArch",
    "load_checkpoint",
    "register",
    "save_checkpoint",
]
