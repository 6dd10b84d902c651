"""Trial records: round trip, durable journal, resume and schema refusal."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st

from harness.records import COLUMNS, SCHEMA_VERSION, RunRecords, TrialRecord, load_trace, read_trials, save_trace
from tests.test_metrics import make_trace


def record(trial: int, caught: bool = True, **kw) -> TrialRecord:
    base = {f.name: None for f in dataclasses.fields(TrialRecord)}
    base.update(
        trial=trial, seed=0, controller="hold", thrower="mechanical", backend="sim",
        outcome="caught" if caught else "missed", caught=caught, throw_side="left",
        catch_side="left" if caught else "", closest_distance_m=0.01, catch_time_s=0.9,
        reachable=True, release_x=3.9, release_y=0.0, release_z=0.7, release_vx=-4.5,
        release_vy=0.1, release_vz=4.6, spin_x=0.0, spin_y=30.0, spin_z=0.0, yaw_deg=1.0, yaw_cmd_deg=float("nan"),
        speed_mps=4.5, intercept_t0=0.6, intercept_t1=0.9, intercept_x=0.3, intercept_y=0.1,
        intercept_z=1.1, orientation_score=0.99, stability_speed_mps=0.1, position_violations=0,
        velocity_violations=0, acceleration_violations=0, controller_mode="left", n_solves=3,
        solve_ms_median=0.3, solve_ms_max=0.5, act_ms_median=0.05, act_ms_max=0.1,
        deadline_misses=0, n_ticks=80, status_counts="{}", error="", wall_s=0.1,
        config_hash="abc", package_version="0.1.0", git_commit="x",
    )
    base.pop("schema_version")
    base.pop("extra")
    base.update(kw)
    return TrialRecord(**base)


def test_journal_and_table_round_trip(tmp_path):
    rec = RunRecords(tmp_path, "abc")
    for i in (3, 1, 2):
        rec.add(record(i, caught=i != 2))
    df = read_trials(tmp_path)
    assert list(df.columns) == COLUMNS
    assert df["trial"].tolist() == [1, 2, 3]
    assert df["caught"].tolist() == [True, False, True]
    assert (df["schema_version"] == SCHEMA_VERSION).all()


def test_resume_skips_finished_and_refuses_duplicates(tmp_path):
    rec = RunRecords(tmp_path, "abc")
    rec.add(record(0))
    rec.add(record(1))
    again = RunRecords(tmp_path, "abc")
    assert again.done() == {0, 1}
    with pytest.raises(ValueError, match="already recorded"):
        again.add(record(1))


def test_other_config_is_refused(tmp_path):
    RunRecords(tmp_path, "abc").add(record(0))
    with pytest.raises(RuntimeError, match="different configuration"):
        RunRecords(tmp_path, "zzz")


def test_unknown_schema_version_is_refused(tmp_path):
    RunRecords(tmp_path, "abc").add(record(0))
    df = pd.read_parquet(tmp_path / "trials.parquet")
    df["schema_version"] = SCHEMA_VERSION + 1
    df.to_parquet(tmp_path / "trials.parquet")
    with pytest.raises(ValueError, match="schema_version"):
        read_trials(tmp_path)


def test_no_temporary_files_left(tmp_path):
    rec = RunRecords(tmp_path, "abc")
    rec.add(record(0), make_trace())
    leftovers = [p for p in tmp_path.rglob("*") if p.name.startswith(".")]
    assert leftovers == []


def test_trace_round_trip(tmp_path):
    tr = make_trace()
    save_trace(tmp_path / "t.npz", tr)
    back = load_trace(tmp_path / "t.npz")
    for f in dataclasses.fields(tr):
        np.testing.assert_array_equal(getattr(tr, f.name), getattr(back, f.name))


@settings(max_examples=25, deadline=None)
@given(
    dist=st.one_of(st.floats(0, 5), st.just(float("nan"))),
    side=st.sampled_from(["left", "right", ""]),
    err=st.text(max_size=40),
)
def test_record_round_trip_property(tmp_path_factory, dist, side, err):
    d = tmp_path_factory.mktemp("r")
    r = record(0, closest_distance_m=dist, catch_side=side, error=err)
    RunRecords(d, "abc").add(r)
    row = read_trials(d).iloc[0]
    assert row["catch_side"] == side and row["error"] == err
    assert (np.isnan(row["closest_distance_m"]) and np.isnan(dist)) or row["closest_distance_m"] == dist
