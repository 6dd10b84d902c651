"""Sweep aggregation: one block per job (controller x thrower x backend) plus paired McNemar
tests between controllers that faced the same throw ledger.

:func:`aggregate_sweep` is standalone (``python -m harness.sweep DIR``) and also runs at the end
of every multirun through :class:`harness.sweep_callback.AggregateSweepCallback` (Hydra lives
there, so readers of sweeps never import it). A job that failed or never finished
still contributes the trials it recorded, and is listed.

A job that stopped early (``stop.*``) is finished, and listed with its reason. A job refused
before its first trial (a bad config, its run directory locked by another process or holding
another configuration) writes no records; it leaves a note in ``<sweep>/_refused/``
(:func:`write_refusal`, cleared when a multirun starts) and is listed as failed: in
``_sweep_status.json``, as a ``failed`` cell of ``_matrix.csv`` and in ``_summary.md``.

Each job is read from its own run directory only (:func:`harness.records.load_trials`), with
its overrides from its ``_job.json``: a trial is never counted under a configuration it was not
run with. Jobs whose tables lag their journal are rebuilt from it and said so in ``problems``.

The run layout (:func:`overrides_path`): ``<controller>/<thrower>/<backend>/seed<N>/`` then one
``key=value`` segment per override (Hive style, so ``pyarrow.dataset(sweep_dir,
partitioning="hive")`` gives them as columns), then the leaf ``run``: no run directory lies
inside another.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote, unquote

import pandas as pd

from harness.records import (
    FINISHED,
    TrialTable,
    atomic_write_text,
    find_runs,
    load_trials,
    read_identity,
    read_status,
)
from harness.stats import format_markdown, mcnemar_table, summary_table, sweep_table

RUN_LEAF = "run"  # the last segment of every run directory
SUMMARY_FILES = ("_summary.csv", "_summary.md", "_paired.csv", "_matrix.csv")  # in a sweep directory
SWEEP_STATUS = "_sweep_status.json"  # in a sweep directory: its status and every job's
REFUSED_DIR = "_refused"  # in a sweep directory: one note per job refused in the last multirun
_MAX_SEGMENT = 200  # bytes; a longer override segment is replaced by its key and a hash


@dataclass(frozen=True)
class SweepResult:
    trials: pd.DataFrame  # every recorded trial of every job, with a ``job`` column
    table: pd.DataFrame  # sweep_table: one block per job
    paired: pd.DataFrame  # mcnemar_table
    incomplete: list[tuple[str, str]]  # (job dir, status) of jobs that did not complete
    matrix: pd.DataFrame = field(default_factory=pd.DataFrame)  # matrix_table
    problems: list[str] = field(default_factory=list)  # refused jobs, damaged files, rebuilt tables
    overrides: dict[str, dict[str, str]] = field(default_factory=dict)  # job -> its overrides
    jobs: pd.DataFrame = field(default_factory=pd.DataFrame)  # one row per job: job, controller, status, ...
    stopped: list[tuple[str, str]] = field(default_factory=list)  # (job dir, why) of jobs that stopped early

    @property
    def status(self) -> str:
        """The sweep's status: failed if any job failed (or is unreadable), else interrupted,
        running, stopped_early if any job stopped early, else complete."""
        states = set(self.jobs["status"]) if len(self.jobs) else set()
        if states - {*FINISHED, "interrupted", "running"}:
            return "failed"
        return next((s for s in ("interrupted", "running", "stopped_early") if s in states), "complete")


@dataclass(frozen=True)
class JobRecords:
    """One job as read from its run directory alone."""

    path: Path
    status: dict  # harness.records.read_status
    overrides: dict[str, str]  # from _job.json, else from the path
    table: TrialTable | None  # None: no records (or refused: see problems)
    problems: tuple[str, ...]


def find_jobs(sweep_dir: Path) -> list[Path]:
    """Run directories at or below ``sweep_dir`` (:func:`harness.records.find_runs`)."""
    return find_runs(sweep_dir)


def read_job(job: Path, name: str | None = None) -> JobRecords:
    """Read one job; problems (refused or damaged records, a table rebuilt from the journal)
    are lines naming the job, never exceptions."""
    job = Path(job)
    name = name or str(job)
    status = read_status(job)
    problems: list[str] = []
    try:
        identity = read_identity(job)
    except ValueError as exc:  # a damaged _job.json: the path still names the overrides
        identity = None
        problems.append(f"{name}: {exc}")
    if identity and isinstance(identity.get("overrides"), dict):
        overrides = {str(k): str(v) for k, v in identity["overrides"].items()}
    else:  # older layout: the overrides are in the path
        overrides = parse_overrides(job)
    table = None
    try:
        table = load_trials(job)
    except FileNotFoundError:
        pass
    except ValueError as exc:  # records of another schema version
        problems.append(f"refused {name}: {exc}")
    except Exception as exc:  # noqa: BLE001 - one unreadable job must not hide the others
        problems.append(f"could not read {name}: {type(exc).__name__}: {exc}")
    if table is not None:
        problems += [f"{name}: {p}" for p in table.problems]
        if table.from_journal and status.get("status") not in ("running",):
            problems.append(
                f"{name}: {table.from_journal} trial(s) were not in its Parquet tables (missing or stale) "
                "and were read from its journal; re-run the same command to rewrite the tables"
            )
    return JobRecords(job, status, overrides, table, tuple(problems))


def write_refusal(sweep_dir: Path, job: str, error: str, *, controller: str, overrides: dict[str, str]) -> None:
    """Note that the job ``job`` (its run directory relative to ``sweep_dir``) was refused
    before its first trial, with the ``error`` it printed (``harness.run`` writes these)."""
    name = hashlib.sha256(job.encode()).hexdigest()[:16] + ".json"
    atomic_write_text(Path(sweep_dir) / REFUSED_DIR / name, json.dumps(
        {"job": job, "status": "failed", "error": error, "controller": controller, "overrides": overrides}, indent=1))


def clear_refusals(sweep_dir: Path) -> None:
    """Forget the refusals of an earlier multirun into ``sweep_dir`` (a new one starts)."""
    for note in (Path(sweep_dir) / REFUSED_DIR).glob("*.json"):
        note.unlink(missing_ok=True)


def read_refusals(sweep_dir: Path) -> list[dict]:
    """The refusal notes of ``sweep_dir`` (:func:`write_refusal`), sorted by job; unreadable ones skipped."""
    notes = []
    for path in sorted((Path(sweep_dir) / REFUSED_DIR).glob("*.json")):
        try:
            note = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(note, dict) and isinstance(note.get("job"), str):
            notes.append(note)
    return sorted(notes, key=lambda n: n["job"])


def collect(sweep_dir: Path) -> SweepResult:
    sweep_dir = Path(sweep_dir)
    frames, problems, overrides, stopped = [], [], {}, []
    jobs: dict[str, dict] = {}
    for job in find_jobs(sweep_dir):
        rel = job.relative_to(sweep_dir).as_posix()
        rec = read_job(job, rel)
        problems += rec.problems
        overrides[rel] = rec.overrides
        status = str(rec.status.get("status", "unknown"))
        n = len(rec.table.frame) if rec.table is not None else 0
        controller = str(rec.table.frame["controller"].iloc[0]) if n else Path(rel).parts[0]
        jobs[rel] = {"job": rel, "controller": controller, "status": status, "finished_trials": n,
                     "error": str(rec.status.get("error", "") or "")}
        if status == "stopped_early":
            why = rec.status.get("stopped_early", {})
            stopped.append((rel, str(why.get("message", "")) if isinstance(why, dict) else ""))
        if n:
            df = rec.table.frame.copy()
            df.insert(0, "job", rel)
            frames.append(df)
    for note in read_refusals(sweep_dir):  # refused before a trial: its run directory is not its own
        rel = note["job"]
        entry = jobs.setdefault(rel, {"job": rel, "controller": str(note.get("controller") or Path(rel).parts[0]),
                                      "finished_trials": 0})
        entry.update(status="failed", error=str(note.get("error", "")))
        overrides.setdefault(rel, {str(k): str(v) for k, v in (note.get("overrides") or {}).items()})
        problems.append(f"{rel}: {entry['error']}")
    if not frames and not jobs:
        raise FileNotFoundError(f"no trial records found under {sweep_dir}")
    job_table = pd.DataFrame(list(jobs.values()), columns=["job", "controller", "status", "finished_trials", "error"])
    job_table = job_table.sort_values("job", ignore_index=True)
    incomplete = [(j, s) for j, s in zip(job_table["job"], job_table["status"]) if s not in FINISHED]
    failed = [(j, c) for j, c, s in zip(job_table["job"], job_table["controller"], job_table["status"])
              if s not in (*FINISHED, "running", "interrupted")]
    by = ["controller", "thrower", "backend", "job"]
    if frames:
        trials = pd.concat(frames, ignore_index=True)
        table = sweep_table(trials, by=by)
        paired = _paired(trials, overrides)
    else:
        trials = table = paired = pd.DataFrame()
    matrix = matrix_table(trials, overrides, failed=failed)
    return SweepResult(trials, table, paired, incomplete, matrix, problems, overrides, job_table, stopped)


def overrides_path(task_overrides, exclude_keys) -> str:
    """The run directory's tail for a job's task overrides (the ``overrides_path`` resolver of
    ``conf/config.yaml``): one ``key=value`` segment per override whose key is not in
    ``exclude_keys``, sorted by key, the value URI-encoded (``/`` and ``,`` are safe; a segment
    over 200 bytes keeps its key and gets ``sha-<hash>``), then the leaf ``run``. E.g.
    ``["thrower.yaw_deg=-9.5", "trials=5"]`` -> ``thrower.yaw_deg=-9.5/run``."""
    exclude = {str(k).lstrip("+~") for k in exclude_keys}
    items = {}
    for ov in task_overrides:
        ov = str(ov)
        if "=" not in ov:
            continue
        key, value = ov.split("=", 1)
        key = key.lstrip("+~")
        if key in exclude:
            continue
        items[key] = value
    segments = []
    for key in sorted(items):
        seg = f"{quote(key, safe='.')}={quote(items[key], safe='')}"
        if len(seg.encode()) > _MAX_SEGMENT:
            seg = f"{quote(key, safe='.')}=sha-{hashlib.sha256(items[key].encode()).hexdigest()[:16]}"
        segments.append(seg)
    return "/".join([*segments, RUN_LEAF])


def overrides_of(task_overrides, exclude_keys) -> dict[str, str]:
    """The overrides :func:`overrides_path` puts in the path, as a dict (written to ``_job.json``)."""
    exclude = {str(k).lstrip("+~") for k in exclude_keys}
    out = {}
    for ov in map(str, task_overrides):
        if "=" in ov:
            key, value = ov.split("=", 1)
            if key.lstrip("+~") not in exclude:
                out[key.lstrip("+~")] = value
    return dict(sorted(out.items()))


_OVERRIDE_ITEM = re.compile(r"^[+~]{0,2}[A-Za-z_][\w.\-/]*=.*$")


def parse_overrides(job_path: Path | str) -> dict[str, str]:
    """The ``key=value`` items in the path's components: one per segment (:func:`overrides_path`,
    URI-decoded) or Hydra ``override_dirname`` items joined by commas (the older layout), e.g.
    ``.../seed0/thrower.yaw_deg=-9.5/run`` -> ``{"thrower.yaw_deg": "-9.5"}``."""
    out: dict[str, str] = {}
    for part in Path(job_path).parts:
        if "=" not in part:
            continue
        items = part.split(",")
        if not all(_OVERRIDE_ITEM.match(unquote(it.split("=", 1)[0]) + "=") for it in items):
            continue
        for it in items:
            key, value = it.split("=", 1)
            out[unquote(key).lstrip("+~")] = unquote(value)
    return out


def controller_label(controller: str, overrides: dict[str, str]) -> str:
    """The controller as compared: its name plus its ``controller.*`` overrides, so e.g.
    ``sqp [controller.n_stages=3]`` is paired against ``sqp`` rather than pooled with it."""
    own = sorted((k, v) for k, v in overrides.items() if k.startswith("controller."))
    return controller + (f" [{','.join(f'{k}={v}' for k, v in own)}]" if own else "")


def _condition(job: str, overrides: dict[str, str]) -> str:
    """thrower/backend (from the job path) plus the job's non-controller overrides."""
    other = sorted((k, v) for k, v in overrides.items() if not k.startswith("controller."))
    return "/".join(Path(job).parts[1:3]) + "".join(f" {k}={v}" for k, v in other)


