"""The NLP's parameters: the static :class:`ProblemSpec`, the layout of the parameter vector p
(:data:`LAYOUT`) and the objective's :class:`CostWeights`, which are NLP parameters, not
constants."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.sqp.ball_polynomial import N_COEF
from controllers.sqp.config import SQPConfig
from harness.validation import require_range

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


LAYOUT = ParamLayout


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
        """ValueError naming ``cost_weights.<field>`` and its range when a weight is out of it."""
        require_range("cost_weights.w_p", self.w_p, lo=0.0)
        require_range("cost_weights.w_v", self.w_v, lo=0.0)
        require_range("cost_weights.lam", self.lam, lo=0.0, lo_open=True)
        require_range("cost_weights.v_c", self.v_c, lo=-5.0, hi=5.0)

    def as_array(self) -> np.ndarray:
        return np.array([self.w_p, self.w_v, self.lam, self.v_c], dtype=float)
