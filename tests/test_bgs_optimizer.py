"""BGS ask/tell: convergence on analytic objectives, purity/determinism, direction structure,
top-k selection, reward normalisation, NaN pruning, config validation."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from controllers.bgs import optimizer as O
from controllers.bgs.optimizer import BGS, BGSConfig


def _run(cfg: BGSConfig, f, d: int, iters: int, seed: int = 0):
    """Full BGS loop under one jit: returns (f(θ0), f(θ_final))."""
    target = jnp.asarray(np.random.default_rng(100 + seed).normal(size=d), jnp.float32)
    state = O.init_state(cfg, jnp.zeros(d))
    fv = jax.vmap(lambda th: f(th, target))

    def body(s, _):
        deltas = O._ask(cfg, s)
        tp, tm = O.candidates(cfg, s, deltas)
        return O._tell(cfg, s, deltas, fv(tp), fv(tm)), None

    final, _ = jax.jit(lambda s: jax.lax.scan(body, s, None, length=iters))(state)
    return float(f(state.theta, target)), float(f(final.theta, target))


def quadratic(th, c):
    return -jnp.sum((th - c) ** 2)


def rastrigin_lite(th, c):
    x = th - c
    return -jnp.sum(x**2 + 0.5 * (1.0 - jnp.cos(2 * jnp.pi * x)))


def test_adam_converges_on_shifted_quadratic_200d():
    cfg = BGSConfig(sigma=0.05, step_size=0.05, num_directions=20, top_k=10)
    f0, f1 = _run(cfg, quadratic, d=200, iters=200)
    assert f1 > 0.02 * f0  # -153 -> about -1: within 2 % of the start's distance²


def test_sgd_converges_on_shifted_quadratic_200d():
    cfg = BGSConfig(sigma=0.05, step_size=0.02, optimizer="sgd", num_directions=20, top_k=10)
    f0, f1 = _run(cfg, quadratic, d=200, iters=200)
    assert f1 > 0.1 * f0


@pytest.mark.slow  # ~5-8 s on a 2-core CPU
def test_converges_on_quadratic_in_3000d():
    """The policy's scale (d ≈ 3,255): 300 iterations of 50 pairs recover > 90 % of the gap."""
    cfg = BGSConfig(sigma=0.05, step_size=0.05, num_directions=50, top_k=25)
    f0, f1 = _run(cfg, quadratic, d=3000, iters=300)
    assert f1 > 0.1 * f0


def test_converges_on_rastrigin_lite_50d():
    cfg = BGSConfig(sigma=0.3, step_size=0.05, num_directions=20, top_k=10)
    f0, f1 = _run(cfg, rastrigin_lite, d=50, iters=300)
    assert f1 > 0.05 * f0


def test_max_ranking_and_unnormalised_rewards_also_ascend():
    cfg = BGSConfig(sigma=0.05, step_size=0.05, num_directions=20, top_k=10, ranking="max", reward_norm="none", orthogonal=False)
    f0, f1 = _run(cfg, quadratic, d=100, iters=200)
    assert f1 > 0.05 * f0


def test_ask_is_pure_and_deterministic_given_the_key():
    cfg = BGSConfig(num_directions=6, top_k=3, seed=7)
    bgs = BGS(cfg)
    s = bgs.init(np.zeros(40))
    a1, a2 = np.asarray(bgs.ask(s)), np.asarray(bgs.ask(s))
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(a1, np.asarray(BGS(cfg).ask(BGS(cfg).init(np.zeros(40)))))
    assert a1.shape == (6, 40)
    other_seed = np.asarray(BGS(dataclasses.replace(cfg, seed=8)).ask(s._replace(key=jax.random.PRNGKey(8))))
    assert not np.allclose(a1, other_seed)
    r = np.arange(6.0)
    s1 = bgs.tell(s, a1, r, -r)
    s2 = bgs.tell(s, a1, r, -r)
    np.testing.assert_array_equal(np.asarray(s1.theta), np.asarray(s2.theta))
    assert int(s1.iteration) == 1 and int(s.iteration) == 0  # the input state is untouched
    assert not np.allclose(np.asarray(bgs.ask(s1)), a1)  # next iteration, new directions


@pytest.mark.parametrize("n,d", [(10, 200), (30, 40), (50, 20)])
def test_orthogonal_directions_are_orthogonal_blocks_with_chi_norms(n, d):
    deltas = np.asarray(O.orthogonal_gaussian(jax.random.PRNGKey(0), n, d), dtype=np.float64)
    assert deltas.shape == (n, d)
    for start in range(0, n, d):
        block = deltas[start : start + d]
        unit = block / np.linalg.norm(block, axis=1, keepdims=True)
        np.testing.assert_allclose(unit @ unit.T, np.eye(len(block)), atol=2e-5)


def test_orthogonal_directions_are_marginally_standard_gaussian():
    d = 1024
    deltas = np.asarray(O.orthogonal_gaussian(jax.random.PRNGKey(1), 64, d), dtype=np.float64)
    norms = np.linalg.norm(deltas, axis=1)
    assert abs(norms.mean() - np.sqrt(d - 0.5)) < 0.3  # E chi_d ≈ sqrt(d - 1/2); sd of the mean ≈ 0.09
    assert abs(deltas.mean()) < 0.02  # 65,536 entries: sd of the mean ≈ 0.004
    assert abs(deltas.var() - 1.0) < 0.03


