"""Trial records: the schema (one source of truth), atomic writing, and resume by trial key.

Layout of a run directory::

    trials.parquet        one row per finished trial (rebuilt atomically after every trial)
    trials.d/00012.json   the durable journal: one file per finished trial, written atomically
    summary.csv/.md       catch-rate table (harness.stats)
    trajectories/00012.npz  per-trial EpisodeTrace arrays when save_trajectories=true

A crash or Ctrl-C loses at most the trial in flight: a trial's journal file is written
(tmp file + ``os.replace``) before the next trial starts, and ``trials.parquet`` is rebuilt from
the journal. Re-running the same command reads the journal and skips finished trials.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import subprocess
import tempfile
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from harness.protocols import EpisodeTrace

SCHEMA_VERSION = 1
JOURNAL_DIR = "trials.d"
TRIALS_FILE = "trials.parquet"
TRAJECTORY_DIR = "trajectories"
JOB_STATUS = "job_status.json"  # {"status": running|complete|failed|interrupted, ...}


@dataclass(frozen=True)
class TrialRecord:
    """One trial's row. Field order is the column order of ``trials.parquet``."""

    # identity
    trial: int
    seed: int
    controller: str
    thrower: str
    backend: str
    # outcome
    outcome: str
    caught: bool
    throw_side: str
    catch_side: str
    closest_distance_m: float
    catch_time_s: float
    # the throw (from the ledger)
    reachable: bool
    release_x: float
    release_y: float
    release_z: float
    release_vx: float
    release_vy: float
    release_vz: float
    spin_x: float
    spin_y: float
    spin_z: float
    yaw_deg: float  # realised yaw of this throw
    yaw_cmd_deg: float  # commanded fixed yaw of the thrower (nan for a yaw range)
    speed_mps: float
    intercept_t0: float
    intercept_t1: float
    intercept_x: float
    intercept_y: float
    intercept_z: float
    # sim-only scores
    orientation_score: float
    stability_speed_mps: float
    position_violations: int
    velocity_violations: int
    acceleration_violations: int
    # controller statistics
    controller_mode: str
    n_solves: int
    solve_ms_median: float
    solve_ms_max: float
    act_ms_median: float
    act_ms_max: float
    deadline_misses: int
    n_ticks: int
    status_counts: str  # JSON object {status: count}
    error: str
    # provenance
    wall_s: float
    config_hash: str
    package_version: str
    git_commit: str
    schema_version: int = SCHEMA_VERSION
    extra: str = field(default="{}")  # JSON object for backend/controller specific values
    # the planner latency applied per solve (ControllerStats.latencies_s), ms; nan: no planner
    planner_latency_ms_median: float = float("nan")
    planner_latency_ms_max: float = float("nan")

    def to_row(self) -> dict:
        return dataclasses.asdict(self)


COLUMNS = [f.name for f in dataclasses.fields(TrialRecord)]


@contextlib.contextmanager
def atomic_path(path: Path, suffix: str = ".tmp"):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically
    (readers see the old file or the complete new one), on failure it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    raise TypeError(f"not JSON serialisable: {type(x)}")


def atomic_write_text(path: Path, text: str) -> None:
    _atomic_write_bytes(Path(path), text.encode())


def atomic_write_parquet(path: Path, df: pd.DataFrame) -> None:
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, index=False)


class RunRecords:
    """Journal of finished trials in one run directory (a small object for state)."""

    def __init__(self, run_dir: Path, config_hash: str):
        self.run_dir = Path(run_dir)
        self.config_hash = config_hash
        self.journal = self.run_dir / JOURNAL_DIR
        self.journal.mkdir(parents=True, exist_ok=True)
        self._rows: dict[int, dict] = {}
        for p in sorted(self.journal.glob("*.json")):
            row = json.loads(p.read_text())
            if row.get("config_hash") != config_hash:
                raise RuntimeError(
                    f"{self.run_dir} holds trials from a different configuration "
                    f"(config_hash {row.get('config_hash')} != {config_hash}); "
                    "use a new output directory (hydra.run.dir=...) to run this one"
                )
            self._rows[int(row["trial"])] = row
        if self._rows:
            # a kill between a journal write and the table rebuild left the table behind
            self.write_table()

    def done(self) -> set[int]:
        return set(self._rows)

    def add(self, record: TrialRecord, trace: EpisodeTrace | None = None) -> None:
        """Durably append one finished trial (journal first, then the Parquet table)."""
        if record.trial in self._rows:
            raise ValueError(f"trial {record.trial} already recorded in {self.run_dir}")
        if trace is not None:
            save_trace(self.run_dir / TRAJECTORY_DIR / f"{record.trial:05d}.npz", trace)
        row = record.to_row()
        atomic_write_text(self.journal / f"{record.trial:05d}.json", json.dumps(row, default=_json_default))
        self._rows[record.trial] = row
        self.write_table()

    def frame(self) -> pd.DataFrame:
        rows = [self._rows[k] for k in sorted(self._rows)]
        return pd.DataFrame(rows, columns=COLUMNS)

    def write_table(self) -> None:
        atomic_write_parquet(self.run_dir / TRIALS_FILE, self.frame())


def read_trials(run_dir: Path) -> pd.DataFrame:
    """Read a run's trials; refuses records from an unknown schema version with a clear message."""
    run_dir = Path(run_dir)
    path = run_dir / TRIALS_FILE
    if not path.exists():
        raise FileNotFoundError(f"no {TRIALS_FILE} in {run_dir}")
    df = pd.read_parquet(path)
    versions = set(df["schema_version"].unique()) if "schema_version" in df else {0}
    unknown = {int(v) for v in versions if int(v) > SCHEMA_VERSION or int(v) < 1}
    if unknown:
        raise ValueError(
            f"{path}: records have schema_version {sorted(unknown)}, this version reads "
            f"1..{SCHEMA_VERSION}; upgrade the package or re-run the trials"
        )
    return df


def save_trace(path: Path, trace: EpisodeTrace) -> None:
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, **dataclasses.asdict(trace))


def load_trace(path: Path) -> EpisodeTrace:
    with np.load(path) as z:
        return EpisodeTrace(**{k: z[k] for k in z.files})


@lru_cache(maxsize=1)
def git_commit() -> str:
    """The project's git commit (with '+dirty' when the tree has changes), or 'unknown'."""
    root = Path(__file__).resolve().parent.parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root, capture_output=True, text=True, timeout=5,
        ).stdout.strip()
        return (sha + ("+dirty" if dirty else "")) if sha else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@lru_cache(maxsize=1)
def package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("agile-catching")
    except PackageNotFoundError:
        return "0+unknown"


def finite_or_nan(x) -> float:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return float("nan")
    return x if math.isfinite(x) else float("nan")
