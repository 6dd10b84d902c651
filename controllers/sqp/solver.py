"""One solver instance for the catching NLP, built from :class:`~controllers.sqp.problem.CatchProblem`.

* ``sqp`` (the main solver): CasADi ``sqpmethod`` with a dense active-set QP solver, the NLP
  functions generated as C and compiled at start-up (:mod:`controllers.sqp.codegen`), a line
  search allowed ``max_iter_ls`` (default 20; CasADi's default of 3 stalls on the endpoint
  constraint's curvature). Hessian ``auto``: at N = 1 the exact Lagrangian Hessian convexified
  by eigenvalue clipping (``convexify_strategy=eigen-clip``) with DAQP as QP solver (the QP has
  8 variables; DAQP solves it in ~6 us vs ~24 us for qpOASES); at N > 1 a Gauss-Newton Hessian
  (see :meth:`CatchSolver._gauss_newton_hessian`) with qpOASES. Why not eigen-clip at N > 1:
  CasADi 3.8's symmetric-QR eigensolver (casadi_cvx) does not converge on the dense 24 x 24
  block of the single-shooting Hessian (the nlpsol call fails before the first QP; even
  ``max_iter_eig`` = 2000 fails at N = 2), and "regularize" (Gershgorin shift) needs 60+
  iterations. Numbers: ``benchmarks/sqp_solve.py`` -> ``benchmarks/results/sqp_solve.json``.
* ``ipopt``: the reference optimum (tight tolerance), same functions.
* ``fatrop``: CasADi's fatrop interface without structure detection (single shooting has no
  stage structure to exploit); robust, slower here.

Failures
    Every call returns a :class:`~controllers.sqp.results.SolveResult`; nothing raises. A plan is
    only returned as usable (``result.ok``) when its constraint violation, re-evaluated here, is
    within ``feas_tol``. An exception inside CasADi, or non-finite output, marks the instance
    broken: it is rebuilt before the next call (qpOASES keeps internal state between calls; a
    hard failure can leave it unusable, which then shows up as CasADi being unable even to
    report its stats).

Wall time
    ``sqpmethod`` has no time limit option, and a Python iteration callback would cost as much
    as an iteration, so its time is capped by ``max_iter`` (sized so ``max_iter`` iterations fit
    the budget) and checked afterwards: a solve longer than ``max_wall_s`` is ``TIMEOUT`` (the
    plan is attached but not ``ok``). IPOPT gets ``max_wall_time`` natively.

The planner that uses a solver (multi-start, warm starts) is :mod:`controllers.sqp.planner`.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from controllers.sqp.codegen import compiled_library, quiet_stdout
from controllers.sqp.config import HESSIANS, QP_SOLVERS, SOLVERS, SQPConfig
from controllers.sqp.problem import CatchProblem
from controllers.sqp.results import SolveResult, SolveStatus, lateral_mode
from harness.validation import require_choice, require_range

__all__ = ["SolverOptions", "CatchSolver", "GN_REGULARIZATION"]

_DEFAULTS = SQPConfig()  # the one source of the solver's defaults
GN_REGULARIZATION = 1e-4
_NLPSOL_INPUTS = ["x0", "p", "lbx", "ubx", "lbg", "ubg", "lam_x0", "lam_g0"]  # CasADi's order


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
        require_choice("solver", self.name, SOLVERS)
        require_choice("qpsol", self.qpsol, QP_SOLVERS)
        require_choice("hessian", self.hessian, HESSIANS)
        require_range("max_iter", self.max_iter, 1, 10_000, integral=True)


@dataclass(frozen=True)
class _Outputs:
    """What one nlpsol call returned, before it is judged."""

    w: np.ndarray
    objective: float
    g: np.ndarray
    lam_g: Any
    lam_x: Any
    iterations: int
    converged: bool
    message: str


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
        """(CasADi plugin, its options, the extra code-relevant key of the compiled library)."""
        common = {"print_time": False, "error_on_fail": False, "calc_lam_p": False}
        if self.options.name == "sqp":
            return self._sqpmethod_options(common)
        if self.options.name == "ipopt":
            return "ipopt", self._ipopt_options(common), {}
        o = self.options
        opts = {**common, "structure_detection": "none", "fatrop": {"print_level": 0, "max_iter": o.max_iter, "tol": o.tol}}
        return "fatrop", opts, {}

    def _sqpmethod_options(self, common: dict) -> tuple[str, dict, dict]:
        o = self.options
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
            "qpsol_options": _qp_solver_options(qpsol),
        }
        key = {"hessian": self.hessian, "qpsol": qpsol}
        if self.hessian == "exact":
            opts.update(hessian_approximation="exact", convexify_strategy="eigen-clip", convexify_margin=1e-6, max_iter_eig=200)
        else:
            opts["hess_lag"] = self._gauss_newton_hessian()
            key["hess_lag"] = hashlib.sha256(opts["hess_lag"].serialize().encode()).hexdigest()[:16]
            opts["hessian_approximation"] = "exact"
        return "sqpmethod", opts, key

    def _ipopt_options(self, common: dict) -> dict:
        o = self.options
        return {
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
        src: Any = self.problem.nlp
        if self.options.compile and self.library is None:
            self.library = compiled_library(self.problem, plugin, opts, key, self.options.cflags, self.options.cache_dir)
        if self.library is not None:
            src = str(self.library)
        with quiet_stdout():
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
        if names_in != _NLPSOL_INPUTS:  # CasADi's nlpsol input order, checked once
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
        """Solve from ``w0`` (n_w,) with parameters ``p``; optional warm-start multipliers and
        constraint bounds (n_g,). Never raises (a CasADi exception is a result, and rebuilds)."""
        if self._broken:
            self.rebuild()
        args = self._call_args(p, w0, lam_g0, lam_x0, lbg, ubg)
        t_start = time.perf_counter()
        try:
            out = self._fn.call(args)
        except Exception as exc:  # noqa: BLE001 - CasADi raises RuntimeError; anything is a failure
            elapsed = time.perf_counter() - t_start
            self._broken = True
            return SolveResult(SolveStatus.EXCEPTION, None, math.nan, math.inf, 0, elapsed, "", self.options.name, message=f"{type(exc).__name__}: {exc}"[:300])
        sol = dict(zip(self._out_names, out))
        elapsed = time.perf_counter() - t_start
        outputs = self._read_outputs(sol)
        if not (np.all(np.isfinite(outputs.w)) and math.isfinite(outputs.objective)):
            self._broken = True
            return SolveResult(SolveStatus.NUMERICAL_ERROR, None, math.nan, math.inf, outputs.iterations, elapsed, "", self.options.name, message=outputs.message)
        return self._judge(outputs, p, elapsed, self._lbg if lbg is None else lbg, self._ubg if ubg is None else ubg)

    def _call_args(self, p, w0, lam_g0, lam_x0, lbg, ubg) -> list:
        # NumPy arrays go straight into call() (converted in C++); wrapping them in ca.DM in
        # Python costs ~16 us each
        pb = self.problem
        return [
            np.clip(w0, pb.lbw, pb.ubw),
            np.asarray(p, dtype=float),
            self._dm_lbw,
            self._dm_ubw,
            self._dm_lbg if lbg is None else np.asarray(lbg, dtype=float),
            self._dm_ubg if ubg is None else np.asarray(ubg, dtype=float),
            self._zero_x if lam_x0 is None else np.asarray(lam_x0, dtype=float),
            self._zero_g if lam_g0 is None else np.asarray(lam_g0, dtype=float),
        ]

    def _read_outputs(self, sol: dict) -> _Outputs:
        try:
            st = self._fn.stats()
            iters = int(st.get("iter_count", -1))
            solver_ok = bool(st.get("success", False))
            msg = str(st.get("return_status", ""))
        except Exception:  # noqa: BLE001 - CasADi cannot even report: the QP failed hard
            iters, solver_ok, msg = -1, False, "stats unavailable (QP failure)"
            self._broken = True
        return _Outputs(sol["x"].full().ravel(), float(sol["f"]), sol["g"].full().ravel(), sol["lam_g"], sol["lam_x"], iters, solver_ok, msg)

    def _judge(self, out: _Outputs, p: np.ndarray, elapsed: float, lbg: np.ndarray, ubg: np.ndarray) -> SolveResult:
        """The status of finite solver output: feasibility re-checked here, then wall time."""
        pb, w, g = self.problem, out.w, out.g
        viol = float(max(np.max(lbg - g, initial=0.0), np.max(g - ubg, initial=0.0), np.max(pb.lbw - w, initial=0.0), np.max(w - pb.ubw, initial=0.0), 0.0))
        feasible = viol <= self.options.feas_tol
        if elapsed > self.options.max_wall_s:
            status = SolveStatus.TIMEOUT
        elif feasible and out.converged:
            status = SolveStatus.SUCCESS
        elif feasible:
            status = SolveStatus.ACCEPTABLE
        else:
            status = SolveStatus.INFEASIBLE
        return SolveResult(
            status,
            pb.plan_from_w(w, p),
            out.objective,
            viol,
            out.iterations,
            elapsed,
            lateral_mode(float(g[pb.mode_row])),
            self.options.name,
            out.lam_g.full().ravel(),
            out.lam_x.full().ravel(),
            out.message,
        )


def _qp_solver_options(qpsol: str) -> dict:
    """Quiet, non-raising options of the QP solver inside sqpmethod."""
    if qpsol == "qpoases":
        return {"printLevel": "none", "error_on_fail": False, "sparse": False}
    if qpsol == "qrqp":
        return {"print_iter": False, "print_header": False, "error_on_fail": False}
    if qpsol == "osqp":
        return {"error_on_fail": False, "osqp": {"verbose": False, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000, "polish": True}}
    return {"error_on_fail": False}