def _labelled(trials: pd.DataFrame, overrides: dict[str, dict[str, str]]) -> pd.DataFrame:
    df = trials.copy()
    ovs = [overrides[job] if job in overrides else parse_overrides(job) for job in df["job"]]
    df["controller"] = [controller_label(str(c), ov) for c, ov in zip(df["controller"], ovs)]
    df["condition"] = [_condition(job, ov) for job, ov in zip(df["job"], ovs)]
    return df


def matrix_table(trials: pd.DataFrame, overrides: dict[str, dict[str, str]] | None = None,
                 failed: list[tuple[str, str]] = ()) -> pd.DataFrame:
    """Controller (rows) x condition (columns): ``rate% (ci_low–ci_high) n=N`` per cell, the
    Clopper–Pearson 95% interval over reachable throws; empty where a pair never ran.
    ``failed``: (job, controller) of jobs that failed, shown as ``failed`` in their cell (after
    the rate if other jobs of the cell recorded trials)."""
    overrides = overrides or {}
    cells: dict[str, dict[str, str]] = {}
    if len(trials):
        df = _labelled(trials, overrides)
        for (ctrl, cond), g in df.groupby(["controller", "condition"], sort=True):
            row = summary_table(g).set_index("split").loc["all"]
            n = int(row["n"])
            cells.setdefault(ctrl, {})[cond] = (
                f"{100 * row['rate']:.1f}% ({100 * row['ci_low']:.1f}–{100 * row['ci_high']:.1f}) n={n}" if n else "n=0")
    for job, controller in failed:
        ov = overrides.get(job, parse_overrides(job))
        row = cells.setdefault(controller_label(controller, ov), {})
        cond = _condition(job, ov)
        row[cond] = f"{row[cond]}, failed" if row.get(cond) else "failed"
    conditions = sorted({c for row in cells.values() for c in row})
    out = pd.DataFrame([{"controller": c, **{k: cells[c].get(k, "") for k in conditions}} for c in sorted(cells)])
    return out


