"""controller=hybrid: the switch rule and signals, its config, one switch per trial in
PyBullet with the switch in the records, the cradle's take-over from the policy at the catch,
and its imports (harness only)."""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from controllers.hybrid import HybridConfig
from controllers.hybrid.controller import SwitchSignals, should_switch, switch_signals
from harness.ball import Predictor
from harness.protocols import BallEstimate, Observation

ROOT = Path(__file__).resolve().parents[1]
NAN = math.nan


@pytest.mark.parametrize("sig, rule, expect", [
    (SwitchSignals(0.10, 0.9), "time", True),
    (SwitchSignals(0.30, 0.3), "time", False),
    (SwitchSignals(0.30, 0.3), "distance", True),
    (SwitchSignals(0.30, 0.3), "either", True),
    (SwitchSignals(0.30, 0.3), "both", False),
    (SwitchSignals(0.10, 0.3), "both", True),
    (SwitchSignals(NAN, NAN), "either", False),  # no ball estimate: never switch
])
def test_switch_rule(sig, rule, expect):
    assert should_switch(sig, rule, time_s=0.15, distance_m=0.4) is expect


def test_switch_signals_on_a_known_flight():
    """A gravity-only ball aimed to pass through the head point 0.4 s from now."""
    g = np.array([0.0, 0.0, -9.81])
    head = np.array([0.2, 0.1, 1.0])
    v0 = np.array([-5.0, 0.0, 2.0])
    t_hit = 0.4
    p0 = head - v0 * t_hit - 0.5 * g * t_hit**2
    ball = BallEstimate(stamp=0.3, position=p0, velocity=v0, covariance=np.eye(6), n_measurements=9)
    obs = Observation(t=0.3, q=np.zeros(7), qd=np.zeros(7), joint_stamp=0.3, ball=ball, proximity=False)
    sig = switch_signals(obs, head, Predictor("ballistic"), horizon_s=1.0, step_s=0.001)
    assert sig.time_to_intercept_s == pytest.approx(t_hit, abs=1.5e-3)
    assert sig.distance_m == pytest.approx(np.linalg.norm(p0 - head), rel=1e-9)
    few = Observation(t=0.3, q=np.zeros(7), qd=np.zeros(7), joint_stamp=0.3,
                      ball=BallEstimate(0.3, p0, v0, np.eye(6), n_measurements=2), proximity=False)
    assert math.isnan(switch_signals(few, head, Predictor("ballistic")).time_to_intercept_s)


def phase(target: str) -> dict:
    return {"_target_": target}


@pytest.mark.parametrize("kwargs, field", [
    ({"switch_rule": "sometimes"}, "controller.switch_rule"),
    ({"switch_time_s": -0.1}, "controller.switch_time_s"),
    ({"cradle_on": "sometimes"}, "controller.cradle_on"),
    ({"cradle_lead_s": 0.9}, "controller.cradle_lead_s"),
    ({"cradle_k_v": 0.0}, "controller.cradle_k_v"),
    ({"intercept": {}}, "controller.intercept"),
    ({"policy": {"_target_": "x.Y", "checkpoint": "other.npz"}}, "controller.policy.checkpoint"),
])
def test_config_errors_name_the_field(kwargs, field):
    base = {"intercept": phase("controllers.sqp.SQPController"), "policy": phase("controllers.bgs.BGSController")}
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        HybridConfig(**{**base, **kwargs})


def test_hybrid_imports_only_harness():
    for path in (ROOT / "controllers" / "hybrid").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 else [])
            for name in names:
                top = name.split(".")[:2]
                assert top[0] not in ("sim", "hardware"), f"{path.name} imports {name}"
                assert top[0] != "controllers" or top[1] == "hybrid", f"{path.name} imports {name}"


def hybrid_run(*overrides: str):
    from harness.config import register, validate

    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        # SQP's planner latency pinned: measured solves on a loaded machine can all be late (no plan, no switch)
        cfg = compose(config_name="config", overrides=["controller=hybrid", "loop.latency_mode=modelled",
                                                       "controller.intercept.latency_mode=modelled", *overrides])
    return validate(cfg)


@pytest.fixture(scope="module")
def world():
    from harness.robot import load_robot
    from harness.run import build_backend

    run = hybrid_run()
    robot = load_robot()
    backend = build_backend(run, robot)
    yield run, robot, backend
    backend.close()


