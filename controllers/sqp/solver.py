"""Solvers for the catching NLP, all built from the one :class:`~controllers.sqp.problem.CatchProblem`.

* ``sqp`` (the main solver): CasADi ``sqpmethod`` with a dense active-set QP solver, the NLP
  functions generated as C and compiled at start-up, a line search allowed ``max_iter_ls``
  (default 20; CasADi's default of 3 stalls on the endpoint constraint's curvature).
  Hessian ``auto``: at N = 1 the exact Lagrangian Hessian convexified by eigenvalue clipping
  (``convexify_strategy=eigen-clip``) with DAQP as QP solver (the QP has 8 variables; DAQP
  solves it in ~6 us vs ~24 us for qpOASES); at N > 1 a Gauss-Newton Hessian (see
  :meth:`CatchSolver._gauss_newton_hessian`) with qpOASES. Why not eigen-clip at N > 1:
  CasADi 3.8's symmetric-QR eigensolver (casadi_cvx) does not converge on the dense 24 x 24
  block of the single-shooting Hessian (the nlpsol call fails before the first QP; even
  ``max_iter_eig`` = 2000 fails at N = 2), and "regularize" (Gershgorin shift) needs 60+
  iterations. Numbers: ``benchmarks/sqp_solve.py`` -> ``benchmarks/results/sqp_solve.json``.
* ``ipopt``: the reference optimum (tight tolerance), same functions.
* ``fatrop``: CasADi's fatrop interface without structure detection (single shooting has no
  stage structure to exploit); robust, slower here.

Compiled code
    :func:`compiled_library` writes the solver's oracle functions with ``casadi.CodeGenerator``
    and compiles them with the system C compiler into ``<cache>/catch_<hash>.so``, where
    ``hash`` = :meth:`CatchProblem.definition_hash` of the expression graphs, bounds, spec and
    the code-relevant options (solver plugin, Hessian mode, compiler flags, CasADi version).
    ``<cache>`` = ``$AGILE_CACHE`` or ``~/.cache/agile_catching``. A build goes to a temporary
    name and is renamed into place (atomic; concurrent processes at worst compile twice). No
    compiler (or a failed build): the solver runs on CasADi's SX virtual machine, ~3x slower.

Failures
    Every call returns a :class:`SolveResult`; nothing raises. A plan is only returned as usable
    (``result.ok``) when its constraint violation, re-evaluated here, is within ``feas_tol``.
    An exception inside CasADi, or non-finite output, marks the instance broken: it is rebuilt
    before the next call (qpOASES keeps internal state between calls; a hard failure can leave it
    unusable, which then shows up as CasADi being unable even to report its stats).

Wall time
    ``sqpmethod`` has no time limit option, and a Python iteration callback would cost as much
    as an iteration, so its time is capped by ``max_iter`` (sized so ``max_iter`` iterations fit
    the budget) and checked afterwards: a solve longer than ``max_wall_s`` is ``TIMEOUT`` (the
    plan is attached but not ``ok``). IPOPT gets ``max_wall_time`` natively.
"""

from __future__ import annotations

import enum
import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterator

import casadi as ca
import numpy as np

from controllers.sqp.config import HESSIANS, QP_SOLVERS, SOLVERS, SQPConfig
from controllers.sqp.problem import (
    LAYOUT,
    N_Q,
    N_U,
    BallPrediction,
    CatchProblem,
    CostWeights,
    Plan,
)

__all__ = [
    "SolveStatus",
    "SolveResult",
    "SolverOptions",
    "CatchSolver",
    "CatchPlanner",
    "compiled_library",
    "cache_dir",
]


class SolveStatus(str, enum.Enum):
    """Outcome of one solve (``str`` values are what ``ControllerStats.status_counts`` holds)."""

    SUCCESS = "success"  # converged, feasible
    ACCEPTABLE = "acceptable"  # not converged (iteration cap) but feasible within feas_tol
    INFEASIBLE = "infeasible"  # stopped with a constraint violation above feas_tol
    TIMEOUT = "timeout"  # exceeded max_wall_s
    UNREACHABLE = "unreachable"  # the reachability pre-check failed: not solved
    NUMERICAL_ERROR = "numerical_error"  # non-finite output
    EXCEPTION = "exception"  # CasADi raised; the instance is rebuilt


