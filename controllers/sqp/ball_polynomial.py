"""The ball prediction p_o_hat(t) as NLP parameters: a cubic polynomial per axis.

The predictor enters the NLP as ``p(tau) = c0 + c1 tau + c2 tau^2 + c3 tau^3`` in
tau = t - stamp, ``v = dp/dtau``. The paper's ballistic predictor is this polynomial *exactly*
(c0 = p, c1 = v, c2 = g/2, c3 = 0), so one NLP serves both predictors: for
``Predictor("drag")`` the coefficients are a least-squares fit to the predictor's RK4 flight over
the plausible catch window (:func:`fit_prediction`; a cubic fits a 0.8 s lacrosse flight with
drag to well under a millimetre).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.ball import GRAVITY, BallPath, Predictor

POLY_DEGREE = 3  # ball prediction polynomial degree in tau
N_COEF = 3 * (POLY_DEGREE + 1)


def ballistic_coefficients(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """Exact polynomial coefficients (POLY_DEGREE + 1, 3) of the gravity-only flight."""
    c = np.zeros((POLY_DEGREE + 1, 3))
    c[0] = position
    c[1] = velocity
    c[2] = 0.5 * GRAVITY
    return c


def poly_eval(coef, tau):
    """(p, v) of the ball polynomial at tau = t - stamp (NumPy or CasADi scalar tau; the pair is
    the symbolic building block of the NLP's endpoint rows)."""
    p = coef[0]
    v = 0 * coef[0]
    for j in range(1, POLY_DEGREE + 1):
        p = p + coef[j] * tau**j
        v = v + j * coef[j] * tau ** (j - 1)
    return p, v


@dataclass(frozen=True)
class BallPrediction:
    """p_o_hat(t) = sum_j coef[j] (t - stamp)^j; ``coef`` (POLY_DEGREE + 1, 3), ``stamp`` s."""

    stamp: float
    coef: np.ndarray
    model: str = "ballistic"

    def at(self, t: float | np.ndarray) -> BallPath:
        """The predicted ball at absolute time(s) ``t`` s: arrays (3,) for a scalar, (T, 3) for (T,)."""
        tau = np.asarray(t, dtype=float) - self.stamp
        if tau.ndim == 0:
            p, v = poly_eval(self.coef, float(tau))
            return BallPath(position=p, velocity=v)
        c = self.coef
        p = sum(c[j][None, :] * tau[:, None] ** j for j in range(POLY_DEGREE + 1))
        v = sum(j * c[j][None, :] * tau[:, None] ** (j - 1) for j in range(1, POLY_DEGREE + 1))
        return BallPath(position=p, velocity=v)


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
    flight = predictor.predict(position, velocity, stamp, stamp + tau)
    deg = POLY_DEGREE
    A_p = np.stack([tau**j for j in range(deg + 1)], axis=1)
    A_v = np.stack([j * tau ** max(j - 1, 0) if j else np.zeros_like(tau) for j in range(deg + 1)], axis=1)
    w_v = 0.1
    A = np.vstack([A_p, w_v * A_v])
    b = np.vstack([flight.position, w_v * flight.velocity])
    coef, *_ = np.linalg.lstsq(A, b, rcond=None)
    return BallPrediction(stamp, coef, "drag")
