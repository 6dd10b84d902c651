"""Trial records: round trip, durable journal, resume, shards and locks, damaged files, schema
versions, batched Parquet with journal tails, pyarrow.dataset readability, kill -9 at random
points of the writer."""

import dataclasses
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.dataset as ds
import pytest
from hypothesis import given, settings, strategies as st

from harness.records import (
    COLUMNS,
    JOB_STATUS,
    JOURNAL_DIR,
    SCHEMA_VERSION,
    TRIALS_FILE,
    ConfigMismatch,
    DamagedFile,
    RunBusy,
    RunRecords,
    TrialRecord,
    load_trace,
    load_trials,
    open_npz,
    read_status,
    read_trials,
    save_trace,
)
from tests.test_metrics import make_trace

ROOT = Path(__file__).resolve().parent.parent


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
    for f in dataclasses.fields(TrialRecord):  # fields other engineers add carry defaults
        if f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING:
            if base.get(f.name) is None:
                base.pop(f.name)
    base.update(kw)
    return TrialRecord(**base)


def write(run_dir: Path, trials, config_hash: str = "abc", **kw) -> None:
    with RunRecords(run_dir, config_hash, **kw) as rec:
        for i in trials:
            rec.add(record(i, caught=i % 3 != 2))


def journal_lines(run_dir: Path) -> list[tuple[Path, list[str]]]:
    return [(p, p.read_text().splitlines()) for p in sorted((run_dir / JOURNAL_DIR).glob("*.jsonl"))]


def test_journal_and_table_round_trip(tmp_path):
    with RunRecords(tmp_path, "abc") as rec:
        for i in (3, 1, 2):
            rec.add(record(i, caught=i != 2))
    df = read_trials(tmp_path)
    assert list(df.columns) == COLUMNS
    assert df["trial"].tolist() == [1, 2, 3]
    assert df["caught"].tolist() == [True, False, True]
    assert (df["schema_version"] == SCHEMA_VERSION).all()
    assert (tmp_path / TRIALS_FILE).exists()  # compacted on close


def test_resume_skips_finished_and_refuses_duplicates(tmp_path):
    write(tmp_path, [0, 1])
    with RunRecords(tmp_path, "abc") as again:
        assert again.done() == {0, 1}
        with pytest.raises(ValueError, match="already recorded"):
            again.add(record(1))


def test_other_config_is_refused_and_nothing_is_written(tmp_path):
    write(tmp_path, [0])
    (tmp_path / JOB_STATUS).write_text('{"status": "complete"}')
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if p.is_file()}
    with pytest.raises(ConfigMismatch, match="different configuration"):
        RunRecords(tmp_path, "zzz")
    after = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if p.is_file() and p.name != "run.lock"}
    assert {p: t for p, t in before.items() if p.name != "run.lock"} == after


def test_unknown_schema_version_in_a_table_is_refused(tmp_path):
    write(tmp_path, [0])
    df = pd.read_parquet(tmp_path / TRIALS_FILE)
    df["schema_version"] = SCHEMA_VERSION + 1
    df.to_parquet(tmp_path / TRIALS_FILE)
    with pytest.raises(ValueError, match="schema_version"):
        read_trials(tmp_path)


def test_writer_batches_parquet_and_readers_add_the_journal_tail(tmp_path):
    """Parquet parts every batch; a reader sees every finished trial, the unflushed ones from
    the journal; pyarrow.dataset reads the tables each trial once; close compacts to one file."""
    rec = RunRecords(tmp_path, "abc", batch_trials=4)
    for i in range(10):
        rec.add(record(i))
    parts = sorted(tmp_path.glob("part-*.parquet"))
    assert len(parts) == 2 and not (tmp_path / TRIALS_FILE).exists()
    table = load_trials(tmp_path, live={rec._journal_path.name})
    assert table.frame["trial"].tolist() == list(range(10)) and table.from_journal == 2
    assert sorted(ds.dataset(tmp_path).to_table().column("trial").to_pylist()) == list(range(8))
    rec.close()
    assert not list(tmp_path.glob("part-*.parquet"))
    assert sorted(ds.dataset(tmp_path).to_table().column("trial").to_pylist()) == list(range(10))
    assert load_trials(tmp_path).from_journal == 0


