"""Two-tower CNN policy (paper sec. 4.2): pure JAX functions of a parameter pytree.

Architecture (the defaults of :class:`PolicyArch`; **3,255 parameters**, the paper's count)::

    joint-position history  (n_hist=8, 7)  ─ conv1d k=3, 7→8,  tanh ─ conv1d k=3, 8→8, tanh ─ flatten (4·8 = 32)
    predicted ball p, v     (n_pred=16, 6) ─ conv1d k=3, 6→16, tanh ─ conv1d k=3, 16→8, tanh ─ flatten (12·8 = 96)
    concat (128) ─ dense 128→16, tanh ─ dense 16→7, tanh ─ × qd_max·qd_scale  →  q̇_cmd (7,)

    parameters: tower 1: 3·7·8+8 = 176, 3·8·8+8 = 200         (376)
                tower 2: 3·6·16+16 = 304, 3·16·8+8 = 392      (696)
                dense:   128·16+16 = 2064, 16·7+7 = 119       (2183)      total 3,255

Convolutions run along time with VALID padding; each image is (time, channels), i.e. the 7 joints
(resp. 6 ball coordinates) are the input channels, so one kernel slides over the time axis.
The ball image holds the predictor's (p, v) at ``n_pred`` times evenly spaced over
``[t, t + pred_horizon_s]`` (row 0 = now). Inputs are already normalised
(:mod:`controllers.bgs.normaliser`). The tanh output times ``qd_max · qd_scale`` is the commanded
joint velocity; the controller clips it and integrates it into a (q, q̇) command.

Why tanh throughout: the blackbox optimiser perturbs every weight; bounded smooth units keep the
reward landscape smooth under those perturbations (as in ARS/ES policies). The output layer is
initialised ×0.01 (``init_params(..., out_scale)``) so an untrained policy barely moves.

The paper gives only the total (3,255) and the two-tower shape; the sizes above are our choice
landing exactly on it: 8 history ticks (≈ 107 ms at 75 Hz) and 16 ball samples 1/15 s apart
(the ~0.9 s flight fits in the 1 s horizon), two k=3 conv layers per tower, hidden width 16.

Inference: :class:`NumpyPolicy` evaluates the *same* parameters with numpy. Each VALID conv
layer is a linear map of its (tiny) flattened input, so it is folded once into a dense
(Toeplitz) matrix at construction; one action is then six small matmuls (two per tower, two
dense) with no JAX dispatch. ``benchmarks/policy_latency.py`` measured a whole controller action
at ~0.04 ms median with it versus ~0.13–0.17 ms through ``jax.jit(apply)`` on one CPU core, so the
controller defaults to it; ``tests/test_bgs_policy.py`` holds it equal to :func:`apply`.
Parameter initialisation draws with numpy (seeded from the JAX key) because compiling JAX's
sampler for every layer shape costs seconds on CPU.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from controllers.bgs.arch import PolicyArch, num_params, tower_output_size  # re-exported: the network's one description
from harness.policy_inputs import N_BALL_FEATURES
from harness.protocols import N_JOINTS


Params = dict[str, Any]


def init_params(key: jax.Array | int, cfg: PolicyArch, out_scale: float = 0.01) -> Params:
    """LeCun-normal weights, zero biases; the output layer's weights scaled by ``out_scale``.

    ``key`` is a JAX PRNG key (or an int seed); the draws use numpy's generator seeded from the
    key's data — the same key gives the same parameters, without compiling a JAX sampler for
    every layer shape (seconds on CPU).
    """
    if isinstance(key, (int, np.integer)):
        seed = [int(key)]
    else:
        data = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
        seed = np.asarray(data, dtype=np.uint32).ravel().tolist()
    rng = np.random.default_rng(seed)
    k = cfg.kernel_size

    def dense_init(shape: tuple[int, ...], fan_in: int, scale: float = 1.0) -> np.ndarray:
        return (scale * rng.standard_normal(shape) / np.sqrt(fan_in)).astype(np.float32)

    def tower(c_in: int, chans: tuple[int, ...]) -> list[dict[str, np.ndarray]]:
        layers = []
        for c_out in chans:
            layers.append({"w": dense_init((k, c_in, c_out), k * c_in), "b": np.zeros(c_out, np.float32)})
            c_in = c_out
        return layers

    hist = tower(N_JOINTS, cfg.hist_channels)
    ball = tower(N_BALL_FEATURES, cfg.ball_channels)
    flat = tower_output_size(cfg.n_hist, cfg.hist_channels, k) + tower_output_size(cfg.n_pred, cfg.ball_channels, k)
    return {
        "hist": hist,
        "ball": ball,
        "fc": {"w": dense_init((flat, cfg.hidden), flat), "b": np.zeros(cfg.hidden, np.float32)},
        "out": {"w": dense_init((cfg.hidden, N_JOINTS), cfg.hidden, out_scale), "b": np.zeros(N_JOINTS, np.float32)},
    }


def _conv1d_valid(x: jax.Array, w: jax.Array, b: jax.Array) -> jax.Array:
    """x (n, c_in), w (k, c_in, c_out) -> (n - k + 1, c_out)."""
    k = w.shape[0]
    n_out = x.shape[0] - k + 1
    y = b
    for j in range(k):
        y = y + x[j : j + n_out] @ w[j]
    return y


def apply(params: Params, obs_hist: jax.Array, ball_pred: jax.Array, qd_max: jax.Array | float = 1.0) -> jax.Array:
    """Commanded joint velocities (7,) = tanh(net(obs_hist, ball_pred)) · qd_max.

    ``obs_hist`` (n_hist, 7) and ``ball_pred`` (n_pred, 6) are normalised inputs (oldest/earliest
    row first). Pass ``qd_max = robot.qd_max · arch.qd_scale``; with the default 1.0 the output
    is the raw tanh in [-1, 1]. Use ``jax.vmap`` for batches.
    """
    h = obs_hist
    for layer in params["hist"]:
        h = jnp.tanh(_conv1d_valid(h, layer["w"], layer["b"]))
    o = ball_pred
    for layer in params["ball"]:
        o = jnp.tanh(_conv1d_valid(o, layer["w"], layer["b"]))
    z = jnp.concatenate([h.reshape(-1), o.reshape(-1)])
    z = jnp.tanh(z @ params["fc"]["w"] + params["fc"]["b"])
    return jnp.tanh(z @ params["out"]["w"] + params["out"]["b"]) * qd_max


# ---------------------------------------------------------------- flat θ <-> pytree


def flatten(params: Params) -> tuple[jax.Array, Any]:
    """(θ (d,), unravel) — ``unravel(θ)`` rebuilds the pytree (``jax.flatten_util.ravel_pytree``)."""
    return ravel_pytree(params)


@functools.lru_cache(maxsize=16)
def unraveler(arch: PolicyArch):
    """The ``unravel`` function for ``arch`` (structure only; cached per architecture)."""
    # a plain integer seed: inside jax.jit a traced PRNG key could not seed the numpy sampler
    return ravel_pytree(init_params(0, arch))[1]


def params_from_flat(theta: np.ndarray | jax.Array, arch: PolicyArch) -> Params:
    theta = jnp.asarray(theta, jnp.float32)
    d = num_params(arch)
    if theta.shape != (d,):
        raise ValueError(f"theta has shape {tuple(theta.shape)}, the architecture needs ({d},)")
    return unraveler(arch)(theta)


def init_flat(key: jax.Array, arch: PolicyArch, out_scale: float = 0.01) -> jax.Array:
    return flatten(init_params(key, arch, out_scale))[0]


# ---------------------------------------------------------------- numpy inference


def _conv_as_dense(w: np.ndarray, b: np.ndarray, n_in: int) -> tuple[np.ndarray, np.ndarray]:
    """A VALID conv1d layer as a dense map of the time-major flattened input.

    Returns (W (n_in·c_in, n_out·c_out), b (n_out·c_out,)) with ``y.ravel() = x.ravel() @ W + b``.
    """
    k, c_in, c_out = w.shape
    n_out = n_in - k + 1
    dense = np.zeros((n_in, c_in, n_out, c_out))
    for t in range(n_out):
        dense[t : t + k, :, t, :] = w
    return dense.reshape(n_in * c_in, n_out * c_out), np.tile(b, n_out)


@dataclass(frozen=True)
class NumpyPolicy:
    """numpy evaluation of :func:`apply` with the same parameters (for the 75 Hz loop).

    Build with :meth:`from_params`; :meth:`__call__` takes the flattened normalised inputs.
    """

    hist_layers: tuple[tuple[np.ndarray, np.ndarray], ...]  # folded conv layers (W, b)
    ball_layers: tuple[tuple[np.ndarray, np.ndarray], ...]
    fc: tuple[np.ndarray, np.ndarray]
    out: tuple[np.ndarray, np.ndarray]

    @classmethod
    def from_params(cls, params: Params, arch: PolicyArch) -> NumpyPolicy:
        p = jax.tree_util.tree_map(lambda a: np.asarray(a, dtype=np.float64), params)

        def fold(layers: list[dict[str, np.ndarray]], n: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
            out = []
            for layer in layers:
                out.append(_conv_as_dense(layer["w"], layer["b"], n))
                n = n - layer["w"].shape[0] + 1
            return tuple(out)

        return cls(
            hist_layers=fold(p["hist"], arch.n_hist),
            ball_layers=fold(p["ball"], arch.n_pred),
            fc=(p["fc"]["w"], p["fc"]["b"]),
            out=(p["out"]["w"], p["out"]["b"]),
        )

    def __call__(self, hist_flat: np.ndarray, ball_flat: np.ndarray, qd_max: np.ndarray | float = 1.0) -> np.ndarray:
        """``hist_flat`` = obs_hist.ravel() (n_hist·7,), ``ball_flat`` = ball_pred.ravel() (n_pred·6,)."""
        h = hist_flat
        for w, b in self.hist_layers:
            h = np.tanh(h @ w + b)
        o = ball_flat
        for w, b in self.ball_layers:
            o = np.tanh(o @ w + b)
        z = np.tanh(np.concatenate((h, o)) @ self.fc[0] + self.fc[1])
        return np.tanh(z @ self.out[0] + self.out[1]) * qd_max