def test_top_k_selection_and_gradient_formula():
    cfg = BGSConfig(sigma=0.1, step_size=1.0, optimizer="sgd", num_directions=4, top_k=2)
    deltas = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], dtype=np.float32)
    r_plus = np.array([1.0, 5.0, 0.0, 2.0], dtype=np.float32)
    r_minus = np.array([0.0, 1.0, 0.5, 2.0], dtype=np.float32)
    # |r+ - r-| = [1, 4, 0.5, 0] -> directions 1 and 0
    est = BGS(cfg).gradient_estimate(deltas, r_plus, r_minus)
    sel = [1, 0]
    rewards = np.concatenate([r_plus[sel], r_minus[sel]])
    std = rewards.std()
    expected = ((r_plus - r_minus)[sel][:, None] * deltas[sel]).sum(0) / (2 * 0.1 * 2 * std)
    np.testing.assert_allclose(np.asarray(est.grad), expected, rtol=1e-5)
    assert int(est.n_selected) == 2 and int(est.n_valid) == 4
    np.testing.assert_allclose(float(est.reward_std), std, rtol=1e-6)
    # SGD step is exactly step_size * g
    s = BGS(cfg).tell(BGS(cfg).init(np.zeros(3)), deltas, r_plus, r_minus)
    np.testing.assert_allclose(np.asarray(s.theta), expected, rtol=1e-5)
    # ranking by max(r+, r-) = [1, 5, 0.5, 2] -> directions 1 and 3
    est_max = BGS(dataclasses.replace(cfg, ranking="max")).gradient_estimate(deltas, r_plus, r_minus)
    sel = [1, 3]
    std = np.concatenate([r_plus[sel], r_minus[sel]]).std()
    expected = ((r_plus - r_minus)[sel][:, None] * deltas[sel]).sum(0) / (2 * 0.1 * 2 * std)
    np.testing.assert_allclose(np.asarray(est_max.grad), expected, rtol=1e-5)


def test_nan_reward_prunes_its_pair():
    cfg = BGSConfig(sigma=0.05, step_size=0.01, num_directions=5, top_k=5)
    bgs = BGS(cfg)
    s = bgs.init(np.zeros(30))
    deltas = np.asarray(bgs.ask(s))
    rng = np.random.default_rng(0)
    rp, rm = rng.normal(size=5), rng.normal(size=5)
    rp_nan = rp.copy()
    rp_nan[2] = np.nan
    rm_inf = rm.copy()
    rm_inf[4] = np.inf
    with_nan = bgs.tell(s, deltas, rp_nan, rm_inf)
    keep = [0, 1, 3]
    cfg3 = dataclasses.replace(cfg, num_directions=3, top_k=3)
    without = BGS(cfg3).tell(s, deltas[keep], rp[keep], rm[keep])
    np.testing.assert_allclose(np.asarray(with_nan.theta), np.asarray(without.theta), rtol=1e-6, atol=1e-9)
    assert np.all(np.isfinite(np.asarray(with_nan.theta)))
    est = bgs.gradient_estimate(deltas, rp_nan, rm_inf)
    assert int(est.n_valid) == 3 and int(est.n_selected) == 3


def test_all_failed_rollouts_leave_theta_and_moments_unchanged():
    cfg = BGSConfig(num_directions=3, top_k=2)
    bgs = BGS(cfg)
    s = bgs.init(np.ones(10))
    s = bgs.tell(s, bgs.ask(s), np.ones(3), np.zeros(3))  # one real Adam step first
    nan = np.full(3, np.nan)
    s2 = bgs.tell(s, bgs.ask(s), nan, nan)
    for name in ("theta", "m", "v", "num_updates"):
        np.testing.assert_array_equal(np.asarray(getattr(s2, name)), np.asarray(getattr(s, name)))
    assert int(s2.iteration) == int(s.iteration) + 1


def test_equal_rewards_give_zero_gradient_without_dividing_by_zero():
    cfg = BGSConfig(num_directions=4, top_k=4, optimizer="sgd")
    est = BGS(cfg).gradient_estimate(np.ones((4, 5), np.float32), np.full(4, 2.0), np.full(4, 2.0))
    np.testing.assert_array_equal(np.asarray(est.grad), 0.0)
    assert float(est.reward_std) == 1.0


@pytest.mark.parametrize(
    "field,value",
    [
        ("sigma", 0.0),
        ("step_size", -1.0),
        ("optimizer", "rmsprop"),
        ("num_directions", 0),
        ("top_k", 51),
        ("ranking", "median"),
        ("reward_norm", "rank"),
        ("adam_beta1", 1.0),
        ("seed", -1),
        ("orthogonal", "yes"),
    ],
)
def test_config_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=rf"train\.{field}"):
        dataclasses.replace(BGSConfig(), **{field: value}).validate()
    BGSConfig().validate()
