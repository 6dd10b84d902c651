"""Import path kept for ``harness/train.py``: the rewards live in :mod:`harness.rewards`."""

from harness.rewards import RewardConfig, episode_reward  # noqa: F401