def _paired(trials: pd.DataFrame, overrides: dict[str, dict[str, str]] | None = None) -> pd.DataFrame:
    """McNemar between controllers (labels: :func:`controller_label`) on the same condition:
    the thrower option and backend from the job path plus the job's non-controller overrides
    (so e.g. yaw sweeps pair per angle); seeds are pooled, trials pair on (seed, trial). The
    report (``reports/load.py``) labels jobs with the same two functions."""
    return mcnemar_table(_labelled(trials, overrides or {}), by=("thrower", "backend", "condition"))


def aggregate_sweep(sweep_dir: Path) -> SweepResult:
    """Write ``_summary.csv``/``_summary.md``, ``_paired.csv``, ``_matrix.csv`` and
    ``_sweep_status.json`` into ``sweep_dir`` (``_``: pyarrow and DuckDB read the directory's
    tables only)."""
    sweep_dir = Path(sweep_dir)
    res = collect(sweep_dir)
    csv, md, paired, matrix = (sweep_dir / name for name in SUMMARY_FILES)
    atomic_write_text(csv, res.table.to_csv(index=False))
    atomic_write_text(paired, res.paired.to_csv(index=False))
    atomic_write_text(matrix, res.matrix.to_csv(index=False))
    atomic_write_text(sweep_dir / SWEEP_STATUS, json.dumps(
        {"status": res.status, "jobs": res.jobs.to_dict("records")}, indent=1))
    parts = ["# Sweep summary", "", "## Catch rate (95% CI), controller x condition", "",
             format_markdown(res.matrix), ""]
    if len(res.table):
        parts += ["## Per job", "", format_markdown(res.table), ""]
    if len(res.paired):
        parts += ["## Paired comparisons (exact McNemar, same throws)", "", format_markdown(res.paired), ""]
    if res.stopped:
        parts += ["## Jobs stopped early (stop.*)", ""]
        parts += [f"- `{job}`: {why}" for job, why in res.stopped]
        parts.append("")
    if res.incomplete:
        parts += ["## Jobs that did not complete", ""]
        parts += [f"- `{job}`: {status}" for job, status in res.incomplete]
        parts.append("")
    if res.problems:
        parts += ["## Problems", "", *(f"- {p}" for p in res.problems), ""]
    atomic_write_text(md, "\n".join(parts))
    return res


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m harness.sweep SWEEP_DIR", file=sys.stderr)
        return 2
    res = aggregate_sweep(Path(argv[0]))
    for p in res.problems:
        print(f"warning: {p}", file=sys.stderr)
    if len(res.table):
        print(format_markdown(res.table))
        print()
    print(format_markdown(res.matrix))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
