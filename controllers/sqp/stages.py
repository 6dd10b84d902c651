"""The stage model of the catching plan (paper eq. ``stage_dyn``) and the plan it produces.

* :func:`stage_dynamics` -- x[k+1] from x[k] = (q, qd, t) and u[k] = (dqd, dt), a pure function
  that works on NumPy arrays and on CasADi symbols alike (same code path, so the NLP and the
  tests cannot drift).
* :func:`stage_position_extrema` -- the smooth Case-2 position bound (see below).
* :class:`Plan` and :func:`decode` -- solved stage controls and their continuous-time
  bang-off-bang profile, evaluated at any time.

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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from harness.protocols import Command

N_Q = 7
N_X = 2 * N_Q + 1  # (q, qd, t)
N_U = N_Q + 1  # (dqd, dt)
ETA = 1e-4  # guards 0/0 in the Case-2 row at qd = 0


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
    (A pair, not a typed result: the function is the symbolic row builder of the NLP.)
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


def decode(plan: Plan, t: float) -> Command:
    """The plan's bang-off-bang profile at absolute time ``t`` s (continuous in t): the commanded
    joint state (q (7,) rad|m, qd (7,) rad/s|m/s).

    Before ``t0`` the initial state is held (q0 and qd0 extrapolated backwards would invent
    motion); after ``t_f`` the final velocity is kept (constant-velocity extrapolation, the
    profile's natural continuation; the controller switches to cradling at t_f).
    """
    st = plan.states
    if t <= plan.t0:
        return Command(q=plan.q0.copy(), qd=plan.qd0.copy())
    if t >= plan.t_f:
        tau = t - plan.t_f
        return Command(q=st[-1, :N_Q] + st[-1, N_Q : 2 * N_Q] * tau, qd=st[-1, N_Q : 2 * N_Q].copy())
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
    return Command(q=q_t, qd=qd_t)
