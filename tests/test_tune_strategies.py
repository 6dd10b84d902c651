"""harness.tune strategies and spaces: known objectives, explicit state round trips, errors."""

from __future__ import annotations

import numpy as np
import pytest

from harness.config import ConfigError
from harness.tune.bgs import BGSConfig
from harness.tune.space import Param, ParamSpace, field_space
from harness.tune.strategies import BGSStrategy, CMAConfig, CMAStrategy, make_strategy

TARGET = np.array([0.3, 0.7, 0.5, 0.15, 0.85])


def shifted_sphere(z: np.ndarray) -> np.ndarray:
    """Maximised at TARGET (fitness 0); rows of z are candidates."""
    return -((np.atleast_2d(z) - TARGET) ** 2).sum(axis=1)


def run(strategy, z0, iters, bounds=None, fitness=shifted_sphere):
    state = strategy.init(z0, bounds)
    for _ in range(iters):
        proposal = strategy.ask(state)
        state = strategy.tell(state, proposal, fitness(proposal.candidates))
    return state


def test_cma_converges_on_a_shifted_sphere_inside_the_unit_cube():
    s = CMAStrategy(CMAConfig(sigma0=0.2, popsize=8, seed=3))
    state = run(s, np.full(5, 0.5), 60, (np.zeros(5), np.ones(5)))
    assert np.abs(s.estimate(state) - TARGET).max() < 1e-3
    assert s.iteration(state) == 60


def test_bgs_converges_on_a_shifted_sphere():
    s = BGSStrategy(BGSConfig(sigma=0.05, step_size=0.02, num_directions=4, top_k=4, seed=1))
    z0 = np.full(5, 0.5)
    state = run(s, z0, 300)
    before, after = shifted_sphere(z0)[0], shifted_sphere(s.estimate(state))[0]
    assert after > 0.01 * before  # within 1 % of the starting squared distance
    assert s.iteration(state) == 300


@pytest.mark.parametrize("make", [
    lambda: CMAStrategy(CMAConfig(sigma0=0.3, popsize=6, seed=5)),
    lambda: BGSStrategy(BGSConfig(sigma=0.1, step_size=0.05, num_directions=3, top_k=2, seed=5)),
])
def test_state_round_trip_resumes_bit_identically(make):
    s = make()
    state = run(s, np.full(5, 0.4), 7, (np.zeros(5), np.ones(5)))
    restored = make().from_arrays({k: np.array(v) for k, v in s.to_arrays(state).items()})
    for _ in range(4):  # the same asks and the same updates from the saved and the live state
        pa, pb = s.ask(state), s.ask(restored)
        assert np.array_equal(pa.candidates, pb.candidates)
        f = shifted_sphere(pa.candidates)
        state, restored = s.tell(state, pa, f), s.tell(restored, pb, f)
    assert np.array_equal(s.estimate(state), s.estimate(restored))


def test_proposal_groups_pair_bgs_signs_and_pool_the_cma_population():
    bgs = BGSStrategy(BGSConfig(sigma=0.1, step_size=0.05, num_directions=3, top_k=2))
    p = bgs.ask(bgs.init(np.zeros(5)))
    assert p.candidates.shape == (6, 5) and list(p.groups) == [0, 1, 2, 0, 1, 2]
    assert np.allclose(p.candidates[:3] + p.candidates[3:], 0.0, atol=1e-7)  # θ ± σδ around θ = 0
    cma = CMAStrategy(CMAConfig(popsize=4))
    q = cma.ask(cma.init(np.full(5, 0.5), (np.zeros(5), np.ones(5))))
    assert q.candidates.shape == (4, 5) and set(q.groups) == {0}
    assert q.candidates.min() >= 0.0 and q.candidates.max() <= 1.0


