"""Read what the report is made of: trial records of runs and sweeps, and training logs.

Nothing is re-run. A directory given on the command line may be

* a single run directory (its records: ``trials.parquet``, Parquet parts, ``_journal/``),
* a sweep directory (run directories ``controller/thrower/backend/seedN/<key=value/...>/run/``
  below it), read job by job with :func:`harness.sweep.read_job`: each job's own records only
  (never a directory below it), its overrides from its ``_job.json``, a table missing or behind
  its journal rebuilt from the journal and said so, and one job with refused records never
  hiding the others,
* a directory holding training logs (``train_log.csv`` / ``train_log.jsonl``,
  :mod:`harness.training_log`),

or any mix; several directories are merged.

Labels (the columns the report groups by, added to the records)
    ``controller``  the record's controller name, plus the job's ``controller.*`` overrides in
                    brackets (``sqp [controller.horizon=5]``) so that two configurations of one
                    controller are two rows, never pooled. The record's own name is kept in
                    ``controller_name``.
    ``yaw_cmd_deg`` the *commanded* yaw: the job path's override ``thrower.yaw_deg=...``; for
                    the ``yaw`` thrower without that override, the median realised ``yaw_deg``
                    of the job's records rounded to 0.1° (the realised yaw carries the
                    thrower's direction noise; the throw ledger is shared by all controllers,
                    so they get the same label); NaN otherwise.
    ``condition``   the thrower, then the commanded yaw (``yaw -9.5°``), then the job's other
                    overrides in brackets (``mechanical [ball=tennis]``).
    ``job``         the job's path relative to the given directory (the directory's own name
                    for a single run), prefixed by the directory's name when several are merged;
                    ``_job_dir`` is the job's absolute path (trajectories are at
                    ``_job_dir/_trajectories/NNNNN.npz``, older runs ``trajectories/``).

Duplicates: when merged directories hold the same trial (backend, controller, condition, seed,
trial) twice, the first directory's row is kept and the drop is listed as a problem.

Problems never crash the report: records of another schema version are refused
(``harness.records.read_trials`` raises ValueError), unreadable logs are skipped, and jobs that
did not complete are listed; each problem is a line in :attr:`ReportData.problems`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from harness.records import FINISHED, JOB_STATUS, TRIALS_FILE
from harness.records import trace_path as _trace_path
from harness.stats import reachable_mask  # noqa: F401  (re-exported for the report modules)
from harness.sweep import controller_label, find_jobs, parse_overrides, read_job
from harness.training_log import (
    TrainingLog,
    TrainingLogError,
    find_training_logs,
    read_training_log,
)

# Conditions in the order of the paper's figures; the rest sort after these, by name.
THROWER_ORDER = ("slow", "mechanical", "fast", "hand_lob", "yaw")
class NothingToReport(RuntimeError):
    """No usable trial records or training logs in the given directories (exit code 2)."""


@dataclass(frozen=True)
class Incomplete:
    """A job that did not complete (its finished trials, if any, are still reported)."""

    job: str
    status: str
    finished_trials: int | None
    error: str


@dataclass
class ReportData:
    trials: pd.DataFrame  # every usable trial, with the label columns above
    logs: list[TrainingLog] = field(default_factory=list)
    incomplete: list[Incomplete] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)  # refused records, broken logs, duplicates
    sources: list[str] = field(default_factory=list)
    common_overrides: list[str] = field(default_factory=list)  # shared by every job: not in condition labels
    controller_overrides: list[str] = field(default_factory=list)  # "name: overrides" left out of controller labels

    @property
    def has_trials(self) -> bool:
        return len(self.trials) > 0


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def label_job(df: pd.DataFrame, job_path: Path, overrides: dict[str, str] | None = None) -> pd.DataFrame:
    """Add controller/condition/yaw labels (module docstring) to one job's records;
    ``overrides``: the job's own (``_job.json``), else parsed from ``job_path``."""
    df = df.copy()
    overrides = parse_overrides(job_path) if overrides is None else overrides
    other_ov = {k: v for k, v in overrides.items() if not k.startswith("controller.") and k != "thrower.yaw_deg"}
    df.insert(0, "controller_name", df["controller"].astype(str))
    df["controller"] = [controller_label(c, overrides) for c in df["controller_name"]]
    yaw = _float(overrides["thrower.yaw_deg"]) + 0.0 if "thrower.yaw_deg" in overrides else math.nan
    df["yaw_source"] = "override" if math.isfinite(yaw) else ""
    if not math.isfinite(yaw) and "yaw_cmd_deg" in df and len(df):
        recorded = pd.to_numeric(df["yaw_cmd_deg"], errors="coerce").dropna().unique()
        if len(recorded) == 1:
            yaw = float(recorded[0]) + 0.0
            df["yaw_source"] = "record"
    if not math.isfinite(yaw) and len(df) and (df["thrower"].astype(str) == "yaw").all():
        realised = pd.to_numeric(df["yaw_deg"], errors="coerce").dropna()
        if len(realised):
            yaw = round(float(realised.median()), 1) + 0.0  # + 0.0: no "-0.0"
            df["yaw_source"] = "median realised"
    df["yaw_cmd_deg"] = yaw
    cond = df["thrower"].astype(str)
    if math.isfinite(yaw):
        cond = cond + f" {yaw:+.1f}°"
    df["_controller_overrides"] = ",".join(
        f"{k}={v}" for k, v in sorted(overrides.items()) if k.startswith("controller."))
    df["_condition_base"] = cond
    df["_condition_overrides"] = ",".join(f"{k}={v}" for k, v in sorted(other_ov.items()))
    df["condition"] = _with_overrides(cond, df["_condition_overrides"].iloc[0] if len(df) else "")
    return df


