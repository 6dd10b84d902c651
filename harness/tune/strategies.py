"""Search strategies behind one ask/tell interface over an explicit, serialisable state.

evosax style: a strategy object holds only its (frozen) config; the state is a value passed in
and returned, so ``ask`` and ``tell`` are functions of (config, state) and a checkpoint of the
state resumes a run bit for bit::

    state = strategy.init(z0, bounds)
    proposal = strategy.ask(state)             # Proposal: candidates (m, d) + CRN groups
    fitness = evaluate(proposal.candidates)    # (m,), maximised; NaN = a failed evaluation
    state = strategy.tell(state, proposal, fitness)
    arrays = strategy.to_arrays(state)         # -> state.npz; from_arrays(arrays) -> state

``Proposal.groups`` tells the evaluator which candidates are to see the same throws under common
random numbers: BGS pairs θ + σδ_i with θ − σδ_i (group i); CMA-ES ranks a whole population, so
all λ candidates share one group.

* :class:`BGSStrategy` — :mod:`harness.tune.bgs` (the paper's optimiser, unchanged).
* :class:`CMAStrategy` — CMA-ES from the maintained ``cma`` package (Hansen's pycma). Its state
  is the pickled ``CMAEvolutionStrategy``; pycma draws its samples through the ``randn`` option,
  which we point at a :class:`_Normal` that owns a ``numpy.random.Generator``, so the sampler's
  state is inside the pickle (never numpy's global RNG) and a resumed run draws the same samples.
"""

from __future__ import annotations

import math
import pickle
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from harness.config import ConfigError
from harness.tune.bgs import BGS, BGSConfig, BGSState

STRATEGIES = ("bgs", "cma")


class StrategyError(ConfigError):
    """A strategy option outside its range (names the field)."""


@dataclass(frozen=True)
class Proposal:
    """One iteration's candidates in search coordinates and their throw groups."""

    candidates: np.ndarray  # (m, d)
    groups: np.ndarray  # (m,) int: same group -> same throws under common random numbers
    aux: Any = None  # strategy-private (BGS: the directions δ; CMA-ES: its state after ask)


class Strategy(Protocol):
    """What the tuner needs of a search strategy (fitness is maximised)."""

    name: str

    def init(self, z0: np.ndarray, bounds: tuple[np.ndarray, np.ndarray] | None) -> Any: ...

    def ask(self, state: Any) -> Proposal: ...

    def tell(self, state: Any, proposal: Proposal, fitness: np.ndarray) -> Any: ...

    def estimate(self, state: Any) -> np.ndarray:
        """The current point (what is evaluated on held-out throws and exported), (d,)."""

    def iteration(self, state: Any) -> int: ...

    def summary(self, proposal: Proposal, fitness: np.ndarray) -> dict[str, float]:
        """Log fields of one tell (e.g. ``n_valid``)."""

    def to_arrays(self, state: Any) -> dict[str, np.ndarray]: ...

    def from_arrays(self, arrays: dict[str, np.ndarray]) -> Any: ...


# ----------------------------------------------------------------------------- BGS


class BGSStrategy:
    """BGS (antithetic, orthogonal, top-k) as a :class:`Strategy`; candidates are float32."""

    name = "bgs"

    def __init__(self, cfg: BGSConfig, prefix: str = "tune.bgs"):
        try:
            cfg.validate(prefix)
        except ValueError as exc:
            raise StrategyError(str(exc)) from None
        self.cfg = cfg
        self.opt = BGS(cfg)

    def init(self, z0: np.ndarray, bounds: tuple[np.ndarray, np.ndarray] | None = None) -> BGSState:
        return self.opt.init(np.asarray(z0, np.float32))

    def ask(self, state: BGSState) -> Proposal:
        deltas = self.opt.ask(state)
        plus, minus = self.opt.candidates(state, deltas)
        n = self.cfg.num_directions
        cands = np.concatenate([np.asarray(plus, np.float32), np.asarray(minus, np.float32)])
        return Proposal(cands, np.concatenate([np.arange(n), np.arange(n)]), deltas)

    def tell(self, state: BGSState, proposal: Proposal, fitness: np.ndarray) -> BGSState:
        import jax.numpy as jnp

        n = self.cfg.num_directions
        f = np.asarray(fitness, np.float32)
        return self.opt.tell(state, proposal.aux, jnp.asarray(f[:n]), jnp.asarray(f[n:]))

    def estimate(self, state: BGSState) -> np.ndarray:
        return np.asarray(state.theta, np.float32)

    def iteration(self, state: BGSState) -> int:
        return int(state.iteration)

    def summary(self, proposal: Proposal, fitness: np.ndarray) -> dict[str, float]:
        import jax.numpy as jnp

        n = self.cfg.num_directions
        f = np.asarray(fitness, np.float32)
        est = self.opt.gradient_estimate(proposal.aux, jnp.asarray(f[:n]), jnp.asarray(f[n:]))
        return {"n_valid": int(est.n_valid)}

    def to_arrays(self, state: BGSState) -> dict[str, np.ndarray]:
        import jax

        key = state.key
        if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
            key = jax.random.key_data(key)
        return {"theta": np.asarray(state.theta, np.float32), "m": np.asarray(state.m, np.float32),
                "v": np.asarray(state.v, np.float32), "iteration": np.int64(state.iteration),
                "num_updates": np.int64(state.num_updates), "key": np.asarray(key, np.uint32)}

    def from_arrays(self, arrays: dict[str, np.ndarray]) -> BGSState:
        import jax.numpy as jnp

        return BGSState(
            theta=jnp.asarray(arrays["theta"]), m=jnp.asarray(arrays["m"]), v=jnp.asarray(arrays["v"]),
            iteration=jnp.int32(int(arrays["iteration"])), num_updates=jnp.int32(int(arrays["num_updates"])),
            key=jnp.asarray(arrays["key"], jnp.uint32),
        )


