"""The catching problem, defined once: stage dynamics, objective, constraints (paper Secs. 2-3).

Everything the solvers, the planner and the tests use comes from here:

* :func:`stage_dynamics` -- eq. ``stage_dyn``, a pure function of arrays that works on NumPy
  arrays and on CasADi symbols alike (same code path, so the NLP and the tests cannot drift).
* :func:`stage_position_extrema` -- the smooth Case-2 position bound (see below).
* :class:`CatchProblem` -- the parametric NLP ``min_w f(w; p)  s.t.  lbg <= g(w; p) <= ubg``
  built with CasADi SX from ``harness.robot``'s ``casadi_fk`` / ``casadi_jacobian`` (the only
  robot description). Single shooting: the decision vector is the N stage controls
  ``w = (u[0], ..., u[N-1])``, ``u[k] = (dqd[k] (7), dt[k])``; the states
  ``x[k] = (q[k], qd[k], t[k])`` are eliminated by rolling out the stage dynamics from the
  parameters ``(q0, qd0, t0)``. With N <= 3 the dense QP has <= 24 variables, which is what a
  dense active-set QP solver (qpOASES) is best at.
* :class:`Plan` and :func:`decode` -- the solved stage controls and their continuous-time
  bang-off-bang profile, evaluated at any time.

Ball prediction p_o_hat(t) as parameters
    The predictor enters the NLP as a cubic polynomial in tau = t - stamp per axis,
    ``p(tau) = c0 + c1 tau + c2 tau^2 + c3 tau^3``, ``v = dp/dtau``. The paper's ballistic
    predictor is this polynomial *exactly* (c0 = p, c1 = v, c2 = g/2, c3 = 0), so one NLP serves
    both predictors: for ``Predictor("drag")`` the coefficients are a least-squares fit to the
    predictor's RK4 flight over the plausible catch window (:func:`fit_prediction`; a cubic
    fits a 0.8 s lacrosse flight with drag to well under a millimetre).

Constraints (all with constant bounds, so the NLP structure never changes):

1. acceleration: ``|dqd[k]| <= qdd_a dt[k]``, as two linear rows per joint;
2. velocity at the stage values ``qd[k+1]``, k = 0..N-1 (qd[0] is a parameter);
3. position at the stage endpoints ``q[k+1]``;
4. position at the interior extremum (Case 2), see below;
5. terminal braking (beyond the paper): ``q_lo <= q_f + qd_f |qd_f| / (2 qdd_a) <= q_hi``, the
   arm can brake to rest from the catch state inside its limits, so the cradle never meets a
   limit at speed (without it ~half the hand-lob cradles hit a3's limit and stopped it within
   one tick, an acceleration violation);
6. horizon: ``t_f - t0 in [dt_min, horizon_max_s]``;
7. endpoint (eq. end_constraints): ``||p_h - p_o_hat(t_f)||^2 <= eps_p^2`` (squared: smooth)
   and ``(R_h e2)^T v_hat / ||v_hat|| >= cos eps_r``;
8. bounds ``dt[k] >= dt_min > 0`` (no zero-length stage: keeps the stage map regular).

Case 2 written smoothly (the design choice)
    The paper's extremum ``q_hat = q + qd|qd| / (2 qdd_a)`` only applies when the stage
    reverses the joint (``qd (qd + dqd) < 0``); gating it with a branch is discontinuous, and
    enforcing it always ("stopping point inside the limits") is conservative in Case 1. We use
    instead, for the upper limit, with ``s = min(max(-dqd, 0), max(qd, 0))`` (the speed shed
    while still moving up):

        q + (3 s^2 - 2 s^3 / max(qd, eta)) / (2 qdd_a)  <=  q_max

    i.e. ``q + qd^2 H(s/qd) / (2 qdd_a)`` with the smoothstep ``H(r) = 3r^2 - 2r^3``. Properties:
    (i) Case 2 (``-dqd >= qd > 0``, so ``s = qd``): exactly the paper's ``q_hat``;
    (ii) Case 1 (``0 < -dqd < qd``): ``H(r) <= 2r - r^2``, so the value is never above the
    actual end of the deceleration phase, itself <= q[k+1]: the row is redundant there, never
    conservative; (iii) no deceleration (s = 0): ``q <= q_max``, also redundant;
    (iv) it is C^1 everywhere (H(0) = H'(0) = H'(1) = 0 removes the kinks of ``min`` at the
    Case 1/2 switch and at dqd = 0), which SQP needs: the linearisation is consistent across the
    switch, so the active set can move through it without the QP jumping. The lower limit is
    the mirror image. ``eta`` (1e-4) only guards 0/0 at qd = 0; its error is < eta^2/qdd_a.
    The rows are always valid, so no gating variable or integer logic is needed.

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
from dataclasses import asdict, dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from controllers.sqp.config import SQPConfig
from harness.ball import GRAVITY, Predictor

N_Q = 7
N_X = 2 * N_Q + 1  # (q, qd, t)
N_U = N_Q + 1  # (dqd, dt)
POLY_DEGREE = 3  # ball prediction polynomial degree in tau
N_COEF = 3 * (POLY_DEGREE + 1)
ETA = 1e-4  # guards 0/0 in the Case-2 row at qd = 0


# --------------------------------------------------------------------------------------------
# pure array functions (NumPy or CasADi)
# --------------------------------------------------------------------------------------------


def _is_sym(*xs: Any) -> bool:
    return any(isinstance(x, (ca.SX, ca.MX, ca.DM)) for x in xs)


def _cat(parts: list, sym: bool):
    if sym:
        return ca.vertcat(*parts)
    return np.concatenate([np.atleast_1d(np.asarray(p, dtype=float)) for p in parts])


def stage_dynamics(x, u, qdd_a):
    """Eq. ``stage_dyn``: x[k+1] from x[k] = (q, qd, t) (15,) and u[k] = (dqd, dt) (8,).

    Each joint accelerates at ``sign(dqd) qdd_a`` for ``|dqd| / qdd_a`` s, then cruises at
    ``qd + dqd`` for the rest of ``dt``. Works on NumPy arrays and CasADi SX/MX columns.
    """
    sym = _is_sym(x, u)
    q, qd, t = x[0:N_Q], x[N_Q : 2 * N_Q], x[2 * N_Q]
    dqd, dt = u[0:N_Q], u[N_Q]
    if sym:
        a = ca.DM(np.asarray(qdd_a, dtype=float))
        q_next = q + (qd + dqd) * dt - 0.5 * dqd * ca.fabs(dqd) / a
    else:
        q_next = q + (qd + dqd) * dt - 0.5 * dqd * np.abs(dqd) / np.asarray(qdd_a, dtype=float)
    return _cat([q_next, qd + dqd, t + dt], sym)


def stage_position_extrema(q, qd, dqd, qdd_a):
    """Smooth, always-valid Case-2 bounds (q_hi, q_lo) for one stage (see module docstring).

    ``q_hi <= q_max`` and ``q_lo >= q_min`` together with the endpoint rows bound the whole
    continuous stage profile; exact (the paper's q_hat) when the stage reverses the joint.
    """
    sym = _is_sym(q, qd, dqd)
    if sym:
        mx, mn = ca.fmax, ca.fmin
        a = ca.DM(np.asarray(qdd_a, dtype=float))
    else:
        mx, mn = np.maximum, np.minimum
        a = np.asarray(qdd_a, dtype=float)
        q, qd, dqd = (np.asarray(v, dtype=float) for v in (q, qd, dqd))
    s_up = mn(mx(-dqd, 0.0), mx(qd, 0.0))
    s_dn = mn(mx(dqd, 0.0), mx(-qd, 0.0))
    e_up = (3.0 * s_up**2 - 2.0 * s_up**3 / mx(qd, ETA)) / (2.0 * a)
    e_dn = (3.0 * s_dn**2 - 2.0 * s_dn**3 / mx(-qd, ETA)) / (2.0 * a)
    return q + e_up, q - e_dn


def ballistic_coefficients(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Exact polynomial coefficients (POLY_DEGREE + 1, 3) of the gravity-only flight."""
    c = np.zeros((POLY_DEGREE + 1, 3))
    c[0] = position
    c[1] = velocity
    c[2] = 0.5 * GRAVITY
    return c


def poly_eval(coef, tau):
    """(p, v) of the ball polynomial at tau = t - stamp (NumPy or CasADi scalar tau)."""
    p = coef[0]
    v = 0 * coef[0]
    for j in range(1, POLY_DEGREE + 1):
        p = p + coef[j] * tau**j
        v = v + j * coef[j] * tau ** (j - 1)
    return p, v


@dataclass(frozen=True)
class BallPrediction:
    """p_o_hat(t) = sum_j coef[j] (t - stamp)^j; ``coef`` (POLY_DEGREE + 1, 3)."""

    stamp: float
    coef: np.ndarray
    model: str = "ballistic"

    def at(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau = np.asarray(t, dtype=float) - self.stamp
        if tau.ndim == 0:
            return poly_eval(self.coef, float(tau))
        c = self.coef
        p = sum(c[j][None, :] * tau[:, None] ** j for j in range(POLY_DEGREE + 1))
        v = sum(j * c[j][None, :] * tau[:, None] ** (j - 1) for j in range(1, POLY_DEGREE + 1))
        return p, v


def fit_prediction(
    predictor: Predictor,
    position: np.ndarray,
    velocity: np.ndarray,
    stamp: float,
    x_end: float = -0.4,
    horizon_s: float = 1.5,
    n_samples: int = 40,
) -> BallPrediction:
    """The predictor as ball-polynomial parameters.

    Ballistic: exact coefficients. Drag: least squares (positions and velocities, the velocity
    rows weighted by 0.1 s) over tau in [0, tau_end], tau_end = when the ball's gravity-only
    flight passes ``x = x_end`` (behind the rail) or ``horizon_s``.
    """
    position = np.asarray(position, dtype=float)
    velocity = np.asarray(velocity, dtype=float)
    if predictor.model == "ballistic":
        return BallPrediction(stamp, ballistic_coefficients(position, velocity), "ballistic")
    vx = velocity[0]
    tau_end = horizon_s
    if vx < -1e-3 and position[0] > x_end:
        tau_end = min(horizon_s, (x_end - position[0]) / vx)
    tau_end = max(tau_end, 0.05)
    tau = np.linspace(0.0, tau_end, n_samples)
    p, v = predictor.predict(position, velocity, stamp, stamp + tau)
    deg = POLY_DEGREE
    A_p = np.stack([tau**j for j in range(deg + 1)], axis=1)
    A_v = np.stack([j * tau ** max(j - 1, 0) if j else np.zeros_like(tau) for j in range(deg + 1)], axis=1)
    w_v = 0.1
    A = np.vstack([A_p, w_v * A_v])
    b = np.vstack([p, w_v * v])
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    return BallPrediction(stamp, coef, "drag")


# --------------------------------------------------------------------------------------------
# the plan and its continuous-time profile
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plan:
    """Solved stage controls from the initial state (q0, qd0) at t0.

    ``dqd`` (N, 7), ``dt`` (N,), ``qdd_a`` (7,) the acceleration magnitudes used. ``states``
    (N + 1, 15) are the stage values x[k] (rolled out with :func:`stage_dynamics`).
    """

    t0: float
    q0: np.ndarray
    qd0: np.ndarray
    dqd: np.ndarray
    dt: np.ndarray
    qdd_a: np.ndarray
    states: np.ndarray

    @property
    def n_stages(self) -> int:
        return int(self.dt.shape[0])

    @property
    def t_f(self) -> float:
        return float(self.states[-1, 2 * N_Q])

    @property
    def q_f(self) -> np.ndarray:
        return self.states[-1, :N_Q]

    @property
    def qd_f(self) -> np.ndarray:
        return self.states[-1, N_Q : 2 * N_Q]

    def w(self) -> np.ndarray:
        """The NLP decision vector (8N,)."""
        return np.concatenate([np.concatenate([self.dqd[k], [self.dt[k]]]) for k in range(self.n_stages)])

    @staticmethod
    def from_w(w: np.ndarray, t0: float, q0: np.ndarray, qd0: np.ndarray, qdd_a: np.ndarray) -> "Plan":
        """Roll the stage controls ``w`` (8N,) out from (q0, qd0) at t0 (eq. stage_dyn)."""
        w = np.asarray(w, dtype=float).ravel()
        n = w.size // N_U
        u = w.reshape(n, N_U)
        a = np.asarray(qdd_a, dtype=float)
        states = np.empty((n + 1, N_X))
        states[0, :N_Q] = q0
        states[0, N_Q : 2 * N_Q] = qd0
        states[0, 2 * N_Q] = t0
        for k in range(n):  # the NumPy path of stage_dynamics, inlined (hot: every solve)
            q, qd, t = states[k, :N_Q], states[k, N_Q : 2 * N_Q], states[k, 2 * N_Q]
            dqd, dt = u[k, :N_Q], u[k, N_Q]
            states[k + 1, :N_Q] = q + (qd + dqd) * dt - 0.5 * dqd * np.abs(dqd) / a
            states[k + 1, N_Q : 2 * N_Q] = qd + dqd
            states[k + 1, 2 * N_Q] = t + dt
        return Plan(
            t0=float(t0),
            q0=states[0, :N_Q].copy(),
            qd0=states[0, N_Q : 2 * N_Q].copy(),
            dqd=u[:, :N_Q].copy(),
            dt=u[:, N_Q].copy(),
            qdd_a=a.copy(),
            states=states,
        )


def decode(plan: Plan, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(q, qd) of the plan's bang-off-bang profile at absolute time ``t`` (continuous in t).

    Before ``t0`` the initial state is held (q0 and qd0 extrapolated backwards would invent
    motion); after ``t_f`` the final velocity is kept (constant-velocity extrapolation, the
    profile's natural continuation; the controller switches to cradling at t_f).
    """
    st = plan.states
    if t <= plan.t0:
        return plan.q0.copy(), plan.qd0.copy()
    if t >= plan.t_f:
        tau = t - plan.t_f
        return st[-1, :N_Q] + st[-1, N_Q : 2 * N_Q] * tau, st[-1, N_Q : 2 * N_Q].copy()
    k = int(np.searchsorted(st[1:, 2 * N_Q], t, side="right"))
    k = min(k, plan.n_stages - 1)
    tau = t - st[k, 2 * N_Q]
    q, qd = st[k, :N_Q], st[k, N_Q : 2 * N_Q]
    dqd = plan.dqd[k]
    a = plan.qdd_a
    t_acc = np.abs(dqd) / a
    acc = np.sign(dqd) * a
    ta = np.minimum(tau, t_acc)  # time spent accelerating so far
    q_t = q + qd * ta + 0.5 * acc * ta**2 + (qd + acc * ta) * (tau - ta)
    qd_t = qd + acc * ta
    return q_t, qd_t


# --------------------------------------------------------------------------------------------
# the parametric NLP
# --------------------------------------------------------------------------------------------


_DEFAULTS = SQPConfig()  # the one source of the OCP's defaults


@dataclass(frozen=True)
class ProblemSpec:
    """Static problem parameters (the OCP's {eps_p, eps_r, v_c, w_p, w_v, lam} and limits).

    Defaults are :class:`~controllers.sqp.config.SQPConfig`'s (validated there, with ranges);
    the controller builds its spec from its config (``controller.problem_spec``).
    """

    n_stages: int = _DEFAULTS.n_stages
    eps_p_m: float = _DEFAULTS.eps_p_m
    eps_r_rad: float = math.radians(_DEFAULTS.eps_r_deg)
    v_c: float = _DEFAULTS.v_c  # m/s, catching speed along head y (eq. term_vel)
    w_p: float = _DEFAULTS.w_p
    w_v: float = _DEFAULTS.w_v
    lam: float = _DEFAULTS.lam
    dt_min_s: float = _DEFAULTS.dt_min_s
    horizon_max_s: float = _DEFAULTS.horizon_max_s
    vel_scale: float = _DEFAULTS.vel_scale  # fraction of the robot's qd_max the plan may use
    acc_scale: float = _DEFAULTS.acc_scale  # fraction of the robot's qdd_max used as qdd_a
    q_margin: float = _DEFAULTS.q_margin  # rad | m kept from each position limit


class ParamLayout:
    """Offsets in the NLP parameter vector p = (q0, qd0, t0, stamp, ball coefficients, cost weights)."""

    q0 = slice(0, 7)
    qd0 = slice(7, 14)
    t0 = 14
    stamp = 15
    coef = slice(16, 16 + N_COEF)  # (POLY_DEGREE + 1, 3) row-major: c0, c1, c2, c3
    weights = slice(16 + N_COEF, 20 + N_COEF)  # CostWeights.as_array(): (w_p, w_v, lam, v_c)
    size = 20 + N_COEF


@dataclass(frozen=True)
class CostWeights:
    """The objective's weights, NLP *parameters* (not constants): one compiled solver serves
    every value (a tuner changes them per candidate with :meth:`CatchProblem.set_weights`;
    the definition hash, hence the compiled library, ignores them)."""

    w_p: float  # soft pose weight
    w_v: float  # soft terminal-velocity weight
    lam: float  # time weight lambda
    v_c: float  # m/s, catching speed along head y

    NAMES = ("w_p", "w_v", "lam", "v_c")

    @staticmethod
    def of(spec: "ProblemSpec") -> "CostWeights":
        return CostWeights(spec.w_p, spec.w_v, spec.lam, spec.v_c)

    def validate(self) -> None:
        vals = self.as_array()
        if not np.all(np.isfinite(vals)) or self.w_p < 0 or self.w_v < 0 or self.lam <= 0 or abs(self.v_c) > 5.0:
            raise ValueError(f"cost weights need finite w_p >= 0, w_v >= 0, lam > 0, |v_c| <= 5, got {self}")

    def as_array(self) -> np.ndarray:
        return np.array([self.w_p, self.w_v, self.lam, self.v_c], dtype=float)


LAYOUT = ParamLayout


@dataclass(frozen=True)
class ConstraintBlocks:
    """Row ranges of g, for reporting which constraint is violated."""

    names: tuple[str, ...]
    ranges: tuple[tuple[int, int], ...]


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

    # -- construction -------------------------------------------------------------------------
    def _build(self) -> None:
        n, sp = self.n, self.spec
        w = ca.SX.sym("w", N_U * n)
        p = ca.SX.sym("p", LAYOUT.size)
        q0, qd0, t0 = p[LAYOUT.q0], p[LAYOUT.qd0], p[LAYOUT.t0]
        stamp = p[LAYOUT.stamp]
        coef = ca.reshape(p[LAYOUT.coef], 3, POLY_DEGREE + 1).T  # row j = c_j
        coef_rows = [coef[j, :].T for j in range(POLY_DEGREE + 1)]
        weights = p[LAYOUT.weights]
        w_p, w_v, lam, v_c = (weights[i] for i in range(len(CostWeights.NAMES)))

        x = ca.vertcat(q0, qd0, t0)
        f = 0
        g_acc, g_vel, g_pos, g_ext = [], [], [], []
        for k in range(n):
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
        qf, qdf, tf = x[:N_Q], x[N_Q : 2 * N_Q], x[2 * N_Q]
        ph, Rh = self.fk(qf)
        J = self.jac(qf)
        vh = ca.mtimes(J[0:3, :], qdf)
        yh = Rh[:, 1]
        pb, vb = poly_eval(coef_rows, tf - stamp)
        vbn = vb / ca.norm_2(vb)
        dp = ph - pb
        align = ca.dot(yh, vbn)
        psi_p = ca.sumsqr(dp) + (1 - align)
        vrel = ca.mtimes(Rh.T, vh) - ca.vertcat(0.0, v_c, 0.0)
        psi_v = ca.sumsqr(vrel)
        f = f + w_p * psi_p + w_v * psi_v

        horizon = tf - t0
        g_end = [ca.sumsqr(dp), align]
        blocks = [
            ("acceleration", ca.vertcat(*g_acc), -np.inf, 0.0),
            ("velocity", ca.vertcat(*g_vel), -np.tile(self.qd_max, n), np.tile(self.qd_max, n)),
            ("position", ca.vertcat(*g_pos), np.tile(self.q_lo, n), np.tile(self.q_hi, n)),
            (
                "position_extremum",
                ca.vertcat(*g_ext),
                np.concatenate([np.r_[np.full(N_Q, -np.inf), self.q_lo] for _ in range(n)]),
                np.concatenate([np.r_[self.q_hi, np.full(N_Q, np.inf)] for _ in range(n)]),
            ),
            # beyond the paper: from the catch state the arm can still brake to rest at qdd_a inside
            # its position limits, so the cradle that follows never meets a limit at speed
            ("terminal_braking", qf + qdf * ca.fabs(qdf) / (2 * ca.DM(self.qdd_a)), self.q_lo, self.q_hi),
            ("horizon", horizon, sp.dt_min_s * n, sp.horizon_max_s),
            ("catch_position", g_end[0], -np.inf, sp.eps_p_m**2),
            ("catch_orientation", g_end[1], math.cos(sp.eps_r_rad), np.inf),
            # catch mode: the head's lateral offset from the carriage, p_h.y - q[0]; free by
            # default, bounded per solve (bounds are call inputs) to pin a mode in multi-start
            ("mode_offset", ph[1] - qf[0], -np.inf, np.inf),
        ]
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
        g = ca.vertcat(*gs)
        self.w_sym, self.p_sym, self.f_sym, self.g_sym = w, p, f, g
        self.lbg = np.concatenate(lbg)
        self.ubg = np.concatenate(ubg)
        self.blocks = ConstraintBlocks(tuple(names), tuple(ranges))
        self.mode_row = ranges[names.index("mode_offset")][0]
        lbw = np.tile(np.r_[-2 * self.qd_max, sp.dt_min_s], n)
        ubw = np.tile(np.r_[2 * self.qd_max, sp.horizon_max_s], n)
        self.lbw, self.ubw = lbw, ubw
        self.nlp = {"x": w, "p": p, "f": f, "g": g}
        self.fg_fn = ca.Function("catch_fg", [w, p], [f, g])
        # terminal quantities, for reports and tests
        self.terminal_fn = ca.Function(
            "catch_terminal",
            [w, p],
            [qf, qdf, tf, ph, yh, pb, vb, vh, ca.sqrt(ca.sumsqr(dp)), align, psi_p, psi_v],
            ["w", "p"],
            ["q_f", "qd_f", "t_f", "p_h", "y_h", "p_ball", "v_ball", "v_h", "pos_err", "align", "psi_p", "psi_v"],
        )
        # Gauss-Newton pieces (solver option hessian="gauss-newton"). Every objective term is a
        # sum of squares: 1 - y.v_n = 1/2 ||y - v_n||^2 for unit vectors, so
        # f = lam sum dt + ||r(w)||^2 with r = (dqd, sqrt(w_p) dp, sqrt(w_p / 2) (y - v_n),
        # sqrt(w_v) vrel). The two curved endpoint constraints are sums of squares too:
        # ||dp||^2 <= eps_p^2 and 1/2 ||y - v_n||^2 <= 1 - cos eps_r.
        dqds = ca.vertcat(*[w[k * N_U : k * N_U + N_Q] for k in range(n)])
        e_ori = yh - vbn
        self.ls_residual = ca.vertcat(
            dqds, ca.sqrt(w_p) * dp, ca.sqrt(w_p / 2.0) * e_ori, ca.sqrt(w_v) * vrel
        )
        self.gn_position_residual = dp  # g[catch_position] = ||dp||^2
        self.gn_orientation_residual = e_ori  # g[catch_orientation] = 1 - 1/2 ||e_ori||^2
        self.row_catch_position = ranges[names.index("catch_position")][0]
        self.row_catch_orientation = ranges[names.index("catch_orientation")][0]

    # -- numeric helpers ----------------------------------------------------------------------
    @property
    def n_w(self) -> int:
        return N_U * self.n

    @property
    def n_g(self) -> int:
        return int(self.lbg.size)

    def params(self, q0: np.ndarray, qd0: np.ndarray, t0: float, ball: BallPrediction) -> np.ndarray:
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

    def mode_bounds(self, mode: str, offset_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(lbg, ubg) with the catch mode pinned: "left" = p_h.y - q[0] >= offset_m,
        "right" = <= -offset_m, "free" = unbounded (the default NLP)."""
        lbg, ubg = self.lbg.copy(), self.ubg.copy()
        if mode == "left":
            lbg[self.mode_row] = offset_m
        elif mode == "right":
            ubg[self.mode_row] = -offset_m
        elif mode != "free":
            raise ValueError(f"mode must be 'left', 'right' or 'free', got {mode!r}")
        return lbg, ubg

    def evaluate(self, w: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray]:
        f, g = self.fg_fn(w, p)
        return float(f), np.asarray(g).ravel()

    def violation(self, w: np.ndarray, p: np.ndarray) -> float:
        """Max constraint violation (inf-norm over g and the variable bounds)."""
        _, g = self.evaluate(w, p)
        v_g = np.maximum(self.lbg - g, g - self.ubg)
        v_w = np.maximum(self.lbw - w, w - self.ubw)
        return float(max(np.max(v_g, initial=0.0), np.max(v_w, initial=0.0), 0.0))

    def violations_by_block(self, w: np.ndarray, p: np.ndarray) -> dict[str, float]:
        _, g = self.evaluate(w, p)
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

    # -- initial guesses ----------------------------------------------------------------------
    def guess_to(self, q0: np.ndarray, qd0: np.ndarray, q_target: np.ndarray, duration: float) -> np.ndarray:
        """Stage controls that move from (q0, qd0) to ``q_target`` in ``duration`` s.

        N equal-duration stages, each changing the velocity by the same V/N per joint, with V
        solving ``V T (N+1)/(2N) - V|V| / (2 N qdd_a) = q_target - q0 - qd0 T`` (exact when the
        move is feasible in T; saturated at the acceleration limit otherwise). For N = 1 this is
        the single bang-off profile that ends at ``q_target``. Equal splits are what the
        objective's sum of ||dqd[k]||^2 prefers, so the guess sits near the N-stage optimum.
        """
        a = self.qdd_a
        n = self.n
        T = max(float(duration), 10 * self.spec.dt_min_s * n)
        qd0 = np.asarray(qd0, float)
        dq = np.asarray(q_target, float) - np.asarray(q0, float) - qd0 * T
        b = T * (n + 1) * a
        disc = np.maximum(b**2 - 8.0 * n * np.abs(dq) * a, 0.0)
        mag = np.minimum((b - np.sqrt(disc)) / 2.0, a * T)
        V = np.sign(dq) * mag
        V = np.clip(qd0 + V, -self.qd_max, self.qd_max) - qd0
        w = np.zeros(self.n_w)
        for k in range(n):
            w[k * N_U : k * N_U + N_Q] = V / n
            w[k * N_U + N_Q] = T / n
        return w

    def shift_guess(self, plan: Plan, t0_new: float) -> np.ndarray:
        """Warm start for a re-plan from ``t0_new`` on ``plan``: the remaining stages.

        The previous plan's stage controls re-expressed from its state at t0_new (same
        continuous profile): the partially executed stage keeps its remaining duration and the
        velocity change still to be made.
        """
        n = self.n
        st = plan.states
        times = st[:, 2 * N_Q]
        k = int(np.clip(np.searchsorted(times[1:], t0_new, side="right"), 0, plan.n_stages - 1))
        q_now, qd_now = decode(plan, t0_new)
        rest_dqd = [st[k + 1, N_Q : 2 * N_Q] - qd_now]
        rest_dt = [max(times[k + 1] - t0_new, self.spec.dt_min_s)]
        for j in range(k + 1, plan.n_stages):
            rest_dqd.append(plan.dqd[j])
            rest_dt.append(plan.dt[j])
        while len(rest_dt) < n:  # split the longest stage into two equivalent pieces
            i = int(np.argmax(rest_dt))
            half = rest_dt[i] / 2.0
            a_time = np.max(np.abs(rest_dqd[i]) / self.qdd_a)
            if a_time <= half:
                rest_dqd.insert(i + 1, np.zeros(N_Q))
                rest_dt[i] = half
                rest_dt.insert(i + 1, half)
            else:  # acceleration longer than half: add a tiny coasting stage
                rest_dqd.insert(i + 1, np.zeros(N_Q))
                rest_dt.insert(i + 1, self.spec.dt_min_s)
        if len(rest_dt) > n:  # merge the tail: keep the first n-1, lump the rest as cruise
            extra_v = sum(rest_dqd[n - 1 :])
            extra_t = sum(rest_dt[n - 1 :])
            rest_dqd = rest_dqd[: n - 1] + [extra_v]
            rest_dt = rest_dt[: n - 1] + [extra_t]
        w = np.zeros(self.n_w)
        for j in range(n):
            w[j * N_U : j * N_U + N_Q] = rest_dqd[j]
            w[j * N_U + N_Q] = rest_dt[j]
        return w
