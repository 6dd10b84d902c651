"""The tuner's resumable checkpoint: one ``state.npz`` written atomically.

Arrays: the strategy's state (:meth:`Strategy.to_arrays`; BGS: theta, m, v, iteration,
num_updates, key — the keys ``python -m harness.train`` always wrote, so its old run
directories resume), the tunable's run-fixed arrays (:meth:`Tunable.arrays`, e.g. the policy's
normaliser), ``extra_json`` (resume key, episode and wall-time counters, the best evaluation)
and ``log_csv`` (the training log up to this state: a resumed run rewinds ``train_log.csv`` to
it, so a kill between a log append and the next checkpoint never duplicates a row).

The file is replaced atomically (temporary file in the same folder, fsync, ``os.replace``):
after a SIGKILL at any instant it holds either the previous or the new state, never a mix.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from harness.config import ConfigError
from harness.records import atomic_path

STATE_FILE = "state.npz"
_RESERVED = ("extra_json", "log_csv")


class CheckpointError(ConfigError):
    """An unreadable or foreign state file (names the file and what to do)."""


@dataclass(frozen=True)
class Checkpoint:
    arrays: dict[str, np.ndarray]  # strategy + tunable arrays
    extra: dict
    log_text: str


def save_state(run_dir: Path, arrays: dict[str, np.ndarray], extra: dict, log_text: str) -> None:
    clash = sorted(set(arrays) & set(_RESERVED))
    if clash:
        raise CheckpointError(f"state arrays may not be named {clash}")
    with atomic_path(Path(run_dir) / STATE_FILE, suffix=".npz") as tmp:
        with open(tmp, "wb") as f:  # a file object: np.savez appends no suffix to it
            np.savez(f, extra_json=np.array(json.dumps(extra, sort_keys=True)), log_csv=np.array(log_text), **arrays)


def load_state(run_dir: Path) -> Checkpoint:
    path = Path(run_dir) / STATE_FILE
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k]) for k in z.files if k not in _RESERVED}
            return Checkpoint(arrays, json.loads(str(z["extra_json"])), str(z["log_csv"]))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error) as exc:  # truncated/garbage
        raise CheckpointError(f"{path}: unreadable tuner state ({type(exc).__name__}: {exc}); "
                              "delete it to start this run over, or use another run dir") from None
