"""BGS lives in the framework now (:mod:`harness.tune.bgs`, shared by every tunable); this
module keeps the old import path for the BGS plugin, its pre-training and its tests."""

from harness.tune.bgs import (  # noqa: F401
    OPTIMIZERS,
    RANKINGS,
    REWARD_NORMS,
    BGS,
    BGSConfig,
    BGSState,
    GradientEstimate,
    _ask,
    _gradient_estimate,
    _tell,
    ask,
    candidates,
    gradient_estimate,
    init_state,
    orthogonal_gaussian,
    tell,
)
