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
from harness.config import to_domain
from harness.tune.space import Param, ParamSpace, SpaceError, field_space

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
    p = predictor.predict(ball.position, ball.velocity, ball.stamp, ts).position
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


@dataclass(frozen=True)
class ContextualSQPConfig:
    """Hydra schema of ``controller=sqp_contextual``: a tuned context policy over an SQP config."""

    name: str = "sqp_contextual"
    checkpoint: str = "conf/tune/tuned/contextual_sqp.json"  # the tuner's export (its contents enter the config hash)
    sqp: Any = field(default_factory=dict)  # the SQP phase's config node (conf/controller/sqp.yaml)

    def __post_init__(self) -> None:
        if not str(self.checkpoint).endswith(".json"):
            raise ValueError(f"controller.checkpoint must be a context policy .json (python -m harness.tune "
                             f"tune=contextual_sqp writes best.json), got {self.checkpoint!r}")
        if not isinstance(self.sqp, dict):
            raise ValueError(f"controller.sqp must be an SQP controller config, got {self.sqp!r}")


def load_context_policy(path: str | Path) -> tuple[ContextPolicy, float]:
    """(policy, catch_x_m) from a tuner export (a relative path is also tried from the repository root)."""
    p = Path(path)
    if not p.exists() and not p.is_absolute():
        p = Path(__file__).resolve().parents[2] / p
    try:
        doc = json.loads(p.read_text())
        box = ParamSpace.of([Param(n, lo, hi, lo, bool(lg)) for n, lo, hi, lg in
                             zip(doc["params"], doc["low"], doc["high"], doc["log"])], "controller.checkpoint")
        theta = np.asarray(doc["theta"], float)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"controller.checkpoint: {path}: not a context policy ({type(exc).__name__}: {exc})") from None
    if theta.size != box.dim * (len(FEATURES) + 1) or list(doc.get("features", [])) != list(FEATURES):
        raise ValueError(f"controller.checkpoint: {path}: policy shape does not match {len(FEATURES)} features "
                         f"x {box.dim} parameters")
    return ContextPolicy(theta, box), float(doc.get("catch_x_m", 0.2))


class ContextualSQPController:
    """An :class:`SQPController` re-tuned once per throw by a :class:`ContextPolicy`.

    Built by the composition root from :class:`ContextualSQPConfig` (``controller=sqp_contextual``)
    or, by the tuner, :meth:`from_parts` around one shared SQP controller.
    """

    def __init__(self, config: ContextualSQPConfig, robot: Any, predictor: Any):
        values = {k: v for k, v in config.sqp.items() if k != "_target_"}
        inner = SQPController(to_domain(SQPConfig, values), robot, predictor)
        policy, catch_x_m = load_context_policy(config.checkpoint)
        unknown = sorted(set(policy.space.names) - set(BOUNDS))
        if unknown:
            raise ValueError(f"controller.checkpoint: {unknown} are not tunable SQP fields")
        self._setup(inner, policy, catch_x_m)
        self.name = config.name

    @classmethod
    def from_parts(cls, inner: SQPController, policy: ContextPolicy, catch_x_m: float = 0.2) -> "ContextualSQPController":
        self = cls.__new__(cls)
        self._setup(inner, policy, catch_x_m)
        return self

    def _setup(self, inner: SQPController, policy: ContextPolicy, catch_x_m: float) -> None:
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
        return ContextualSQPController.from_parts(self.inner, ContextPolicy(np.asarray(x, float), self.tunable.box()),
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
