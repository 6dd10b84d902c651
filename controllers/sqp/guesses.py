"""Initial guesses of the stage controls w (n_w,) for a :class:`~controllers.sqp.problem.CatchProblem`:
a straight move to a target configuration (first plans) and a previous plan re-expressed from a
later start (warm-started re-plans)."""

from __future__ import annotations

import numpy as np

from controllers.sqp.problem import CatchProblem
from controllers.sqp.stages import N_Q, N_U, Plan, decode


def guess_to(problem: CatchProblem, q0: np.ndarray, qd0: np.ndarray, q_target: np.ndarray, duration: float) -> np.ndarray:
    """Stage controls that move from (q0, qd0) to ``q_target`` (7,) in ``duration`` s.

    N equal-duration stages, each changing the velocity by the same V/N per joint, with V
    solving ``V T (N+1)/(2N) - V|V| / (2 N qdd_a) = q_target - q0 - qd0 T`` (exact when the
    move is feasible in T; saturated at the acceleration limit otherwise). For N = 1 this is
    the single bang-off profile that ends at ``q_target``. Equal splits are what the
    objective's sum of ||dqd[k]||^2 prefers, so the guess sits near the N-stage optimum.
    """
    a = problem.qdd_a
    n = problem.n
    T = max(float(duration), 10 * problem.spec.dt_min_s * n)
    qd0 = np.asarray(qd0, float)
    dq = np.asarray(q_target, float) - np.asarray(q0, float) - qd0 * T
    b = T * (n + 1) * a
    disc = np.maximum(b**2 - 8.0 * n * np.abs(dq) * a, 0.0)
    mag = np.minimum((b - np.sqrt(disc)) / 2.0, a * T)
    V = np.sign(dq) * mag
    V = np.clip(qd0 + V, -problem.qd_max, problem.qd_max) - qd0
    w = np.zeros(problem.n_w)
    for k in range(n):
        w[k * N_U : k * N_U + N_Q] = V / n
        w[k * N_U + N_Q] = T / n
    return w


def shift_guess(problem: CatchProblem, plan: Plan, t0_new: float) -> np.ndarray:
    """Warm start for a re-plan from ``t0_new`` s on ``plan``: the remaining stages.

    The previous plan's stage controls re-expressed from its state at t0_new (same
    continuous profile): the partially executed stage keeps its remaining duration and the
    velocity change still to be made; then the stage list is fitted to N stages.
    """
    st = plan.states
    times = st[:, 2 * N_Q]
    k = int(np.clip(np.searchsorted(times[1:], t0_new, side="right"), 0, plan.n_stages - 1))
    now = decode(plan, t0_new)
    rest_dqd = [st[k + 1, N_Q : 2 * N_Q] - now.qd]
    rest_dt = [max(times[k + 1] - t0_new, problem.spec.dt_min_s)]
    for j in range(k + 1, plan.n_stages):
        rest_dqd.append(plan.dqd[j])
        rest_dt.append(plan.dt[j])
    rest_dqd, rest_dt = _fit_stage_count(problem, rest_dqd, rest_dt)
    w = np.zeros(problem.n_w)
    for j in range(problem.n):
        w[j * N_U : j * N_U + N_Q] = rest_dqd[j]
        w[j * N_U + N_Q] = rest_dt[j]
    return w


def _fit_stage_count(problem: CatchProblem, rest_dqd: list, rest_dt: list) -> tuple[list, list]:
    """The remaining stages as exactly N (lists of dqd (7,) and dt): the longest stage split in
    two equivalent pieces while there are fewer, the tail merged into a cruise while more."""
    n = problem.n
    while len(rest_dt) < n:
        i = int(np.argmax(rest_dt))
        half = rest_dt[i] / 2.0
        a_time = np.max(np.abs(rest_dqd[i]) / problem.qdd_a)
        if a_time <= half:
            rest_dqd.insert(i + 1, np.zeros(N_Q))
            rest_dt[i] = half
            rest_dt.insert(i + 1, half)
        else:  # acceleration longer than half: add a tiny coasting stage
            rest_dqd.insert(i + 1, np.zeros(N_Q))
            rest_dt.insert(i + 1, problem.spec.dt_min_s)
    if len(rest_dt) > n:  # keep the first n-1, lump the rest as cruise
        extra_v = sum(rest_dqd[n - 1 :])
        extra_t = sum(rest_dt[n - 1 :])
        rest_dqd = rest_dqd[: n - 1] + [extra_v]
        rest_dt = rest_dt[: n - 1] + [extra_t]
    return rest_dqd, rest_dt
