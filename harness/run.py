"""Run one job: build robot, predictor, controller and backend from a validated config, run the
ledger's trials with resume, and write the records and the summary table.

This is the composition root's work, kept apart from the Hydra entry point so that tests and
scripts can call :func:`run_job` directly.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import traceback
from pathlib import Path

from hydra.utils import get_class
from tqdm import tqdm

from harness.ball import Predictor
from harness.config import RunConfig
from harness.loop import RunIdentity, run_trial
from harness.records import JOB_STATUS, RunRecords, atomic_write_text
from harness.robot import load_robot
from harness.stats import format_markdown, summary_table
from harness.throws import make_ledger



def build_controller(run: RunConfig, robot, predictor):
    """The registered controller target with its validated config (harness.plugins contract)."""
    return get_class(run.controller_target)(run.controller, robot=robot, predictor=predictor)


def build_backend(run: RunConfig, robot):
    return get_class(run.backend_target)(cfg=run.backend, ball=run.ball, robot=robot)


def write_summary(run_dir: Path, records: RunRecords) -> str:
    table = summary_table(records.frame())
    atomic_write_text(run_dir / "summary.csv", table.to_csv(index=False))
    md = format_markdown(table)
    atomic_write_text(run_dir / "summary.md", md + "\n")
    return md


def run_job(run: RunConfig, run_dir: Path) -> RunRecords:
    """Run (or resume) every trial of ``run`` in ``run_dir``; returns the records."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / JOB_STATUS, json.dumps({"status": "running"}))
    robot = load_robot()
    records = RunRecords(run_dir, run.config_hash)
    ledger = make_ledger(run.thrower, run.seed, run.trials, robot.workspace(), run.ball, start=run.start_trial)
    todo = [t for t in ledger if t.trial not in records.done()]
    identity = RunIdentity(
        seed=run.seed, controller=run.controller.name, thrower=run.thrower.name,
        backend=run.backend.name, config_hash=run.config_hash, yaw_cmd_deg=float(run.thrower.yaw_deg),
    )
    predictor = Predictor(model=run.predictor_model, ball=run.ball)
    backend = controller = None
    try:
        if todo:
            backend = build_backend(run, robot)
            controller = build_controller(run, robot, predictor)
        skipped = len(ledger) - len(todo)
        bar = tqdm(
            todo, desc=f"{identity.controller}/{identity.thrower}/{identity.backend}",
            unit="throw", disable=not run.progress, file=sys.stderr, initial=0,
        )
        if skipped:
            tqdm.write(f"resuming: {skipped} finished trials found in {run_dir}", file=sys.stderr)
        caught = 0
        for i, throw in enumerate(bar, start=1):
            record, trace = run_trial(controller, backend, throw, robot, run.loop, identity)
            records.add(record, trace if run.save_trajectories else None)
            caught += record.caught
            bar.set_postfix(caught=f"{caught}/{i}")
    except BaseException as exc:
        status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed"
        atomic_write_text(run_dir / JOB_STATUS, json.dumps({
            "status": status, "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(), "finished_trials": len(records.done()),
        }))
        if records.done():
            write_summary(run_dir, records)
        raise
    finally:
        if controller is not None:
            controller.close()
        if backend is not None:
            backend.close()
    md = write_summary(run_dir, records)
    atomic_write_text(run_dir / JOB_STATUS, json.dumps({"status": "complete", "finished_trials": len(records.done())}))
    print(f"\n{identity.controller} / {identity.thrower} / {identity.backend}  (seed {run.seed}, {run_dir})")
    print(md)
    return records
