"""Sweeps through Hydra's submitit launcher (the `cluster` extra), end to end with submitit's
local executor: the preset hydra/launcher=local (conf/hydra/launcher/local.yaml) has the job
shape of hydra/launcher=slurm, each job its own process started by submitit. Also one run
split into shards over jobs (the records' shard merge, harness/records.py)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir

import hydra_plugins.hydra_submitit_launcher  # noqa: F401  (the `cluster` / `test` extra)
from harness.config import register, validate
from harness.robot import load_robot
from harness.sweep import collect
from harness.throws import make_ledger

ROOT = Path(__file__).resolve().parent.parent

def ledger(thrower: str, trials: int) -> pd.DataFrame:
    """The throws a run of ``thrower`` (seed 0) must have made, from the ledger itself."""
    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        run = validate(compose(config_name="config", overrides=[f"thrower={thrower}"]))
    throws = make_ledger(run.thrower, 0, trials, load_robot().workspace(), run.ball)
    return pd.DataFrame({"trial": [t.trial for t in throws],
                         "release": [np.concatenate([t.release_pos, t.release_vel]) for t in throws]})


def sweep(sweep_dir: Path, *overrides: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, HYDRA_FULL_ERROR="1", PYTHONUNBUFFERED="1")
    res = subprocess.run(
        [sys.executable, "-m", "harness", "-m", "controller=hold", "progress=false", "loop.latency_mode=modelled",
         f"hydra.sweep.dir={sweep_dir}", *overrides],
        cwd=ROOT, capture_output=True, text=True, timeout=300, env=env,
    )
    assert res.returncode == 0, f"sweep {overrides} failed:\n{res.stdout}\n{res.stderr}"
    return res


def _by_job(trials: pd.DataFrame) -> dict[str, list[int]]:
    return {job: sorted(g["trial"]) for job, g in trials.groupby("job")}


def test_sweep_through_the_submitit_local_launcher(tmp_path):
    """hold on mechanical and slow throws, two submitit jobs: every trial recorded once, each
    the throw of its run's ledger, and the sweep aggregated by the launching process."""
    res = sweep(tmp_path / "submitit", "hydra/launcher=local", "thrower=mechanical,slow", "trials=2")
    assert "Submitit 'local' sweep output dir" in res.stdout + res.stderr
    logs = sorted((tmp_path / "submitit" / ".submitit").glob("*/*_log.out"))
    assert len(logs) == 2  # each job ran in its own submitit process
    got = collect(tmp_path / "submitit")
    assert not got.incomplete
    jobs = _by_job(got.trials)
    assert len(jobs) == 2 and all(trials == [0, 1] for trials in jobs.values())
    assert got.table.loc[got.table["split"] == "all", "n"].tolist() == [2, 2]

    for job, rows in got.trials.groupby("job"):
        thrower = rows["thrower"].iloc[0]
        expected = ledger(thrower, 2)
        rows = rows.sort_values("trial")
        assert rows["trial"].tolist() == expected["trial"].tolist()
        release = rows[["release_x", "release_y", "release_z", "release_vx", "release_vy", "release_vz"]]
        np.testing.assert_allclose(release.to_numpy(), np.stack(expected["release"]), rtol=0, atol=1e-12)


@pytest.mark.slow  # ~20 s; shards of one run merging is tested in tests/test_run_concurrency.py on every run
def test_one_run_split_into_shards_across_submitit_jobs(tmp_path):
    """One run of 6 trials as two shards (trials=3 with start_trial=0 and 3: neither is part of
    a run's directory, so both jobs write the same run directory) in parallel submitit jobs:
    merged, every trial once, each the throw of the run's ledger."""
    sweep(tmp_path, "hydra/launcher=local", "thrower=mechanical", "trials=3", "start_trial=0,3")
    got = collect(tmp_path)
    assert not got.incomplete
    assert list(_by_job(got.trials).values()) == [[0, 1, 2, 3, 4, 5]]  # one run, each trial once
    assert got.table.loc[got.table["split"] == "all", "n"].tolist() == [6]
    rows = got.trials.sort_values("trial")
    release = rows[["release_x", "release_y", "release_z", "release_vx", "release_vy", "release_vz"]]
    np.testing.assert_allclose(release.to_numpy(), np.stack(ledger("mechanical", 6)["release"]), rtol=0, atol=1e-12)
