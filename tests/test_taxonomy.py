"""The failure taxonomy (harness.metrics.failure_outcome) on constructed traces, its place in
the trial record, and its counts in the summary tables (harness.stats, reports.tables)."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from harness.metrics import SETTLED_TICKS, failure_outcome, trial_metrics
from harness.protocols import Outcome
from harness.stats import OUTCOME_COLUMNS, format_markdown, summary_table
from tests.test_metrics import LIM, make_trace

N = 60


def flags(*spans: tuple[int, int]) -> np.ndarray:
    out = np.zeros(N, bool)
    for a, b in spans:
        out[a:b] = True
    return out


def trace(in_pocket=(), frame=(), net=(), slow=(), hardware=False):
    """A 60-tick trace: the ball moves at 4 m/s relative to the head except during ``slow``
    spans (0.05 m/s); contact flags as given; ``hardware``: no contact flags, no ball truth."""
    tr = make_trace(N, in_pocket=flags(*in_pocket))
    vel = tr.ball_vel.copy()
    vel[flags(*slow)] = [0.05, 0.0, 0.0]
    if hardware:
        nan = np.full((N, 3), np.nan)
        return dataclasses.replace(tr, ball_pos=nan, ball_vel=nan)
    return dataclasses.replace(tr, ball_vel=vel, touched_frame=flags(*frame), touched_net=flags(*net))


@pytest.mark.parametrize(
    "kw,expected",
    [
        (dict(), Outcome.MISSED),  # never touched the head, never in the pocket
        (dict(frame=[(20, 21)]), Outcome.RIM_HIT),  # off the frame, never in
        (dict(frame=[(20, 21)], in_pocket=[(21, 26)], net=[(22, 24)]), Outcome.RIM_HIT),  # frame first
        (dict(in_pocket=[(19, 25)], net=[(20, 23)]), Outcome.BOUNCE_OUT),  # in and out, fast
        (dict(in_pocket=[(19, 25)], net=[(20, 23)], frame=[(23, 24)]), Outcome.BOUNCE_OUT),  # pocket first
        (dict(in_pocket=[(19, 25)], net=[(20, 23)], frame=[(20, 21)]), Outcome.BOUNCE_OUT),  # same tick
        (dict(net=[(20, 22)]), Outcome.BOUNCE_OUT),  # touched the pocket below the sensor volume
        # slow for SETTLED_TICKS - 1 ticks only (a rebound's turn): still a bounce-out
        (dict(in_pocket=[(19, 30)], net=[(20, 30)], slow=[(22, 22 + SETTLED_TICKS - 1)]), Outcome.BOUNCE_OUT),
        # rested in the pocket, then lost (before the 0.25 s hold): dropped
        (dict(in_pocket=[(19, 30)], net=[(20, 30)], slow=[(22, 22 + SETTLED_TICKS)]), Outcome.DROPPED),
        # resting but outside the sensor volume does not count as held
        (dict(in_pocket=[(19, 22)], net=[(20, 30)], slow=[(23, 30)]), Outcome.BOUNCE_OUT),
    ],
)
def test_failure_kinds(kw, expected):
    tr = trace(**kw)
    assert failure_outcome(tr) == expected
    assert trial_metrics(tr, **LIM).outcome == expected  # not caught: the taxonomy decides


def test_caught_and_fault_outrank_the_taxonomy():
    caught = trace(in_pocket=[(20, N)], net=[(20, 40)], frame=[(10, 11)])  # > 0.25 s in the pocket
    assert trial_metrics(caught, **LIM).outcome == Outcome.CAUGHT
    fault = dataclasses.replace(trace(frame=[(20, 21)]), fault=flags((30, 31)))
    assert trial_metrics(fault, **LIM).outcome == Outcome.FAULT


def test_without_contact_flags_or_ball_truth():
    """Hardware: no contact flags (False) and no ball velocity: in-pocket time decides held
    (HELD_S = 0.2 s, 16 samples at 75 Hz); no rim hit can be seen. Old traces: flags None."""
    assert failure_outcome(trace(hardware=True)) == Outcome.MISSED
    hw_short = trace(in_pocket=[(20, 35)], hardware=True)  # 15 samples: 187 ms
    hw_long = trace(in_pocket=[(20, 36)], hardware=True)  # 16 samples: 200 ms
    assert failure_outcome(hw_short) == Outcome.BOUNCE_OUT
    assert failure_outcome(hw_long) == Outcome.DROPPED
    old = dataclasses.replace(trace(in_pocket=[(20, 24)]), touched_frame=None, touched_net=None)
    assert failure_outcome(old) == Outcome.BOUNCE_OUT
    assert failure_outcome(dataclasses.replace(old, in_pocket=flags())) == Outcome.MISSED


def test_proximity_source_uses_the_sensor_flags():
    tr = dataclasses.replace(trace(), proximity=flags((20, 24)))
    assert failure_outcome(tr, source="truth") == Outcome.MISSED
    assert failure_outcome(tr, source="proximity") == Outcome.BOUNCE_OUT


# --- summaries --------------------------------------------------------------------------------


def records() -> pd.DataFrame:
    outcomes = (["caught"] * 3 + ["bounce_out"] * 2 + ["rim_hit", "missed", "dropped", "solver_fail", "fault"]
                + ["unreachable"])
    sides = ["left", "right"] * 6
    return pd.DataFrame({
        "caught": [o == "caught" for o in outcomes],
        "outcome": outcomes,
        "throw_side": sides[: len(outcomes)],
        "catch_side": ["left" if o == "caught" else "" for o in outcomes],
    })


def test_summary_counts_every_failure_kind():
    t = summary_table(records()).set_index("split")
    allrow = t.loc["all"]
    assert (allrow["n"], allrow["caught"]) == (10, 3)
    counts = {c: allrow[c] for c in OUTCOME_COLUMNS}
    assert counts == {"missed": 1, "rim_hit": 1, "bounce_out": 2, "dropped": 1, "solver_fail": 1, "fault": 1}
    assert sum(counts.values()) + allrow["caught"] == allrow["n"]  # every reachable trial once
    left, right = t.loc["throw_side=left"], t.loc["throw_side=right"]
    for c in OUTCOME_COLUMNS:
        assert left[c] + right[c] == allrow[c]
    for split in ("catch_side=left", "catch_side=right", "unreachable"):
        assert all(pd.isna(t.loc[split, c]) for c in OUTCOME_COLUMNS)  # not trials split by outcome
    md = format_markdown(t.reset_index())
    assert md.splitlines()[0].endswith("| missed | rim_hit | bounce_out | dropped | solver_fail | fault |")
    assert "nan" not in md.lower() and "<NA>" not in md


def test_report_outcome_table():
    from reports.tables import catch_rate_table, outcome_table

    df = records().assign(controller="sqp", thrower="mechanical", backend="sim", condition="mechanical",
                          yaw_cmd_deg=float("nan"), seed=0, trial=range(11))
    catch = catch_rate_table(df)
    table = outcome_table(catch)
    row = table.iloc[0]
    assert (row["controller"], row["condition"], row["n"]) == ("sqp", "mechanical", 10)
    assert row["caught"] == "3 (30.0%)" and row["bounce_out"] == "2 (20.0%)" and row["fault"] == "1 (10.0%)"
