"""harness.plan: sample sizes against hand-checked values, statsmodels and simulation."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats as st
from statsmodels.stats.contingency_tables import mcnemar as sm_mcnemar
from statsmodels.stats.proportion import proportion_confint

from harness.plan import (
    Discordance,
    clopper_pearson_halfwidths,
    connor_sample_size,
    discordance,
    interval_sample_size,
    main,
    mcnemar_critical,
    mcnemar_power,
    paired_sample_size,
)
from harness.stats import clopper_pearson, mcnemar_exact


def test_interval_default_is_265_throws():
    """+/-5% at 80% (95% Clopper–Pearson): 265 throws, the issue's "about 270"."""
    plan = interval_sample_size(0.8, 0.05, 0.95)
    assert (plan.n, plan.k, plan.n_stable) == (265, 212, 265)
    lo, hi = proportion_confint(212, 265, alpha=0.05, method="beta")
    assert (plan.lower, plan.upper) == pytest.approx((lo, hi), abs=1e-9)
    assert (hi - lo) / 2 <= 0.05
    lo4, hi4 = clopper_pearson(round(0.8 * 264), 264)
    assert (hi4 - lo4) / 2 > 0.05  # one fewer throw is not enough
    assert plan.n_sequential > plan.n  # anytime validity costs throws at 80%


@pytest.mark.parametrize("rate", [0.0, 0.3, 0.5, 0.8, 0.97, 1.0])
def test_vectorised_halfwidths_match_statsmodels(rate):
    ns = np.arange(1, 301)
    ours = clopper_pearson_halfwidths(ns, rate)
    for n in (1, 2, 7, 50, 123, 300):
        k = int(np.rint(rate * n))
        lo, hi = proportion_confint(k, n, alpha=0.05, method="beta")
        lo = 0.0 if k == 0 else lo
        hi = 1.0 if k == n else hi
        assert ours[n - 1] == pytest.approx((hi - lo) / 2, abs=1e-9)


def test_interval_hand_checked_edge_case():
    """At rate 0 the interval is [0, 1 - (alpha/2)^(1/n)]: half-width <= 5% needs
    n >= ln(0.025) / ln(0.9) = 35.01, i.e. 36."""
    assert interval_sample_size(0.0, 0.05).n == 36


def test_mcnemar_rejection_region_matches_the_exact_test():
    d = np.arange(0, 51)
    crit = mcnemar_critical(d, 0.05)
    for di, c in zip(d, crit):
        for b in range(di + 1):
            assert (min(b, di - b) <= c) == (mcnemar_exact(b, di - b) <= 0.05), (di, b)
    assert crit[10] == 1  # 2 P[Bin(10, 1/2) <= 1] = 22/1024 <= 0.05 < 2 * 56/1024


def test_mcnemar_power_hand_checked():
    """Every pair discordant, theta = 0.9, 10 pairs: reject iff b <= 1 or b >= 9, so power =
    P[Bin(10, 0.9) >= 9] + P[Bin(10, 0.9) <= 1] = 0.9^10 + 10 * 0.9^9 * 0.1 + ~1e-8."""
    cells = Discordance(0.9, 0.1, 0.9, 0.1, "test")
    expected = 0.9**10 + 10 * 0.9**9 * 0.1 + st.binom.cdf(1, 10, 0.9)
    assert mcnemar_power(10, cells) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(0.7361, abs=1e-4)


def test_mcnemar_power_matches_simulation_with_statsmodels():
    cells = discordance(0.85, 0.75, correlation=0.0)
    n, sims = 269, 3000
    rng = np.random.default_rng(7)
    u = rng.random((sims, n))
    b = (u < cells.a_only).sum(axis=1)
    c = ((u >= cells.a_only) & (u < cells.discordant)).sum(axis=1)
    rejected = [sm_mcnemar([[0, int(bi)], [int(ci), 0]], exact=True).pvalue <= 0.05 for bi, ci in zip(b, c)]
    exact = mcnemar_power(n, cells)
    se = math.sqrt(exact * (1 - exact) / sims)
    assert abs(np.mean(rejected) - exact) < 3.5 * se


def test_paired_default_is_269_pairs_under_independence():
    plan = paired_sample_size(0.85, 0.75, simulations=500)
    assert plan.cells.discordant == pytest.approx(0.325)  # 0.85*0.25 + 0.75*0.15
    assert plan.cells.theta == pytest.approx(0.2125 / 0.325)
    assert (plan.n, plan.n_stable) == (269, 269)
    assert mcnemar_power(268, plan.cells) < 0.8 <= mcnemar_power(269, plan.cells) == plan.achieved
    # Connor (1987): (1.95996 sqrt(0.325) + 0.84162 sqrt(0.325 - 0.01))^2 / 0.01 = 252.7
    assert plan.n_connor == connor_sample_size(plan.cells) == 253
    seq = plan.sequential
    assert seq.decided > 0.95 and seq.wrong_sign <= 0.05 and seq.median < seq.p90


def test_correlation_sets_the_discordance():
    cells = discordance(0.85, 0.75, correlation=0.3)
    both = 0.85 * 0.75 + 0.3 * math.sqrt(0.85 * 0.15 * 0.75 * 0.25)
    assert (cells.a_only, cells.b_only) == pytest.approx((0.85 - both, 0.75 - both))
    given = discordance(0.85, 0.75, correlation=None, discordant=0.2)
    assert given.discordant == pytest.approx(0.2) and given.a_only - given.b_only == pytest.approx(0.1)
    # positively correlated catches -> fewer discordant pairs -> fewer throws
    assert paired_sample_size(0.85, 0.75, correlation=0.3, simulations=0).n < 269


@pytest.mark.parametrize("argv, message", [
    (["--rate", "1.5"], "rate (--rate) must be in [0, 1], got 1.5"),
    (["--halfwidth", "0"], "halfwidth (--halfwidth) must be in (0, 0.5)"),
    (["--correlation", "0.9"], "correlation (--correlation) must be in [-0.243, 0.728]"),
    (["--discordant", "0.05"], "discordant (--discordant) must be in [0.1, 0.4]"),
    (["--rate-a", "0.75"], "must differ"),
    (["--power", "1"], "power (--power) must be in (0, 1)"),
])
def test_cli_errors_name_the_option(argv, message, capsys):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_cli_prints_both_answers_and_json(capsys):
    assert main(["--simulations", "200"]) == 0
    out = capsys.readouterr().out
    assert "265 throws" in out and "269 paired throws" in out and "independent" in out
    assert main(["--json", "--only", "interval"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["interval"]["n"] == 265 and "paired" not in data


def test_module_entry_point():
    res = subprocess.run([sys.executable, "-m", "harness.plan", "--only", "paired", "--simulations", "0"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "269 paired throws" in res.stdout
