"""harness.sequential: anytime-valid confidence sequences and the stopping rules built on them.

Coverage is checked by simulation: the CS must contain the true rate at *every* trial count of
a run in >= 95% of runs, where a fixed-n Clopper–Pearson interval looked at after every trial
fails far more often (so the check can fail)."""

import math

import numpy as np
import pytest
from scipy.stats import beta as beta_dist

import pandas as pd

from harness.sequential import (
    SequentialStop,
    outcomes_by_trial,
    StopConfig,
    log_mixture_martingale,
    paired_sequence,
    rate_sequence,
    stop_decision,
)

ALPHA = 0.05
THRESHOLD = math.log(1 / ALPHA)


def _missed_ever(p: float, runs: int, horizon: int, seed: int) -> np.ndarray:
    """(runs,) bool: the CS excluded the true p at some trial count 1..horizon."""
    rng = np.random.default_rng(seed)
    s = np.cumsum(rng.random((runs, horizon)) < p, axis=1)
    n = np.arange(1, horizon + 1)
    return (log_mixture_martingale(p, s, n) >= THRESHOLD).any(axis=1)


@pytest.mark.parametrize("p", [0.8, 0.5, 0.97])
def test_coverage_at_every_trial_count_by_simulation(p):
    missed = _missed_ever(p, runs=500, horizon=1000, seed=int(p * 1000))
    assert missed.mean() <= ALPHA, f"CS missed p={p} at some n in {missed.mean():.3f} of 500 runs"


def test_peeking_at_a_fixed_n_interval_after_every_trial_is_not_anytime_valid():
    """The same simulation on the pointwise Clopper–Pearson interval: it misses far more than
    5%, so the coverage test above has the power to fail."""
    rng = np.random.default_rng(1)
    p, runs, horizon = 0.8, 500, 1000
    s = np.cumsum(rng.random((runs, horizon)) < p, axis=1)
    n = np.arange(1, horizon + 1)
    lo = np.where(s > 0, beta_dist.ppf(ALPHA / 2, s, n - s + 1), 0.0)
    hi = np.where(s < n, beta_dist.ppf(1 - ALPHA / 2, s + 1, n - s), 1.0)
    missed = ((lo > p) | (hi < p)).any(axis=1)
    assert missed.mean() > 0.15


def test_the_interval_contains_exactly_the_points_the_martingale_does_not_reject():
    rng = np.random.default_rng(2)
    grid = np.linspace(1e-6, 1 - 1e-6, 20001)
    for _ in range(25):
        n = int(rng.integers(1, 3000))
        s = int(rng.binomial(n, rng.random()))
        cs = rate_sequence(s, n)
        kept = log_mixture_martingale(grid, s, n) < THRESHOLD
        assert grid[kept].min() >= cs.lower - 1e-9 and grid[kept].max() <= cs.upper + 1e-9  # contains the set
        inside = (grid > cs.lower + 1e-6) & (grid < cs.upper - 1e-6)
        assert kept[inside].all()  # and is no wider (one interval)
        for bound, edge in ((cs.lower, 0.0), (cs.upper, 1.0)):
            if bound != edge:
                assert log_mixture_martingale(bound, s, n) == pytest.approx(THRESHOLD, abs=1e-6)
        assert cs.lower <= s / n <= cs.upper


def test_hand_checked_bounds():
    # n = 1: M_1(p) = 1 for every p, nothing is excluded
    assert (rate_sequence(1, 1).lower, rate_sequence(1, 1).upper) == (0.0, 1.0)
    # n = s = 2: M(p) = (c p + 1) / ((c + 1) p) >= 1/alpha  <=>  p <= 1 / ((c + 1)/alpha - c)
    c = 10.0
    assert rate_sequence(2, 2).lower == pytest.approx(1 / ((c + 1) / ALPHA - c), rel=1e-9)
    assert rate_sequence(0, 2).upper == pytest.approx(1 - 1 / ((c + 1) / ALPHA - c), rel=1e-9)
    assert (rate_sequence(0, 0).lower, rate_sequence(0, 0).upper) == (0.0, 1.0)


