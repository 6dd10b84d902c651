"""Sweep aggregation: one block per job (controller x thrower x backend) plus paired McNemar
tests between controllers that faced the same throw ledger.

:func:`aggregate_sweep` is standalone (``python -m harness.sweep DIR``) and also runs at the end
of every multirun through :class:`harness.sweep_callback.AggregateSweepCallback` (Hydra lives
there, so readers of sweeps never import it). A job that failed or never finished
still contributes the trials it recorded, and is listed.
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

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


_OVERRIDE_ITEM = re.compile(r"^[+~]{0,2}[A-Za-z_][\w.\-/]*=.*$")


def parse_overrides(job_path: Path | str) -> dict[str, str]:
    """Hydra ``override_dirname`` items (``key=value`` joined by commas) found in the path's
    components, e.g. ``.../seed0/thrower.yaw_deg=-9.5`` -> ``{"thrower.yaw_deg": "-9.5"}``."""
    out: dict[str, str] = {}
    for part in Path(job_path).parts:
        if "=" not in part:
            continue
        items = part.split(",")
        if not all(_OVERRIDE_ITEM.match(it) for it in items):
            continue
        for it in items:
            key, value = it.split("=", 1)
            out[key.lstrip("+~")] = value
    return out


def controller_label(controller: str, overrides: dict[str, str]) -> str:
    """The controller as compared: its name plus its ``controller.*`` overrides, so e.g.
    ``sqp [controller.n_stages=3]`` is paired against ``sqp`` rather than pooled with it."""
    own = sorted((k, v) for k, v in overrides.items() if k.startswith("controller."))
    return controller + (f" [{','.join(f'{k}={v}' for k, v in own)}]" if own else "")


def _paired(trials: pd.DataFrame) -> pd.DataFrame:
    """McNemar between controllers (labels: :func:`controller_label`) on the same condition:
    the thrower option and backend from the job path plus the job's non-controller overrides
    (so e.g. yaw sweeps pair per angle); seeds are pooled, trials pair on (seed, trial). The
    report (``reports/load.py``) labels jobs with the same two functions."""
    df = trials.copy()
    labels, conditions = [], []
    for job, ctrl in zip(df["job"], df["controller"]):
        ov = parse_overrides(job)
        parts = Path(job).parts
        other = sorted((k, v) for k, v in ov.items() if not k.startswith("controller."))
        conditions.append("/".join(parts[1:3]) + "".join(f" {k}={v}" for k, v in other))
        labels.append(controller_label(str(ctrl), ov))
    df["controller"], df["condition"] = labels, conditions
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