def run_trials(run, robot, backend, n=2):
    from harness.loop import RunIdentity, run_trial
    from harness.run import build_controller
    from harness.throws import make_ledger

    ctrl = build_controller(run, robot, Predictor(model=run.predictor_model, ball=run.ball))
    takeovers = []
    real = ctrl.policy.take_over
    ctrl.policy.take_over = lambda recent, cmd: (takeovers.append((len(recent), cmd)), real(recent, cmd))[1]
    ident = RunIdentity(seed=0, controller=ctrl.name, thrower=run.thrower.name, backend=run.backend.name,
                        config_hash=run.config_hash)
    out = []
    try:
        for throw in [t for t in make_ledger(run.thrower, 0, 6, robot.workspace(), run.ball) if t.reachable][:n]:
            before = len(takeovers)
            record, trace = run_trial(ctrl, backend, throw, robot, run.loop, ident)
            out.append((record, trace, len(takeovers) - before, ctrl.switch_time_s, ctrl.cradle_time_s))
    finally:
        ctrl.close()
    return out


def test_hybrid_switches_exactly_once_and_records_it(world):
    run, robot, backend = world
    for record, trace, n_takeovers, switch_t, _ in run_trials(run, robot, backend):
        assert n_takeovers == 1  # exactly one hand-over per trial
        assert math.isfinite(record.switch_time_s) and record.switch_time_s == switch_t
        assert 0.0 < record.switch_time_s < trace.t[-1]
        assert record.controller_mode in ("intercept", "policy", "cradle")
        counts = json.loads(record.status_counts)
        assert counts["switched"] == 1 and counts["intercept.success"] > 0 and counts["policy.ok"] > 0
        k = int(np.searchsorted(trace.t, record.switch_time_s))
        # the policy continues from the command in force: no jump at the hand-over
        jump = np.abs(trace.q_cmd[k + 1] - trace.q_cmd[k]).max()
        assert jump < 0.2, jump


def test_hybrid_that_never_switches_is_plain_intercept(world):
    _, robot, backend = world
    run = hybrid_run("controller.switch_rule=both", "controller.switch_time_s=0.0", "controller.switch_distance_m=0.0")
    for record, _, n_takeovers, _, cradle_t in run_trials(run, robot, backend, n=1):
        assert n_takeovers == 0 and math.isnan(record.switch_time_s) and math.isnan(cradle_t)
        assert record.controller_mode == "intercept" and "cradle" not in json.loads(record.status_counts)


def test_hybrid_cradle_takes_over_from_the_policy_at_the_catch(world):
    """After the switch the policy drives until the pocket sensor sees the ball (or the predicted
    closest approach is cradle_lead_s away); then the cradle primitive continues, once, from the
    policy's command in force; ``cradle_on=never`` leaves the policy in charge to the end."""
    run, robot, backend = world
    for record, trace, _, switch_t, cradle_t in run_trials(run, robot, backend):
        assert trace.proximity.any()  # these throws reach the pocket
        assert switch_t < cradle_t <= trace.t[np.argmax(trace.proximity)] + 1e-9
        assert json.loads(record.status_counts)["cradle"] == 1
        k = int(np.searchsorted(trace.t, cradle_t))
        assert np.abs(trace.q_cmd[k + 1] - trace.q_cmd[k]).max() < 0.05  # one tick of motion, no jump
        assert np.abs(trace.qd_cmd[k + 1] - trace.qd_cmd[k]).max() < 1.0  # within one tick's acceleration
    never = hybrid_run("controller.cradle_on=never")
    for record, _, n_takeovers, _, cradle_t in run_trials(never, robot, backend, n=1):
        assert n_takeovers == 1 and math.isnan(cradle_t) and "cradle" not in json.loads(record.status_counts)


def test_hybrid_policy_tunable_trains_the_policy_phase_in_place(world):
    """The hybrid's policy phase as a tunable: candidates replace the policy (θ in memory), the
    SQP phase stays the one built per worker."""
    from controllers.bgs.controller import load_checkpoint
    from controllers.bgs.policy import flatten
    from controllers.hybrid.tunable import HybridPolicyTunable

    run, robot, _ = world
    tunable = HybridPolicyTunable(run.controller)
    space = tunable.space()
    ck = load_checkpoint(ROOT / run.controller.checkpoint)
    assert space.dim == ck.theta.size and np.array_equal(space.init, ck.theta)
    assert set(tunable.arrays()) and tunable.with_arrays(tunable.arrays()).space().dim == space.dim
    factory = tunable.bind(robot, Predictor("ballistic"))
    try:
        sqp = factory.hybrid.intercept
        theta = ck.theta + np.float32(0.01)
        hybrid = factory.controller(theta)
        assert hybrid.intercept is sqp and hybrid.policy.name == "bgs"
        assert np.array_equal(np.asarray(flatten(hybrid.policy.params)[0]), theta)  # the candidate's θ
    finally:
        factory.close()