def test_width_against_the_fixed_n_interval():
    """The price of anytime validity at the sizes a study runs: wider than Clopper–Pearson at
    the same n, but within 1.8x from 200 to 5000 trials (the ratio grows like sqrt(log n)),
    and it keeps shrinking."""
    widths = []
    for n in (200, 1000, 5000):
        k = round(0.8 * n)
        cs = rate_sequence(k, n)
        cp_half = (beta_dist.ppf(0.975, k + 1, n - k) - beta_dist.ppf(0.025, k, n - k + 1)) / 2
        assert cp_half < cs.halfwidth < 1.8 * cp_half
        widths.append(cs.halfwidth)
    assert widths[0] > widths[1] > widths[2]
    assert rate_sequence(200, 200).lower > 0.98  # all caught: the one side that matters
    assert rate_sequence(160, 200, alpha=0.01).halfwidth > rate_sequence(160, 200, alpha=0.05).halfwidth


@pytest.mark.parametrize("bad", [dict(successes=3, n=2), dict(successes=-1, n=2), dict(successes=1.5, n=2),
                                 dict(successes=1, n=2, alpha=0.0), dict(successes=1, n=2, concentration=0.0)])
def test_rate_sequence_rejects_bad_input(bad):
    with pytest.raises(ValueError):
        rate_sequence(**bad)


# ----------------------------------------------------------------------------- paired


def _paired_counts(p_a, p_b, runs, horizon, seed, rho_identical=False):
    rng = np.random.default_rng(seed)
    u = rng.random((runs, horizon))
    a = u < p_a
    b = (u < p_b) if rho_identical else (rng.random((runs, horizon)) < p_b)
    return np.cumsum(a & ~b, axis=1), np.cumsum(b & ~a, axis=1)


def test_paired_rule_declares_a_difference_between_equal_controllers_rarely():
    """Type I error by simulation: equal rates (0.8 vs 0.8, independent catches), 500 runs of
    1000 pairs looked at after every pair: a difference is declared in <= 5% of runs."""
    a_only, b_only = _paired_counts(0.8, 0.8, 500, 1000, seed=3)
    rejected = log_mixture_martingale(0.5, a_only, a_only + b_only) >= THRESHOLD
    assert rejected.any(axis=1).mean() <= ALPHA


def test_paired_rule_finds_sqp_85_vs_bgs_75_and_never_the_wrong_way():
    a_only, b_only = _paired_counts(0.85, 0.75, 500, 1000, seed=4)
    rejected = log_mixture_martingale(0.5, a_only, a_only + b_only) >= THRESHOLD
    decided = rejected.any(axis=1)
    first = rejected.argmax(axis=1)
    runs = np.arange(500)
    wrong = decided & (b_only[runs, first] > a_only[runs, first])
    assert decided.mean() >= 0.8
    assert wrong.mean() <= ALPHA
    # the function reads the same decision as the martingale at the first rejection
    i = int(np.flatnonzero(decided)[0])
    d = paired_sequence(int(a_only[i, first[i]]), int(b_only[i, first[i]]), int(first[i]) + 1)
    assert d.decision == "a_better"
    d_before = paired_sequence(int(a_only[i, first[i] - 1]), int(b_only[i, first[i] - 1]), int(first[i]))
    assert d_before.decision == ""


def test_equivalence_is_never_claimed_for_a_real_difference_larger_than_the_margin():
    """Rates 0.80 vs 0.65 (difference 0.15) with margin 0.10: "equivalent" must stay rare, checked
    at 20 looks per run (fewer looks than the CS allows: a weaker but valid check)."""
    a_only, b_only = _paired_counts(0.80, 0.65, 150, 800, seed=5)
    looks = np.arange(39, 800, 40)
    claimed = 0
    for r in range(150):
        for t in looks:
            d = paired_sequence(int(a_only[r, t]), int(b_only[r, t]), int(t) + 1, margin=0.10)
            assert d.decision != "b_better"
            if d.decision == "equivalent":
                claimed += 1
                break
    assert claimed / 150 <= ALPHA


