"""Typed outcomes of the catching solvers: one solve (:class:`SolveResult`) and one multi-start
first plan (:class:`MultiStartResult`). Nothing in the solvers raises: a failure is a status."""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

import numpy as np

from controllers.sqp.stages import Plan


class SolveStatus(str, enum.Enum):
    """Outcome of one solve (``str`` values are what ``ControllerStats.status_counts`` holds)."""

    SUCCESS = "success"  # converged, feasible
    ACCEPTABLE = "acceptable"  # not converged (iteration cap) but feasible within feas_tol
    INFEASIBLE = "infeasible"  # stopped with a constraint violation above feas_tol
    TIMEOUT = "timeout"  # exceeded max_wall_s
    UNREACHABLE = "unreachable"  # the reachability pre-check failed: not solved
    NUMERICAL_ERROR = "numerical_error"  # non-finite output
    EXCEPTION = "exception"  # CasADi raised; the instance is rebuilt


USABLE = (SolveStatus.SUCCESS, SolveStatus.ACCEPTABLE)


@dataclass(frozen=True)
class SolveResult:
    """One solve. ``plan`` is None unless the solver returned finite numbers; ``objective`` is f,
    ``constraint_violation`` the inf-norm over g and the bounds, ``solve_time_s`` wall time s."""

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
        return self.status in USABLE and self.plan is not None


@dataclass(frozen=True)
class MultiStartResult:
    """A first plan: the ``best`` candidate (its ``solve_time_s`` is the whole multi-start's wall
    time) and every ``candidates`` solve, in the order they ran."""

    best: SolveResult
    candidates: list[SolveResult]


def lateral_mode(offset: float) -> str:
    """The catch mode of a head ``offset`` m left (+) / right (-) of the carriage."""
    return "left" if offset >= 0.0 else "right"


def best_of(cands: list[SolveResult]) -> SolveResult:
    """The usable result with the lowest objective; else the one with a plan and the smallest
    violation; else the first."""
    ok = [c for c in cands if c.ok]
    if ok:
        return min(ok, key=lambda c: c.objective)
    with_plan = [c for c in cands if c.plan is not None]
    if with_plan:
        return min(with_plan, key=lambda c: c.constraint_violation)
    return cands[0]


def with_solve_time(r: SolveResult, total_s: float) -> SolveResult:
    return replace(r, solve_time_s=total_s)
