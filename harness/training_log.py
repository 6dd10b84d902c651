"""The BGS training-log format, and its reader (what the training code writes, the report reads).

A training run writes one log file, ``train_log.csv`` or ``train_log.jsonl``, anywhere under the
directories given to ``python -m reports`` (usually its run directory). One row per BGS
iteration, in the order the iterations ran.

Required columns (exact names; extra columns are allowed and ignored by the report):

==================  ======  ==============================================================
column              type    meaning
==================  ======  ==============================================================
``iteration``       int     BGS iteration (gradient step) index, >= 0, strictly increasing
                            within a phase
``episodes``        int     cumulative rollouts (throws) consumed so far, training and eval
                            together, >= 0, non-decreasing within a phase
``wall_s``          float   cumulative wall-clock seconds since the run started, >= 0
``mean_reward``     float   mean episode reward of the iteration's training rollouts
                            (controllers/bgs/rewards.py ``episode_reward``); may be empty/NaN
                            on an eval-only row
``eval_catch_rate`` float   catch rate of the current policy on the evaluation throws, in
                            [0, 1]; empty/NaN on iterations without evaluation
==================  ======  ==============================================================

Optional columns:

==================  ======  ==============================================================
``phase``           str     ``"sim"`` (training in simulation, the default when absent or
                            empty) or ``"finetune"`` (fine-tuning on the real robot, the
                            paper's Figure 2 right); iteration numbering may restart or
                            continue in the finetune phase
``eval_n``          int     number of evaluation throws behind ``eval_catch_rate``; when
                            given the report draws Clopper–Pearson 95% error bars
``backend``         str     backend the phase ran on (the records' ``backend`` name); default
                            ``"sim"`` for phase sim, ``"hardware"`` for phase finetune. The
                            report's SQP reference line uses SQP records of this backend.
``thrower``         str     thrower of the training/eval throws; default ``"mechanical"``
==================  ======  ==============================================================

Encodings
    CSV: a header line with the column names, comma separated, ``.`` decimal point; a missing
    value is an empty cell (``nan`` is accepted too). JSONL: one JSON object per line with the
    column names as keys; a missing value is ``null``, ``NaN`` or an absent key (for the
    optional columns and ``eval_catch_rate`` / ``mean_reward``). Blank lines are ignored.

Append one row per iteration and flush (a crashed run then still has a readable log);
:class:`TrainLogWriter` does that for JSONL or CSV. Every problem the reader finds raises
:class:`TrainingLogError` naming the file, the line and the column.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = [
    "LOG_NAMES",
    "REQUIRED_COLUMNS",
    "OPTIONAL_COLUMNS",
    "PHASES",
    "TrainingLog",
    "TrainingLogError",
    "TrainLogWriter",
    "find_training_logs",
    "read_training_log",
]

LOG_NAMES = ("train_log.csv", "train_log.jsonl")
REQUIRED_COLUMNS = ("iteration", "episodes", "wall_s", "mean_reward", "eval_catch_rate")
OPTIONAL_COLUMNS = ("phase", "eval_n", "backend", "thrower")
PHASES = ("sim", "finetune")
DEFAULT_BACKEND = {"sim": "sim", "finetune": "hardware"}
DEFAULT_THROWER = "mechanical"
_NULLABLE = {"mean_reward", "eval_catch_rate", "eval_n"}  # may be missing on a row


class TrainingLogError(ValueError):
    """A training log that does not follow the format of this module."""


@dataclass(frozen=True)
class TrainingLog:
    """One parsed log. ``frame`` columns: the required ones, then phase, eval_n, backend,
    thrower (defaults filled in), in file order."""

    path: Path
    run: str  # a label for the run (the log's directory, relative to the scanned dir)
    frame: pd.DataFrame

    @property
    def phases(self) -> list[str]:
        present = set(self.frame["phase"])
        return [p for p in PHASES if p in present]


def find_training_logs(root: Path, exclude: Path | None = None) -> list[Path]:
    """Every ``train_log.csv`` / ``train_log.jsonl`` under ``root`` (sorted), skipping ``exclude``."""
    root = Path(root)
    found = []
    for name in LOG_NAMES:
        for p in root.rglob(name):
            if exclude is not None and _is_within(p, exclude):
                continue
            found.append(p)
    return sorted(found)


def _is_within(p: Path, parent: Path) -> bool:
    try:
        p.resolve().relative_to(Path(parent).resolve())
        return True
    except ValueError:
        return False


def _read_rows(path: Path) -> list[tuple[int, dict]]:
    """(line number, raw row) pairs from a CSV or JSONL log."""
    text = path.read_text()
    rows: list[tuple[int, dict]] = []
    if path.suffix == ".jsonl":
        for lineno, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                raise TrainingLogError(f"{path}:{lineno}: not a JSON object ({exc.msg})") from None
            if not isinstance(obj, dict):
                raise TrainingLogError(f"{path}:{lineno}: expected a JSON object, got {type(obj).__name__}")
            rows.append((lineno, obj))
        header = sorted({k for _, r in rows for k in r})
    elif path.suffix == ".csv":
        reader = csv.DictReader(io.StringIO(text))
        header = list(reader.fieldnames or [])
        for row in reader:
            if all((v is None or not str(v).strip()) for v in row.values()):
                continue
            if None in row:
                raise TrainingLogError(
                    f"{path}:{reader.line_num}: more cells than the header has columns"
                )
            rows.append((reader.line_num, row))
    else:
        raise TrainingLogError(f"{path}: a training log must be .csv or .jsonl, got {path.suffix!r}")
    if not rows:
        raise TrainingLogError(f"{path}: no rows (a training log needs one row per iteration)")
    # JSONL: a nullable column may be absent on some rows, but must appear in the file
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise TrainingLogError(
            f"{path}: missing column(s) {missing}; a training log needs "
            f"{list(REQUIRED_COLUMNS)} (optional {list(OPTIONAL_COLUMNS)}), see reports/training_log.py"
        )
    return rows


def _number(path: Path, lineno: int, column: str, value, integer: bool, nullable: bool) -> float:
    where = f"{path}:{lineno}: column {column!r}"
    if value is None or (isinstance(value, str) and value.strip().lower() in ("", "nan", "null", "none")):
        if nullable:
            return math.nan
        raise TrainingLogError(f"{where} is empty; it must be a number on every row")
    if isinstance(value, bool):
        raise TrainingLogError(f"{where}: expected a number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TrainingLogError(f"{where}: expected a number, got {value!r}") from None
    if math.isnan(x):
        if nullable:
            return math.nan
        raise TrainingLogError(f"{where} is NaN; it must be a number on every row")
    if math.isinf(x):
        raise TrainingLogError(f"{where}: expected a finite number, got {value!r}")
    if integer and not x.is_integer():
        raise TrainingLogError(f"{where}: expected an integer, got {value!r}")
    return x


def _text(row: Mapping, column: str) -> str:
    v = row.get(column)
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    return str(v).strip()


def read_training_log(path: Path, run: str | None = None) -> TrainingLog:
    """Parse and validate one log (see the module docstring); raises :class:`TrainingLogError`."""
    path = Path(path)
    if not path.is_file():
        raise TrainingLogError(f"{path}: no such training log")
    rows = _read_rows(path)
    out: dict[str, list] = {c: [] for c in (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS)}
    for lineno, row in rows:
        for c in REQUIRED_COLUMNS:
            integer = c in ("iteration", "episodes")
            out[c].append(_number(path, lineno, c, row.get(c), integer, nullable=c in _NULLABLE))
        phase = _text(row, "phase") or "sim"
        if phase not in PHASES:
            raise TrainingLogError(
                f"{path}:{lineno}: column 'phase' must be one of {list(PHASES)} (or empty = sim), got {phase!r}"
            )
        out["phase"].append(phase)
        out["eval_n"].append(_number(path, lineno, "eval_n", row.get("eval_n"), True, nullable=True))
        out["backend"].append(_text(row, "backend") or DEFAULT_BACKEND[phase])
        out["thrower"].append(_text(row, "thrower") or DEFAULT_THROWER)
        it, ep, wall, rate = (out[c][-1] for c in ("iteration", "episodes", "wall_s", "eval_catch_rate"))
        if it < 0 or ep < 0 or wall < 0:
            raise TrainingLogError(f"{path}:{lineno}: iteration, episodes and wall_s must be >= 0")
        if not math.isnan(rate) and not 0.0 <= rate <= 1.0:
            raise TrainingLogError(
                f"{path}:{lineno}: column 'eval_catch_rate' must be a fraction in [0, 1], got {rate!r}"
            )
        n = out["eval_n"][-1]
        if not math.isnan(n) and n < 0:
            raise TrainingLogError(f"{path}:{lineno}: column 'eval_n' must be >= 0, got {n!r}")
    df = pd.DataFrame(out)
    df["iteration"] = df["iteration"].astype("int64")
    df["episodes"] = df["episodes"].astype("int64")
    df["eval_n"] = df["eval_n"].astype("Float64").round().astype("Int64")
    df["_line"] = [lineno for lineno, _ in rows]
    for phase, group in df.groupby("phase", sort=False):
        it = group["iteration"].to_numpy()
        bad = np.flatnonzero(np.diff(it) <= 0)
        if bad.size:
            line = int(group["_line"].iloc[bad[0] + 1])
            raise TrainingLogError(
                f"{path}:{line}: iteration {int(it[bad[0] + 1])} does not follow {int(it[bad[0]])}; "
                f"iterations must increase strictly within phase {phase!r}"
            )
        ep = group["episodes"].to_numpy()
        bad = np.flatnonzero(np.diff(ep) < 0)
        if bad.size:
            line = int(group["_line"].iloc[bad[0] + 1])
            raise TrainingLogError(f"{path}:{line}: episodes decrease within phase {phase!r}")
    df = df.drop(columns="_line")
    return TrainingLog(path=path, run=run if run is not None else path.parent.name, frame=df)


class TrainLogWriter:
    """Append-and-flush writer of the format above (``.jsonl`` or ``.csv`` by the path's suffix).

    ``TrainLogWriter(run_dir / "train_log.jsonl").write(iteration=3, episodes=400, wall_s=12.5,
    mean_reward=-0.7, eval_catch_rate=None, phase="sim")``. Unknown keyword columns are written
    too (JSONL: always; CSV: only those named in ``extra_columns`` at construction).
    """

    def __init__(self, path: Path, extra_columns: tuple[str, ...] = ()):
        self.path = Path(path)
        if self.path.suffix not in (".jsonl", ".csv"):
            raise TrainingLogError(f"{self.path}: a training log must be .csv or .jsonl")
        self.columns = (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS, *extra_columns)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.path.suffix == ".csv" and (not self.path.exists() or self.path.stat().st_size == 0):
            with open(self.path, "w", newline="") as f:
                csv.writer(f).writerow(self.columns)

    def write(self, **row) -> None:
        missing = [c for c in ("iteration", "episodes", "wall_s") if row.get(c) is None]
        if missing:
            raise TrainingLogError(f"training log row lacks {missing}")

        def clean(v):
            if v is None:
                return None
            if isinstance(v, (np.integer,)):
                return int(v)
            if isinstance(v, (float, np.floating)):
                return None if math.isnan(float(v)) else float(v)
            return v

        row = {k: clean(v) for k, v in row.items()}
        with open(self.path, "a", newline="") as f:
            if self.path.suffix == ".jsonl":
                f.write(json.dumps(row) + "\n")
            else:
                unknown = sorted(set(row) - set(self.columns))
                if unknown:
                    raise TrainingLogError(f"{self.path}: columns {unknown} not in the CSV header")
                csv.writer(f).writerow(["" if row.get(c) is None else row[c] for c in self.columns])
            f.flush()
