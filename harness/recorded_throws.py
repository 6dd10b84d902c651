"""Recorded releases for ``thrower.replay_path``: throw the balls a real cell measured.

A thrower distribution is an assumption (``conf/thrower/*.yaml``); a lab that has run its own
thrower (or its own people) on the real cell can instead replay what its tracker saw. Trial
``t`` of a replaying ledger is release ``t`` of the recording: same ball state whatever the
seed (the seed still draws the spin when the recording has none).

Sources, read by :func:`load_releases`:

* a **run directory** of this harness (any backend): its records' releases, in trial order.
  Hardware records carry the tracker's first estimate of the flight (``extra.measured_release``:
  position and velocity at its time stamp, which is what actually flew); records without one
  (sim, or a hardware trial whose tracker saw nothing) give the ledger's commanded release
  instead when *every* record lacks it, and are skipped otherwise (the count is reported);
  the spin is the records' (the ledger's assumption: a tracker does not measure spin);
* a **CSV or Parquet table** with columns ``release_x, release_y, release_z, release_vx,
  release_vy, release_vz`` (m, m/s, world frame of :mod:`harness.protocols`), optional
  ``spin_x, spin_y, spin_z`` (rad/s) and an optional ``trial`` column that orders the rows.

Loading is cached on the file's identity (path, size, modification time).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

__all__ = ["RecordedReleases", "load_releases", "resolve_replay_path"]

_POS = ("release_x", "release_y", "release_z")
_VEL = ("release_vx", "release_vy", "release_vz")
_SPIN = ("spin_x", "spin_y", "spin_z")


@dataclass(frozen=True)
class RecordedReleases:
    """Releases in replay order: ``positions`` / ``velocities`` (N, 3) m, m/s; ``spins`` (N, 3)
    rad/s or None (then drawn from the thrower's spin distribution)."""

    positions: np.ndarray
    velocities: np.ndarray
    spins: np.ndarray | None
    source: str  # "measured" (tracker), "commanded" (a ledger's) or "table"
    skipped: int  # records left out (no measured release)
    fingerprint: str  # sha256 (16 hex) of the arrays: identifies the recording in config hashes

    @property
    def count(self) -> int:
        return int(self.positions.shape[0])


def resolve_replay_path(path: str) -> Path:
    """``path`` as given (``~`` expanded), else relative to the repository root; ValueError naming
    ``thrower.replay_path`` when neither exists."""
    p = Path(path).expanduser()
    if p.exists():
        return p
    alt = Path(__file__).resolve().parent.parent / path
    if alt.exists():
        return alt
    raise ValueError(f"thrower.replay_path: no such file or run directory: {path!r}")


def load_releases(path: str) -> RecordedReleases:
    """The releases recorded at ``path`` (a run directory, ``.csv`` or ``.parquet``); ValueError
    naming ``thrower.replay_path`` for anything unreadable, a missing column, a non-finite value
    or an empty recording."""
    p = resolve_replay_path(path)
    files = sorted(p.rglob("*")) if p.is_dir() else [p]
    stamp = tuple((str(f), f.stat().st_size, f.stat().st_mtime_ns) for f in files if f.is_file())
    return _load(str(p.resolve()), stamp)


@lru_cache(maxsize=16)
def _load(path: str, stamp: tuple) -> RecordedReleases:  # stamp: the cache key's file identity
    p = Path(path)
    if p.is_dir():
        pos, vel, spin, source, skipped = _from_run(p)
    else:
        pos, vel, spin = _from_table(p)
        source, skipped = "table", 0
    if pos.shape[0] == 0:
        raise ValueError(f"thrower.replay_path: {path} holds no releases")
    arrays = [pos, vel] + ([spin] if spin is not None else [])
    if not all(np.all(np.isfinite(a)) for a in arrays):
        raise ValueError(f"thrower.replay_path: {path} has non-finite release values")
    digest = hashlib.sha256(b"".join(np.ascontiguousarray(a, dtype=float).tobytes() for a in arrays))
    return RecordedReleases(pos, vel, spin, source, skipped, digest.hexdigest()[:16])


def _from_table(p: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    import pandas as pd

    try:
        df = pd.read_parquet(p) if p.suffix.lower() in (".parquet", ".pq") else pd.read_csv(p)
    except Exception as exc:  # noqa: BLE001 -- any reader error is the user's file
        raise ValueError(f"thrower.replay_path: cannot read {p} as a table: {exc}") from exc
    missing = [c for c in _POS + _VEL if c not in df.columns]
    if missing:
        raise ValueError(f"thrower.replay_path: {p} lacks column(s) {', '.join(missing)}")
    if "trial" in df.columns:
        df = df.sort_values("trial", kind="stable")
    spin = df[list(_SPIN)].to_numpy(float) if all(c in df.columns for c in _SPIN) else None
    return df[list(_POS)].to_numpy(float), df[list(_VEL)].to_numpy(float), spin


def _from_run(p: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, int]:
    from harness.records import read_trials

    try:
        df = read_trials(p)
    except Exception as exc:  # noqa: BLE001
        raise ValueError(f"thrower.replay_path: cannot read the records of {p}: {exc}") from exc
    if len(df) == 0:
        raise ValueError(f"thrower.replay_path: {p} holds no trial records")
    df = df.sort_values("trial", kind="stable")
    measured = [_measured(e) for e in df["extra"]]
    if all(m is None for m in measured):
        return (df[list(_POS)].to_numpy(float), df[list(_VEL)].to_numpy(float),
                df[list(_SPIN)].to_numpy(float), "commanded", 0)
    keep = [m is not None for m in measured]
    rows = [m for m in measured if m is not None]
    pos = np.array([m[0] for m in rows], dtype=float)
    vel = np.array([m[1] for m in rows], dtype=float)
    return pos, vel, df.loc[keep, list(_SPIN)].to_numpy(float), "measured", int(len(keep) - sum(keep))


def _measured(extra: str) -> tuple[list, list] | None:
    """(position, velocity) of a record's ``measured_release``, or None."""
    try:
        m = json.loads(extra or "{}").get("measured_release")
    except (TypeError, json.JSONDecodeError):
        return None
    if not isinstance(m, dict) or m.get("position") is None or m.get("velocity") is None:
        return None
    pos, vel = m["position"], m["velocity"]
    if len(pos) != 3 or len(vel) != 3 or not all(math.isfinite(float(x)) for x in (*pos, *vel)):
        return None
    return pos, vel
