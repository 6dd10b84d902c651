"""harness.stats against statsmodels, hand-computed cases and hand-counted tables."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from statsmodels.stats.contingency_tables import mcnemar as sm_mcnemar
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.proportion import proportion_confint

from harness import stats

NS = (1, 2, 5, 10, 30, 100, 200, 1000)


def _grid():
    for n in NS:
        for k in sorted({0, 1, n // 3, n // 2, n - 1, n} & set(range(n + 1))):
            yield k, n


# --- Clopper–Pearson ------------------------------------------------------------------------


@pytest.mark.parametrize(("k", "n"), list(_grid()))
def test_clopper_pearson_matches_statsmodels_beta(k, n):
    lo, hi = stats.clopper_pearson(k, n)
    sm_lo, sm_hi = proportion_confint(k, n, alpha=0.05, method="beta")
    assert lo == pytest.approx(sm_lo, abs=1e-9)
    assert hi == pytest.approx(sm_hi, abs=1e-9)
    if k == 0:
        assert lo == 0.0  # statsmodels returns exactly 0 / 1 at the extremes; so do we
    if k == n:
        assert hi == 1.0


def test_clopper_pearson_other_level():
    lo, hi = stats.clopper_pearson(7, 20, level=0.9)
    sm_lo, sm_hi = proportion_confint(7, 20, alpha=0.1, method="beta")
    assert (lo, hi) == pytest.approx((sm_lo, sm_hi), abs=1e-9)


def test_clopper_pearson_empty_bin_is_nan():
    lo, hi = stats.clopper_pearson(0, 0)
    assert math.isnan(lo) and math.isnan(hi)


@pytest.mark.parametrize(("k", "n"), [(3, 2), (-1, 5), (1, -1), (1.5, 3)])
def test_clopper_pearson_rejects_bad_counts(k, n):
    with pytest.raises(ValueError):
        stats.clopper_pearson(k, n)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 2000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_clopper_pearson_contains_point_estimate(kn):
    k, n = kn
    lo, hi = stats.clopper_pearson(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0


# --- McNemar --------------------------------------------------------------------------------


def test_mcnemar_hand_computed():
    # b=1, c=6: n=7, P[X <= 1] = (C(7,0) + C(7,1)) / 2^7 = 8/128, two-sided 16/128 = 0.125
    assert stats.mcnemar_exact(1, 6) == pytest.approx(0.125, abs=1e-15)
    assert stats.mcnemar_exact(6, 1) == pytest.approx(0.125, abs=1e-15)
    assert stats.mcnemar_exact(0, 0) == 1.0
    assert stats.mcnemar_exact(4, 4) == 1.0


@pytest.mark.parametrize(("b", "c"), [(0, 1), (0, 5), (1, 6), (3, 3), (2, 9), (10, 25), (40, 61)])
def test_mcnemar_matches_statsmodels(b, c):
    table = np.array([[17, b], [c, 5]])  # concordant cells do not matter
    ref = sm_mcnemar(table, exact=True).pvalue
    assert stats.mcnemar_exact(b, c) == pytest.approx(ref, abs=1e-12)


def test_paired_table_counts():
    a = np.array([1, 1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool)
    b = np.array([1, 0, 0, 0, 1, 1, 0, 0, 0, 0], dtype=bool)
    pc = stats.paired_table(a, b)
    assert (pc.n, pc.both, pc.a_only, pc.b_only, pc.neither) == (10, 2, 5, 1, 2)
    assert pc.rate_a == pytest.approx(0.7) and pc.rate_b == pytest.approx(0.3)
    assert pc.p_value == pytest.approx(stats.mcnemar_exact(5, 1))
    with pytest.raises(ValueError):
        stats.paired_table(a, b[:-1])
    with pytest.raises(ValueError):
        stats.paired_table(a.astype(int), b)


# --- Holm -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "p",
    [
        [0.01, 0.04, 0.03, 0.005],
        [0.5, 0.2, 0.9],
        [0.001, 0.001, 0.2, 0.04, 0.6, 0.03],
        [0.3],
        [0.02, 0.5, 0.02],
    ],
)
def test_holm_matches_statsmodels(p):
    ref = multipletests(p, method="holm")[1]
    np.testing.assert_allclose(stats.holm(p), ref, atol=1e-12)


def test_holm_nan_passthrough_and_empty():
    out = stats.holm([0.01, math.nan, 0.04])
    np.testing.assert_allclose(out[[0, 2]], multipletests([0.01, 0.04], method="holm")[1])
    assert math.isnan(out[1])
    assert stats.holm([]).shape == (0,)


# --- unpaired -------------------------------------------------------------------------------


def test_unpaired_fisher_and_barnard():
    from scipy.stats import barnard_exact, fisher_exact

    f = stats.unpaired_test(135, 196, 3, 150)  # hand lobs: SQP 68.9% vs blackbox 2.0%
    assert f.method == "fisher" and f.p_value < 1e-30
    assert f.rate1 == pytest.approx(135 / 196)
    b = stats.unpaired_test(8, 10, 3, 10, method="barnard")
    assert b.method == "barnard"
    assert b.p_value == pytest.approx(barnard_exact([[8, 3], [2, 7]]).pvalue)
    assert stats.unpaired_test(8, 10, 3, 10).p_value == pytest.approx(
        fisher_exact([[8, 2], [3, 7]]).pvalue
    )
    assert math.isnan(stats.unpaired_test(0, 0, 3, 10).p_value)
    with pytest.raises(ValueError):
        stats.unpaired_test(1, 2, 3, 4, method="chi2")


# --- tables ---------------------------------------------------------------------------------


def _records() -> pd.DataFrame:
    #        caught outcome        throw   catch
    rows = [
        (True, "caught", "left", "left"),
        (True, "caught", "left", "left"),
        (True, "caught", "left", "right"),
        (False, "dropped", "left", "left"),
        (True, "caught", "right", "right"),
        (True, "caught", "right", "right"),
        (True, "caught", "right", "right"),
        (False, "missed", "right", ""),
        (False, "solver_fail", "right", ""),
        (False, "unreachable", "right", ""),
        (False, "unreachable", "", ""),
    ]
    return pd.DataFrame(rows, columns=["caught", "outcome", "throw_side", "catch_side"])


def test_summary_table_hand_counted():
    t = stats.summary_table(_records()).set_index("split")
    assert list(t.index) == [
        "all",
        "throw_side=left",
        "throw_side=right",
        "catch_side=left",
        "catch_side=right",
        "unreachable",
    ]
    expect = {  # (n, caught): reachable only; catch_side rows share of the 6 catches
        "all": (9, 6),
        "throw_side=left": (4, 3),
        "throw_side=right": (5, 3),
        "catch_side=left": (6, 2),
        "catch_side=right": (6, 4),
    }
    for split, (n, k) in expect.items():
        assert (t.loc[split, "n"], t.loc[split, "caught"]) == (n, k), split
        assert t.loc[split, "rate"] == pytest.approx(k / n)
        lo, hi = proportion_confint(k, n, alpha=0.05, method="beta")
        assert (t.loc[split, "ci_low"], t.loc[split, "ci_high"]) == pytest.approx((lo, hi))
    assert t.loc["unreachable", "n"] == 2
    assert pd.isna(t.loc["unreachable", "caught"]) and math.isnan(t.loc["unreachable", "rate"])


def test_summary_reachable_column_and_empty_bin_markdown():
    df = _records()
    df = df[df["throw_side"] != "right"].assign(reachable=True)  # no right throws left
    df.loc[0, "reachable"] = False
    t = stats.summary_table(df).set_index("split")
    assert t.loc["all", "n"] == 3 and t.loc["unreachable", "n"] == 2
    assert t.loc["throw_side=right", "n"] == 0 and math.isnan(t.loc["throw_side=right", "rate"])
    md = stats.format_markdown(t.reset_index())
    assert "nan" not in md.lower() and "<NA>" not in md
    right = next(line for line in md.splitlines() if "throw_side=right" in line)
    assert right == "| throw_side=right | 0 | 0 | — | — | 0 | 0 | 0 | 0 | 0 | 0 |"  # + failure counts


def test_format_markdown_percentages():
    md = stats.format_markdown(stats.summary_table(_records()))
    lines = md.splitlines()
    failures = "missed | rim_hit | bounce_out | dropped | solver_fail | fault"  # harness.metrics taxonomy
    assert lines[0] == f"| split | n | caught | rate | 95% CI | {failures} |"
    assert lines[1] == "| --- | --- | --- | --- | --- |" + " --- |" * 6
    lo, hi = proportion_confint(6, 9, alpha=0.05, method="beta")
    assert lines[2] == f"| all | 9 | 6 | 66.7% | {100 * lo:.1f}–{100 * hi:.1f}% | 1 | 0 | 0 | 1 | 1 | 0 |"
    assert lines[-1] == "| unreachable | 2 | — | — | — |" + " — |" * 6


def test_sweep_table_blocks():
    a = _records().assign(controller="sqp", thrower="mech", backend="sim")
    b = _records().iloc[:4].assign(controller="bgs", thrower="mech", backend="sim")
    t = stats.sweep_table(pd.concat([a, b], ignore_index=True))
    assert list(t.columns[:4]) == ["controller", "thrower", "backend", "split"]
    assert len(t) == 12
    bgs_all = t[(t.controller == "bgs") & (t.split == "all")].iloc[0]
    assert (bgs_all.n, bgs_all.caught) == (4, 3)
    sqp_all = t[(t.controller == "sqp") & (t.split == "all")].iloc[0]
    assert (sqp_all.n, sqp_all.caught) == (9, 6)


def _paired_records() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    rows = []
    for thrower, p_a, p_b in (("mech", 0.9, 0.6), ("lob", 0.7, 0.1), ("fast", 0.8, 0.8)):
        for trial in range(40):
            reach = trial != 3  # trial 3 unreachable for every controller
            for ctrl, p in (("sqp", p_a), ("bgs", p_b), ("hybrid", 0.75)):
                if ctrl == "hybrid" and trial >= 30:
                    continue  # hybrid ran only 30 throws
                c = bool(reach and rng.random() < p)
                rows.append(
                    dict(seed=7, trial=trial, thrower=thrower, backend="sim", controller=ctrl,
                         caught=c, outcome="caught" if c else ("missed" if reach else "unreachable"),
                         throw_side="left", catch_side="left" if c else "")  # fmt: skip
                )
    return pd.DataFrame(rows)


def test_mcnemar_table_pairs_and_holm():
    df = _paired_records()
    t = stats.mcnemar_table(df)
    assert len(t) == 3 * 3  # 3 conditions x 3 controller pairs
    assert {"controller_a", "controller_b", "n_pairs", "a_only", "b_only", "p_value", "p_holm"} <= set(
        t.columns
    )
    for _, row in t.iterrows():
        sub = df[(df.thrower == row.thrower) & (df.backend == row.backend)]
        a = sub[(sub.controller == row.controller_a) & (sub.outcome != "unreachable")]
        b = sub[(sub.controller == row.controller_b) & (sub.outcome != "unreachable")]
        m = a.merge(b, on=["seed", "trial"], suffixes=("_a", "_b"))
        assert row.n_pairs == len(m) == (29 if "hybrid" in (row.controller_a, row.controller_b) else 39)
        assert row.a_only == int((m.caught_a & ~m.caught_b).sum())
        assert row.b_only == int((~m.caught_a & m.caught_b).sum())
        assert row.p_value == pytest.approx(stats.mcnemar_exact(row.a_only, row.b_only))
    for _, grp in t.groupby(["controller_a", "controller_b"]):
        np.testing.assert_allclose(grp.p_holm, multipletests(grp.p_value, method="holm")[1])
    md = stats.format_markdown(t)
    assert "nan" not in md.lower()


def test_mcnemar_table_rejects_duplicate_keys():
    df = _paired_records()
    df = pd.concat([df, df.iloc[[0]]], ignore_index=True)
    with pytest.raises(ValueError, match="duplicate"):
        stats.mcnemar_table(df)