# ----------------------------------------------------------------------------- CMA-ES


@dataclass(frozen=True)
class CMAConfig:
    """CMA-ES options (``tune.cma.*``). ``sigma0`` is in search coordinates: on a bounded
    space (the unit cube) 0.2 is a fifth of every parameter's range."""

    sigma0: float = 0.2
    popsize: int = 0  # λ; 0 = pycma's default 4 + floor(3 ln d)
    seed: int = 0
    diagonal: bool = False  # separable CMA (diagonal covariance), for d in the thousands

    def validate(self, prefix: str = "tune.cma") -> None:
        if not (isinstance(self.sigma0, (int, float)) and math.isfinite(self.sigma0) and self.sigma0 > 0):
            raise StrategyError(f"{prefix}.sigma0 must be a finite float > 0, got {self.sigma0!r}")
        if not (isinstance(self.popsize, int) and (self.popsize == 0 or 2 <= self.popsize <= 10_000)):
            raise StrategyError(f"{prefix}.popsize must be 0 (default) or an int in [2, 10000], got {self.popsize!r}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**32):
            raise StrategyError(f"{prefix}.seed must be an int in [0, 2**32), got {self.seed!r}")
        if not isinstance(self.diagonal, bool):
            raise StrategyError(f"{prefix}.diagonal must be a bool, got {self.diagonal!r}")


class _Normal:
    """pycma's ``randn(*shape)``, drawing from an owned Generator (pickled with the strategy)."""

    def __init__(self, seed: int):
        self.rng = np.random.default_rng(seed)

    def __call__(self, *shape: int) -> np.ndarray:
        return self.rng.standard_normal(shape)


@dataclass(frozen=True)
class CMAState:
    """The pickled ``cma.CMAEvolutionStrategy`` (bytes): an explicit, immutable state value."""

    blob: bytes


class CMAStrategy:
    """CMA-ES (pycma) as a :class:`Strategy`; minimises −fitness, NaN ranks last."""

    name = "cma"

    def __init__(self, cfg: CMAConfig, prefix: str = "tune.cma"):
        cfg.validate(prefix)
        self.cfg = cfg

    def init(self, z0: np.ndarray, bounds: tuple[np.ndarray, np.ndarray] | None = None) -> CMAState:
        import cma

        opts: dict[str, Any] = {"randn": _Normal(self.cfg.seed), "verbose": -9, "verb_log": 0,
                                "verb_disp": 0, "seed": float("nan")}
        if self.cfg.popsize:
            opts["popsize"] = self.cfg.popsize
        if self.cfg.diagonal:
            opts["CMA_diagonal"] = True
        if bounds is not None:
            opts["bounds"] = [list(map(float, bounds[0])), list(map(float, bounds[1]))]
        es = cma.CMAEvolutionStrategy(np.asarray(z0, np.float64).tolist(), self.cfg.sigma0, opts)
        return CMAState(pickle.dumps(es))

    def ask(self, state: CMAState) -> Proposal:
        es = pickle.loads(state.blob)
        cands = np.asarray(es.ask(), np.float64)
        return Proposal(cands, np.zeros(len(cands), int), CMAState(pickle.dumps(es)))

    def tell(self, state: CMAState, proposal: Proposal, fitness: np.ndarray) -> CMAState:
        es = pickle.loads(proposal.aux.blob)  # the strategy as it was after ``ask``
        cost = -np.asarray(fitness, np.float64)
        finite = np.isfinite(cost)
        worst = float(cost[finite].max()) + 1.0 if finite.any() else 1.0
        es.tell(list(proposal.candidates), np.where(finite, cost, worst).tolist())
        return CMAState(pickle.dumps(es))

    def estimate(self, state: CMAState) -> np.ndarray:
        es = pickle.loads(state.blob)
        return np.asarray(es.result.xfavorite, np.float64)  # the distribution mean, inside the bounds

    def iteration(self, state: CMAState) -> int:
        return int(pickle.loads(state.blob).countiter)

    def summary(self, proposal: Proposal, fitness: np.ndarray) -> dict[str, float]:
        es = pickle.loads(proposal.aux.blob)
        return {"n_valid": int(np.isfinite(np.asarray(fitness, float)).sum()), "sigma": float(es.sigma)}

    def to_arrays(self, state: CMAState) -> dict[str, np.ndarray]:
        return {"cma_pickle": np.frombuffer(state.blob, np.uint8).copy()}

    def from_arrays(self, arrays: dict[str, np.ndarray]) -> CMAState:
        return CMAState(np.asarray(arrays["cma_pickle"], np.uint8).tobytes())


def make_strategy(name: str, bgs: BGSConfig, cma_cfg: CMAConfig, prefix: str = "tune") -> Strategy:
    """The strategy ``name`` ("bgs" | "cma") with its config."""
    if name == "bgs":
        return BGSStrategy(bgs, f"{prefix}.bgs")
    if name == "cma":
        return CMAStrategy(cma_cfg, f"{prefix}.cma")
    raise StrategyError(f"{prefix}.strategy must be one of {list(STRATEGIES)}, got {name!r}")


__all__ = ["STRATEGIES", "BGSStrategy", "CMAConfig", "CMAState", "CMAStrategy", "Proposal", "Strategy",
           "StrategyError", "make_strategy"]
