"""Blackbox Gradient Sensing (BGS): antithetic, orthogonal ES with top-k direction selection.

The framework's BGS (moved here from ``controllers/bgs/optimizer.py``, which re-exports it, so
the BGS-policy trainer, the kinematic pre-training and every tunable share one optimiser; the
code is unchanged, so a run gives the same θ bit for bit on the same seed).
:class:`harness.tune.strategies.BGSStrategy` wraps it behind the tuner's ask/tell interface.

Pure core (evosax style): a frozen :class:`BGSConfig`, a :class:`BGSState` pytree, and pure
functions ``ask(cfg, state) -> deltas`` and ``tell(cfg, state, deltas, r_plus, r_minus) -> state``
(jit-compiled with the config static). :class:`BGS` binds a config for the short form
``bgs.ask(state)`` / ``bgs.tell(state, ...)``.

One iteration, with θ ∈ R^d and n = ``num_directions``:

1. ``ask``: n directions δ_i (rows of an (n, d) array) from the key ``fold_in(state.key,
   state.iteration)`` — pure and deterministic given the state. With ``orthogonal=True`` each
   block of up to d directions is the Q factor of a Gaussian (d, m) block (sign-fixed by
   diag R, so Haar-distributed; computed by Cholesky QR when m ≤ d/4), each row rescaled to the norm of an independent Gaussian
   d-vector (chi_d), so every δ_i is marginally N(0, I) while the block is exactly orthogonal
   (Choromanski et al. 2018, "Structured evolution with compact architectures").
2. The caller evaluates the antithetic pair θ ± σδ_i (see :meth:`BGS.candidates`) for every i,
   giving r⁺_i and r⁻_i. **Common random numbers are the caller's job**: both signs of a
   direction must see the same throw(s) / simulator seed, so r⁺ − r⁻ measures the policy change
   and not the throw (the harness ledger makes this a matter of passing the same trial keys).
3. ``tell``: pairs with a non-finite reward (a failed rollout) are pruned. The remaining pairs
   are ranked by ``|r⁺ − r⁻|`` (``ranking="abs_diff"``, the default) or ``max(r⁺, r⁻)``
   (``"max"``, as in ARS), and the top k = min(top_k, #valid) are kept. With
   ``reward_norm="std"`` the rewards are scaled by the std of the 2k selected rewards (ARS);
   the gradient estimate of the smoothed objective J_σ is

       g = Σ_{i ∈ top-k} (r⁺_i − r⁻_i) δ_i / (2 σ k · std)

   and θ ascends by SGD (θ += step_size · g) or Adam (bias-corrected, ascent). An iteration with
   no valid pair leaves θ and the moments unchanged and only advances the iteration (new
   directions next time).

References for the design (code written from the descriptions): Mania et al. 2018 (ARS:
antithetic pairs, top-b selection, reward std normalisation), Choromanski et al. 2018
(orthogonal ES), google/ml-compiler-opt ``compiler_opt/es`` (antithetic Monte-Carlo estimator,
top-direction filtering, f-value normalisation).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg
import numpy as np

OPTIMIZERS = ("sgd", "adam")
RANKINGS = ("abs_diff", "max")
REWARD_NORMS = ("std", "none")


@dataclass(frozen=True)
class BGSConfig:
    """Hydra schema ``train`` (the BGS part). Defaults: 50 directions = 100 rollouts per step."""

    sigma: float = 0.02  # perturbation scale σ
    step_size: float = 0.01  # SGD learning rate, or Adam's per-coordinate step
    optimizer: str = "adam"  # "sgd" | "adam"
    num_directions: int = 50  # antithetic pairs per iteration (2x rollouts)
    top_k: int = 25  # directions kept after ranking
    orthogonal: bool = True
    ranking: str = "abs_diff"  # "abs_diff": |r+ - r-|  |  "max": max(r+, r-)
    reward_norm: str = "std"  # "std": divide by the std of the selected rewards | "none"
    adam_beta1: float = 0.9
    adam_beta2: float = 0.999
    adam_eps: float = 1e-8
    seed: int = 0

    def validate(self, prefix: str = "train") -> None:
        def bad(name: str, allowed: str) -> ValueError:
            return ValueError(f"{prefix}.{name} must be {allowed}, got {getattr(self, name)!r}")

        if not (isinstance(self.sigma, (int, float)) and self.sigma > 0 and math.isfinite(self.sigma)):
            raise bad("sigma", "a finite float > 0")
        if not (isinstance(self.step_size, (int, float)) and self.step_size > 0 and math.isfinite(self.step_size)):
            raise bad("step_size", "a finite float > 0")
        if self.optimizer not in OPTIMIZERS:
            raise bad("optimizer", f"one of {OPTIMIZERS}")
        if not (isinstance(self.num_directions, int) and self.num_directions >= 1):
            raise bad("num_directions", "an int >= 1")
        if not (isinstance(self.top_k, int) and 1 <= self.top_k <= self.num_directions):
            raise bad("top_k", f"an int in [1, num_directions={self.num_directions}]")
        if not isinstance(self.orthogonal, bool):
            raise bad("orthogonal", "a bool")
        if self.ranking not in RANKINGS:
            raise bad("ranking", f"one of {RANKINGS}")
        if self.reward_norm not in REWARD_NORMS:
            raise bad("reward_norm", f"one of {REWARD_NORMS}")
        for name in ("adam_beta1", "adam_beta2"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise bad(name, "in [0, 1)")
        if not self.adam_eps > 0:
            raise bad("adam_eps", "> 0")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise bad("seed", "an int >= 0")


class BGSState(NamedTuple):
    theta: jax.Array  # (d,) current parameters
    m: jax.Array  # (d,) Adam first moment (unused by SGD)
    v: jax.Array  # (d,) Adam second moment
    iteration: jax.Array  # int32: number of tells so far (drives the directions' key)
    num_updates: jax.Array  # int32: tells that changed θ (Adam's bias-correction step)
    key: jax.Array  # base PRNG key (never split in place; directions use fold_in)


class GradientEstimate(NamedTuple):
    grad: jax.Array  # (d,) ascent direction estimate
    n_valid: jax.Array  # pairs with finite rewards
    n_selected: jax.Array  # k actually used
    reward_std: jax.Array  # the normaliser applied (1.0 with reward_norm="none" or degenerate)


def init_state(cfg: BGSConfig, theta0: jax.Array | np.ndarray) -> BGSState:
    cfg.validate()
    theta = jnp.asarray(theta0, jnp.float32)
    if theta.ndim != 1:
        raise ValueError(f"theta0 must be a flat vector, got shape {theta.shape}")
    z = jnp.zeros_like(theta)
    return BGSState(theta, z, z, jnp.int32(0), jnp.int32(0), jax.random.PRNGKey(cfg.seed))


@partial(jax.jit, static_argnums=(1, 2))
def orthogonal_gaussian(key: jax.Array, n: int, d: int) -> jax.Array:
    """(n, d) rows, orthogonal within each block of d rows, each marginally N(0, I_d)."""
    blocks = []
    for b in range(-(-n // d)):
        m = min(d, n - b * d)
        k_dir, k_norm = jax.random.split(jax.random.fold_in(key, b))
        g = jax.random.normal(k_dir, (m, d))
        if 4 * m <= d:
            # Cholesky QR: G = L Q with L = chol(G Gᵀ) — the same Q as Householder QR of Gᵀ with
            # a positive diagonal, at a fraction of the cost; G Gᵀ is well conditioned for m ≪ d.
            chol = jnp.linalg.cholesky(g @ g.T)
            q = jax.scipy.linalg.solve_triangular(chol, g, lower=True)
        else:
            qt, r = jnp.linalg.qr(g.T)  # (d, m)
            q = (qt * jnp.where(jnp.diagonal(r) < 0, -1.0, 1.0)).T  # unique (Haar) factor
        norms = jnp.linalg.norm(jax.random.normal(k_norm, (m, d)), axis=1)  # chi_d
        blocks.append(q * norms[:, None])
    return jnp.concatenate(blocks, axis=0)


def _ask(cfg: BGSConfig, state: BGSState) -> jax.Array:
    key = jax.random.fold_in(state.key, state.iteration)
    n, d = cfg.num_directions, state.theta.shape[0]
    if cfg.orthogonal:
        return orthogonal_gaussian(key, n, d)
    return jax.random.normal(key, (n, d))


def _gradient_estimate(
    cfg: BGSConfig, deltas: jax.Array, r_plus: jax.Array, r_minus: jax.Array
) -> GradientEstimate:
    r_plus = jnp.asarray(r_plus, jnp.float32)
    r_minus = jnp.asarray(r_minus, jnp.float32)
    n = r_plus.shape[0]
    valid = jnp.isfinite(r_plus) & jnp.isfinite(r_minus)
    rp = jnp.where(valid, r_plus, 0.0)
    rm = jnp.where(valid, r_minus, 0.0)
    score = jnp.abs(rp - rm) if cfg.ranking == "abs_diff" else jnp.maximum(rp, rm)
    score = jnp.where(valid, score, -jnp.inf)
    n_valid = valid.sum()
    k = jnp.minimum(cfg.top_k, n_valid)
    order = jnp.argsort(-score, stable=True)  # best first, invalid last
    rank = jnp.zeros(n, jnp.int32).at[order].set(jnp.arange(n, dtype=jnp.int32))
    sel = valid & (rank < k)
    k_f = jnp.maximum(k, 1).astype(jnp.float32)
    if cfg.reward_norm == "std":
        mean = (jnp.where(sel, rp + rm, 0.0)).sum() / (2.0 * k_f)
        var = jnp.where(sel, (rp - mean) ** 2 + (rm - mean) ** 2, 0.0).sum() / (2.0 * k_f)
        std = jnp.sqrt(var)
        std = jnp.where(std > 1e-8, std, 1.0)
    else:
        std = jnp.float32(1.0)
    diff = jnp.where(sel, rp - rm, 0.0)
    grad = diff @ deltas / (2.0 * cfg.sigma * k_f * std)
    return GradientEstimate(grad, n_valid, k, std)


def _tell(cfg: BGSConfig, state: BGSState, deltas: jax.Array, r_plus: jax.Array, r_minus: jax.Array) -> BGSState:
    est = _gradient_estimate(cfg, deltas, r_plus, r_minus)
    g = est.grad
    do = est.n_valid > 0
    t = state.num_updates + 1
    if cfg.optimizer == "adam":
        m = cfg.adam_beta1 * state.m + (1.0 - cfg.adam_beta1) * g
        v = cfg.adam_beta2 * state.v + (1.0 - cfg.adam_beta2) * g * g
        m_hat = m / (1.0 - cfg.adam_beta1 ** t.astype(jnp.float32))
        v_hat = v / (1.0 - cfg.adam_beta2 ** t.astype(jnp.float32))
        theta = state.theta + cfg.step_size * m_hat / (jnp.sqrt(v_hat) + cfg.adam_eps)
    else:
        m, v = state.m, state.v
        theta = state.theta + cfg.step_size * g
    return BGSState(
        theta=jnp.where(do, theta, state.theta),
        m=jnp.where(do, m, state.m),
        v=jnp.where(do, v, state.v),
        iteration=state.iteration + 1,
        num_updates=jnp.where(do, t, state.num_updates),
        key=state.key,
    )


ask = jax.jit(_ask, static_argnums=0)
gradient_estimate = jax.jit(_gradient_estimate, static_argnums=0)
tell = jax.jit(_tell, static_argnums=0)


def candidates(cfg: BGSConfig, state: BGSState, deltas: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The parameters to evaluate: (θ + σδ, θ − σδ), each (n, d); row i is pair i."""
    step = cfg.sigma * deltas
    return state.theta[None, :] + step, state.theta[None, :] - step


