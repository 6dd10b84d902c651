"""The planner on top of one :class:`~controllers.sqp.solver.CatchSolver`: reachability,
first-plan guesses, the multi-start over the two catch modes, warm-started re-plans."""

from __future__ import annotations

import time
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from controllers.sqp.ball_polynomial import BallPrediction, ballistic_coefficients
from controllers.sqp.config import SQPConfig
from controllers.sqp.guesses import guess_to, shift_guess
from controllers.sqp.parameters import CostWeights
from controllers.sqp.problem import CatchProblem
from controllers.sqp.results import MultiStartResult, SolveResult, SolveStatus, best_of, with_solve_time
from controllers.sqp.solver import CatchSolver
from controllers.sqp.stages import N_Q

_DEFAULTS = SQPConfig()  # the one source of mode_offset_m's default


@dataclass(frozen=True)
class PlannerOptions:
    mode_offset_m: float = _DEFAULTS.mode_offset_m  # |p_h.y - q[0]| pinned in the left / right multi-start solves
    guess_catch_x_m: float = 0.20  # catch-point x the first-plan guess aims at
    min_lead_s: float = 0.10  # earliest catch: this long after t0
    reach_samples: int = 48
    seed_modes_from_free: bool = True  # left/right solves start from the free solution


@dataclass(frozen=True)
class NominalCatch:
    """A catch solved once at construction: final joints ``q_f`` (7,), the head's lateral
    offset from the carriage ``lateral_offset_m`` and its catch point x ``catch_x_m`` (m)."""

    q_f: np.ndarray
    lateral_offset_m: float
    catch_x_m: float


@dataclass(frozen=True)
class ReachWindow:
    """Sample ``times`` (T,) s at which the predicted ball is in the coarse workspace, and the
    ball's ``positions`` (T, 3) m there."""

    times: np.ndarray
    positions: np.ndarray


