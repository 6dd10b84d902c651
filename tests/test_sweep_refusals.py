"""Jobs of a multirun that are refused before their first trial (a bad config; a run directory
locked by another process) are listed as failed by the sweep: in ``_sweep_status.json``, as
``failed`` cells of ``_matrix.csv``, in ``_summary.md`` and the end-of-sweep output (exit 1);
a job that stopped early (``stop.*``) is finished, not failed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
from hydra import compose, initialize_config_dir

from harness.config import register
from harness.records import RunRecords, read_trials
from harness.run import check_config
from harness.sweep import SWEEP_STATUS, aggregate_sweep, clear_refusals, read_refusals, write_refusal

ROOT = Path(__file__).resolve().parent.parent
HOLD = ["controller=hold", "backend=sim", "progress=false"]


def config_hash(*overrides: str) -> str:
    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return check_config(compose(config_name="config", overrides=[*HOLD, *overrides])).config_hash


def test_refused_and_bad_jobs_of_a_joblib_sweep_are_listed_as_failed(tmp_path):
    sweep = tmp_path / "sweep"
    locked = sweep / "hold/slow/sim/seed0/loop.time_limit_s=1.6/run"
    # another process's writer holds the slow job's run directory (same configuration)
    holder = RunRecords(locked, config_hash("thrower=slow", "loop.time_limit_s=1.6"), trials=None)
    try:
        res = subprocess.run(
            [sys.executable, "-m", "harness", "-m", *HOLD, "thrower=mechanical,slow", "loop.time_limit_s=1.6,-1",
             "trials=6", "stop.halfwidth=0.45", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
             f"hydra.sweep.dir={sweep}"],
            cwd=ROOT, capture_output=True, text=True, timeout=400, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    finally:
        holder.close()
    out = res.stdout + res.stderr
    assert res.returncode == 1, out

    status = json.loads((sweep / SWEEP_STATUS).read_text())
    jobs = {j["job"]: j for j in status["jobs"]}
    ok = "hold/mechanical/sim/seed0/loop.time_limit_s=1.6/run"
    assert status["status"] == "failed" and len(jobs) == 4, jobs
    assert jobs[ok]["status"] == "stopped_early" and 0 < jobs[ok]["finished_trials"] < 6
    refused = jobs["hold/slow/sim/seed0/loop.time_limit_s=1.6/run"]
    assert refused["status"] == "failed" and "refused" in refused["error"] and "is in use" in refused["error"]
    for thrower in ("mechanical", "slow"):
        bad = jobs[f"hold/{thrower}/sim/seed0/loop.time_limit_s=-1/run"]
        assert bad["status"] == "failed" and "loop.time_limit_s must be in [0.1, 10] s" in bad["error"]

    matrix = pd.read_csv(sweep / "_matrix.csv", keep_default_na=False).set_index("controller")
    assert matrix.loc["hold", "mechanical/sim loop.time_limit_s=1.6"].startswith("0.0% (")
    for cond in ("slow/sim loop.time_limit_s=1.6", "mechanical/sim loop.time_limit_s=-1", "slow/sim loop.time_limit_s=-1"):
        assert matrix.loc["hold", cond] == "failed"
    summary = (sweep / "_summary.md").read_text()
    assert "## Jobs stopped early" in summary and f"- `{ok}`: stop: half-width" in summary
    assert "- `hold/slow/sim/seed0/loop.time_limit_s=1.6/run`: failed" in summary
    assert "job failed: hold/slow/sim/seed0/loop.time_limit_s=1.6/run" in res.stderr  # end-of-sweep output
    assert "job stopped early: " + ok in res.stdout
    assert len(read_trials(sweep / ok)) == jobs[ok]["finished_trials"]
    assert not (locked / "trials.parquet").exists()  # the refused job wrote nothing into the locked run


def test_refusal_notes_alone_make_a_failed_sweep_and_a_new_multirun_clears_them(tmp_path):
    write_refusal(tmp_path, "sqp/slow/sim/seed0/run", "refused: in use", controller="sqp", overrides={})
    write_refusal(tmp_path, "bgs/slow/sim/seed0/controller.x=1/run", "config error: bad",
                  controller="bgs", overrides={"controller.x": "1"})
    res = aggregate_sweep(tmp_path)  # no job recorded a trial: still a result, not "no records"
    assert res.status == "failed" and len(res.trials) == 0
    assert res.incomplete == [("bgs/slow/sim/seed0/controller.x=1/run", "failed"), ("sqp/slow/sim/seed0/run", "failed")]
    matrix = res.matrix.set_index("controller")
    assert matrix.loc["sqp", "slow/sim"] == "failed" and matrix.loc["bgs [controller.x=1]", "slow/sim"] == "failed"
    assert json.loads((tmp_path / SWEEP_STATUS).read_text())["status"] == "failed"
    clear_refusals(tmp_path)
    assert read_refusals(tmp_path) == []