class BGS:
    """A config bound to the pure functions: ``bgs.ask(state)``, ``bgs.tell(state, ...)``."""

    def __init__(self, cfg: BGSConfig) -> None:
        cfg.validate()
        self.cfg = cfg
        static = dataclasses.replace(cfg, seed=0)  # the seed only enters init: one compile for all seeds
        self._ask = partial(ask, static)
        self._tell = partial(tell, static)
        self._estimate = partial(gradient_estimate, static)

    def init(self, theta0: jax.Array | np.ndarray) -> BGSState:
        return init_state(self.cfg, theta0)

    def ask(self, state: BGSState) -> jax.Array:
        """(num_directions, d) directions δ for this iteration (evaluate θ ± σδ)."""
        return self._ask(state)

    def candidates(self, state: BGSState, deltas: jax.Array) -> tuple[jax.Array, jax.Array]:
        return candidates(self.cfg, state, deltas)

    def tell(self, state: BGSState, deltas: jax.Array, r_plus: jax.Array, r_minus: jax.Array) -> BGSState:
        """Next state from the rewards of θ + σδ (``r_plus``) and θ − σδ (``r_minus``); NaN prunes."""
        return self._tell(state, deltas, r_plus, r_minus)

    def gradient_estimate(self, deltas: jax.Array, r_plus: jax.Array, r_minus: jax.Array) -> GradientEstimate:
        """The estimate ``tell`` uses (for logging: n_valid, n_selected, reward_std)."""
        return self._estimate(deltas, r_plus, r_minus)