_OK = (SolveStatus.SUCCESS, SolveStatus.ACCEPTABLE)
_DEFAULTS = SQPConfig()  # the one source of the solver's defaults
GN_REGULARIZATION = 1e-4


@dataclass(frozen=True)
class SolveResult:
    """One solve. ``plan`` is None unless the solver returned finite numbers."""

    status: SolveStatus
    plan: Plan | None
    objective: float
    constraint_violation: float
    iterations: int
    solve_time_s: float
    mode: str  # "left" / "right": sign of the head's lateral offset from the carriage at t_f
    solver: str = ""
    lam_g: np.ndarray | None = None  # multipliers, for warm starts
    lam_x: np.ndarray | None = None
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status in _OK and self.plan is not None


@dataclass(frozen=True)
class SolverOptions:
    """Options of one solver instance (all solvers share the NLP).

    Defaults are :class:`~controllers.sqp.config.SQPConfig`'s, except ``max_wall_s``: direct
    users (tests, benchmarks) get a loose 50 ms cap; the controller passes its own
    (``controller.solver_options``).
    """

    name: str = _DEFAULTS.solver  # one of SOLVERS
    qpsol: str = _DEFAULTS.qpsol  # sqp only, one of QP_SOLVERS: "auto" = daqp with the exact Hessian, else qpoases
    hessian: str = _DEFAULTS.hessian  # sqp only, one of HESSIANS: "auto" = exact at N = 1, else Gauss-Newton
    max_iter: int = _DEFAULTS.max_iter
    max_iter_ls: int = _DEFAULTS.max_iter_ls
    tol: float = _DEFAULTS.tol  # sqp: tol_du (tol_pr = feas_tol / 100); ipopt/fatrop: tol
    feas_tol: float = _DEFAULTS.feas_tol  # max constraint violation of a usable plan
    max_wall_s: float = 0.05
    compile: bool = _DEFAULTS.compile
    cache_dir: str = _DEFAULTS.cache_dir  # "" -> $AGILE_CACHE or ~/.cache/agile_catching
    cflags: str = "-O1"

    def validate(self) -> None:
        for field, value, options in (("solver", self.name, SOLVERS), ("qpsol", self.qpsol, QP_SOLVERS),
                                      ("hessian", self.hessian, HESSIANS)):
            if value not in options:
                raise ValueError(f"{field} must be one of {list(options)}, got {value!r}")
        if not (1 <= self.max_iter <= 10_000):
            raise ValueError(f"max_iter must be in [1, 10000], got {self.max_iter}")


# --------------------------------------------------------------------------------------------
# compiled code cache
# --------------------------------------------------------------------------------------------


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


_BUILD_LOCK = threading.Lock()


@contextmanager
def _quiet_stdout() -> Iterator[None]:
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
        if so.exists():
            return so
        with _quiet_stdout():
            S = ca.nlpsol("gen", plugin, problem.nlp, solver_opts)
        name = f"catch_{plugin}_{key}_{os.getpid()}_{threading.get_ident()}"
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
                return None
            os.replace(out, so)
        except (OSError, RuntimeError):
            return None
        finally:
            shutil.rmtree(tmpdir, ignore_errors=True)
    return so


# --------------------------------------------------------------------------------------------
# one solver instance
# --------------------------------------------------------------------------------------------


def lateral_mode(offset: float) -> str:
    return "left" if offset >= 0.0 else "right"


