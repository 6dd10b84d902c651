"""Contextual SQP: a small policy picks SQP/cradle parameters once per throw (paper Sec. 6).

At the first tick with a usable ball estimate (``min_measurements`` measurements — never after
SQP's first plan request, which needs at least as many), the early ball state is summarised by
:func:`context_features` — where and when the predicted ball crosses the catch plane
``x = catch_x_m`` (intercept y, z, time to it) and its speed — and a linear-sigmoid policy maps
it into the box of the tuned SQP fields::

    z = sigmoid(W f + b)  in (0, 1)^k,    values = space.to_natural(z)

(``space``: the :mod:`controllers.sqp.tunable` box of the chosen fields, log-scaled where the
box is). The SQP controller is then :func:`~controllers.sqp.tunable.retune`\\ d to those values
for the rest of the throw. θ = (W (k x 4), b (k)) flat; θ0 = (0, logit(z0)) reproduces the base
config (up to the clip of z0 into [0.02, 0.98]). Trained with BGS through the tuner
(``tune=contextual_sqp``); the export is a JSON of θ, the fields and their box.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from controllers.sqp.config import SQPConfig
from controllers.sqp.controller import SQPController
from controllers.sqp.tunable import BOUNDS, retune
from harness.protocols import Command, ControllerStats, Observation
from harness.records import atomic_write_text
from harness.tune.space import ParamSpace, SpaceError, field_space

FEATURES = ("intercept_y", "intercept_z", "time_to_intercept", "speed")
# feature = (value - centre) / scale: typical throws map to about [-1, 1]
FEATURE_CENTRE = np.array([0.0, 1.0, 0.6, 6.0])
FEATURE_SCALE = np.array([0.5, 0.3, 0.2, 1.0])
Z0_CLIP = 0.02


def context_features(obs: Observation, predictor: Any, catch_x_m: float = 0.2, horizon_s: float = 1.5) -> np.ndarray:
    """(4,) normalised :data:`FEATURES` of the ball estimate in ``obs`` (zeros without one)."""
    ball = obs.ball
    if ball is None:
        return np.zeros(len(FEATURES))
    ts = obs.t + np.linspace(0.0, horizon_s, 151)
    p, _ = predictor.predict(ball.position, ball.velocity, ball.stamp, ts)
    p = np.asarray(p)
    past = np.flatnonzero(p[:, 0] <= catch_x_m)
    i = int(past[0]) if past.size else int(np.argmin(np.abs(p[:, 0] - catch_x_m)))
    raw = np.array([p[i, 1], p[i, 2], ts[i] - obs.t, float(np.linalg.norm(ball.velocity))])
    return (raw - FEATURE_CENTRE) / FEATURE_SCALE


def _sigmoid(u: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-u))


@dataclass(frozen=True)
class ContextPolicy:
    """θ (k (F + 1),) over the box ``space`` of k SQP fields."""

    theta: np.ndarray
    space: ParamSpace

    def values(self, features: np.ndarray) -> np.ndarray:
        k, f = self.space.dim, len(FEATURES)
        w = np.asarray(self.theta, float)[: k * f].reshape(k, f)
        b = np.asarray(self.theta, float)[k * f:]
        return self.space.to_natural(_sigmoid(w @ features + b))

    @staticmethod
    def initial_theta(space: ParamSpace) -> np.ndarray:
        z0 = np.clip(space.to_search(space.init), Z0_CLIP, 1.0 - Z0_CLIP)
        return np.concatenate([np.zeros(space.dim * len(FEATURES)), np.log(z0 / (1.0 - z0))])


class ContextualSQPController:
    """An :class:`SQPController` re-tuned once per throw by a :class:`ContextPolicy`."""

    def __init__(self, inner: SQPController, policy: ContextPolicy, catch_x_m: float = 0.2):
        self.inner = inner
        self.base = inner.config
        self.policy = policy
        self.catch_x_m = catch_x_m
        self.name = inner.name
        self.chosen: dict[str, float] = {}

    @property
    def last_foreground_s(self) -> float:
        return self.inner.last_foreground_s

    def reset(self, first: Observation) -> None:
        retune(self.inner, self.base)
        self.chosen = {}
        self.inner.reset(first)

    def act(self, obs: Observation) -> Command:
        b = obs.ball
        if not self.chosen and b is not None and b.n_measurements >= self.base.min_measurements:
            x = self.policy.values(context_features(obs, self.inner.predictor, self.catch_x_m))
            self.chosen = self.policy.space.as_dict(x)
            retune(self.inner, dataclasses.replace(self.base, **self.chosen))
        return self.inner.act(obs)

    def stats(self) -> ControllerStats:
        s = self.inner.stats()
        if self.chosen:
            s.count("contextualised")
        return s

    def close(self) -> None:
        self.inner.close()


@dataclass
class _ContextFactory:
    tunable: "ContextualSQPTunable"
    inner: SQPController

    def controller(self, x: np.ndarray) -> ContextualSQPController:
        return ContextualSQPController(self.inner, ContextPolicy(np.asarray(x, float), self.tunable.box()),
                                       self.tunable.catch_x_m)

    def close(self) -> None:
        self.inner.close()


@dataclass(frozen=True)
class ContextualSQPTunable:
    """θ of the context policy over the SQP fields ``params`` (boxes from :data:`BOUNDS`)."""

    controller: SQPConfig
    params: tuple[str, ...] = ("w_p", "w_v", "lam", "v_c", "cradle_t_s")
    bounds: dict = field(default_factory=dict)
    catch_x_m: float = 0.2
    prefix: str = "tune.tunable"

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", tuple(self.params))
        if not isinstance(self.controller, SQPConfig):
            raise SpaceError(f"{self.prefix}: ContextualSQPTunable tunes controller=sqp, "
                             f"got {type(self.controller).__name__}")
        if not (math.isfinite(self.catch_x_m) and -1.0 <= self.catch_x_m <= 2.0):
            raise SpaceError(f"{self.prefix}.catch_x_m must be in [-1, 2] m, got {self.catch_x_m}")
        self.box()  # validates

    @property
    def name(self) -> str:
        return self.controller.name

    def box(self) -> ParamSpace:
        """The box of the SQP fields the policy outputs."""
        return field_space(self.controller, self.params, BOUNDS, self.bounds, self.prefix)

    def space(self) -> ParamSpace:
        return ParamSpace.unbounded(ContextPolicy.initial_theta(self.box()), "context_theta")

    def bind(self, robot: Any, predictor: Any) -> _ContextFactory:
        return _ContextFactory(self, SQPController(self.controller, robot, predictor))

    def export(self, path: Path, x: np.ndarray, metadata: dict) -> Path:
        out = Path(path).with_suffix(".json")
        box = self.box()
        doc = {"theta": [float(v) for v in np.asarray(x, float)], "params": list(self.params),
               "low": box.low.tolist(), "high": box.high.tolist(), "log": box.log.tolist(),
               "features": list(FEATURES), "feature_centre": FEATURE_CENTRE.tolist(),
               "feature_scale": FEATURE_SCALE.tolist(), "catch_x_m": self.catch_x_m, "metadata": metadata}
        atomic_write_text(out, json.dumps(doc, indent=1, sort_keys=True) + "\n")
        return out

    def arrays(self) -> dict[str, np.ndarray]:
        return {}

    def with_arrays(self, arrays: dict[str, np.ndarray]) -> "ContextualSQPTunable":
        return self
