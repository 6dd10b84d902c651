"""Sweep aggregation: one block per job (controller x thrower x backend) plus paired McNemar
tests between controllers that faced the same throw ledger.

:func:`aggregate_sweep` is standalone (``python -m harness.sweep DIR``) and also runs at the end
of every multirun through :class:`AggregateSweepCallback`. A job that failed or never finished
still contributes the trials it recorded, and is listed.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd
from hydra.experimental.callback import Callback

from harness.records import JOB_STATUS, TRIALS_FILE, atomic_write_text, read_trials
from harness.stats import format_markdown, mcnemar_table, sweep_table


@dataclass(frozen=True)
class SweepResult:
    trials: pd.DataFrame  # every recorded trial of every job, with a ``job`` column
    table: pd.DataFrame  # sweep_table: one block per job
    paired: pd.DataFrame  # mcnemar_table
    incomplete: list[tuple[str, str]]  # (job dir, status) of jobs that did not complete


def find_jobs(sweep_dir: Path) -> list[Path]:
    """Job directories under ``sweep_dir``: those with a job status or a trials table."""
    sweep_dir = Path(sweep_dir)
    found = {p.parent for p in sweep_dir.rglob(JOB_STATUS)} | {p.parent for p in sweep_dir.rglob(TRIALS_FILE)}
    return sorted(found)


def collect(sweep_dir: Path) -> SweepResult:
    sweep_dir = Path(sweep_dir)
    frames, incomplete = [], []
    for job in find_jobs(sweep_dir):
        status_file = job / JOB_STATUS
        status = json.loads(status_file.read_text()).get("status", "unknown") if status_file.exists() else "unknown"
        if status != "complete":
            incomplete.append((str(job.relative_to(sweep_dir)), status))
        if (job / TRIALS_FILE).exists():
            df = read_trials(job)
            df.insert(0, "job", str(job.relative_to(sweep_dir)))
            frames.append(df)
    if not frames:
        raise FileNotFoundError(f"no {TRIALS_FILE} found under {sweep_dir}")
    trials = pd.concat(frames, ignore_index=True)
    by = ["controller", "thrower", "backend", "job"]
    table = sweep_table(trials, by=by)
    paired = _paired(trials)
    return SweepResult(trials, table, paired, incomplete)


def _paired(trials: pd.DataFrame) -> pd.DataFrame:
    """McNemar between controllers on the same condition; the condition is the job path
    without its controller part, so e.g. yaw sweeps pair per yaw angle."""
    df = trials.copy()
    df["condition"] = [
        "/".join(part for i, part in enumerate(job.split("/")) if i != 0) for job in df["job"]
    ]
    return mcnemar_table(df, by=("thrower", "backend", "condition"))


def aggregate_sweep(sweep_dir: Path) -> SweepResult:
    """Write ``summary.csv``/``summary.md`` (and ``paired.csv``) into ``sweep_dir``."""
    sweep_dir = Path(sweep_dir)
    res = collect(sweep_dir)
    atomic_write_text(sweep_dir / "summary.csv", res.table.to_csv(index=False))
    atomic_write_text(sweep_dir / "paired.csv", res.paired.to_csv(index=False))
    parts = ["# Sweep summary", "", format_markdown(res.table), ""]
    if len(res.paired):
        parts += ["## Paired comparisons (exact McNemar, same throws)", "", format_markdown(res.paired), ""]
    if res.incomplete:
        parts += ["## Jobs that did not complete", ""]
        parts += [f"- `{job}`: {status}" for job, status in res.incomplete]
        parts.append("")
    atomic_write_text(sweep_dir / "summary.md", "\n".join(parts))
    return res


class AggregateSweepCallback(Callback):
    """Hydra callback: aggregate the sweep directory when a multirun ends."""

    def on_multirun_end(self, config, **kwargs) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        try:
            res = aggregate_sweep(sweep_dir)
        except FileNotFoundError as exc:  # no job recorded a single trial
            print(f"sweep aggregation: {exc}", file=sys.stderr)
            raise SystemExit(1) from None
        print(f"\nSweep summary ({sweep_dir}/summary.md)")
        print(format_markdown(res.table))
        if len(res.paired):
            print("\nPaired comparisons (exact McNemar)")
            print(format_markdown(res.paired))
        failed = [(job, status) for job, status in res.incomplete if status != "complete"]
        if failed:
            for job, status in failed:
                print(f"job {status}: {job}", file=sys.stderr)
            raise SystemExit(1)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m harness.sweep SWEEP_DIR", file=sys.stderr)
        return 2
    res = aggregate_sweep(Path(argv[0]))
    print(format_markdown(res.table))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