def test_equivalence_of_identical_controllers_is_established():
    d = paired_sequence(0, 0, 400, margin=0.05)
    assert d.decision == "equivalent" and -0.05 < d.delta_lower <= 0 <= d.delta_upper < 0.05
    assert paired_sequence(0, 0, 20, margin=0.05).decision == ""


# ----------------------------------------------------------------------------- config + run-loop state


@pytest.mark.parametrize("kwargs, message", [
    (dict(halfwidth=-0.1), "stop.halfwidth must be in [0, 0.5) (0 = off), got -0.1"),
    (dict(halfwidth=0.5), "stop.halfwidth must be in [0, 0.5)"),
    (dict(alpha=0.0), "stop.alpha must be in (0, 0.5]"),
    (dict(margin=0.1), "stop.margin must be 0 unless stop.paired names a reference run"),
    (dict(min_trials=-1), "stop.min_trials must be an int >= 0"),
    (dict(concentration=float("nan")), "stop.concentration must be a finite number"),
    (dict(halfwidth=True), "stop.halfwidth must be a finite number"),
])
def test_stop_config_names_the_field_and_range(kwargs, message):
    with pytest.raises(ValueError, match=None) as exc:
        StopConfig(**kwargs)
    assert message in str(exc.value)


def test_stop_config_defaults_are_off():
    assert not StopConfig().enabled
    assert StopConfig(halfwidth=0.03).enabled and StopConfig(paired="outputs/sqp").enabled


def test_halfwidth_stop_respects_min_trials_and_says_why():
    cfg = StopConfig(halfwidth=0.05)
    assert not stop_decision(cfg, 150, 160).stop  # 0.94 after 160: half-width 0.052
    d = stop_decision(cfg, 190, 200)
    assert d.stop and d.reason == "halfwidth" and d.rate.halfwidth <= 0.05
    assert "stop: half-width" in d.message and "after 200 trials" in d.message
    assert not stop_decision(StopConfig(halfwidth=0.05, min_trials=300), 190, 200).stop


def test_sequential_stop_counts_each_trial_once_and_skips_unreachable():
    stop = SequentialStop(StopConfig(halfwidth=0.2))
    stop.add(0, True)
    stop.add(0, True)  # a resumed run feeding a finished trial again
    d = stop.add(1, False, counted=False)  # unreachable
    assert (d.rate.successes, d.rate.n) == (1, 1)
    d = stop.extend((t, True, True) for t in range(2, 60))
    assert d.rate.n == 59 and d.stop


def test_sequential_stop_pairs_only_trials_the_reference_ran():
    reference = {t: t % 3 != 0 for t in range(0, 400)}  # reference catches 2/3, misses every third
    stop = SequentialStop(StopConfig(paired="outputs/ref"), reference=reference)
    d = None
    for t in range(0, 500):
        d = stop.add(t, True)  # this run catches everything
        if d.stop:
            break
    assert d.stop and d.reason == "a_better"
    assert d.paired.b_only == 0 and d.paired.a_only == sum(1 for u in range(t + 1) if u % 3 == 0)
    with pytest.raises(ValueError, match="reference"):
        SequentialStop(StopConfig(paired="outputs/ref"))


def test_reference_outcomes_from_a_runs_records_leave_out_unreachable_throws():
    frame = pd.DataFrame({"trial": [0, 1, 2, 3], "caught": [True, False, False, True],
                          "outcome": ["caught", "missed", "unreachable", "caught"]})
    assert outcomes_by_trial(frame) == {0: True, 1: False, 3: True}
