"""Blackbox Gradient Sensing agent: two-tower CNN policy, BGS optimiser, rewards, controller.

* :mod:`.policy` — the 3,255-parameter network (pure JAX) and its numpy inference twin;
* :mod:`.normaliser` — running observation statistics (Welford/Chan, mergeable);
* :mod:`.optimizer` — BGS ask/tell (antithetic, orthogonal, top-k, SGD/Adam);
* :mod:`.rewards` — sim and real episode rewards over an ``EpisodeTrace``;
* :mod:`.controller` — :class:`BGSController` (75 Hz adapter) and atomic checkpoints.

The composition root builds the controller from ``conf/controller/bgs.yaml``
(``_target_: controllers.bgs.BGSController``, schema :class:`BGSControllerConfig`) and passes
``robot=load_robot()`` and ``predictor=Predictor(...)``. A relative checkpoint path is read
from the working directory, else from the repository root.
"""

from __future__ import annotations

from dataclasses import dataclass

from controllers.bgs.controller import INFERENCE, BGSController, Checkpoint, load_checkpoint, save_checkpoint
from controllers.bgs.policy import PolicyArch

DEFAULT_CHECKPOINT = "controllers/bgs/checkpoints/bgs_sim.npz"


@dataclass(frozen=True)
class BGSControllerConfig:
    """Hydra schema of ``controller=bgs`` (every constructor argument but ``robot``/``predictor``).

    Registered by ``harness.config`` as ``base_bgs`` (which adds ``_target_``); the composition
    root passes each field as a keyword argument to :class:`BGSController`.
    """

    name: str = "bgs"
    checkpoint: str = DEFAULT_CHECKPOINT
    n_hist: int = 8
    n_pred: int = 16
    pred_horizon_s: float = 1.0
    hist_channels: tuple[int, ...] = (8, 8)
    ball_channels: tuple[int, ...] = (16, 8)
    kernel_size: int = 3
    hidden: int = 16
    qd_scale: float = 1.0
    obs_clip: float = 5.0
    inference: str = "numpy"  # "numpy" | "jax"
    update_normaliser: bool = False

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


__all__ = [
    "BGSController",
    "BGSControllerConfig",
    "Checkpoint",
    "PolicyArch",
    "load_checkpoint",
    "save_checkpoint",
]
