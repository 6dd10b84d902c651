"""SQP weights are NLP parameters: one compiled solver serves every candidate (no rebuild, no
new C), and a retuned controller plans exactly as one built with those weights."""

from __future__ import annotations

import dataclasses

import casadi
import numpy as np
import pytest

from controllers.sqp import solver as solver_module
from controllers.sqp.config import SQPConfig
from controllers.sqp.ball_polynomial import BallPrediction, ballistic_coefficients
from controllers.sqp.parameters import CostWeights, ProblemSpec
from controllers.sqp.problem import CatchProblem
from controllers.sqp.tunable import SQPTunable
from harness.ball import Predictor
from harness.config import ConfigError
from harness.robot import load_robot

BALL = BallPrediction(0.0, ballistic_coefficients(np.array([3.9, 0.1, 0.35]), np.array([-4.6, -0.1, 5.2])))


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def first_plan(planner, robot):
    res = planner.first_plan(np.asarray(robot.home, float), np.zeros(7), 0.05, BALL).best
    assert res.ok, res.status
    return res


def test_weights_are_not_part_of_the_compiled_definition(robot):
    a = CatchProblem(robot, ProblemSpec())
    b = CatchProblem(robot, dataclasses.replace(ProblemSpec(), w_p=5.0, w_v=10.0, lam=0.5, v_c=1.5))
    assert a.definition_hash() == b.definition_hash()
    c = CatchProblem(robot, dataclasses.replace(ProblemSpec(), eps_p_m=0.03))  # a constraint is not a weight
    assert c.definition_hash() != a.definition_hash()


def test_one_compiled_solver_serves_every_candidate(robot, tmp_path, monkeypatch):
    base = SQPConfig(cache_dir=str(tmp_path), latency_mode="modelled")  # no wall-time cap on a loaded machine
    tunable = SQPTunable(base, params=("w_p", "w_v", "lam", "v_c", "command_lead_s", "cradle_k_v"))
    factory = tunable.bind(robot, Predictor("ballistic"))
    ctrl = factory.ctrl
    solver = ctrl.planner.solver
    library = solver.library
    assert solver.compiled and library is not None and library.exists()
    built = {"nlpsol": 0, "compiled_library": 0}
    real_nlpsol, real_compiled = casadi.nlpsol, solver_module.compiled_library

    def counting_nlpsol(*a, **k):
        built["nlpsol"] += 1
        return real_nlpsol(*a, **k)

    def counting_compiled(*a, **k):
        built["compiled_library"] += 1
        return real_compiled(*a, **k)

    monkeypatch.setattr(casadi, "nlpsol", counting_nlpsol)
    monkeypatch.setattr(solver_module.ca, "nlpsol", counting_nlpsol)
    monkeypatch.setattr(solver_module, "compiled_library", counting_compiled)
    space = tunable.space()
    plans = []
    for z in ([0.2, 0.5, 0.3, 0.6, 0.0, 0.5], [0.9, 0.1, 0.8, 0.2, 1.0, 0.9]):
        x = space.to_natural(np.array(z))
        c = factory.controller(x)
        assert c is ctrl  # the same controller, solver and library for every candidate
        assert ctrl.config.w_p == pytest.approx(x[0]) and ctrl.cradle.params.k_v == pytest.approx(x[5])
        assert ctrl.planner.problem.weights == CostWeights(*x[:4])
        plans.append(first_plan(ctrl.planner, robot))
    assert built == {"nlpsol": 0, "compiled_library": 0}
    assert solver.n_rebuilds == 0 and solver.library == library
    assert sorted(p.name for p in tmp_path.glob("*.so")) == [library.name]
    assert not np.allclose(plans[0].plan.w(), plans[1].plan.w())  # the weights do change the plan
    monkeypatch.undo()
    # ... and exactly as a controller built with those weights from the start (same library)
    fresh_cfg = dataclasses.replace(base, **tunable.space().as_dict(space.to_natural(np.array([0.9, 0.1, 0.8, 0.2, 1.0, 0.9]))))
    fresh = SQPTunable(fresh_cfg, params=tunable.params).bind(robot, Predictor("ballistic"))
    assert fresh.ctrl.planner.solver.library == library
    assert np.array_equal(first_plan(fresh.ctrl.planner, robot).plan.w(), plans[1].plan.w())
    factory.close()
    fresh.close()


def test_sqp_tunable_rejects_what_it_cannot_tune():
    with pytest.raises(ConfigError, match=r"tune\.tunable\.params: 'n_stages' is not tunable"):
        SQPTunable(SQPConfig(), params=("n_stages",))
    with pytest.raises(ConfigError, match=r"tune\.tunable\.params\.w_p: init must be in"):
        SQPTunable(SQPConfig(w_p=5000.0), params=("w_p",))


