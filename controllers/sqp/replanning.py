"""The asynchronous re-planning machinery of :class:`~controllers.sqp.controller.SQPController`:
plan requests and outcomes, the planner latency models ("modelled", "measured", "paper") and the
background solver thread (``async_mode="thread"``). See the controller's module docstring for
the timing contract."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, replace

import numpy as np
from scipy.special import ndtr, ndtri

from controllers.sqp.ball_polynomial import fit_prediction
from controllers.sqp.planner import CatchPlanner
from controllers.sqp.results import SolveResult, SolveStatus
from harness.ball import Predictor


@dataclass(frozen=True)
class PaperLatency:
    """The "paper" latency mode's draws: a normal (``mean_s``, ``std_s``) truncated below at
    ``floor_s`` (s); values from ``SQPConfig.paper_solve_*``."""

    mean_s: float
    std_s: float
    floor_s: float


@dataclass(frozen=True)
class PlanRequest:
    t_obs: float  # s, observation time the request was made at
    t0: float  # s, the plan's start (t_obs + latency budget)
    q0: np.ndarray
    qd0: np.ndarray
    ball_position: np.ndarray  # the estimate theta_o at ``stamp`` (fitted in the planner)
    ball_velocity: np.ndarray
    previous: SolveResult | None  # warm start (None: first plan, multi-start)
    stamp: float  # ball estimate stamp
    trial: int = 0  # reset counter: outcomes of an earlier trial are dropped


@dataclass(frozen=True)
class PlanOutcome:
    request: PlanRequest
    result: SolveResult
    latency_s: float  # the latency charged: measured wall time or the modelled budget
    available_at: float  # t_obs + latency_s


def paper_latency(u: float, mean_s: float, std_s: float, floor_s: float) -> float:
    """A solve time (s) from the normal (mean_s, std_s) truncated below at floor_s, by inverse
    CDF from one uniform ``u`` in [0, 1) (one variate per solve, whatever happens)."""
    if std_s <= 0.0:
        return max(mean_s, floor_s)
    lo = ndtr((floor_s - mean_s) / std_s)
    return float(max(mean_s + std_s * ndtri(lo + u * (1.0 - lo)), floor_s))


class PlanRunner:
    """Runs requests; shared by the simulated and the threaded modes."""

    def __init__(self, planner: CatchPlanner, predictor: Predictor, latency_mode: str, modelled_solve_s: float,
                 paper: PaperLatency):
        self.planner = planner
        # the drag predictor is sampled on its RK4 grid for the polynomial fit; a 50 ms step is
        # ample for a smooth drag-only flight (fit error ~0.1 mm is the cubic's, not RK4's) and
        # costs ~4 ms instead of ~20 ms at the predictor's own 1/150 s
        self.predictor = replace(predictor, max_dt=max(predictor.max_dt, 0.05)) if predictor.model == "drag" else predictor
        self.latency_mode = latency_mode
        self.modelled_solve_s = modelled_solve_s
        self.paper = paper  # the "paper" mode's draws
        self.rng = np.random.default_rng(0)  # replaced per trial (SQPController.seed_trial)
        self.request_log: list[PlanRequest] | None = None  # set to a list to record requests

    def run(self, req: PlanRequest) -> PlanOutcome:
        if self.request_log is not None:
            self.request_log.append(req)
        t = time.perf_counter()
        try:
            ball = fit_prediction(self.predictor, req.ball_position, req.ball_velocity, req.stamp, n_samples=12)
            if req.previous is None:
                res = self.planner.first_plan(req.q0, req.qd0, req.t0, ball).best
            else:
                res = self.planner.replan(req.q0, req.qd0, req.t0, ball, req.previous)
        except Exception as exc:  # noqa: BLE001 - nothing may escape to the loop
            res = SolveResult(SolveStatus.EXCEPTION, None, math.nan, math.inf, 0, time.perf_counter() - t, "", message=f"{type(exc).__name__}: {exc}"[:300])
        wall = time.perf_counter() - t
        if self.latency_mode == "modelled":
            latency = self.modelled_solve_s
        elif self.latency_mode == "paper":
            latency = paper_latency(float(self.rng.random()), self.paper.mean_s, self.paper.std_s, self.paper.floor_s)
        else:
            latency = wall
        return PlanOutcome(req, res, latency, req.t_obs + latency)


class PlannerThread:
    """Background solver thread: one request at a time, latest-wins."""

    def __init__(self, planner: PlanRunner):
        self._planner = planner
        self._cv = threading.Condition()
        self._request: PlanRequest | None = None
        self._outcome: PlanOutcome | None = None
        self._stop = False
        self._thread = threading.Thread(target=self._loop, name="sqp-planner", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while True:
            with self._cv:
                while self._request is None and not self._stop:
                    self._cv.wait()
                if self._stop:
                    return
                req, self._request = self._request, None
            out = self._planner.run(req)
            with self._cv:
                self._outcome = out

    def submit(self, req: PlanRequest) -> None:
        with self._cv:
            self._request = req
            self._cv.notify()

    def take(self) -> PlanOutcome | None:
        with self._cv:
            out, self._outcome = self._outcome, None
            return out

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._request = None
            self._cv.notify()
        self._thread.join(timeout=2.0)
