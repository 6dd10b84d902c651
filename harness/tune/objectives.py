"""What a tuning run maximises: per-episode objectives over an ``EpisodeTrace``.

An objective is a small picklable callable ``objective(trace, robot) -> float`` (it travels to
the worker processes with the :class:`~harness.tune.evaluator.WorkerSpec`):

* ``reward`` — the paper's episode reward (:func:`harness.rewards.episode_reward`: position,
  orientation, stability and limit terms in sim; position, catch, fault on hardware), the BGS
  policy's training signal and a dense one for any controller;
* ``catch`` — 1 for a catch (ball held > 0.25 s, :func:`harness.metrics.detect_catch`), else
  half the reward's position term (dense toward the ball, never worth a catch): the quantity
  the comparisons count, for tuning controllers that already catch most throws.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from harness.limits import JointLimits
from harness.metrics import detect_catch
from harness.rewards import RewardConfig, episode_reward, position_reward

OBJECTIVES = ("reward", "catch")


@dataclass(frozen=True)
class ObjectiveConfig:
    """``tune.objective``: which objective, and the reward's shape."""

    kind: str = "reward"  # "reward" | "catch"
    catch_source: str = "truth"  # catch detection for kind="catch": "truth" | "proximity"
    reward: RewardConfig = field(default_factory=RewardConfig)

    def __post_init__(self) -> None:
        if self.kind not in OBJECTIVES:
            raise ValueError(f"tune.objective.kind must be one of {list(OBJECTIVES)}, got {self.kind!r}")
        if self.catch_source not in ("truth", "proximity"):
            raise ValueError(f"tune.objective.catch_source must be 'truth' or 'proximity', got {self.catch_source!r}")


@dataclass(frozen=True)
class RewardObjective:
    reward: RewardConfig

    def __call__(self, trace, robot) -> float:
        return float(episode_reward(trace, self.reward, JointLimits.from_robot(robot)).total)


@dataclass(frozen=True)
class CatchObjective:
    reward: RewardConfig
    catch_source: str = "truth"

    def __call__(self, trace, robot) -> float:
        if detect_catch(trace, hold_s=self.reward.catch_hold_s, source=self.catch_source).caught:
            return 1.0
        return 0.5 * position_reward(trace, self.reward)


def make_objective(cfg: ObjectiveConfig):
    if cfg.kind == "reward":
        return RewardObjective(cfg.reward)
    return CatchObjective(cfg.reward, cfg.catch_source)