@dataclass(frozen=True)
class CatchGuess:
    """Guessed catch: time ``t_c`` s and the predicted ball position ``p_c`` (3,) m."""

    t_c: float
    p_c: np.ndarray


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
        self.nominal: dict[str, NominalCatch] = {}
        self._build_nominal()

    def _simple_guess(self, which: str, p_catch: np.ndarray) -> np.ndarray:
        q = np.asarray(self.robot.home, dtype=float) + self.WRIST_BIAS[which]
        d = {"free": 0.0, "left": 1.5, "right": -1.5}[which] * self.options.mode_offset_m
        q[0] = float(np.clip(p_catch[1] - d, self._rail_lo, self._rail_hi))
        return np.clip(q, self.robot.q_min, self.robot.q_max)

    def _build_nominal(self) -> None:
        pb = self.problem
        p0, v0 = self.NOMINAL_RELEASE
        ball = BallPrediction(0.0, ballistic_coefficients(p0, v0))
        home = np.asarray(self.robot.home, dtype=float)
        t_c = (p0[0] - self.options.guess_catch_x_m) / -v0[0]
        p_c = ball.at(t_c).position
        p = pb.params(home, np.zeros(N_Q), 0.0, ball)
        for which in ("free", "left", "right"):
            bounds = pb.mode_bounds(which, self.options.mode_offset_m)
            w0 = guess_to(pb, home, np.zeros(N_Q), self._simple_guess(which, p_c), t_c)
            res = self.solver.solve(p, w0, lbg=bounds.lower, ubg=bounds.upper)
            if res.ok:
                q_f = res.plan.q_f
                p_h, _ = self.robot.fk(q_f)
                self.nominal[which] = NominalCatch(q_f.copy(), float(p_h[1] - q_f[0]), float(p_h[0]))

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
        """Joint guess (7,) for a head at ``p_catch`` (3,) m (world) in mode ``which``."""
        if which not in self.nominal:
            return self._simple_guess(which, p_catch)
        nominal = self.nominal[which]
        q = nominal.q_f.copy()
        q[0] = float(np.clip(p_catch[1] - nominal.lateral_offset_m, self._rail_lo, self._rail_hi))
        return q

    # -- reachability --------------------------------------------------------------------------
    def reach_window(self, ball: BallPrediction, t0: float) -> ReachWindow:
        """Sample times in [t0 + min_lead, t0 + horizon] at which the predicted ball is in the
        coarse workspace (``robot.workspace()``), and the ball positions there."""
        ws = self.ws
        o = self.options
        ts = t0 + np.linspace(o.min_lead_s, self.problem.spec.horizon_max_s, o.reach_samples)
        p = ball.at(ts).position
        y_c = np.clip(p[:, 1], ws.rail_min_y, ws.rail_max_y)
        dist = np.sqrt((p[:, 0] - ws.shoulder_x) ** 2 + (p[:, 1] - y_c) ** 2 + (p[:, 2] - ws.shoulder_z) ** 2)
        ok = (dist >= ws.reach_min_m) & (dist <= ws.reach_max_m) & (p[:, 0] >= ws.x_min_m) & (p[:, 2] >= ws.z_min_m)
        return ReachWindow(times=ts[ok], positions=p[ok])

    def catch_guess(self, ball: BallPrediction, t0: float) -> CatchGuess | None:
        """The in-reach sample nearest the nominal catch x, or None (unreachable)."""
        window = self.reach_window(ball, t0)
        if window.times.size == 0:
            return None
        x_c = self.nominal["free"].catch_x_m if "free" in self.nominal else self.options.guess_catch_x_m
        i = int(np.argmin(np.abs(window.positions[:, 0] - x_c)))
        return CatchGuess(t_c=float(window.times[i]), p_c=window.positions[i])

    # -- plans ---------------------------------------------------------------------------------
    def _unreachable(self, t_start: float) -> SolveResult:
        return SolveResult(SolveStatus.UNREACHABLE, None, math.nan, math.inf, 0, time.perf_counter() - t_start, "", self.solver.options.name, message="ball path misses the workspace")

    def first_plan(self, q0: np.ndarray, qd0: np.ndarray, t0: float, ball: BallPrediction) -> MultiStartResult:
        """Multi-start over the two catch modes from (q0, qd0) (7,) at t0 s.

        For N > 1 the N = 1 seed planner's best plan is lifted first (continuation,
        :meth:`_lift_seed_plans`) and the mode multi-start (:meth:`_multi_start`) only runs if
        that fails. The best usable candidate (lowest objective) wins; its ``mode`` is the sign
        of the head's lateral offset from the carriage at t_f. ``best.solve_time_s`` is the
        whole multi-start's wall time.
        """
        t_start = time.perf_counter()
        guess = self.catch_guess(ball, t0)
        if guess is None:
            r = self._unreachable(t_start)
            return MultiStartResult(best=r, candidates=[r])
        p = self.problem.params(q0, qd0, t0, ball)
        cands = self._lift_seed_plans(p, q0, qd0, t0, ball) if self.seed_planner is not None else []
        if not any(c.ok for c in cands):
            cands += self._multi_start(p, q0, qd0, t0, guess)
        best = with_solve_time(best_of(cands), time.perf_counter() - t_start)
        return MultiStartResult(best=best, candidates=cands)

    def _lift_seed_plans(self, p: np.ndarray, q0: np.ndarray, qd0: np.ndarray, t0: float, ball: BallPrediction) -> list[SolveResult]:
        """Solves from the seed planner's usable single-stage plans re-timed into N stages, best
        objective first, stopping at the first usable one."""
        seeds = self.seed_planner.first_plan(q0, qd0, t0, ball).candidates
        cands: list[SolveResult] = []
        for c in sorted((c for c in seeds if c.ok), key=lambda c: c.objective):
            w0 = guess_to(self.problem, q0, qd0, c.plan.q_f, c.plan.t_f - t0)
            cands.append(self.solver.solve(p, w0))
            if cands[-1].ok:
                break
        return cands

    def _multi_start(self, p: np.ndarray, q0: np.ndarray, qd0: np.ndarray, t0: float, guess: CatchGuess) -> list[SolveResult]:
        """1. free: the neutral nominal guess, mode unconstrained;
        2. left / right: the same NLP with the mode pinned (``p_h.y - q[0] >= +mode_offset_m``
           resp. ``<= -mode_offset_m``), started from the free solution (5-7 iterations
           instead of ~10 cold); if that fails, or the free solve failed, from the cold guess
           with the wrist (A4, A6, a little A1) rolled toward that side."""
        pb = self.problem
        seed_from_free = self.options.seed_modes_from_free

        def cold(which: str) -> np.ndarray:
            return guess_to(pb, q0, qd0, self.guess_q(which, guess.p_c), guess.t_c - t0)

        cands: list[SolveResult] = []
        free: SolveResult | None = None
        for which in ("free", "left", "right"):
            warm = free is not None and free.ok and seed_from_free
            # the mode-pinned solves start next to the free optimum, wrist rolled toward their
            # side: a few iterations instead of a cold start
            w0 = free.plan.w() if warm else cold(which)
            bounds = pb.mode_bounds(which, self.options.mode_offset_m)
            res = self.solver.solve(p, w0, lbg=bounds.lower, ubg=bounds.upper)
            if which != "free" and not res.ok and warm:
                res = best_of([res, self.solver.solve(p, cold(which), lbg=bounds.lower, ubg=bounds.upper)])  # cold retry
            cands.append(res)
            if which == "free":
                free = res
        return cands

    def replan(self, q0: np.ndarray, qd0: np.ndarray, t0: float, ball: BallPrediction, previous: SolveResult) -> SolveResult:
        """Warm start from ``previous`` (its profile re-expressed from t0, its multipliers)."""
        t_start = time.perf_counter()
        pb = self.problem
        if previous.plan is None:
            return self.first_plan(q0, qd0, t0, ball).best
        p = pb.params(q0, qd0, t0, ball)
        w0 = shift_guess(pb, previous.plan, t0)
        res = self.solver.solve(p, w0, previous.lam_g, previous.lam_x)
        if not res.ok and res.status != SolveStatus.EXCEPTION:
            # second chance: the shifted plan without multipliers (cold duals)
            res2 = self.solver.solve(p, w0)
            res = best_of([res, res2])
        return with_solve_time(res, time.perf_counter() - t_start)
