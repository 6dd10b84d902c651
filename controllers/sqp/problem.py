"""The catching NLP, defined once: objective and constraints (paper Secs. 2-3).

:class:`CatchProblem` is the parametric NLP ``min_w f(w; p)  s.t.  lbg <= g(w; p) <= ubg`` built
with CasADi SX from ``harness.robot``'s ``casadi_fk`` / ``casadi_jacobian`` (the only robot
description). Single shooting: the decision vector is the N stage controls
``w = (u[0], ..., u[N-1])``, ``u[k] = (dqd[k] (7), dt[k])``; the states ``x[k] = (q[k], qd[k], t[k])``
are eliminated by rolling out :func:`~controllers.sqp.stages.stage_dynamics` from the parameters
``(q0, qd0, t0)``. With N <= 3 the dense QP has <= 24 variables, which is what a dense
active-set QP solver (qpOASES) is best at. The ball prediction enters as polynomial
coefficients (:mod:`controllers.sqp.ball_polynomial`).

Constraints (all with constant bounds, so the NLP structure never changes):

1. acceleration: ``|dqd[k]| <= qdd_a dt[k]``, as two linear rows per joint;
2. velocity at the stage values ``qd[k+1]``, k = 0..N-1 (qd[0] is a parameter);
3. position at the stage endpoints ``q[k+1]``;
4. position at the interior extremum (Case 2, :func:`~controllers.sqp.stages.stage_position_extrema`);
5. terminal braking (beyond the paper): ``q_lo <= q_f + qd_f |qd_f| / (2 qdd_a) <= q_hi``, the
   arm can brake to rest from the catch state inside its limits, so the cradle never meets a
   limit at speed (without it ~half the hand-lob cradles hit a3's limit and stopped it within
   one tick, an acceleration violation);
6. horizon: ``t_f - t0 in [dt_min, horizon_max_s]``;
7. endpoint (eq. end_constraints): ``||p_h - p_o_hat(t_f)||^2 <= eps_p^2`` (squared: smooth)
   and ``(R_h e2)^T v_hat / ||v_hat|| >= cos eps_r``;
8. bounds ``dt[k] >= dt_min > 0`` (no zero-length stage: keeps the stage map regular).

Objective (eq. ocp_obj_dt):  ``sum_k (lam dt[k] + ||dqd[k]||^2) + Psi``, with
``Psi = w_p psi_p + w_v psi_v`` and ``psi_v = ||R_h^T J_v(q) qd - (0, v_c, 0)||^2``
(eq. term_vel), all evaluated at x[N]. The weights ``(w_p, w_v, lam, v_c)`` are NLP parameters
(``p[LAYOUT.weights]``, :class:`CostWeights`), not constants: one compiled solver serves every
weight setting, which is what lets a tuner try a new candidate without generating C.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import casadi as ca
import numpy as np

from controllers.sqp.ball_polynomial import POLY_DEGREE, BallPrediction, poly_eval
from controllers.sqp.parameters import LAYOUT, CostWeights, ProblemSpec
from controllers.sqp.stages import N_Q, N_U, Plan, stage_dynamics, stage_position_extrema

@dataclass(frozen=True)
class ConstraintBlocks:
    """Row ranges of g, for reporting which constraint is violated."""

    names: tuple[str, ...]
    ranges: tuple[tuple[int, int], ...]

    def first_row(self, name: str) -> int:
        return self.ranges[self.names.index(name)][0]


@dataclass(frozen=True)
class ConstraintBounds:
    """Bounds of the constraint rows g for one solve: ``lower`` and ``upper``, each (n_g,)."""

    lower: np.ndarray
    upper: np.ndarray


@dataclass(frozen=True)
class Evaluation:
    """The NLP functions at one (w, p): ``objective`` f and the constraint rows ``g`` (n_g,)."""

    objective: float
    g: np.ndarray


@dataclass(frozen=True)
class _StageRows:
    """Symbolic pieces of the stage roll-out: the stage cost, the per-stage constraint rows and
    the final state x[N] = (q_f, qd_f, t_f)."""

    cost: Any
    acceleration: list
    velocity: list
    position: list
    extremum: list
    x_final: Any


@dataclass(frozen=True)
class _Terminal:
    """Symbolic endpoint quantities at x[N]: head pose/velocity, predicted ball, costs."""

    p_h: Any
    y_h: Any
    v_h: Any
    p_ball: Any
    v_ball: Any
    v_ball_unit: Any
    dp: Any
    align: Any
    vrel: Any
    psi_p: Any
    psi_v: Any


class CatchProblem:
    """The parametric NLP for an N-stage catch (see the module docstring).

    ``robot`` is a ``harness.robot.RobotModel``; only its limits, ``casadi_fk()`` and
    ``casadi_jacobian()`` are used.
    """

    def __init__(self, robot: Any, spec: ProblemSpec):
        self.spec = spec
        self.weights = CostWeights.of(spec)  # values of p[LAYOUT.weights] in params()
        self.n = spec.n_stages
        self.qdd_a = np.asarray(robot.qdd_max, dtype=float) * spec.acc_scale
        self.qd_max = np.asarray(robot.qd_max, dtype=float) * spec.vel_scale
        self.q_lo = np.asarray(robot.q_min, dtype=float) + spec.q_margin
        self.q_hi = np.asarray(robot.q_max, dtype=float) - spec.q_margin
        self.fk = robot.casadi_fk()
        self.jac = robot.casadi_jacobian()
        self._build()

    # -- construction: named steps ----------------------------------------------------------
    def _build(self) -> None:
        n, sp = self.n, self.spec
        w = ca.SX.sym("w", N_U * n)
        p = ca.SX.sym("p", LAYOUT.size)
        q0, qd0, t0 = p[LAYOUT.q0], p[LAYOUT.qd0], p[LAYOUT.t0]
        coef = ca.reshape(p[LAYOUT.coef], 3, POLY_DEGREE + 1).T  # row j = c_j
        coef_rows = [coef[j, :].T for j in range(POLY_DEGREE + 1)]
        weights = p[LAYOUT.weights]
        w_p, w_v, lam, v_c = (weights[i] for i in range(len(CostWeights.NAMES)))

        stages = self._roll_out(w, ca.vertcat(q0, qd0, t0), lam)
        qf, qdf, tf = stages.x_final[:N_Q], stages.x_final[N_Q : 2 * N_Q], stages.x_final[2 * N_Q]
        end = self._terminal(qf, qdf, tf - p[LAYOUT.stamp], coef_rows, v_c)
        f = stages.cost + w_p * end.psi_p + w_v * end.psi_v
        g = self._stack_constraints(self._constraint_blocks(stages, end, qf, qdf, tf - t0))

        self.w_sym, self.p_sym = w, p
        lbw = np.tile(np.r_[-2 * self.qd_max, sp.dt_min_s], n)
        ubw = np.tile(np.r_[2 * self.qd_max, sp.horizon_max_s], n)
        self.lbw, self.ubw = lbw, ubw
        self.nlp = {"x": w, "p": p, "f": f, "g": g}
        self.fg_fn = ca.Function("catch_fg", [w, p], [f, g])
        # terminal quantities, for reports and tests
        self.terminal_fn = ca.Function(
            "catch_terminal",
            [w, p],
            [qf, qdf, tf, end.p_h, end.y_h, end.p_ball, end.v_ball, end.v_h, ca.sqrt(ca.sumsqr(end.dp)), end.align, end.psi_p, end.psi_v],
            ["w", "p"],
            ["q_f", "qd_f", "t_f", "p_h", "y_h", "p_ball", "v_ball", "v_h", "pos_err", "align", "psi_p", "psi_v"],
        )
        self._gauss_newton_pieces(w, end, w_p, w_v)

    def _roll_out(self, w: Any, x: Any, lam: Any) -> _StageRows:
        """Stage cost ``sum_k lam dt[k] + ||dqd[k]||^2`` and the per-stage rows, rolling x[0] out."""
        f = 0
        g_acc, g_vel, g_pos, g_ext = [], [], [], []
        for k in range(self.n):
            u = w[k * N_U : (k + 1) * N_U]
            dqd, dt = u[:N_Q], u[N_Q]
            f = f + lam * dt + ca.sumsqr(dqd)
            a = ca.DM(self.qdd_a)
            g_acc += [dqd - a * dt, -dqd - a * dt]
            hi, lo = stage_position_extrema(x[:N_Q], x[N_Q : 2 * N_Q], dqd, self.qdd_a)
            g_ext += [hi, lo]
            x = stage_dynamics(x, u, self.qdd_a)
            g_vel.append(x[N_Q : 2 * N_Q])
            g_pos.append(x[:N_Q])
        return _StageRows(f, g_acc, g_vel, g_pos, g_ext, x)

    def _terminal(self, qf: Any, qdf: Any, tau_f: Any, coef_rows: list, v_c: Any) -> _Terminal:
        """Head pose and velocity at the catch, the predicted ball at ``tau_f = t_f - stamp``,
        and the soft terminal costs psi_p, psi_v."""
        ph, Rh = self.fk(qf)
        J = self.jac(qf)
        vh = ca.mtimes(J[0:3, :], qdf)
        yh = Rh[:, 1]
        pb, vb = poly_eval(coef_rows, tau_f)
        vbn = vb / ca.norm_2(vb)
        dp = ph - pb
        align = ca.dot(yh, vbn)
        psi_p = ca.sumsqr(dp) + (1 - align)
        vrel = ca.mtimes(Rh.T, vh) - ca.vertcat(0.0, v_c, 0.0)
        psi_v = ca.sumsqr(vrel)
        return _Terminal(ph, yh, vh, pb, vb, vbn, dp, align, vrel, psi_p, psi_v)

    def _constraint_blocks(self, stages: _StageRows, end: _Terminal, qf: Any, qdf: Any, horizon: Any) -> list:
        """(name, rows, lower, upper) of every constraint block, in g's order."""
        n, sp = self.n, self.spec
        return [
            ("acceleration", ca.vertcat(*stages.acceleration), -np.inf, 0.0),
            ("velocity", ca.vertcat(*stages.velocity), -np.tile(self.qd_max, n), np.tile(self.qd_max, n)),
            ("position", ca.vertcat(*stages.position), np.tile(self.q_lo, n), np.tile(self.q_hi, n)),
            (
                "position_extremum",
                ca.vertcat(*stages.extremum),
                np.concatenate([np.r_[np.full(N_Q, -np.inf), self.q_lo] for _ in range(n)]),
                np.concatenate([np.r_[self.q_hi, np.full(N_Q, np.inf)] for _ in range(n)]),
            ),
            # beyond the paper: from the catch state the arm can still brake to rest at qdd_a inside
            # its position limits, so the cradle that follows never meets a limit at speed
            ("terminal_braking", qf + qdf * ca.fabs(qdf) / (2 * ca.DM(self.qdd_a)), self.q_lo, self.q_hi),
            ("horizon", horizon, sp.dt_min_s * n, sp.horizon_max_s),
            ("catch_position", ca.sumsqr(end.dp), -np.inf, sp.eps_p_m**2),
            ("catch_orientation", end.align, math.cos(sp.eps_r_rad), np.inf),
            # catch mode: the head's lateral offset from the carriage, p_h.y - q[0]; free by
            # default, bounded per solve (bounds are call inputs) to pin a mode in multi-start
            ("mode_offset", end.p_h[1] - qf[0], -np.inf, np.inf),
        ]

    def _stack_constraints(self, blocks: list) -> Any:
        """g = the blocks stacked; sets lbg, ubg (n_g,), :attr:`blocks` and the named rows."""
        gs, lbg, ubg, names, ranges = [], [], [], [], []
        row = 0
        for name, expr, lb, ub in blocks:
            m = expr.shape[0]
            gs.append(expr)
            lbg.append(np.broadcast_to(np.asarray(lb, dtype=float), (m,)))
            ubg.append(np.broadcast_to(np.asarray(ub, dtype=float), (m,)))
            names.append(name)
            ranges.append((row, row + m))
            row += m
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        self.blocks = ConstraintBlocks(tuple(names), tuple(ranges))
        self.mode_row = self.blocks.first_row("mode_offset")
        self.row_catch_position = self.blocks.first_row("catch_position")
        self.row_catch_orientation = self.blocks.first_row("catch_orientation")
        return ca.vertcat(*gs)

    def _gauss_newton_pieces(self, w: Any, end: _Terminal, w_p: Any, w_v: Any) -> None:
        """Residuals for the solver's Gauss-Newton Hessian (option hessian="gauss-newton").

        Every objective term is a sum of squares: 1 - y.v_n = 1/2 ||y - v_n||^2 for unit vectors,
        so f = lam sum dt + ||r(w)||^2 with r = (dqd, sqrt(w_p) dp, sqrt(w_p / 2) (y - v_n),
        sqrt(w_v) vrel). The two curved endpoint constraints are sums of squares too:
        ||dp||^2 <= eps_p^2 and 1/2 ||y - v_n||^2 <= 1 - cos eps_r.
        """
        dqds = ca.vertcat(*[w[k * N_U : k * N_U + N_Q] for k in range(self.n)])
        e_ori = end.y_h - end.v_ball_unit
        self.ls_residual = ca.vertcat(
            dqds, ca.sqrt(w_p) * end.dp, ca.sqrt(w_p / 2.0) * e_ori, ca.sqrt(w_v) * end.vrel
        )
        self.gn_position_residual = end.dp  # g[catch_position] = ||dp||^2
        self.gn_orientation_residual = e_ori  # g[catch_orientation] = 1 - 1/2 ||e_ori||^2

    # -- numeric helpers ----------------------------------------------------------------------
    @property
    def n_w(self) -> int:
        return N_U * self.n

    @property
    def n_g(self) -> int:
        return int(self.lbg.size)

    def params(self, q0: np.ndarray, qd0: np.ndarray, t0: float, ball: BallPrediction) -> np.ndarray:
        """The parameter vector p (LAYOUT.size,) for a plan from (q0, qd0) (7,) at t0 s."""
        p = np.empty(LAYOUT.size)
        p[LAYOUT.q0] = q0
        p[LAYOUT.qd0] = qd0
        p[LAYOUT.t0] = t0
        p[LAYOUT.stamp] = ball.stamp
        p[LAYOUT.coef] = np.asarray(ball.coef, dtype=float).ravel()
        p[LAYOUT.weights] = self.weights.as_array()
        return p

    def set_weights(self, weights: CostWeights) -> None:
        """New objective weights for the following solves (parameters: nothing is rebuilt)."""
        weights.validate()
        self.weights = weights

    def mode_bounds(self, mode: str, offset_m: float) -> ConstraintBounds:
        """Bounds with the catch mode pinned: "left" = p_h.y - q[0] >= offset_m (m),
        "right" = <= -offset_m, "free" = unbounded (the default NLP)."""
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        if mode == "left":
            lbg[self.mode_row] = offset_m
        elif mode == "right":
            ubg[self.mode_row] = -offset_m
        elif mode != "free":
            raise ValueError(f"mode must be 'left', 'right' or 'free', got {mode!r}")
        return ConstraintBounds(lower=lbg, upper=ubg)

    def evaluate(self, w: np.ndarray, p: np.ndarray) -> Evaluation:
        f, g = self.fg_fn(w, p)
        return Evaluation(objective=float(f), g=np.asarray(g).ravel())

    def violation(self, w: np.ndarray, p: np.ndarray) -> float:
        """Max constraint violation (inf-norm over g and the variable bounds)."""
        g = self.evaluate(w, p).g
        v_g = np.maximum(self.lbg - g, g - self.ubg)
        v_w = np.maximum(self.lbw - w, w - self.ubw)
        return float(max(np.max(v_g, initial=0.0), np.max(v_w, initial=0.0), 0.0))

    def violations_by_block(self, w: np.ndarray, p: np.ndarray) -> dict[str, float]:
        g = self.evaluate(w, p).g
        v = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)
        return {nm: float(np.max(v[a:b], initial=0.0)) for nm, (a, b) in zip(self.blocks.names, self.blocks.ranges)}

    def plan_from_w(self, w: np.ndarray, p: np.ndarray) -> Plan:
        return Plan.from_w(w, float(p[LAYOUT.t0]), p[LAYOUT.q0], p[LAYOUT.qd0], self.qdd_a)

    def definition_hash(self, extra: dict | None = None) -> str:
        """Hash of the NLP definition (the expression graphs, bounds, spec) + ``extra`` options."""
        h = hashlib.sha256()
        h.update(self.fg_fn.serialize().encode())
        h.update(ca.Function("ls", [self.w_sym, self.p_sym], [self.ls_residual]).serialize().encode())
        for arr in (self.lbg, self.ubg, self.lbw, self.ubw):
            h.update(np.ascontiguousarray(arr).tobytes())
        static = {k: v for k, v in asdict(self.spec).items() if k not in CostWeights.NAMES}  # weights: parameters
        h.update(json.dumps(static, sort_keys=True).encode())
        h.update(json.dumps(extra or {}, sort_keys=True, default=str).encode())
        h.update(ca.__version__.encode())
        return h.hexdigest()[:20]
