"""End-to-end runs of ``python -m harness`` in subprocesses: records, resume after a kill,
serial vs joblib sweeps, ledger independence of job order, sweep aggregation."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.records import read_trials

ROOT = Path(__file__).resolve().parent.parent
TIMING = ["wall_s", "act_ms_median", "act_ms_max", "solve_ms_median", "solve_ms_max"]
THROW = ["trial", "seed", "release_x", "release_y", "release_z", "release_vx", "release_vy",
         "release_vz", "spin_x", "spin_y", "spin_z", "yaw_deg", "throw_side", "reachable"]


def harness(*args: str, timeout: float = 300, check: bool = True) -> subprocess.CompletedProcess:
    env = dict(os.environ, HYDRA_FULL_ERROR="1", PYTHONUNBUFFERED="1")
    flags = [a for a in args if a.startswith("-")]
    overrides = [a for a in args if not a.startswith("-")]
    res = subprocess.run(
        [sys.executable, "-m", "harness", *flags, "progress=false", *overrides],
        cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=env,
    )
    if check and res.returncode != 0:
        raise AssertionError(f"harness {args} failed:\n{res.stdout}\n{res.stderr}")
    return res


def test_single_run_writes_records_and_summary(tmp_path):
    res = harness("trials=4", f"hydra.run.dir={tmp_path}")
    df = read_trials(tmp_path)
    assert sorted(df["trial"]) == [0, 1, 2, 3]
    assert set(df["outcome"]) <= {"caught", "dropped", "missed", "unreachable", "solver_fail", "fault"}
    summary = pd.read_csv(tmp_path / "summary.csv")
    assert list(summary.columns) == ["split", "n", "caught", "rate", "ci_low", "ci_high"]
    assert summary.loc[summary.split == "all", "n"].item() == (df["outcome"] != "unreachable").sum()
    assert "| all |" in res.stdout  # the table is printed at the end
    assert json.loads((tmp_path / "job_status.json").read_text())["status"] == "complete"


def test_bad_config_fails_before_any_trial(tmp_path):
    res = harness("trials=-1", f"hydra.run.dir={tmp_path}", check=False)
    assert res.returncode != 0
    assert "trials must be in [1, 1000000], got -1" in res.stderr
    assert not (tmp_path / "trials.parquet").exists()


def test_resume_after_kill_mid_sweep_recomputes_nothing(tmp_path):
    """SIGKILL a sweep in the middle of its first job; re-running the same command finishes
    it: nothing recomputed (journal files untouched), nothing lost or duplicated."""
    overrides = ["-m", "controller=hold", "thrower=mechanical,slow", "trials=40", f"hydra.sweep.dir={tmp_path}"]
    args = [sys.executable, "-m", "harness", "-m", "progress=false", *overrides[1:]]
    proc = subprocess.Popen(args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    journal = tmp_path / "hold" / "mechanical" / "sim" / "seed0" / "trials.d"
    deadline = time.time() + 120
    while time.time() < deadline and (not journal.exists() or len(list(journal.glob("*.json"))) < 3):
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = {p.name: p.read_text() for p in journal.glob("*.json")}
    assert 3 <= len(first) < 40, "the sweep must be killed mid-way"
    res = harness(*overrides)
    assert f"resuming: {len(first)} finished trials" in res.stderr
    for thrower in ("mechanical", "slow"):
        df = read_trials(tmp_path / "hold" / thrower / "sim" / "seed0")
        assert sorted(df["trial"]) == list(range(40))  # nothing lost, nothing duplicated
    for name, text in first.items():  # finished trials were not recomputed
        assert (journal / name).read_text() == text


def sweep(tmp_path: Path, name: str, *overrides: str) -> pd.DataFrame:
    harness("-m", f"hydra.sweep.dir={tmp_path / name}", "trials=3", "loop.latency_mode=modelled", *overrides)
    frames = [read_trials(p.parent).assign(job=str(p.parent.relative_to(tmp_path / name)))
              for p in sorted((tmp_path / name).rglob("trials.parquet"))]
    return pd.concat(frames, ignore_index=True).sort_values(["job", "trial"]).reset_index(drop=True)


def test_serial_and_joblib_sweeps_give_identical_records(tmp_path):
    serial = sweep(tmp_path, "serial", "thrower=mechanical,slow")
    parallel = sweep(tmp_path, "joblib", "thrower=mechanical,slow", "hydra/launcher=joblib",
                     "hydra.launcher.n_jobs=2")
    reordered = sweep(tmp_path, "reordered", "thrower=slow,mechanical")
    drop = TIMING
    pd.testing.assert_frame_equal(serial.drop(columns=drop), parallel.drop(columns=drop))
    pd.testing.assert_frame_equal(serial.drop(columns=drop), reordered.drop(columns=drop))
    assert set(serial["thrower"]) == {"mechanical", "slow"}
    summary = (tmp_path / "serial" / "summary.md").read_text()
    assert "mechanical" in summary and "slow" in summary


def test_ledger_is_identical_across_controllers_in_a_sweep(tmp_path):
    controllers = sorted(p.stem for p in (ROOT / "conf" / "controller").glob("*.yaml"))
    df = sweep(tmp_path, "ctl", f"controller={','.join(c for c in controllers if c in ('hold', 'sqp'))}")
    groups = [g[THROW].reset_index(drop=True) for _, g in df.groupby("controller")]
    for g in groups[1:]:
        pd.testing.assert_frame_equal(groups[0], g)


def test_sweep_with_a_failed_job_still_aggregates(tmp_path):
    """A job that fails mid-sweep (here: a policy checkpoint that does not exist) does not stop
    the other jobs; the sweep summary holds the finished job, lists the failed one, and the
    sweep exits non-zero."""
    from controllers.bgs import PolicyArch, save_checkpoint
    from controllers.bgs.normaliser import normaliser_init
    from controllers.bgs.policy import num_params

    good = tmp_path / "ckpt" / "random.npz"
    arch = PolicyArch()
    save_checkpoint(good, np.zeros(num_params(arch)), normaliser_init(), arch)
    sweep_dir = tmp_path / "sweep"
    res = harness("-m", f"hydra.sweep.dir={sweep_dir}", "trials=2", "controller=bgs",
                  f"controller.checkpoint={tmp_path}/missing.npz,{good}", check=False)
    assert res.returncode == 1
    summary = (sweep_dir / "summary.md").read_text()
    assert "random.npz" in summary  # the finished job's block
    assert "## Jobs that did not complete" in summary and "missing.npz" in summary


def test_sweep_job_with_a_bad_value_fails_alone(tmp_path):
    """A sweep value out of range fails that job before any of its trials (named in the
    error); the other jobs run, the summary lists the failed one, the exit code is 1."""
    res = harness("-m", f"hydra.sweep.dir={tmp_path}", "trials=2", "controller=hold",
                  "thrower.speed_mps=4.5,-1", check=False)
    assert res.returncode == 1
    assert "thrower.speed_mps must be in (0, 20], got -1" in res.stderr
    summary = (tmp_path / "summary.md").read_text()
    assert "thrower.speed_mps=4.5" in summary and "thrower.speed_mps=-1" in summary
    assert not list((tmp_path).rglob("thrower.speed_mps=-1/trials.parquet"))
