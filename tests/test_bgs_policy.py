"""Two-tower policy: parameter count, shapes, flat θ round trip, numpy twin == JAX, normaliser."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.bgs import normaliser as nz
from controllers.bgs.policy import (
    NumpyPolicy,
    PolicyArch,
    apply as apply_eager,
    flatten,
    init_flat,
    init_params,
    num_params,
    params_from_flat,
)

apply = jax.jit(apply_eager)  # eager mode would compile every small op separately

PAPER_PARAM_COUNT = 3255  # the paper's count, and the number stated in policy.py's docstring


def test_default_architecture_has_the_papers_parameter_count():
    arch = PolicyArch()
    theta, _ = flatten(init_params(jax.random.PRNGKey(0), arch))
    assert num_params(arch) == PAPER_PARAM_COUNT
    assert theta.shape == (PAPER_PARAM_COUNT,)


def test_documented_layer_sizes():
    p = init_params(jax.random.PRNGKey(0), PolicyArch())
    assert [layer["w"].shape for layer in p["hist"]] == [(3, 7, 8), (3, 8, 8)]
    assert [layer["w"].shape for layer in p["ball"]] == [(3, 6, 16), (3, 16, 8)]
    assert p["fc"]["w"].shape == (4 * 8 + 12 * 8, 16)
    assert p["out"]["w"].shape == (16, 7)


@pytest.mark.parametrize(
    "arch",
    [
        PolicyArch(n_hist=5, n_pred=7, hist_channels=(4,), ball_channels=(3, 5), kernel_size=2, hidden=9),
        PolicyArch(n_hist=12, n_pred=20, hist_channels=(6, 6, 6), ball_channels=(8,), kernel_size=4, hidden=32),
    ],
)
def test_num_params_matches_pytree_for_other_architectures(arch):
    theta = init_flat(jax.random.PRNGKey(1), arch)
    assert theta.shape == (num_params(arch),)
    out = apply(params_from_flat(theta, arch), jnp.zeros((arch.n_hist, 7)), jnp.zeros((arch.n_pred, 6)))
    assert out.shape == (7,)


def test_flat_round_trip_and_wrong_length():
    arch = PolicyArch()
    p = init_params(jax.random.PRNGKey(2), arch)
    theta, _ = flatten(p)
    p2 = params_from_flat(np.asarray(theta), arch)
    for a, b in zip(jax.tree_util.tree_leaves(p), jax.tree_util.tree_leaves(p2)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    with pytest.raises(ValueError, match="3255"):
        params_from_flat(np.zeros(3254), arch)


def test_output_is_bounded_by_qd_max_and_small_at_init():
    arch = PolicyArch()
    rng = np.random.default_rng(0)
    qd_max = np.array([2.0, 4.3, 4.3, 4.3, 7.3, 10.3, 10.5])
    big = init_params(jax.random.PRNGKey(3), arch, out_scale=50.0)
    h, b = rng.normal(size=(8, 7)) * 5, rng.normal(size=(16, 6)) * 5
    out = np.asarray(apply(big, h, b, qd_max))
    assert np.all(np.abs(out) <= qd_max + 1e-6)
    assert np.abs(out).max() > 0.5 * qd_max.min()  # saturates somewhere: the scale is applied
    small = np.asarray(apply(init_params(jax.random.PRNGKey(3), arch), h, b, qd_max))
    assert np.all(np.abs(small) < 0.1 * qd_max)


def test_conv_tower_is_a_valid_time_convolution():
    """Shifting the history in time shifts the first conv layer's output (weight sharing)."""
    arch = PolicyArch()
    p = init_params(jax.random.PRNGKey(4), arch)
    from controllers.bgs.policy import _conv1d_valid

    x = np.random.default_rng(1).normal(size=(9, 7)).astype(np.float32)
    layer = p["hist"][0]
    y_full = np.asarray(_conv1d_valid(x, layer["w"], layer["b"]))
    y_late = np.asarray(_conv1d_valid(x[1:], layer["w"], layer["b"]))
    np.testing.assert_allclose(y_full[1:], y_late, rtol=1e-5, atol=1e-6)
    # explicit definition of one output
    manual = sum(x[j] @ np.asarray(layer["w"][j]) for j in range(3)) + np.asarray(layer["b"])
    np.testing.assert_allclose(y_full[0], manual, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_numpy_policy_equals_jax_apply(seed):
    arch = PolicyArch()
    rng = np.random.default_rng(seed)
    p = init_params(jax.random.PRNGKey(seed), arch, out_scale=1.0)
    qd_max = rng.uniform(1, 10, size=7)
    npol = NumpyPolicy.from_params(p, arch)
    for _ in range(5):
        h, b = rng.normal(size=(8, 7)), rng.normal(size=(16, 6))
        ref = np.asarray(apply(p, h.astype(np.float32), b.astype(np.float32), qd_max.astype(np.float32)))
        np.testing.assert_allclose(npol(h.ravel(), b.ravel(), qd_max), ref, rtol=1e-4, atol=1e-5 * qd_max.max())


def test_numpy_policy_equals_jax_for_uneven_towers():
    arch = PolicyArch(n_hist=6, n_pred=9, hist_channels=(5,), ball_channels=(4, 6, 3), kernel_size=2, hidden=11)
    p = init_params(jax.random.PRNGKey(7), arch, out_scale=1.0)
    h, b = np.random.default_rng(3).normal(size=(6, 7)), np.random.default_rng(4).normal(size=(9, 6))
    ref = np.asarray(apply(p, h.astype(np.float32), b.astype(np.float32)))
    np.testing.assert_allclose(NumpyPolicy.from_params(p, arch)(h.ravel(), b.ravel()), ref, atol=2e-6)


def test_apply_vmaps_over_a_batch():
    arch = PolicyArch()
    p = init_params(jax.random.PRNGKey(5), arch, out_scale=1.0)
    h = jnp.asarray(np.random.default_rng(0).normal(size=(4, 8, 7)), jnp.float32)
    b = jnp.asarray(np.random.default_rng(1).normal(size=(4, 16, 6)), jnp.float32)
    batched = jax.jit(jax.vmap(apply_eager, in_axes=(None, 0, 0)))(p, h, b)
    np.testing.assert_allclose(batched[2], apply(p, h[2], b[2]), rtol=1e-5, atol=1e-6)


def test_arch_validation_names_the_field_and_json_round_trip():
    with pytest.raises(ValueError, match=r"controller\.n_hist"):
        PolicyArch(n_hist=4)  # two k=3 VALID layers need >= 5 rows
    with pytest.raises(ValueError, match=r"controller\.hidden"):
        PolicyArch(hidden=0)
    arch = PolicyArch(hist_channels=[8, 8])  # lists from YAML become tuples
    assert arch == PolicyArch()
    assert PolicyArch.from_json(arch.to_json()) == arch
    assert dataclasses.asdict(arch)["ball_channels"] == (16, 8)


# ----------------------------------------------------------------------------- normaliser

arrays = st.integers(2, 40).flatmap(
    lambda n: st.lists(
        st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=3, max_size=3), min_size=n, max_size=n
    )
)


