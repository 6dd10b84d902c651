"""Import path kept for ``harness/train.py``: the joint limits live in :mod:`harness.limits`."""

from harness.limits import JointLimits  # noqa: F401