class CatchSolver:
    """One NLP solver for ``problem`` (see the module docstring). Not thread-safe: one caller."""

    def __init__(self, problem: CatchProblem, options: SolverOptions | None = None):
        self.problem = problem
        self.options = options or SolverOptions()
        self.options.validate()
        o = self.options
        self.hessian = ("exact" if problem.n == 1 else "gauss-newton") if o.hessian == "auto" else o.hessian
        if o.name == "sqp" and self.hessian == "exact" and problem.n > 1:
            raise ValueError(
                "hessian='exact' needs n_stages == 1: CasADi's eigen-clip convexification does not "
                "converge on the dense (8N x 8N) Hessian block for N > 1; use 'gauss-newton' or 'auto'"
            )
        self.qpsol = ("daqp" if self.hessian == "exact" else "qpoases") if o.qpsol == "auto" else o.qpsol
        self.library: Path | None = None
        self.compiled = False
        self.n_rebuilds = 0
        self._broken = False
        self._fn: ca.Function | None = None
        self._build()

    # -- construction -------------------------------------------------------------------------
    def _plugin_and_opts(self) -> tuple[str, dict, dict]:
        o = self.options
        common = {"print_time": False, "error_on_fail": False, "calc_lam_p": False}
        if o.name == "sqp":
            qpsol = self.qpsol
            opts = {
                **common,
                "qpsol": qpsol,
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "max_iter": o.max_iter,
                "max_iter_ls": o.max_iter_ls,
                "tol_pr": 0.01 * o.feas_tol,  # primal: well inside the usability check
                "tol_du": o.tol,  # dual: GN converges linearly; 1e-6 keeps gaps < 1e-7
                "min_step_size": 1e-12,
            }
            if qpsol == "qpoases":
                opts["qpsol_options"] = {"printLevel": "none", "error_on_fail": False, "sparse": False}
            elif qpsol == "qrqp":
                opts["qpsol_options"] = {"print_iter": False, "print_header": False, "error_on_fail": False}
            elif qpsol == "osqp":
                opts["qpsol_options"] = {"error_on_fail": False, "osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "polish": True}}
            else:
                opts["qpsol_options"] = {"error_on_fail": False}
            hessian = self.hessian
            key = {"hessian": hessian, "qpsol": qpsol}
            if hessian == "exact":
                opts.update(hessian_approximation="exact", convexify_strategy="eigen-clip", convexify_margin=1e-6, max_iter_eig=200)
            else:
                opts["hess_lag"] = self._gauss_newton_hessian()
                key["hess_lag"] = hashlib.sha256(opts["hess_lag"].serialize().encode()).hexdigest()[:16]
                opts["hessian_approximation"] = "exact"
            return "sqpmethod", opts, key
        if o.name == "ipopt":
            opts = {
                **common,
                "ipopt": {
                    "print_level": 0,
                    "sb": "yes",
                    "tol": o.tol,
                    "constr_viol_tol": o.tol,
                    "max_iter": o.max_iter,
                    **({"max_wall_time": o.max_wall_s} if math.isfinite(o.max_wall_s) else {}),
                    "mu_strategy": "adaptive",
                },
            }
            return "ipopt", opts, {}
        opts = {**common, "structure_detection": "none", "fatrop": {"print_level": 0, "max_iter": o.max_iter, "tol": o.tol}}
        return "fatrop", opts, {}

    def _gauss_newton_hessian(self) -> ca.Function:
        """PD Lagrangian Hessian from the problem's least-squares structure.

        ``2 J_r^T J_r`` (objective residuals, incl. the orientation term written as
        1/2 ||y - v_n||^2) ``+ max(lam_pos, 0) 2 J_p^T J_p + max(-lam_ori, 0) J_o^T J_o`` (the
        two curved endpoint constraints, also sums of squares). Only the residual-weighted
        second derivatives are dropped; they vanish as the catch errors do. A small
        Levenberg-Marquardt term (``GN_REGULARIZATION`` I) makes it positive definite: the
        stage durations enter the residuals only through t_f, so their splits carry no
        curvature (dense active-set QP solvers such as DAQP need a PD Hessian).
        """
        pb = self.problem
        w, p = pb.w_sym, pb.p_sym
        jacs = ca.Function(
            "gn_jacobians",
            [w, p],
            [ca.jacobian(pb.ls_residual, w), ca.jacobian(pb.gn_position_residual, w), ca.jacobian(pb.gn_orientation_residual, w)],
        )
        # MX outer layer: the J^T J products become dense mat-mat loops in the generated C
        # (an SX product of two symbolic Jacobians expands into a graph 10x slower to run)
        w = ca.MX.sym("x", pb.n_w)
        p = ca.MX.sym("p", pb.p_sym.shape[0])
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", pb.n_g)
        Jr, Jp, Jo = jacs(w, p)
        n_w = pb.n_w
        H = (
            lam_f * (2 * ca.mtimes(Jr.T, Jr) + GN_REGULARIZATION * ca.DM.eye(n_w))
            + ca.fmax(lam_g[pb.row_catch_position], 0) * 2 * ca.mtimes(Jp.T, Jp)
            + ca.fmax(-lam_g[pb.row_catch_orientation], 0) * ca.mtimes(Jo.T, Jo)
        )
        return ca.Function("nlp_hess_l", [w, p, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    def _build(self) -> None:
        plugin, opts, key = self._plugin_and_opts()
        self._plugin = plugin
        src: Any = self.problem.nlp
        if self.options.compile and self.library is None:
            self.library = compiled_library(self.problem, plugin, opts, key, self.options.cflags, self.options.cache_dir)
        if self.library is not None:
            src = str(self.library)
        with _quiet_stdout():
            try:
                self._fn = ca.nlpsol(f"catch_{self.options.name}", plugin, src, opts)
                self.compiled = self.library is not None
            except RuntimeError:  # a stale / incompatible library: fall back to the SX oracle
                self.library = None
                self.compiled = False
                self._fn = ca.nlpsol(f"catch_{self.options.name}", plugin, self.problem.nlp, opts)
        self._broken = False
        pb = self.problem
        names_in = self._fn.name_in()
        order = ["x0", "p", "lbx", "ubx", "lbg", "ubg", "lam_x0", "lam_g0"]
        if names_in != order:  # CasADi's nlpsol input order, checked once
            raise RuntimeError(f"unexpected nlpsol inputs {names_in}")
        self._out_names = self._fn.name_out()
        self._lbg, self._ubg = pb.lbg, pb.ubg
        self._dm_lbw, self._dm_ubw = ca.DM(pb.lbw), ca.DM(pb.ubw)
        self._dm_lbg, self._dm_ubg = ca.DM(pb.lbg), ca.DM(pb.ubg)
        self._zero_x, self._zero_g = ca.DM.zeros(pb.n_w), ca.DM.zeros(pb.n_g)

    def rebuild(self) -> None:
        self.n_rebuilds += 1
        self._build()

    @property
    def broken(self) -> bool:
        return self._broken

    # -- solving -------------------------------------------------------------------------------
    def solve(
        self,
        p: np.ndarray,
        w0: np.ndarray,
        lam_g0: np.ndarray | None = None,
        lam_x0: np.ndarray | None = None,
        lbg: np.ndarray | None = None,
        ubg: np.ndarray | None = None,
    ) -> SolveResult:
        """Solve from ``w0``; never raises (a CasADi exception is a result, and rebuilds)."""
        if self._broken:
            self.rebuild()
        pb = self.problem
        # NumPy arrays go straight into call() (converted in C++); wrapping them in ca.DM in
        # Python costs ~16 us each
        args = [
            np.clip(w0, pb.lbw, pb.ubw),
            np.asarray(p, dtype=float),
            self._dm_lbw,
            self._dm_ubw,
            self._dm_lbg if lbg is None else np.asarray(lbg, dtype=float),
            self._dm_ubg if ubg is None else np.asarray(ubg, dtype=float),
            self._zero_x if lam_x0 is None else np.asarray(lam_x0, dtype=float),
            self._zero_g if lam_g0 is None else np.asarray(lam_g0, dtype=float),
        ]
        t_start = time.perf_counter()
        try:
            out = self._fn.call(args)
        except Exception as exc:  # noqa: BLE001 - CasADi raises RuntimeError; anything is a failure
            elapsed = time.perf_counter() - t_start
            self._broken = True
            return SolveResult(SolveStatus.EXCEPTION, None, math.nan, math.inf, 0, elapsed, "", self.options.name, message=f"{type(exc).__name__}: {exc}"[:300])
        sol = dict(zip(self._out_names, out))
        lbg_ = self._lbg if lbg is None else lbg
        ubg_ = self._ubg if ubg is None else ubg
        elapsed = time.perf_counter() - t_start
        try:
            st = self._fn.stats()
            iters = int(st.get("iter_count", -1))
            solver_ok = bool(st.get("success", False))
            msg = str(st.get("return_status", ""))
        except Exception:  # noqa: BLE001 - CasADi cannot even report: the QP failed hard
            iters, solver_ok, msg = -1, False, "stats unavailable (QP failure)"
            self._broken = True
        w = sol["x"].full().ravel()
        f = float(sol["f"])
        if not (np.all(np.isfinite(w)) and math.isfinite(f)):
            self._broken = True
            return SolveResult(SolveStatus.NUMERICAL_ERROR, None, math.nan, math.inf, iters, elapsed, "", self.options.name, message=msg)
        g = sol["g"].full().ravel()
        viol = float(max(np.max(lbg_ - g, initial=0.0), np.max(g - ubg_, initial=0.0), np.max(pb.lbw - w, initial=0.0), np.max(w - pb.ubw, initial=0.0), 0.0))
        feasible = viol <= self.options.feas_tol
        if elapsed > self.options.max_wall_s:
            status = SolveStatus.TIMEOUT
        elif feasible and solver_ok:
            status = SolveStatus.SUCCESS
        elif feasible:
            status = SolveStatus.ACCEPTABLE
        else:
            status = SolveStatus.INFEASIBLE
        plan = pb.plan_from_w(w, p)
        offset = float(g[pb.mode_row])
        return SolveResult(
            status,
            plan,
            f,
            viol,
            iters,
            elapsed,
            lateral_mode(offset),
            self.options.name,
            sol["lam_g"].full().ravel(),
            sol["lam_x"].full().ravel(),
            msg,
        )


# --------------------------------------------------------------------------------------------
# the planner: reachability, guesses, multi-start, warm-started re-plans
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlannerOptions:
    mode_offset_m: float = _DEFAULTS.mode_offset_m  # |p_h.y - q[0]| pinned in the left / right multi-start solves
    guess_catch_x_m: float = 0.20  # catch-point x the first-plan guess aims at
    min_lead_s: float = 0.10  # earliest catch: this long after t0
    reach_samples: int = 48
    seed_modes_from_free: bool = True  # left/right solves start from the free solution


class CatchPlanner:
    """First plans (multi-start) and re-plans (warm start) for one :class:`CatchProblem`.

    First-plan guesses come from *nominal catches* solved once at construction (a throw down
    the middle, solved free and with the mode pinned left / right, from home with the wrist
    rolled toward each side): for a new throw the nominal final configuration is translated
    along the rail so the head is at the predicted ball's lateral position (the arm's
    kinematics do not depend on the rail position), and the guessed catch time is when the
    predicted ball reaches the nominal catch x. A guess then costs microseconds instead of an
    IK solve, and the SQP starts inside the right basin.
    """

    WRIST_BIAS = {
        "free": np.zeros(N_Q),
        # forearm roll A4 and flange roll A6 (and a little A1) turned toward the side
        "left": np.array([0.0, 0.1, 0.0, 0.0, 0.3, 0.0, 0.2]),
        "right": np.array([0.0, -0.1, 0.0, 0.0, -0.3, 0.0, -0.2]),
    }
    NOMINAL_RELEASE = (np.array([3.9, 0.0, 0.35]), np.array([-4.5, 0.0, 5.3]))

    def __init__(
        self,
        robot: Any,
        problem: CatchProblem,
        solver: CatchSolver,
        options: PlannerOptions | None = None,
        seed_planner: "CatchPlanner | None" = None,
    ):
        self.robot = robot
        self.problem = problem
        self.solver = solver
        self.options = options or PlannerOptions()
        # N > 1: first plans are seeded by an N = 1 planner's multi-start (continuation): the
        # N-stage NLP has more local minima, and its best basin is the one around the
        # single-stage optimum re-timed into N equal stages.
        self.seed_planner = seed_planner
        self.ws = robot.workspace()
        self._rail_lo = float(robot.q_min[0]) + 0.02
        self._rail_hi = float(robot.q_max[0]) - 0.02
        self.nominal: dict[str, tuple[np.ndarray, float, float]] = {}
        self._build_nominal()

    def _simple_guess(self, which: str, p_catch: np.ndarray) -> np.ndarray:
        q = np.asarray(self.robot.home, dtype=float) + self.WRIST_BIAS[which]
        d = {"free": 0.0, "left": 1.5, "right": -1.5}[which] * self.options.mode_offset_m
        q[0] = float(np.clip(p_catch[1] - d, self._rail_lo, self._rail_hi))
        return np.clip(q, self.robot.q_min, self.robot.q_max)

    def _build_nominal(self) -> None:
        pb = self.problem
        p0, v0 = self.NOMINAL_RELEASE
        ball = BallPrediction(0.0, _ballistic(p0, v0))
        home = np.asarray(self.robot.home, dtype=float)
        t_c = (p0[0] - self.options.guess_catch_x_m) / -v0[0]
        p_c, _ = ball.at(t_c)
        p = pb.params(home, np.zeros(N_Q), 0.0, ball)
        for which in ("free", "left", "right"):
            lbg, ubg = pb.mode_bounds(which, self.options.mode_offset_m)
            res = self.solver.solve(p, pb.guess_to(home, np.zeros(N_Q), self._simple_guess(which, p_c), t_c), lbg=lbg, ubg=ubg)
            if res.ok:
                q_f = res.plan.q_f
                p_h, _ = self.robot.fk(q_f)
                self.nominal[which] = (q_f.copy(), float(p_h[1] - q_f[0]), float(p_h[0]))

    def set_cost_weights(self, weights: CostWeights) -> None:
        """New objective weights (NLP parameters) for this planner and its seed planner; the
        nominal catches the first-plan guesses come from are re-solved (three solves; no
        rebuild, no new compiled code)."""
        self.problem.set_weights(weights)
        if self.seed_planner is not None:
            self.seed_planner.set_cost_weights(weights)
        self.nominal = {}
        self._build_nominal()

    def guess_q(self, which: str, p_catch: np.ndarray) -> np.ndarray:
        """Joint guess for a head at ``p_catch`` (world) in mode ``which``."""
        if which not in self.nominal:
            return self._simple_guess(which, p_catch)
        q_f, d, _ = self.nominal[which]
        q = q_f.copy()
        q[0] = float(np.clip(p_catch[1] - d, self._rail_lo, self._rail_hi))
        return q

    # -- reachability --------------------------------------------------------------------------
    def reach_window(self, ball: BallPrediction, t0: float) -> tuple[np.ndarray, np.ndarray]:
        """Sample times in [t0 + min_lead, t0 + horizon] at which the predicted ball is in the
        coarse workspace (``robot.workspace()``), and the ball positions there."""
        ws = self.ws
        o = self.options
        ts = t0 + np.linspace(o.min_lead_s, self.problem.spec.horizon_max_s, o.reach_samples)
        p, _ = ball.at(ts)
        y_c = np.clip(p[:, 1], ws.rail_min_y, ws.rail_max_y)
        dist = np.sqrt((p[:, 0] - ws.shoulder_x) ** 2 + (p[:, 1] - y_c) ** 2 + (p[:, 2] - ws.shoulder_z) ** 2)
        ok = (dist >= ws.reach_min_m) & (dist <= ws.reach_max_m) & (p[:, 0] >= ws.x_min_m) & (p[:, 2] >= ws.z_min_m)
        return ts[ok], p[ok]

    def catch_guess(self, ball: BallPrediction, t0: float) -> tuple[float, np.ndarray] | None:
        """(t_c, p_c): the in-reach sample nearest the nominal catch x, or None (unreachable)."""
        ts, ps = self.reach_window(ball, t0)
        if ts.size == 0:
            return None
        x_c = self.nominal["free"][2] if "free" in self.nominal else self.options.guess_catch_x_m
        i = int(np.argmin(np.abs(ps[:, 0] - x_c)))
        return float(ts[i]), ps[i]

    # -- plans ---------------------------------------------------------------------------------
    def _unreachable(self, t_start: float) -> SolveResult:
        return SolveResult(SolveStatus.UNREACHABLE, None, math.nan, math.inf, 0, time.perf_counter() - t_start, "", self.solver.options.name, message="ball path misses the workspace")

    def first_plan(self, q0: np.ndarray, qd0: np.ndarray, t0: float, ball: BallPrediction) -> tuple[SolveResult, list[SolveResult]]:
        """Multi-start over the two catch modes; returns (best usable, all candidates).

        1. free: the neutral nominal guess, mode unconstrained;
        2. left / right: the same NLP with the mode pinned (``p_h.y - q[0] >= +mode_offset_m``
           resp. ``<= -mode_offset_m``), started from the free solution (5-7 iterations
           instead of ~10 cold); if that fails, or the free solve failed, from the cold guess
           with the wrist (A4, A6, a little A1) rolled toward that side.
        The best usable candidate (lowest objective) wins; its ``mode`` is the sign of the
        head's lateral offset from the carriage at t_f. For N > 1 the N = 1 seed planner's
        best plan is lifted first (continuation) and the multi-start only runs if that fails.
        ``solve_time_s`` of the returned result is the whole multi-start's wall time.
        """
        t_start = time.perf_counter()
        guess = self.catch_guess(ball, t0)
        if guess is None:
            r = self._unreachable(t_start)
            return r, [r]
        t_c, p_c = guess
        pb = self.problem
        p = pb.params(q0, qd0, t0, ball)
        cands: list[SolveResult] = []
        if self.seed_planner is not None:
            _, seeds = self.seed_planner.first_plan(q0, qd0, t0, ball)
            order = sorted((c for c in seeds if c.ok), key=lambda c: c.objective)
            for c in order:  # lift the best single-stage plan; the next one only if it fails
                w0 = pb.guess_to(q0, qd0, c.plan.q_f, c.plan.t_f - t0)
                cands.append(self.solver.solve(p, w0))
                if cands[-1].ok:
                    break
        if not any(c.ok for c in cands):
            free: SolveResult | None = None
            for which in ("free", "left", "right"):
                if free is not None and free.ok and self.options.seed_modes_from_free:
                    # the mode-pinned solves start next to the free optimum, wrist rolled
                    # toward their side: a few iterations instead of a cold start
                    w0 = free.plan.w()
                else:
                    w0 = pb.guess_to(q0, qd0, self.guess_q(which, p_c), t_c - t0)
                lbg, ubg = pb.mode_bounds(which, self.options.mode_offset_m)
                res = self.solver.solve(p, w0, lbg=lbg, ubg=ubg)
                if which != "free" and not res.ok and free is not None and free.ok and self.options.seed_modes_from_free:
                    w0 = pb.guess_to(q0, qd0, self.guess_q(which, p_c), t_c - t0)  # cold retry
                    res = _best([res, self.solver.solve(p, w0, lbg=lbg, ubg=ubg)])
                cands.append(res)
                if which == "free":
                    free = res
        best = _best(cands)
        total = time.perf_counter() - t_start
        best = _with_time(best, total)
        return best, cands

    def replan(self, q0: np.ndarray, qd0: np.ndarray, t0: float, ball: BallPrediction, previous: SolveResult) -> SolveResult:
        """Warm start from ``previous`` (its profile re-expressed from t0, its multipliers)."""
        t_start = time.perf_counter()
        pb = self.problem
        if previous.plan is None:
            best, _ = self.first_plan(q0, qd0, t0, ball)
            return best
        p = pb.params(q0, qd0, t0, ball)
        w0 = pb.shift_guess(previous.plan, t0)
        res = self.solver.solve(p, w0, previous.lam_g, previous.lam_x)
        if not res.ok and res.status != SolveStatus.EXCEPTION:
            # second chance: the shifted plan without multipliers (cold duals)
            res2 = self.solver.solve(p, w0)
            res = _best([res, res2])
        return _with_time(res, time.perf_counter() - t_start)


def _ballistic(p0: np.ndarray, v0: np.ndarray) -> np.ndarray:
    from controllers.sqp.problem import ballistic_coefficients

    return ballistic_coefficients(p0, v0)


def _best(cands: list[SolveResult]) -> SolveResult:
    ok = [c for c in cands if c.ok]
    if ok:
        return min(ok, key=lambda c: c.objective)
    with_plan = [c for c in cands if c.plan is not None]
    if with_plan:
        return min(with_plan, key=lambda c: c.constraint_violation)
    return cands[0]


def _with_time(r: SolveResult, total: float) -> SolveResult:
    from dataclasses import replace

    return replace(r, solve_time_s=total)
