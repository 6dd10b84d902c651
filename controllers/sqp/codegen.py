"""Compiled NLP functions for the catching solvers, cached on disk by definition hash.

:func:`compiled_library` writes the solver's oracle functions with ``casadi.CodeGenerator`` and
compiles them with the system C compiler into ``<cache>/catch_<plugin>_<hash>.so``, where
``hash`` = :meth:`CatchProblem.definition_hash` of the expression graphs, bounds, spec and the
code-relevant options (solver plugin, Hessian mode, compiler flags, CasADi version).
``<cache>`` = :func:`cache_dir`. A build goes to a temporary name and is renamed into place
(atomic; concurrent processes at worst compile twice). No compiler (or a failed build): None,
and the solver runs on CasADi's SX virtual machine, ~3x slower.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import casadi as ca

from controllers.sqp.problem import CatchProblem

_BUILD_LOCK = threading.Lock()


def _writable(d: Path) -> bool:
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".probe."):
            return True
    except OSError:
        return False


def cache_dir(override: str = "") -> Path:
    """Where compiled solvers are cached: ``override``, ``$AGILE_CACHE`` or
    ``~/.cache/agile_catching``; when that is not writable, a warning and a per-user directory
    in the system temp dir (OSError when neither is writable)."""
    d = Path(override or os.environ.get("AGILE_CACHE") or Path.home() / ".cache" / "agile_catching")
    if _writable(d):
        return d
    fallback = Path(tempfile.gettempdir()) / f"agile_catching-{os.getuid() if hasattr(os, 'getuid') else 'user'}"
    if not _writable(fallback):
        warnings.warn(f"SQP solver cache: neither {d} nor {fallback} is writable; running the uncompiled "
                      "solver (~3x slower). Set AGILE_CACHE to a writable directory.", stacklevel=2)
        raise OSError(f"no writable solver cache ({d}, {fallback})")
    warnings.warn(f"SQP solver cache {d} is not writable; compiling into {fallback} instead "
                  "(set AGILE_CACHE to choose the directory)", stacklevel=2)
    return fallback


def _compiler() -> str | None:
    for cc in (os.environ.get("CC", ""), "gcc", "cc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


@contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence C-level stdout (qpOASES prints a banner at construction)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, ValueError, OSError):
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
        yield
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _oracle_function_names(plugin: str) -> tuple[str, ...]:
    if plugin == "sqpmethod":
        return ("nlp_fg", "nlp_grad", "nlp_jac_fg", "nlp_hess_l")
    return ("nlp_f", "nlp_g", "nlp_grad", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


def _build_library(problem: CatchProblem, plugin: str, solver_opts: dict, cc: str, cflags: str, d: Path, so: Path) -> bool:
    """Generate C for the oracle of ``plugin`` and compile it into ``so`` (True on success)."""
    with quiet_stdout():
        S = ca.nlpsol("gen", plugin, problem.nlp, solver_opts)
    name = f"{so.stem}_{os.getpid()}_{threading.get_ident()}"
    tmpdir = Path(tempfile.mkdtemp(prefix="catch_cg_", dir=d))
    try:
        cg = ca.CodeGenerator(name + ".c", {"with_header": False})
        cg.add(S.oracle())
        for fn in _oracle_function_names(plugin):
            if S.has_function(fn):
                cg.add(S.get_function(fn))
        cg.generate(str(tmpdir) + os.sep)
        src = tmpdir / (name + ".c")
        out = tmpdir / (name + ".so")
        cmd = [cc, *cflags.split(), "-shared", "-fPIC", "-o", str(out), str(src), "-lm"]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0 or not out.exists():
            return False
        os.replace(out, so)
        return True
    except (OSError, RuntimeError):
        return False
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)


def compiled_library(problem: CatchProblem, plugin: str, solver_opts: dict, key_extra: dict, cflags: str = "-O1", cache: str = "") -> Path | None:
    """The compiled oracle of ``plugin`` for ``problem`` (built once per hash), or None."""
    cc = _compiler()
    if cc is None:
        return None
    key = problem.definition_hash({"plugin": plugin, "cflags": cflags, "cc": cc, **key_extra})
    try:
        d = cache_dir(cache)
    except OSError:  # read-only home / cache: run uncompiled
        return None
    so = d / f"catch_{plugin}_{key}.so"
    if so.exists():
        return so
    with _BUILD_LOCK:
        if so.exists() or _build_library(problem, plugin, solver_opts, cc, cflags, d, so):
            return so
    return None