def test_failed_evaluations_rank_last_not_crash():
    cma = CMAStrategy(CMAConfig(sigma0=0.2, popsize=6, seed=2))
    state = cma.init(np.full(5, 0.5), (np.zeros(5), np.ones(5)))
    for _ in range(30):
        p = cma.ask(state)
        f = shifted_sphere(p.candidates)
        f[::3] = np.nan  # a third of the episodes crash
        state = cma.tell(state, p, f)
    assert np.isfinite(cma.estimate(state)).all()
    assert shifted_sphere(cma.estimate(state))[0] > shifted_sphere(np.full(5, 0.5))[0]
    bgs = BGSStrategy(BGSConfig(sigma=0.05, step_size=0.02, num_directions=2, top_k=2))
    st = bgs.init(np.full(5, 0.5))
    p = bgs.ask(st)
    all_nan = bgs.tell(st, p, np.full(4, np.nan))
    assert np.array_equal(bgs.estimate(all_nan), bgs.estimate(st))  # nothing valid: θ unchanged
    assert bgs.summary(p, np.full(4, np.nan))["n_valid"] == 0


@pytest.mark.parametrize("build, field", [
    (lambda: CMAStrategy(CMAConfig(sigma0=-1.0)), "tune.cma.sigma0"),
    (lambda: CMAStrategy(CMAConfig(popsize=1)), "tune.cma.popsize"),
    (lambda: BGSStrategy(BGSConfig(top_k=9, num_directions=2)), "tune.bgs.top_k"),
    (lambda: make_strategy("nelder", BGSConfig(), CMAConfig()), "tune.strategy"),
])
def test_bad_strategy_options_name_the_field(build, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        build()


def test_space_maps_the_unit_cube_linearly_and_log_uniformly():
    sp = ParamSpace.of([Param("w", 1.0, 100.0, 10.0, log=True), Param("t", 0.0, 0.2, 0.05)])
    assert np.allclose(sp.to_natural([0.5, 0.5]), [10.0, 0.1])  # log midpoint of [1, 100] is 10
    assert np.allclose(sp.to_natural(sp.to_search(sp.init)), sp.init)
    assert np.allclose(sp.to_natural([-3.0, 7.0]), [1.0, 0.2])  # outside the cube: clipped
    theta = np.arange(4, dtype=np.float32)
    flat = ParamSpace.unbounded(theta)
    assert flat.to_natural(theta).dtype == np.float32 and np.array_equal(flat.to_natural(theta), theta)
    assert flat.search_bounds() is None and sp.search_bounds()[1].tolist() == [1.0, 1.0]


@pytest.mark.parametrize("params, match", [
    ([Param("w", 0.0, 1.0, 0.5, log=True)], r"tune\.params\.w: a log-scaled parameter needs low > 0"),
    ([Param("w", 1.0, 2.0, 3.0)], r"tune\.params\.w: init must be in \[1\.0, 2\.0\]"),
    ([Param("w", 2.0, 1.0, 1.5)], r"tune\.params\.w: bounds must be finite with low < high"),
    ([Param("w", 1.0, 2.0, 1.5), Param("w", 1.0, 2.0, 1.5)], r"parameter 'w' given twice"),
])
def test_bad_parameter_declarations_are_refused(params, match):
    with pytest.raises(ConfigError, match=match):
        ParamSpace.of(params)


def test_field_space_names_unknown_fields_and_bad_bounds():
    from controllers.sqp.config import SQPConfig
    from controllers.sqp.tunable import BOUNDS

    sp = field_space(SQPConfig(), ("w_p", "lam"), BOUNDS, {"lam": [0.5, 4.0]}, "tune.tunable")
    assert sp.names == ("w_p", "lam") and sp.low.tolist() == [1.0, 0.5] and sp.init.tolist() == [50.0, 2.0]
    with pytest.raises(ConfigError, match=r"tune\.tunable\.params: 'eps_p_m' is not tunable"):
        field_space(SQPConfig(), ("eps_p_m",), BOUNDS, None, "tune.tunable")
    with pytest.raises(ConfigError, match=r"tune\.tunable\.bounds\.w_p must be \[low, high\]"):
        field_space(SQPConfig(), ("w_p",), BOUNDS, {"w_p": [1.0]}, "tune.tunable")