def _with_overrides(base, overrides: str):
    return base + f" [{overrides}]" if overrides else base


def drop_shared_controller_overrides(trials: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """A controller that ran with one set of ``controller.*`` overrides in every job of the
    report is labelled by its name alone (``sqp``, not ``sqp [controller.latency_mode=paper]``);
    several variants of one controller keep their bracketed labels. Returns the dropped ones."""
    if "_controller_overrides" not in trials or not len(trials):
        return trials, []
    trials = trials.copy()
    notes = []
    for name, rows in trials.groupby("controller_name", sort=True):
        variants = rows["_controller_overrides"].unique()
        if len(variants) == 1 and variants[0]:
            trials.loc[rows.index, "controller"] = name
            notes.append(f"{name}: {variants[0]}")
    return trials, notes


def drop_common_overrides(trials: pd.DataFrame) -> tuple[pd.DataFrame, list[str]]:
    """Condition labels without the overrides every job shares (``loop.latency_mode=modelled``
    on a whole study says nothing about one condition); returns them for the provenance line."""
    if "_condition_overrides" not in trials or not len(trials):
        return trials, []
    sets = [set(filter(None, o.split(","))) for o in trials["_condition_overrides"].unique()]
    common = sorted(set.intersection(*sets)) if sets else []
    if not common:
        return trials, []
    trials = trials.copy()
    kept = [",".join(x for x in o.split(",") if x and x not in common) for o in trials["_condition_overrides"]]
    trials["_condition_overrides"] = kept
    trials["condition"] = [_with_overrides(b, o) for b, o in zip(trials["_condition_base"], kept)]
    return trials, common


def condition_sort_key(condition: str, thrower: str, yaw: float) -> tuple:
    rank = THROWER_ORDER.index(thrower) if thrower in THROWER_ORDER else len(THROWER_ORDER)
    return (rank, thrower, -math.inf if not math.isfinite(yaw) else yaw, condition)


def ordered_conditions(trials: pd.DataFrame) -> list[str]:
    """Conditions in figure order: slow, mechanical, fast, hand_lob, yaw by angle, the rest."""
    if not len(trials):
        return []
    first = trials.drop_duplicates("condition")
    keys = {
        r.condition: condition_sort_key(r.condition, str(r.thrower), float(r.yaw_cmd_deg))
        for r in first.itertuples()
    }
    return sorted(keys, key=keys.get)


def _join(label: str, rel: str) -> str:
    rel = "" if rel == "." else rel
    return f"{label}/{rel}" if label and rel else (label or rel)


def _load_records(root: Path, label: str, data: ReportData, frames: list[pd.DataFrame]) -> int:
    """Read every job under ``root``; returns the number of jobs found."""
    jobs = find_jobs(root)
    for job in jobs:
        rel = job.relative_to(root).as_posix()
        name = _join(label, rel) or root.resolve().name
        rec = read_job(job, name)
        data.problems += rec.problems
        status = str(rec.status.get("status", "unknown"))
        finished = rec.status.get("finished_trials")
        finished = int(finished) if finished is not None else None
        error = str(rec.status.get("error", "") or "")
        if status not in FINISHED:
            n = finished if finished is not None else (len(rec.table.frame) if rec.table is not None else 0)
            data.incomplete.append(Incomplete(name, status, n, error))
        if rec.table is None or not len(rec.table.frame):
            continue
        df = label_job(rec.table.frame, job, rec.overrides)
        df.insert(0, "job", name)
        df["_job_dir"] = str(job.resolve())
        frames.append(df)
    return len(jobs)


def load_dirs(dirs: list[Path], exclude: Path | None = None) -> ReportData:
    """Load and merge the given directories. Raises :class:`NothingToReport` when a directory
    does not exist or holds nothing a report is made of, or when nothing usable remains."""
    data = ReportData(trials=pd.DataFrame())
    frames: list[pd.DataFrame] = []
    dirs = [Path(d) for d in dirs]
    names = [d.resolve().name or str(d) for d in dirs]
    for d, name in zip(dirs, names, strict=True):
        # job labels: relative to the directory, prefixed by its name when several are merged
        if len(dirs) == 1:
            label = ""
        elif names.count(name) == 1:
            label = name
        else:
            label = str(d)
        data.sources.append(str(d))
        if not d.is_dir():
            raise NothingToReport(f"{d}: no such directory")
        n_jobs = _load_records(d, label, data, frames)
        logs = find_training_logs(d, exclude=exclude)
        for p in logs:
            run = _join(label, p.parent.relative_to(d).as_posix()) or d.resolve().name
            try:
                data.logs.append(read_training_log(p, run=run))
            except TrainingLogError as exc:
                data.problems.append(f"skipped training log: {exc}")
        if n_jobs == 0 and not logs:
            raise NothingToReport(
                f"{d}: nothing to report: no trial records ({TRIALS_FILE}), sweep jobs "
                f"({JOB_STATUS}) or training logs (train_log.csv / train_log.jsonl) under it"
            )
    if frames:
        trials = pd.concat(frames, ignore_index=True)
        key = ["backend", "controller", "condition", "seed", "trial"]
        dup = trials.duplicated(key, keep="first")
        if dup.any():
            jobs = sorted(set(trials.loc[dup, "job"]))
            data.problems.append(
                f"dropped {int(dup.sum())} duplicate trial(s) (same backend, controller, condition, "
                f"seed and trial as an earlier directory) from: {', '.join(jobs)}"
            )
            trials = trials.loc[~dup].reset_index(drop=True)
        trials, data.common_overrides = drop_common_overrides(trials)
        data.trials, data.controller_overrides = drop_shared_controller_overrides(trials)
    if not data.has_trials and not data.logs:
        lines = [*data.problems, *(f"{i.job}: {i.status}" for i in data.incomplete)]
        detail = ("; ".join(lines)) if lines else "no records"
        raise NothingToReport(f"no usable trial records or training logs ({detail})")
    return data


def trace_path(row) -> Path:
    """Where a trial's saved EpisodeTrace lives (it may not exist)."""
    return _trace_path(Path(row["_job_dir"]), int(row["trial"]))


def has_trace(row) -> bool:
    return trace_path(row).is_file()


def controllers_in_order(trials: pd.DataFrame) -> list[str]:
    return sorted(set(trials["controller"])) if len(trials) else []


