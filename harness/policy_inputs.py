"""Observation assembly for learned policies: two normalised images per 75 Hz tick.

Any learned controller (the BGS policy, a hybrid's learned cradle) sees the same two inputs:

* the **joint history** (n_hist, 7): the measured ``obs.q`` of the last ``n_hist`` ticks,
  oldest row first (``reset`` fills every row with the first observation's q);
* the **ball image** (n_pred, 6): the predictor's (p, v) at ``obs.t + offsets_s`` from
  ``obs.ball`` (position, velocity, stamp). Before perception has a track
  (``obs.ball is None``) it is the **normalised zero** image, i.e. the mean predicted
  trajectory (the least informative in-distribution input; a raw zero image would read as "a
  ball resting at the world origin").

Both are normalised per channel with fixed statistics, ``clip((x - mean) / std, ±clip)``,
and flattened row-major. The statistics (:class:`InputScaling`) belong to the policy (stored
in its checkpoint); this module only applies them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from harness.protocols import N_JOINTS, Observation

N_BALL_FEATURES = 6  # predicted position (3) + velocity (3)


@dataclass(frozen=True)
class InputScaling:
    """Per-channel normalisation: joints (7,) and ball features (6,) means and stds, clip > 0."""

    mean_joints: np.ndarray
    std_joints: np.ndarray
    mean_ball: np.ndarray
    std_ball: np.ndarray
    clip: float

    def __post_init__(self) -> None:
        for name, n in (("mean_joints", N_JOINTS), ("std_joints", N_JOINTS),
                        ("mean_ball", N_BALL_FEATURES), ("std_ball", N_BALL_FEATURES)):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ValueError(f"input scaling {name} must be ({n},) finite, got shape {a.shape}")
            object.__setattr__(self, name, a)
        if not (np.all(self.std_joints > 0) and np.all(self.std_ball > 0)):
            raise ValueError("input scaling stds must be > 0")
        if not self.clip > 0:
            raise ValueError(f"input scaling clip must be > 0, got {self.clip}")


@dataclass(frozen=True)
class PolicyInputs:
    """One tick's inputs: ``joints`` (n_hist * 7,) and ``ball`` (n_pred * 6,), normalised."""

    joints: np.ndarray
    ball: np.ndarray
    tracking: bool  # a ball estimate was available (else ``ball`` is the normalised zero image)


def _clip(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """np.clip without its dispatch overhead (~1 µs instead of ~2.5 µs per call at this size)."""
    return np.minimum(np.maximum(x, lo), hi)


class InputAssembler:
    """Per-trial state (the joint history) behind :meth:`assemble`; the maths is fixed at init.

    ``predictor`` needs ``predict(position, velocity, stamp, times) -> BallPath`` ((n, 3) arrays)
    (``harness.ball.Predictor``); ``offsets_s`` (n_pred,) are the prediction times relative to
    the observation time (s).
    """

    def __init__(self, n_hist: int, offsets_s: np.ndarray, predictor: Any, scaling: InputScaling):
        if n_hist < 1:
            raise ValueError(f"n_hist must be >= 1, got {n_hist}")
        self.offsets_s = np.asarray(offsets_s, dtype=float)
        self.predictor = predictor
        self.scaling = scaling
        self._hist = np.zeros((n_hist, N_JOINTS))
        self._rows = np.zeros((len(self.offsets_s), N_BALL_FEATURES))
        self._ball_none = np.zeros(len(self.offsets_s) * N_BALL_FEATURES)  # normalised zero image

    def reset(self, q0: np.ndarray) -> None:
        """New trial: every history row = q0 (7,), the first (at-rest) measurement."""
        self._hist[:] = np.asarray(q0, dtype=float)

    def assemble(self, obs: Observation) -> PolicyInputs:
        """Push ``obs.q`` into the history and build this tick's normalised inputs."""
        s = self.scaling
        hist = self._hist
        hist[:-1] = hist[1:]
        hist[-1] = obs.q
        joints = _clip((hist - s.mean_joints) / s.std_joints, -s.clip, s.clip).ravel()
        ball = obs.ball
        if ball is None:
            return PolicyInputs(joints, self._ball_none, tracking=False)
        flight = self.predictor.predict(ball.position, ball.velocity, ball.stamp, obs.t + self.offsets_s)
        p, v = flight.position, flight.velocity
        rows = self._rows
        rows[:, :3] = p
        rows[:, 3:] = v
        return PolicyInputs(joints, _clip((rows - s.mean_ball) / s.std_ball, -s.clip, s.clip).ravel(), tracking=True)
