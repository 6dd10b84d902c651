"""What a BGS network is, without JAX: :class:`PolicyArch` (stored with every checkpoint) and its
analytic parameter count. The config schema (``controllers.bgs.BGSControllerConfig``) is built
from it, so composing a config or validating ``controller=bgs`` never imports JAX (~1.4 s); the
network's maths is in :mod:`controllers.bgs.policy`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from harness.policy_inputs import N_BALL_FEATURES
from harness.protocols import N_JOINTS


@dataclass(frozen=True)
class PolicyArch:
    """Static description of the network and its inputs (stored with every checkpoint)."""

    n_hist: int = 8  # past joint-position samples (75 Hz: 8 ticks ≈ 107 ms)
    n_pred: int = 16  # predicted ball samples
    pred_horizon_s: float = 1.0  # the predictions span [t, t + horizon] (the flight is < 1 s)
    hist_channels: tuple[int, ...] = (8, 8)
    ball_channels: tuple[int, ...] = (16, 8)
    kernel_size: int = 3
    hidden: int = 16
    qd_scale: float = 1.0  # tanh output spans ±qd_scale·qd_max
    obs_clip: float = 5.0  # normalised inputs are clipped to ±obs_clip

    def __post_init__(self) -> None:
        object.__setattr__(self, "hist_channels", tuple(int(c) for c in self.hist_channels))
        object.__setattr__(self, "ball_channels", tuple(int(c) for c in self.ball_channels))
        self.validate()

    def validate(self, prefix: str = "controller") -> None:
        def bad(name: str, why: str, value: Any) -> ValueError:
            return ValueError(f"{prefix}.{name} {why}, got {value!r}")

        if self.kernel_size < 1:
            raise bad("kernel_size", "must be >= 1", self.kernel_size)
        for name, n, chans in (
            ("n_hist", self.n_hist, self.hist_channels),
            ("n_pred", self.n_pred, self.ball_channels),
        ):
            if len(chans) < 1 or any(c < 1 for c in chans):
                raise bad(name.replace("n_", "") + "_channels", "must be one or more ints >= 1", chans)
            if n - len(chans) * (self.kernel_size - 1) < 1:
                raise bad(
                    name,
                    f"must be >= {len(chans) * (self.kernel_size - 1) + 1} for {len(chans)} VALID "
                    f"conv layers of kernel {self.kernel_size}",
                    n,
                )
        if self.n_pred > 1 and not self.pred_horizon_s > 0:
            raise bad("pred_horizon_s", "must be > 0", self.pred_horizon_s)
        if self.hidden < 1:
            raise bad("hidden", "must be >= 1", self.hidden)
        if not self.qd_scale > 0:
            raise bad("qd_scale", "must be > 0", self.qd_scale)
        if not self.obs_clip > 0:
            raise bad("obs_clip", "must be > 0", self.obs_clip)

    @property
    def pred_offsets_s(self) -> np.ndarray:
        """(n_pred,) prediction times relative to the observation time."""
        return np.linspace(0.0, self.pred_horizon_s, self.n_pred)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> PolicyArch:
        return cls(**json.loads(text))


def tower_output_size(n: int, chans: tuple[int, ...], k: int) -> int:
    """Flattened size of a tower of VALID conv layers (``chans`` outputs, kernel ``k``) over ``n`` samples."""
    return (n - len(chans) * (k - 1)) * chans[-1]


def num_params(arch: PolicyArch) -> int:
    """Analytic parameter count (equals the length of the flat θ)."""
    k = arch.kernel_size
    total = 0
    for c_in, chans in ((N_JOINTS, arch.hist_channels), (N_BALL_FEATURES, arch.ball_channels)):
        for c_out in chans:
            total += k * c_in * c_out + c_out
            c_in = c_out
    flat = tower_output_size(arch.n_hist, arch.hist_channels, k) + tower_output_size(arch.n_pred, arch.ball_channels, k)
    total += flat * arch.hidden + arch.hidden
    total += arch.hidden * N_JOINTS + N_JOINTS
    return total