def test_missing_or_stale_table_is_rebuilt_from_the_journal(tmp_path):
    write(tmp_path, range(5))
    stale = (tmp_path / TRIALS_FILE).read_bytes()
    write(tmp_path, range(5, 8))
    (tmp_path / TRIALS_FILE).write_bytes(stale)  # an older table: the journal holds 3 more
    table = load_trials(tmp_path)
    assert table.frame["trial"].tolist() == list(range(8)) and table.from_journal == 3
    (tmp_path / TRIALS_FILE).unlink()
    table = load_trials(tmp_path)
    assert table.frame["trial"].tolist() == list(range(8)) and table.from_journal == 8
    with RunRecords(tmp_path, "abc") as rec:  # the next writer rewrites the table
        assert rec.done() == set(range(8))
    assert pd.read_parquet(tmp_path / TRIALS_FILE)["trial"].tolist() == list(range(8))


@pytest.mark.parametrize("damage", ["truncated", "garbage", "other_schema", "missing_field"])
def test_a_damaged_journal_entry_is_named_and_does_not_block_the_others(tmp_path, damage):
    write(tmp_path, range(4))
    (tmp_path / TRIALS_FILE).unlink()
    path, lines = journal_lines(tmp_path)[0]
    row = json.loads(lines[1])
    if damage == "truncated":
        lines[1] = lines[1][: len(lines[1]) // 2]
    elif damage == "garbage":
        lines[1] = "\x00\x07 not json at all"
    elif damage == "other_schema":
        lines[1] = json.dumps({**row, "schema_version": SCHEMA_VERSION + 1})
    else:
        del row["outcome"]
        lines[1] = json.dumps(row)
    path.write_text("\n".join(lines) + "\n")
    table = load_trials(tmp_path)
    assert table.frame["trial"].tolist() == [0, 2, 3]
    assert len(table.problems) == 1 and f"{path}:2:" in table.problems[0]
    expected = {"truncated": "truncated or garbage", "garbage": "truncated or garbage",
                "other_schema": "schema_version", "missing_field": "lacks field(s) ['outcome']"}[damage]
    assert expected in table.problems[0] and "re-run on resume" in table.problems[0]
    with RunRecords(tmp_path, "abc") as rec:  # resume: the damaged trial is run again
        assert rec.done() == {0, 2, 3}
        rec.add(record(1))
    assert read_trials(tmp_path)["trial"].tolist() == [0, 1, 2, 3]


def test_rows_of_an_older_schema_load_with_the_new_fields_defaults(tmp_path):
    write(tmp_path, range(2))
    (tmp_path / TRIALS_FILE).unlink()
    path, lines = journal_lines(tmp_path)[0]
    rows = [json.loads(line) for line in lines]
    for r in rows:
        del r["extra"]  # a field with a default, as if added after the row was written
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    table = load_trials(tmp_path)
    assert table.problems == () and table.frame["extra"].tolist() == ["{}", "{}"]


def test_overlapping_writer_is_refused_disjoint_shards_merge(tmp_path):
    a = RunRecords(tmp_path, "abc", trials=range(0, 30), batch_trials=7)
    with pytest.raises(RunBusy, match=r"in use: trials 0\.\.29 are being run by pid"):
        RunRecords(tmp_path, "abc", trials=range(20, 40))
    b = RunRecords(tmp_path, "abc", trials=range(30, 40), batch_trials=3)
    for i in range(30):
        a.add(record(i))
        if i < 10:
            b.add(record(30 + i))
    with pytest.raises(ValueError, match="outside this writer"):
        b.add(record(5))
    b.close("complete")
    assert read_status(tmp_path)["status"] == "running"  # shard a still runs
    a.close("complete")
    status = read_status(tmp_path)
    assert status["status"] == "complete" and status["finished_trials"] == 40
    assert {(s["start"], s["stop"], s["status"]) for s in status["shards"]} == {(0, 30, "complete"), (30, 40, "complete")}
    df = read_trials(tmp_path)
    assert df["trial"].tolist() == list(range(40))
    assert sorted(ds.dataset(tmp_path).to_table().column("trial").to_pylist()) == list(range(40))


def test_leftover_temporary_files_are_removed_on_the_next_start(tmp_path):
    write(tmp_path, [0])
    (tmp_path / f".{TRIALS_FILE}.abcd.tmp").write_bytes(b"x" * 100)  # a kill -9 mid atomic write
    (tmp_path / "_trajectories").mkdir()
    (tmp_path / "_trajectories" / ".00001.npz.efgh.tmp.npz").write_bytes(b"y")
    with RunRecords(tmp_path, "abc") as rec:
        rec.add(record(1), make_trace())
    leftovers = [p for p in tmp_path.rglob(".*") if p.is_file()]
    assert leftovers == []


def test_trace_round_trip(tmp_path):
    tr = make_trace()
    save_trace(tmp_path / "t.npz", tr)
    back = load_trace(tmp_path / "t.npz")
    for f in dataclasses.fields(tr):
        a, b = getattr(tr, f.name), getattr(back, f.name)
        assert (a is None and b is None) or np.array_equal(a, b)


@pytest.mark.parametrize("content", [b"", b"garbage bytes, not an archive", "truncated"])
def test_damaged_npz_is_one_clear_error(tmp_path, content):
    path = tmp_path / "x.npz"
    if content == "truncated":
        np.savez(path, a=np.arange(1000))
        path.write_bytes(path.read_bytes()[:300])
    else:
        path.write_bytes(content)
    with pytest.raises(DamagedFile) as exc:
        with open_npz(path, "policy checkpoint", "re-export it") as z:
            z["a"]
    msg = str(exc.value)
    assert str(path) in msg and "re-export it" in msg and "allow_pickle" not in msg and "\n" not in msg


def test_legacy_layout_is_read_and_migrated_on_resume(tmp_path):
    """A run directory of the one-JSON-per-trial layout (trials.d/ + trials.parquet)."""
    rows = [record(i).to_row() for i in range(3)]
    (tmp_path / "trials.d").mkdir()
    for r in rows:
        (tmp_path / "trials.d" / f"{r['trial']:05d}.json").write_text(json.dumps(r))
    pd.DataFrame(rows[:2], columns=COLUMNS).to_parquet(tmp_path / TRIALS_FILE, index=False)
    assert read_trials(tmp_path)["trial"].tolist() == [0, 1, 2]
    with pytest.raises(ConfigMismatch):
        RunRecords(tmp_path, "zzz")
    with RunRecords(tmp_path, "abc") as rec:
        assert rec.done() == {0, 1, 2}
        rec.add(record(3))
    assert not (tmp_path / "trials.d").exists()
    assert read_trials(tmp_path)["trial"].tolist() == [0, 1, 2, 3]


WRITER = r"""
import sys, time
sys.path.insert(0, sys.argv[3])
from tests.test_records import record
from harness.records import RunRecords
rec = RunRecords(sys.argv[1], "abc", batch_trials=int(sys.argv[2]))
for i in range(200):
    if i not in rec.done():
        rec.add(record(i))
rec.close("complete")
"""


def test_kill_9_at_random_points_loses_and_duplicates_nothing(tmp_path):
    """SIGKILL a writer at random moments (mid journal line, mid Parquet part, mid compaction)
    and restart it, many times: in the end every trial is recorded exactly once, in the
    reader and in the raw Parquet dataset."""
    rng = np.random.default_rng(0)
    run = tmp_path / "run"
    kills = 0
    for _ in range(12):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(run), str(int(rng.integers(3, 30))), str(ROOT)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(float(rng.uniform(0.3, 1.5)))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.wait()
        if (run / JOURNAL_DIR).exists():
            t = load_trials(run).frame["trial"].tolist()
            assert t == sorted(set(t))  # never a duplicate, even right after a kill
    assert kills >= 3, "the writer must be killed mid-run a few times"
    res = subprocess.run([sys.executable, "-c", WRITER, str(run), "10", str(ROOT)], capture_output=True, timeout=120)
    assert res.returncode == 0, res.stderr.decode()[-2000:]
    assert read_trials(run)["trial"].tolist() == list(range(200))
    assert sorted(ds.dataset(run).to_table().column("trial").to_pylist()) == list(range(200))
    assert read_status(run)["status"] == "complete"


@settings(max_examples=25, deadline=None)
@given(
    dist=st.one_of(st.floats(0, 5), st.just(float("nan"))),
    side=st.sampled_from(["left", "right", ""]),
    err=st.text(max_size=40),
)
def test_record_round_trip_property(tmp_path_factory, dist, side, err):
    d = tmp_path_factory.mktemp("r")
    r = record(0, closest_distance_m=dist, catch_side=side, error=err)
    with RunRecords(d, "abc") as rec:
        rec.add(r)
    row = read_trials(d).iloc[0]
    assert row["catch_side"] == side and row["error"] == err
    assert (np.isnan(row["closest_distance_m"]) and np.isnan(dist)) or row["closest_distance_m"] == dist
