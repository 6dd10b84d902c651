"""Observation normalisation with running statistics (pure numpy functions).

Statistics are **per channel**, shared over the time axis of each image: 7 joint-position
channels for the history tower and 6 ball channels (p, v) for the prediction tower. Sharing over
time keeps the convolutions' weight sharing meaningful (every time row is scaled alike).

* :class:`RunningStats` holds per-feature (count, mean, M2). :func:`stats_update` folds a batch in
  with the Welford/Chan update; :func:`stats_merge` combines two sample sets' statistics exactly
  (associative and commutative).
* A policy's statistics are fixed for a training run (from the kinematic pre-training's
  :func:`controllers.bgs.pretrain.default_normaliser`, or the initial checkpoint) and stored in
  its checkpoint; the controller applies them frozen (:mod:`harness.policy_inputs`).
* Empty statistics (count < 2) normalise with mean 0, std 1; std is floored at ``std_floor``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from harness.policy_inputs import N_BALL_FEATURES
from harness.protocols import N_JOINTS

STD_FLOOR = 1e-3


class RunningStats(NamedTuple):
    count: np.ndarray  # (F,) samples seen per feature
    mean: np.ndarray  # (F,)
    m2: np.ndarray  # (F,) sum of squared deviations from the mean


def stats_init(n_features: int) -> RunningStats:
    z = np.zeros(n_features)
    return RunningStats(z.copy(), z.copy(), z.copy())


def stats_from_batch(x: np.ndarray, mask: np.ndarray | None = None) -> RunningStats:
    """Statistics of the rows of ``x`` (N, F); ``mask`` (N, F) or (N,) selects entries."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    if mask is None:
        w = np.ones_like(x)
    else:
        w = np.broadcast_to(np.asarray(mask, dtype=float).reshape(len(x), -1), x.shape)
    count = w.sum(axis=0)
    safe = np.maximum(count, 1.0)
    mean = np.where(count > 0, (w * np.where(w > 0, x, 0.0)).sum(axis=0) / safe, 0.0)
    dev = np.where(w > 0, x - mean, 0.0)
    m2 = (w * dev**2).sum(axis=0)
    return RunningStats(count, mean, m2)


def stats_merge(a: RunningStats, b: RunningStats) -> RunningStats:
    """Chan et al.'s parallel combination: the statistics of the union of both sample sets."""
    n = a.count + b.count
    safe = np.maximum(n, 1.0)
    delta = b.mean - a.mean
    mean = np.where(n > 0, a.mean + delta * b.count / safe, 0.0)
    m2 = a.m2 + b.m2 + delta**2 * a.count * b.count / safe
    return RunningStats(n, mean, m2)


def stats_update(s: RunningStats, x: np.ndarray, mask: np.ndarray | None = None) -> RunningStats:
    """Fold the rows of ``x`` into ``s`` (Welford/Chan); returns new statistics."""
    return stats_merge(s, stats_from_batch(x, mask))


def stats_mean_std(s: RunningStats, std_floor: float = STD_FLOOR) -> tuple[np.ndarray, np.ndarray]:
    """(mean, std) with population variance; identity (0, 1) for features with count < 2."""
    enough = s.count >= 2
    var = np.where(enough, s.m2 / np.maximum(s.count, 1.0), 1.0)
    mean = np.where(enough, s.mean, 0.0)
    return mean, np.maximum(np.sqrt(var), std_floor)


class Normaliser(NamedTuple):
    """Running statistics of both towers' input channels."""

    joints: RunningStats  # (7,)
    ball: RunningStats  # (6,)


def normaliser_init() -> Normaliser:
    return Normaliser(stats_init(N_JOINTS), stats_init(N_BALL_FEATURES))


def normalise(x: np.ndarray, mean: np.ndarray, std: np.ndarray, clip: float) -> np.ndarray:
    """clip((x - mean) / std, ±clip), broadcasting over rows."""
    return np.clip((x - mean) / std, -clip, clip)


def to_arrays(n: Normaliser) -> dict[str, np.ndarray]:
    """Flat name -> array mapping (checkpoint storage)."""
    out = {}
    for part in ("joints", "ball"):
        s = getattr(n, part)
        for f in RunningStats._fields:
            out[f"norm_{part}_{f}"] = np.asarray(getattr(s, f), dtype=float)
    return out


def from_arrays(d: dict[str, np.ndarray]) -> Normaliser:
    parts = {}
    for part in ("joints", "ball"):
        parts[part] = RunningStats(*(np.asarray(d[f"norm_{part}_{f}"], dtype=float) for f in RunningStats._fields))
    return Normaliser(**parts)