def test_context_features_on_a_known_flight():
    from controllers.sqp.contextual import FEATURE_CENTRE, FEATURE_SCALE, context_features
    from harness.protocols import BallEstimate, Observation

    g = np.array([0.0, 0.0, -9.81])
    p0, v0 = np.array([3.0, 0.2, 1.5]), np.array([-5.0, 0.1, 1.0])
    t_c = (3.0 - 0.2) / 5.0  # reaches x = 0.2 m after 0.56 s
    p_c = p0 + v0 * t_c + 0.5 * g * t_c**2
    obs = Observation(t=0.1, q=np.zeros(7), qd=np.zeros(7), joint_stamp=0.1,
                      ball=BallEstimate(0.1, p0, v0, np.eye(6), 6), proximity=False)
    raw = context_features(obs, Predictor("ballistic")) * FEATURE_SCALE + FEATURE_CENTRE
    assert raw[0] == pytest.approx(p_c[1], abs=0.01) and raw[1] == pytest.approx(p_c[2], abs=0.06)
    assert raw[2] == pytest.approx(t_c, abs=0.011) and raw[3] == pytest.approx(np.linalg.norm(v0))


def test_contextual_sqp_retunes_once_per_throw_before_the_first_plan(robot):
    from controllers.sqp.contextual import ContextPolicy, ContextualSQPTunable
    from harness.protocols import BallEstimate, Observation

    base = SQPConfig(latency_mode="modelled")
    tunable = ContextualSQPTunable(base, params=("w_p", "lam", "cradle_t_s"))
    theta0 = tunable.space().init
    start = ContextPolicy(theta0, tunable.box()).values(np.array([0.3, -0.5, 1.0, 0.2]))
    assert np.allclose(start, [base.w_p, base.lam, base.cradle_t_s], rtol=0.15)  # θ0 ≈ the untuned SQP
    theta = theta0.copy()
    theta[-3] += 2.0  # b for w_p: a different weight for every throw
    theta[0] = 1.0  # W[w_p, intercept_y]: and one that depends on the throw
    factory = tunable.bind(robot, Predictor("ballistic"))
    ctrl = factory.controller(theta)
    home = np.asarray(robot.home, float)

    def obs(t, n):
        ball = BallEstimate(t, np.array([3.5, 0.1, 1.2]), np.array([-5.0, 0.0, 2.5]), np.eye(6), n)
        return Observation(t=t, q=home, qd=np.zeros(7), joint_stamp=t, ball=ball, proximity=False)

    ctrl.reset(obs(0.0, 0))
    ctrl.act(obs(0.04, base.min_measurements - 1))
    assert ctrl.chosen == {} and ctrl.inner.stats().solve_times_s == []  # not yet, and SQP has not planned
    ctrl.act(obs(0.048, base.min_measurements))
    chosen = dict(ctrl.chosen)
    assert set(chosen) == {"w_p", "lam", "cradle_t_s"} and chosen["w_p"] > 2 * base.w_p
    assert ctrl.inner.config.w_p == chosen["w_p"] and ctrl.inner.planner.problem.weights.w_p == chosen["w_p"]
    assert ctrl.inner.cradle.params.t_s == chosen["cradle_t_s"]
    ctrl.act(obs(0.056, base.min_measurements + 1))
    assert ctrl.chosen == chosen  # once per throw
    assert ctrl.stats().status_counts["contextualised"] == 1
    ctrl.reset(obs(0.0, 0))  # the next throw starts from the base config
    assert ctrl.chosen == {} and ctrl.inner.config == base and ctrl.inner.planner.problem.weights.w_p == base.w_p
    factory.close()


def test_controller_sqp_contextual_loads_the_committed_policy(robot):
    from hydra import compose, initialize_config_dir

    from controllers.sqp.contextual import ContextualSQPController, load_context_policy
    from harness.config import register, validate
    from harness.run import build_controller

    root = __import__("pathlib").Path(__file__).resolve().parents[1]
    register()
    with initialize_config_dir(config_dir=str(root / "conf"), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["controller=sqp_contextual"])
    run = validate(cfg)
    ctrl = build_controller(run, robot, Predictor("ballistic"))
    try:
        assert isinstance(ctrl, ContextualSQPController) and ctrl.name == "sqp_contextual"
        policy, _ = load_context_policy(run.controller.checkpoint)
        assert ctrl.policy.space.names == policy.space.names == ("w_p", "w_v", "lam", "v_c", "cradle_t_s")
        assert np.array_equal(ctrl.policy.theta, policy.theta)
    finally:
        ctrl.close()
    with pytest.raises(ValueError, match=r"controller\.checkpoint"):
        load_context_policy(root / "conf" / "tune" / "sqp_cma.yaml")
