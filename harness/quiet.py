"""Quiet start-up: no PyBullet build banner, no JAX INFO lines in a run's output.

* PyBullet's C extension prints ``pybullet build time: ...`` (C stdio, to the process's
  standard error) when it is first imported; there is no switch for it. It is imported here once
  with descriptors 1 and 2 pointed at /dev/null, so later imports are silent (an import error
  still raises and is reported after they are restored).
* JAX logs its backend probing (``Unable to initialize backend 'tpu' ...``) at INFO, which
  Hydra's INFO-level job logging prints and writes to every job's log; the ``jax`` logger is
  set to WARNING (its warnings and errors still show).

:func:`silence_third_party_output` is idempotent and cheap after the first call; the composition
root calls it before the plugins (and so PyBullet) are imported, and again in each job (a
worker process of a parallel launcher).
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import importlib.util
import logging
import os
import sys
from collections.abc import Iterator

_QUIET_IMPORTS = ("pybullet",)  # modules whose import prints a banner
_QUIET_LOGGERS = ("jax",)  # loggers held at WARNING


@contextlib.contextmanager
def _descriptors_muted(*fds: int) -> Iterator[None]:
    """Point the descriptors at /dev/null for the duration (C-level writes included)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(fd) for fd in fds]
    try:
        with open(os.devnull, "wb") as null:
            for fd in fds:
                os.dup2(null.fileno(), fd)
        try:
            yield
        finally:
            with contextlib.suppress(Exception):
                ctypes.CDLL(None).fflush(None)  # drain C stdio buffers into /dev/null
            for fd, copy in zip(fds, saved):
                os.dup2(copy, fd)
    finally:
        for copy in saved:
            os.close(copy)


def silence_third_party_output() -> None:
    """Import PyBullet silently (if installed and not yet imported) and hold JAX's logger at
    WARNING."""
    for name in _QUIET_LOGGERS:
        logging.getLogger(name).setLevel(logging.WARNING)
    for name in _QUIET_IMPORTS:
        if name in sys.modules or importlib.util.find_spec(name) is None:
            continue
        with contextlib.ExitStack() as stack:
            with contextlib.suppress(OSError):  # a closed standard descriptor: import as is
                stack.enter_context(_descriptors_muted(1, 2))
            importlib.import_module(name)
