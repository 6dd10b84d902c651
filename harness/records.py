"""Trial records: the schema (one source of truth), the run directory, its writer and readers.

A run directory is a leaf (no other run directory lies below it) and holds::

    trials.parquet                compacted table of every finished trial (all shards)
    part-<writer>-<n>.parquet     Parquet parts a writer adds in batches while it runs
    _journal/<writer>.jsonl       the durable record: one JSON line per finished trial, appended
                                  and fsynced before the next trial starts; one file per writer
    _job.json                     the run's identity: config hash, overrides, group choices
    _status.json                  status merged over every shard (JOB_STATUS)
    _shards/<start>-<stop>.json   each shard's own status (a shard: one trial range of the run)
    _locks/                       run.lock (short critical sections); <writer>.lock, held while
                                  that writer lives, and <writer>.json (its pid, host, range)
    _summary.csv, _summary.md     catch-rate table (harness.stats) of all shards
    _trajectories/00012.npz       per-trial EpisodeTrace arrays (save_trajectories=true)

Everything that is not a table starts with ``_`` or ``.``, which ``pyarrow.dataset`` and DuckDB
skip, so ``pyarrow.dataset.dataset(run_dir)`` (and a sweep directory with
``partitioning="hive"``) reads exactly the trials, each once.

Writing is O(1) per trial: a journal line, handed to the OS before the next trial starts (a
killed process loses nothing), fsynced as a group commit at most ``fsync_s`` (1 s) apart and
before every table that refers to it (a power cut loses at most that last second); and, every
``batch_trials`` trials or ``batch_s`` seconds, one Parquet part of the new rows. Each Parquet file records, in its schema
metadata, which byte range of which journal file it holds (``COVERS_KEY``), so a reader adds
exactly the journal lines no table holds yet (:func:`load_trials`): a run that was killed, is
still going, or lost its tables reads complete from its journal.

Several writers may share a run directory: shards with disjoint trial ranges (``trials=30`` and
``start_trial=30 trials=10``, on one machine or on several sharing a filesystem) each append to
their own journal and parts; a writer whose range overlaps a live writer's is refused
(:class:`RunBusy`). Liveness is an OS file lock (``filelock``), released by the kernel when a
process dies, so ``kill -9`` leaves no stale lock. Leftover ``.tmp`` files of killed writers are
removed by the next writer that finds no other writer alive.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import secrets
import socket
import subprocess
import sys
import tempfile
import time
import typing
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from filelock import FileLock, Timeout

from harness.protocols import EpisodeTrace

SCHEMA_VERSION = 1
TRIALS_FILE = "trials.parquet"
PART_GLOB = "part-*.parquet"
JOURNAL_DIR = "_journal"
JOB_FILE = "_job.json"
JOB_STATUS = "_status.json"  # {"status": running|complete|stopped_early|failed|interrupted, "finished_trials", ...}
FINISHED = ("complete", "stopped_early")  # job statuses that are not failures (every other one is)
SHARD_DIR = "_shards"
LOCK_DIR = "_locks"
SUMMARY_CSV = "_summary.csv"
SUMMARY_MD = "_summary.md"
TRAJECTORY_DIR = "_trajectories"
COVERS_KEY = b"agile_catching.covers"  # Parquet schema metadata: {journal file: [begin, end) bytes}
# the layout before journal segments (one JSON file per trial, a table rebuilt every trial)
LEGACY_JOURNAL_DIR = "trials.d"
LEGACY_STATUS = "job_status.json"
LEGACY_TRAJECTORY_DIR = "trajectories"
RUN_MARKERS = (JOB_FILE, JOB_STATUS, JOURNAL_DIR, TRIALS_FILE, LEGACY_STATUS, LEGACY_JOURNAL_DIR)


@dataclass(frozen=True)
class TrialRecord:
    """One trial's row. Field order is the column order of ``trials.parquet``.

    New fields need a default (older journals then still load, filled with it)."""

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
    switch_time_s: float = float("nan")  # s, when a phased controller (hybrid) handed over; nan: never
    # the planner latency applied per solve (ControllerStats.latencies_s), ms; nan: no planner
    planner_latency_ms_median: float = float("nan")
    planner_latency_ms_max: float = float("nan")

    def to_row(self) -> dict:
        return {name: getattr(self, name) for name in COLUMNS}  # scalars: no deep copy needed


COLUMNS = [f.name for f in dataclasses.fields(TrialRecord)]


def _defaults() -> dict[str, Any]:
    out = {}
    for f in dataclasses.fields(TrialRecord):
        if f.default is not dataclasses.MISSING:
            out[f.name] = f.default
        elif f.default_factory is not dataclasses.MISSING:
            out[f.name] = f.default_factory()
    return out


def _arrow_type(tp) -> pa.DataType:
    base = [a for a in typing.get_args(tp) if a is not type(None)] or [tp]
    tp = base[0]
    return {bool: pa.bool_(), int: pa.int64(), float: pa.float64()}.get(tp, pa.string())


_HINTS = typing.get_type_hints(TrialRecord)
SCHEMA = pa.schema([pa.field(n, _arrow_type(_HINTS[n])) for n in COLUMNS])
_PY = {n: {pa.bool_(): bool, pa.int64(): int, pa.float64(): float}.get(SCHEMA.field(n).type, str) for n in COLUMNS}
DEFAULTS = _defaults()
REQUIRED = [n for n in COLUMNS if n not in DEFAULTS]


# ----------------------------------------------------------------------------- errors


class RunRefused(RuntimeError):
    """A writer may not start in this run directory (nothing was written)."""


class ConfigMismatch(RunRefused):
    """The run directory holds trials of another configuration."""


class RunBusy(RunRefused):
    """A live writer runs an overlapping trial range in this run directory."""


class NoRecords(FileNotFoundError):
    """A directory without trial records."""


class DamagedFile(ValueError):
    """A file of the records cannot be read; the message names it and what to do."""


# ----------------------------------------------------------------------------- atomic files


@contextlib.contextmanager
def atomic_path(path: Path, suffix: str = ""):
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically
    (readers see the old file or the complete new one), on failure it is removed. The
    temporary name is ``.<name>.<random>.tmp<suffix>`` (see :func:`remove_leftovers`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp" + suffix)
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


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    raise TypeError(f"not JSON serialisable: {type(x)}")


def atomic_write_text(path: Path, text: str) -> None:
    with atomic_path(Path(path)) as tmp:
        with open(tmp, "wb") as f:
            f.write(text.encode())


def remove_leftovers(run_dir: Path) -> list[Path]:
    """Delete the temporary files of interrupted atomic writes (``.<name>.*.tmp*``) in a run
    directory and its subdirectories. Only safe while no other writer is alive."""
    removed = []
    for p in Path(run_dir).rglob(".*.tmp*"):
        if p.is_file():
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
                removed.append(p)
    return removed


@contextlib.contextmanager
def open_npz(path: Path, what: str, remedy: str) -> Iterator[Any]:
    """``np.load`` of a ``.npz`` archive (no pickles). A missing, empty, truncated or foreign
    file, or a missing or damaged member read inside the block, raises :class:`DamagedFile`
    naming ``path``, ``what`` it should be and the ``remedy``."""
    import zipfile
    import zlib

    path = Path(path)
    if not path.is_file():
        raise DamagedFile(f"{path}: no such file ({what}); {remedy}")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - NumPy's errors here all mean "not an archive"
        reason = "empty file" if path.stat().st_size == 0 else (
            "truncated or damaged archive" if isinstance(exc, (zipfile.BadZipFile, EOFError)) else "not a .npz archive")
        raise DamagedFile(f"{path}: not a readable {what} ({reason}); {remedy}") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise DamagedFile(f"{path}: not a readable {what} (a bare .npy array, not a .npz archive); {remedy}")
    with z:
        try:
            yield z
        except DamagedFile:
            raise
        except (zipfile.BadZipFile, zlib.error, EOFError, KeyError) as exc:
            detail = f"missing member: {exc.args[0] if exc.args else exc}" if isinstance(exc, KeyError) else type(exc).__name__
            raise DamagedFile(f"{path}: damaged {what} ({detail}); {remedy}") from None


# ----------------------------------------------------------------------------- rows


def coerce_row(raw: Any) -> dict:
    """A journal row as a complete, typed record dict; raises ValueError saying what is wrong.

    Fields added to the schema since the row was written get their defaults; unknown keys (a
    newer writer's additions) are dropped; a row of another ``schema_version`` or without a
    field that has no default is refused."""
    if not isinstance(raw, dict):
        raise ValueError(f"expected a JSON object, got {type(raw).__name__}")
    version = raw.get("schema_version", SCHEMA_VERSION)
    if not isinstance(version, int) or not 1 <= version <= SCHEMA_VERSION:
        raise ValueError(
            f"schema_version {version!r}, this version reads 1..{SCHEMA_VERSION}; "
            "upgrade the package or re-run the trials in a new directory"
        )
    missing = [n for n in REQUIRED if n not in raw]
    if missing:
        raise ValueError(f"lacks field(s) {missing} (a row of another schema); re-run the trials in a new directory")
    row = {}
    for n in COLUMNS:
        v = raw.get(n, DEFAULTS.get(n))
        kind = _PY[n]
        if v is None:
            row[n] = float("nan") if kind is float else v
            continue
        if kind is bool:
            if not isinstance(v, (bool, int)):
                raise ValueError(f"field {n!r} must be a boolean, got {v!r}")
            row[n] = bool(v)
        elif kind is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise ValueError(f"field {n!r} must be an integer, got {v!r}")
            row[n] = v
        elif kind is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f"field {n!r} must be a number, got {v!r}")
            row[n] = float(v)
        else:
            row[n] = v if isinstance(v, str) else json.dumps(v)
    return row


def _to_arrow(rows: list[dict]) -> pa.Table:
    return pa.Table.from_pylist(rows, schema=SCHEMA)


def _frame(tables: list[pa.Table]) -> pd.DataFrame:
    return pa.concat_tables(tables or [SCHEMA.empty_table()]).to_pandas()


def _conform(df: pd.DataFrame, path: Path) -> pd.DataFrame:
    """A table read from Parquet in the current column set; refuses other schema versions."""
    versions = set(df["schema_version"].unique()) if "schema_version" in df else {0}
    unknown = {int(v) for v in versions if int(v) > SCHEMA_VERSION or int(v) < 1}
    if unknown:
        raise ValueError(
            f"{path}: records have schema_version {sorted(unknown)}, this version reads "
            f"1..{SCHEMA_VERSION}; upgrade the package or re-run the trials"
        )
    missing = [n for n in REQUIRED if n not in df]
    if missing:
        raise ValueError(f"{path}: lacks column(s) {missing}; re-run the trials in a new directory")
    for n, default in DEFAULTS.items():
        if n not in df:
            df[n] = default
    return df[COLUMNS]


# ----------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class TrialTable:
    """A run directory's trials, merged over its tables and journal.

    ``frame``: one row per trial (``COLUMNS``), sorted by trial. ``from_journal``: rows no
    table held yet, read from the journal. ``problems``: one line per damaged file or row
    (file and line named, with what to do); those rows are left out."""

    frame: pd.DataFrame
    from_journal: int
    problems: tuple[str, ...]

    @property
    def trials(self) -> set[int]:
        return set(int(t) for t in self.frame["trial"])


@dataclass(frozen=True)
class _Part:
    path: Path
    covers: dict[str, tuple[int, int]] | None  # None: a table without coverage (older layout or edited)


def _parquet_files(run_dir: Path) -> list[Path]:
    files = sorted(run_dir.glob(PART_GLOB))
    if (run_dir / TRIALS_FILE).is_file():
        files.insert(0, run_dir / TRIALS_FILE)
    return files


def _covers(path: Path) -> dict[str, tuple[int, int]] | None:
    meta = pq.read_schema(path).metadata or {}
    if COVERS_KEY not in meta:
        return None
    return {k: (int(a), int(b)) for k, (a, b) in json.loads(meta[COVERS_KEY]).items()}


def _read_table(path: Path) -> pa.Table:
    """A Parquet table in the current schema (columns added since filled with their defaults)."""
    table = pq.read_table(path)
    if table.schema.remove_metadata().equals(SCHEMA):
        versions = pc.unique(table.column("schema_version")).to_pylist()
        if all(v == SCHEMA_VERSION for v in versions):
            return table.replace_schema_metadata(None)
    return pa.Table.from_pandas(_conform(table.to_pandas(), path), schema=SCHEMA, preserve_index=False)


def _coverage(parts: list[_Part]) -> dict[str, int] | None:
    """Journal file -> end of the bytes the tables hold, or None when that is not a clean
    prefix of every file (a table without coverage, a gap, an overlap)."""
    ranges: dict[str, list[tuple[int, int]]] = {}
    for part in parts:
        if part.covers is None:
            return None
        for name, ab in part.covers.items():
            ranges.setdefault(name, []).append(ab)
    ends = {}
    for name, rs in ranges.items():
        pos = 0
        for a, b in sorted(rs):
            if a != pos:
                return None
            pos = b
        ends[name] = pos
    return ends


def _read_lines(path: Path, begin: int, complete_only: bool) -> tuple[list[tuple[int, int, bytes]], int]:
    """(line number, byte offset, line) of each line from byte ``begin``; a last line without a
    newline is included unless ``complete_only`` (a live writer may be writing it). Returns the
    lines and the offset after the last complete line."""
    with open(path, "rb") as f:
        head = f.read(begin) if begin else b""
        data = f.read()
    lineno = head.count(b"\n")
    out, pos = [], 0
    while pos < len(data):
        nl = data.find(b"\n", pos)
        if nl < 0:
            if not complete_only:
                out.append((lineno + 1, begin + pos, data[pos:]))
            break
        lineno += 1
        out.append((lineno, begin + pos, data[pos:nl]))
        pos = nl + 1
    end = begin + (data.rfind(b"\n") + 1 if b"\n" in data else 0)
    return out, end


def _parse_journal_lines(path: Path, lines, problems: list[str]) -> list[dict]:
    rows = []
    for lineno, _, line in lines:
        if not line.strip():
            continue
        try:
            rows.append(coerce_row(json.loads(line)))
        except (ValueError, RecursionError) as exc:
            msg = str(exc) if not isinstance(exc, json.JSONDecodeError) else "truncated or garbage JSON"
            problems.append(
                f"{path}:{lineno}: unreadable journal entry ({msg}); skipped, its trial is re-run "
                "on resume (delete the line to silence this)"
            )
    return rows


def _legacy_rows(run_dir: Path, problems: list[str]) -> list[dict]:
    rows = []
    for p in sorted((run_dir / LEGACY_JOURNAL_DIR).glob("*.json")):
        try:
            rows.append(coerce_row(json.loads(p.read_text())))
        except (ValueError, OSError) as exc:
            msg = str(exc) if not isinstance(exc, json.JSONDecodeError) else "truncated or garbage JSON"
            problems.append(f"{p}: unreadable journal entry ({msg}); skipped, its trial is re-run on resume (delete the file)")
    return rows


def load_trials(run_dir: Path, live: set[str] = frozenset(), _retries: int = 3) -> TrialTable:
    """Every trial of one run directory (this directory only, never a subdirectory): its
    Parquet tables, plus the journal lines no table holds (see the module docstring).

    ``live``: journal files whose writer is alive (an unfinished last line is then not an
    error). Raises FileNotFoundError when the directory holds no records, ValueError when a
    table holds records of another schema version."""
    run_dir = Path(run_dir)
    try:
        return _load(run_dir, live)
    except NoRecords:
        raise
    except FileNotFoundError:
        if _retries:
            time.sleep(0.05)  # a compaction replaced the parts while we listed them
            return load_trials(run_dir, live, _retries - 1)
        raise


def _load(run_dir: Path, live: set[str]) -> TrialTable:
    journal = sorted((run_dir / JOURNAL_DIR).glob("*.jsonl"))
    legacy = (run_dir / LEGACY_JOURNAL_DIR).is_dir()
    parts = [_Part(p, _covers(p)) for p in _parquet_files(run_dir)]
    if not parts and not journal and not legacy:
        raise NoRecords(f"no trial records ({TRIALS_FILE} or {JOURNAL_DIR}/) in {run_dir}")
    problems: list[str] = []
    tables = [_read_table(part.path) for part in parts]
    # which journal bytes the tables hold; anything unexplained -> reconcile by trial number
    ends = None if legacy else _coverage(parts)
    exact = ends is not None
    tail: list[dict] = []
    if exact:
        for path in journal:
            size = path.stat().st_size
            begin = ends.get(path.name, 0)
            if begin > size:
                exact = False
                break
            lines, _ = _read_lines(path, begin, complete_only=path.name in live)
            tail += _parse_journal_lines(path, lines, problems)
    if not exact:  # every journal row whose trial no table holds
        problems = []
        rows = _legacy_rows(run_dir, problems)
        for path in journal:
            lines, _ = _read_lines(path, 0, complete_only=path.name in live)
            rows += _parse_journal_lines(path, lines, problems)
        held = set()
        for t in tables:
            held.update(t.column("trial").to_pylist())
        tail = [r for r in rows if r["trial"] not in held]
    if tail:
        tables.append(_to_arrow(tail))
    df = _frame(tables)
    dup = df.duplicated("trial", keep="first")
    if dup.any():
        problems.append(
            f"{run_dir}: {int(dup.sum())} trial(s) recorded twice ({sorted(set(df.loc[dup, 'trial']))[:10]}); "
            "the first record of each is used"
        )
        df = df.loc[~dup]
    df = df.sort_values("trial", kind="stable").reset_index(drop=True)
    return TrialTable(df, len(tail), tuple(problems))


def read_trials(run_dir: Path) -> pd.DataFrame:
    """A run's trials (:func:`load_trials`); its problems are issued as warnings."""
    table = load_trials(run_dir)
    for p in table.problems:
        warnings.warn(p, stacklevel=2)
    return table.frame


def find_runs(root: Path) -> list[Path]:
    """Run directories at or below ``root``: those holding records or a run status."""
    root = Path(root)
    found = set()
    for marker in RUN_MARKERS:
        found |= {p.parent for p in root.rglob(marker) if ".hydra" not in p.parts}
    return sorted(found)


def read_status(run_dir: Path) -> dict:
    """The run's merged status (``{"status": "unknown"}`` when none was written)."""
    for name in (JOB_STATUS, LEGACY_STATUS):
        path = Path(run_dir) / name
        if path.exists():
            try:
                data = json.loads(path.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                return {"status": "unreadable", "error": f"{path}: {exc}"}
            return data if isinstance(data, dict) else {"status": "unreadable", "error": f"{path}: not an object"}
    return {"status": "unknown"}


def read_identity(run_dir: Path) -> dict | None:
    path = Path(run_dir) / JOB_FILE
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DamagedFile(f"{path}: unreadable run identity ({exc}); restore it or use a new directory") from None


# ----------------------------------------------------------------------------- writing


def _range_text(r: range | None) -> str:
    return "all trials" if r is None else f"trials {r.start}..{r.stop - 1}"


def _overlap(a: range | None, b: range | None) -> bool:
    return a is None or b is None or (a.start < b.stop and b.start < a.stop)


class RunRecords:
    """One writer of a run directory (a small object for state). See the module docstring.

    ``trials``: the trial range this writer runs (a shard); None = any trial. ``identity``:
    written to ``_job.json`` on the run's first start (config hash added). Raises
    :class:`ConfigMismatch` or :class:`RunBusy` before writing anything. Use as a context
    manager or call :meth:`close`; a writer dropped without either still flushes its tables.
    """

    def __init__(self, run_dir: Path, config_hash: str, *, trials: range | None = None,
                 identity: dict | None = None, batch_trials: int = 1000, batch_s: float = 60.0,
                 fsync_s: float | None = 1.0, lock_timeout_s: float = 60.0):
        self.run_dir = Path(run_dir)
        self.config_hash = config_hash
        self.trials = trials
        self.batch_trials, self.batch_s, self.fsync_s = batch_trials, batch_s, fsync_s
        self._last_fsync = 0.0
        self.problems: list[str] = []
        self._closed = True
        self._writer_lock: FileLock | None = None
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self._locks = self.run_dir / LOCK_DIR
        self._locks.mkdir(exist_ok=True)
        self._run_lock = FileLock(self._locks / "run.lock", timeout=lock_timeout_s)
        self.writer = f"{int(time.time() * 1000):012x}-{os.getpid()}-{secrets.token_hex(3)}"
        with self._run_lock:
            self._check_identity()
            others = self._live_writers()
            busy = [w for w in others if _overlap(self.trials, w["range"])]
            if busy:
                w = busy[0]
                raise RunBusy(
                    f"{self.run_dir} is in use: {_range_text(w['range'])} are being run by pid "
                    f"{w.get('pid')} on {w.get('host')} since {w.get('started')}; wait for it to "
                    f"finish (or stop it) and re-run, or run a disjoint shard (start_trial=...)"
                )
            self._writer_lock = FileLock(self._locks / f"{self.writer}.lock", timeout=0)
            self._writer_lock.acquire()
            self._closed = False
            try:
                table = self._start(others, identity)
            except BaseException:
                self._release()
                raise
        self.problems += table.problems
        self._done = table.trials
        self._journal_path = self.run_dir / JOURNAL_DIR / f"{self.writer}.jsonl"
        self._journal = None
        self._pending: list[dict] = []
        self._flushed = 0  # bytes of my journal already in a Parquet part
        self._written = 0  # bytes of my journal written
        self._parts = 0
        self._last_flush = time.monotonic()

    def _start(self, others: list[dict], identity: dict | None) -> TrialTable:
        """Register this writer, tidy up after dead ones, read what the run holds (run lock held)."""
        trials = self.trials
        atomic_write_text(self._locks / f"{self.writer}.json", json.dumps({
            "pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "start": None if trials is None else trials.start, "stop": None if trials is None else trials.stop,
        }))
        try:
            if not others:  # nobody else writes: tidy what killed writers left
                remove_leftovers(self.run_dir)
                self._migrate_legacy()
                self._compact(set())
            table = load_trials(self.run_dir, live={f"{w['writer']}.jsonl" for w in others})
        except NoRecords:
            table = TrialTable(_frame([]), 0, ())
        except ValueError as exc:  # a table of another schema version
            raise RunRefused(f"{exc}; use a new output directory for this run") from None
        if not (self.run_dir / JOB_FILE).exists():
            atomic_write_text(self.run_dir / JOB_FILE, json.dumps(
                {**(identity or {}), "config_hash": self.config_hash, "schema_version": SCHEMA_VERSION},
                indent=1, sort_keys=True, default=str))
        return table

    # -- identity and other writers

    def _check_identity(self) -> None:
        ident = read_identity(self.run_dir)
        theirs = ident.get("config_hash") if ident else self._first_row_hash()
        if theirs is not None and theirs != self.config_hash:
            raise ConfigMismatch(
                f"{self.run_dir} holds trials of a different configuration (config_hash {theirs} != "
                f"{self.config_hash}); use a new output directory (hydra.run.dir=... or sweep_name=...)"
            )

    def _first_row_hash(self) -> str | None:
        for p in sorted((self.run_dir / LEGACY_JOURNAL_DIR).glob("*.json"))[:1] + sorted(
                (self.run_dir / JOURNAL_DIR).glob("*.jsonl"))[:1]:
            with contextlib.suppress(OSError, ValueError, json.JSONDecodeError):
                with open(p, "rb") as f:
                    return json.loads(f.readline()).get("config_hash")
        return None

    def _live_writers(self) -> list[dict]:
        """Other writers holding their lock; the files of dead ones are removed."""
        live = []
        for info in sorted(self._locks.glob("*.json")):
            writer = info.stem
            if writer == self.writer:
                continue
            probe = FileLock(self._locks / f"{writer}.lock", timeout=0)
            try:
                probe.acquire()
            except Timeout:
                try:
                    data = json.loads(info.read_text())
                except (OSError, json.JSONDecodeError):
                    data = {}
                start, stop = data.get("start"), data.get("stop")
                live.append({**data, "writer": writer, "range": None if start is None else range(start, stop)})
                continue
            probe.release()
            for p in (info, self._locks / f"{writer}.lock"):
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()
        return live

    # -- writing

    def done(self) -> set[int]:
        return set(self._done)

    def add(self, record: TrialRecord, trace: EpisodeTrace | None = None) -> None:
        """Durably append one finished trial (journal line, group-committed; Parquet in batches)."""
        if self._closed:
            raise RuntimeError(f"records of {self.run_dir} are closed")
        if record.trial in self._done:
            raise ValueError(f"trial {record.trial} already recorded in {self.run_dir}")
        if self.trials is not None and record.trial not in self.trials:
            raise ValueError(f"trial {record.trial} is outside this writer's {_range_text(self.trials)}")
        if trace is not None:
            save_trace(self.run_dir / TRAJECTORY_DIR / f"{record.trial:05d}.npz", trace)
        row = record.to_row()
        line = (json.dumps(row, default=_json_default) + "\n").encode()
        if self._journal is None:
            self._journal_path.parent.mkdir(exist_ok=True)
            self._journal = open(self._journal_path, "ab")
        self._journal.write(line)
        self._journal.flush()  # in the OS from here: a killed process loses nothing
        now = time.monotonic()
        if self.fsync_s is not None and now - self._last_fsync >= self.fsync_s:
            os.fsync(self._journal.fileno())  # on disk: group commit, at most fsync_s behind
            self._last_fsync = now
        self._written += len(line)
        self._done.add(record.trial)
        self._pending.append(coerce_row(row))
        if len(self._pending) >= self.batch_trials or time.monotonic() - self._last_flush >= self.batch_s:
            self.flush()

    def flush(self) -> None:
        """Write the rows since the last flush as one Parquet part."""
        self._last_flush = time.monotonic()
        if not self._pending:
            return
        if self._journal is not None:  # the journal is on disk before any table refers to it
            os.fsync(self._journal.fileno())
        table = _to_arrow(self._pending).replace_schema_metadata(
            {COVERS_KEY: json.dumps({self._journal_path.name: [self._flushed, self._written]})})
        with atomic_path(self.run_dir / f"part-{self.writer}-{self._parts:05d}.parquet") as tmp:
            pq.write_table(table, tmp)
        self._parts += 1
        self._flushed = self._written
        self._pending = []

    # -- merged views

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """The run lock: hold it to read-and-write merged files (summary, status)."""
        with self._run_lock:
            yield

    def table(self) -> TrialTable:
        """Every shard's trials as they stand (this writer's unflushed rows included)."""
        return self._load_or_empty({f"{w['writer']}.jsonl" for w in self._live_writers()} | {self._journal_path.name})

    def frame(self) -> pd.DataFrame:
        return self.table().frame

    def close(self, status: str | None = None, *, error: str = "", traceback: str = "",
              summarise: Callable[[pd.DataFrame], None] | None = None,
              lock_timeout_s: float | None = None, stop: dict | None = None) -> TrialTable | None:
        """Flush, compact, and (with ``status``) write this shard's status, the merged status
        and (``summarise``) the merged summary, all under the run lock; release the writer.
        ``stop``: why a "stopped_early" shard stopped (reason, interval), kept in both statuses."""
        if self._closed:
            return None
        self.flush()
        if self._journal is not None:
            os.fsync(self._journal.fileno())
            self._journal.close()
            self._journal = None
        table = None
        try:
            with self._run_lock.acquire(timeout=lock_timeout_s if lock_timeout_s is not None else self._run_lock.timeout):
                others = self._live_writers()
                live = {f"{w['writer']}.jsonl" for w in others}
                self._compact(live)
                table = self._load_or_empty(live)
                if status is not None:
                    self._write_status(status, error, traceback, table, others, stop)
                if summarise is not None and len(table.frame):
                    summarise(table.frame)
        finally:
            self._release()
        return table

    def _release(self) -> None:
        self._closed = True
        with contextlib.suppress(FileNotFoundError):
            (self._locks / f"{self.writer}.json").unlink()
        if self._writer_lock is not None:
            self._writer_lock.release()
            with contextlib.suppress(FileNotFoundError):
                (self._locks / f"{self.writer}.lock").unlink()

    def __enter__(self) -> "RunRecords":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # dropped without close: compact if possible, free the range
        if getattr(self, "_closed", True):
            return
        with contextlib.suppress(Exception):
            if not sys.is_finalizing():
                self.close(lock_timeout_s=5.0)
        if not self._closed:
            with contextlib.suppress(Exception):
                self.flush()
                if self._journal is not None:
                    self._journal.close()
                self._release()

    def mark(self, status: str, **info) -> None:
        """Write the merged status now (e.g. "running" once a writer started)."""
        with self._run_lock:
            others = self._live_writers()
            live = {f"{w['writer']}.jsonl" for w in others} | {self._journal_path.name}
            self._write_status(status, info.get("error", ""), info.get("traceback", ""),
                               self._load_or_empty(live), others)

    def _load_or_empty(self, live: set[str]) -> TrialTable:
        try:
            return load_trials(self.run_dir, live=live)
        except NoRecords:
            return TrialTable(_frame([]), 0, ())

    def _write_status(self, status: str, error: str, tb: str, table: TrialTable, others: list[dict],
                      stop: dict | None = None) -> None:
        shard = self.trials
        name = "all" if shard is None else f"{shard.start}-{shard.stop}"
        info = {"status": status, "start": None if shard is None else shard.start,
                "stop": None if shard is None else shard.stop, "error": error, "traceback": tb,
                "updated": time.strftime("%Y-%m-%dT%H:%M:%S"), **({"stopped_early": stop} if stop else {})}
        atomic_write_text(self.run_dir / SHARD_DIR / f"{name}.json", json.dumps(info, indent=1))
        if shard is not None:  # an earlier shard inside my range (e.g. a run resumed with more trials) is superseded
            for p in (self.run_dir / SHARD_DIR).glob("*-*.json"):
                with contextlib.suppress(ValueError, OSError):
                    lo, hi = (int(x) for x in p.stem.split("-"))
                    if p.stem != name and shard.start <= lo and hi <= shard.stop:
                        p.unlink()
        done = table.trials
        shards = []
        for p in sorted((self.run_dir / SHARD_DIR).glob("*.json")):
            with contextlib.suppress(OSError, json.JSONDecodeError):
                s = json.loads(p.read_text())
                if s.get("start") is not None and set(range(s["start"], s["stop"])) <= done:
                    s["status"] = "complete"  # every trial of it finished (by any writer)
                shards.append(s)
        states = {s["status"] for s in shards}
        merged = ("running" if others or "running" in states else "failed" if "failed" in states
                  else "interrupted" if "interrupted" in states
                  else "stopped_early" if "stopped_early" in states else "complete")
        first_err = next((s for s in shards if s["status"] == merged and s.get("error")), {})
        stopped = next((s["stopped_early"] for s in shards if s["status"] == "stopped_early"), None)
        atomic_write_text(self.run_dir / JOB_STATUS, json.dumps({
            "status": merged, "finished_trials": len(done), "error": first_err.get("error", ""),
            "traceback": first_err.get("traceback", ""),
            "shards": [{k: s.get(k) for k in ("start", "stop", "status", "error", "updated")} for s in shards],
            "problems": list(table.problems),
            **({"stopped_early": stopped} if merged == "stopped_early" and stopped else {}),
        }, indent=1))

    # -- compaction (under the run lock)

    def _compact(self, live: set[str]) -> None:
        """Fold the Parquet parts (and the unflushed lines of dead writers) into
        ``trials.parquet``. Journal lines of live writers stay theirs to flush."""
        parts = [_Part(p, _covers(p)) for p in _parquet_files(self.run_dir)]
        journal = {p.name: p for p in (self.run_dir / JOURNAL_DIR).glob("*.jsonl")}
        if not journal:
            return
        ends = _coverage(parts)
        if ends is None:  # an edited or foreign table, or a compaction cut short
            if live:
                return  # left to the last writer
            if any(p.covers is None for p in parts):
                self.problems.append(f"{self.run_dir}: a table not written by this version was rebuilt from the journal")
            parts, ends = [], {}
        tables = [_read_table(p.path) for p in parts]
        covers = {name: (0, end) for name, end in ends.items()}
        rows: list[dict] = []
        for name, path in sorted(journal.items()):
            if name in live:
                continue
            lines, _ = _read_lines(path, ends.get(name, 0), complete_only=False)
            rows += _parse_journal_lines(path, lines, [])
            covers[name] = (0, path.stat().st_size)
        if not rows and (not parts or [p.path.name for p in parts] == [TRIALS_FILE]):
            return  # nothing new, or already compact
        if rows:
            tables.append(_to_arrow(rows))
        merged = pa.concat_tables(tables)
        merged = merged.sort_by("trial").replace_schema_metadata(
            {COVERS_KEY: json.dumps({k: list(v) for k, v in covers.items()})})
        with atomic_path(self.run_dir / TRIALS_FILE) as tmp:
            pq.write_table(merged, tmp)
            for part in parts:  # removed before the new table appears: a crash here hides rows
                if part.path.name != TRIALS_FILE:  # from raw Parquet readers, never doubles them
                    part.path.unlink()

    def _migrate_legacy(self) -> None:
        """A run directory of the one-file-per-trial layout: its journal becomes one journal
        file of this layout (the old files are removed once the new one is durable)."""
        legacy = self.run_dir / LEGACY_JOURNAL_DIR
        if not legacy.is_dir():
            return
        rows = _legacy_rows(self.run_dir, self.problems)
        if rows:
            path = self.run_dir / JOURNAL_DIR / "000000000000-legacy.jsonl"
            with atomic_path(path) as tmp:
                Path(tmp).write_bytes(b"".join((json.dumps(r, default=_json_default) + "\n").encode() for r in rows))
        for p in legacy.glob("*.json"):
            p.unlink()
        with contextlib.suppress(OSError):
            legacy.rmdir()
        for name in (TRIALS_FILE, LEGACY_STATUS):
            with contextlib.suppress(FileNotFoundError):
                (self.run_dir / name).unlink()
        old = self.run_dir / LEGACY_TRAJECTORY_DIR
        if old.is_dir() and not (self.run_dir / TRAJECTORY_DIR).exists():
            old.rename(self.run_dir / TRAJECTORY_DIR)


# ----------------------------------------------------------------------------- traces


def trace_path(run_dir: Path, trial: int) -> Path:
    """Where a trial's saved EpisodeTrace lives (it may not exist; older runs: trajectories/)."""
    new = Path(run_dir) / TRAJECTORY_DIR / f"{int(trial):05d}.npz"
    old = Path(run_dir) / LEGACY_TRAJECTORY_DIR / f"{int(trial):05d}.npz"
    return old if not new.exists() and old.exists() else new


def save_trace(path: Path, trace: EpisodeTrace) -> None:
    arrays = {f.name: getattr(trace, f.name) for f in dataclasses.fields(trace)}
    with atomic_path(path, suffix=".npz") as tmp:  # an optional field left None is left out
        np.savez_compressed(tmp, **{k: v for k, v in arrays.items() if v is not None})


def load_trace(path: Path) -> EpisodeTrace:
    with open_npz(path, "saved trajectory", "re-run the trial with save_trajectories=true") as z:
        return EpisodeTrace(**{k: z[k] for k in z.files})


# ----------------------------------------------------------------------------- provenance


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