@settings(max_examples=40, deadline=None)
@given(data=arrays, split=st.integers(0, 40))
def test_welford_merge_equals_whole_batch(data, split):
    x = np.asarray(data)
    split = min(split, len(x))
    whole = nz.stats_from_batch(x)
    merged = nz.stats_merge(nz.stats_update(nz.stats_init(3), x[:split]), nz.stats_from_batch(x[split:]))
    np.testing.assert_allclose(merged.count, len(x))
    np.testing.assert_allclose(merged.mean, x.mean(axis=0), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(merged.m2, whole.m2, rtol=1e-7, atol=1e-6)
    mean, std = nz.stats_mean_std(merged, std_floor=0.0)
    np.testing.assert_allclose(std, x.std(axis=0), rtol=1e-6, atol=1e-6)


def test_sequential_welford_updates_match_numpy_and_merge_is_order_free():
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, size=(500, 7))
    s = nz.stats_init(7)
    for row in x:
        s = nz.stats_update(s, row[None])
    mean, std = nz.stats_mean_std(s)
    np.testing.assert_allclose(mean, x.mean(0), rtol=1e-10)
    np.testing.assert_allclose(std, x.std(0), rtol=1e-10)
    parts = [nz.stats_from_batch(c) for c in np.array_split(x, 5)]
    a = parts[0]
    for p in parts[1:]:
        a = nz.stats_merge(a, p)
    b = parts[-1]
    for p in reversed(parts[:-1]):
        b = nz.stats_merge(p, b)
    for u, v in zip(a, b):
        np.testing.assert_allclose(u, v, rtol=1e-10)


def test_masked_update_and_empty_stats_are_identity():
    mean, std = nz.stats_mean_std(nz.stats_init(6))
    np.testing.assert_array_equal(mean, 0.0)
    np.testing.assert_array_equal(std, 1.0)
    x = np.array([[1.0, np.nan], [3.0, 10.0], [5.0, 20.0]])
    s = nz.stats_from_batch(x, mask=np.isfinite(x))
    np.testing.assert_array_equal(s.count, [3, 2])
    np.testing.assert_allclose(s.mean, [3.0, 15.0])
    np.testing.assert_allclose(s.m2, [8.0, 50.0])


def test_normaliser_arrays_round_trip():
    rng = np.random.default_rng(0)
    qs, balls = rng.normal(size=(10, 7)), rng.normal(size=(10, 16, 6))
    n = nz.Normaliser(nz.stats_from_batch(qs), nz.stats_from_batch(balls[::2].reshape(-1, 6)))
    np.testing.assert_array_equal(n.joints.count, 10)
    np.testing.assert_array_equal(n.ball.count, 5 * 16)
    np.testing.assert_allclose(n.ball.mean, balls[::2].reshape(-1, 6).mean(0))
    back = nz.from_arrays(nz.to_arrays(n))
    for u, v in zip(jax.tree_util.tree_leaves(back), jax.tree_util.tree_leaves(n)):
        np.testing.assert_array_equal(u, v)
    out = nz.normalise(np.array([[100.0, -100.0, 0.0]]), np.zeros(3), np.ones(3), clip=5.0)
    np.testing.assert_array_equal(out, [[5.0, -5.0, 0.0]])


def test_init_is_deterministic_in_the_key():
    arch = PolicyArch()
    a = np.asarray(init_flat(jax.random.PRNGKey(3), arch))
    np.testing.assert_array_equal(a, np.asarray(init_flat(jax.random.PRNGKey(3), arch)))
    assert not np.array_equal(a, np.asarray(init_flat(jax.random.PRNGKey(4), arch)))
    np.testing.assert_array_equal(np.asarray(init_flat(jax.random.key(3), arch)), a)  # typed keys too
    with pytest.raises(ValueError, match=r"controller\.hist_channels"):
        PolicyArch(hist_channels=())
