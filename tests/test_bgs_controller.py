"""BGSController: checkpoints, observation assembly, inference backends, command integration."""

from __future__ import annotations

import os
from types import SimpleNamespace

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf

from controllers.bgs import BGSController, BGSControllerConfig, load_checkpoint, save_checkpoint
from controllers.bgs import normaliser as nz
from controllers.bgs.policy import PolicyArch, apply, init_flat, num_params, params_from_flat
from harness.ball import Predictor
from harness.protocols import CONTROL_PERIOD_S, BallEstimate, Controller, Observation

DT = CONTROL_PERIOD_S
ROBOT = SimpleNamespace(  # limits in the shape of harness.robot.RobotModel (values: parameters.md)
    q_min=np.array([-0.9, -2.88, -1.92, -1.92, -2.793, -2.094, -6.981]),
    q_max=np.array([0.9, 2.88, 1.92, 1.222, 2.793, 2.094, 6.981]),
    qd_max=np.array([2.5, 4.363, 4.363, 4.363, 7.33, 10.297, 10.472]),
    qdd_max=np.array([25.0, 20.0, 20.0, 20.0, 60.0, 60.0, 60.0]),
    jerk_max=np.full(7, 500.0),
    home=np.array([0.0, 0.0, 0.3, 0.3, 0.0, 0.5, 0.0]),
)
ARCH = PolicyArch()
PRED = Predictor("ballistic")
_apply = jax.jit(apply)


def _normaliser(seed: int = 0) -> nz.Normaliser:
    rng = np.random.default_rng(seed)
    joints, ball = nz.normaliser_init()
    for _ in range(50):
        rows = np.concatenate([rng.normal([2, 0, 1], 0.5, (16, 3)), rng.normal([-4, 0, 1], 1.0, (16, 3))], axis=1)
        joints = nz.stats_update(joints, (ROBOT.home + rng.normal(0, 0.3, 7))[None, :])
        ball = nz.stats_update(ball, rows)
    return nz.Normaliser(joints, ball)


def _obs(t: float, q: np.ndarray, ball: BallEstimate | None = None) -> Observation:
    return Observation(t=t, q=np.asarray(q, float), qd=np.zeros(7), joint_stamp=t, ball=ball, proximity=False)


def _ball(stamp: float) -> BallEstimate:
    return BallEstimate(stamp, np.array([3.5, 0.2, 1.2]), np.array([-4.5, -0.1, 2.0]), np.eye(6) * 1e-4, 10)


@pytest.fixture(scope="module")
def theta() -> np.ndarray:
    return np.asarray(init_flat(jax.random.PRNGKey(0), ARCH, out_scale=3.0))


def test_checkpoint_round_trip_is_atomic(tmp_path, theta):
    path = tmp_path / "ck" / "bgs.npz"
    n = _normaliser()
    save_checkpoint(path, theta, n, ARCH, {"iteration": 12})
    ck = load_checkpoint(path)
    np.testing.assert_array_equal(ck.theta, theta)
    assert ck.arch == ARCH and ck.metadata == {"iteration": 12}
    for u, v in zip(jax.tree_util.tree_leaves(ck.normaliser), jax.tree_util.tree_leaves(n)):
        np.testing.assert_array_equal(u, v)
    with pytest.raises(ValueError, match="3255"):
        save_checkpoint(path, theta[:-1], n, ARCH)  # a failed save leaves the old file intact
    np.testing.assert_array_equal(load_checkpoint(path).theta, theta)
    assert sorted(os.listdir(path.parent)) == ["bgs.npz"]  # no temporary files left behind


def test_controller_from_checkpoint_checks_the_architecture(tmp_path, theta):
    path = str(tmp_path / "bgs.npz")
    save_checkpoint(path, theta, _normaliser(), ARCH)
    c = BGSController(BGSControllerConfig(checkpoint=path), robot=ROBOT, predictor=PRED)
    assert isinstance(c, Controller)
    with pytest.raises(ValueError, match="hidden"):
        BGSController(BGSControllerConfig(checkpoint=path, hidden=32), robot=ROBOT, predictor=PRED)
    with pytest.raises(FileNotFoundError, match="controller.checkpoint"):
        BGSController(BGSControllerConfig(checkpoint=str(tmp_path / "missing.npz")), robot=ROBOT, predictor=PRED)


def test_config_group_builds_the_controller_through_the_composition_root(tmp_path, theta):
    """conf/controller/bgs.yaml -> harness.config schema -> harness.run.build_controller."""
    import harness.config as config
    import harness.run as run_mod

    path = str(tmp_path / "bgs.npz")
    save_checkpoint(path, theta, _normaliser(), ARCH)
    yaml = OmegaConf.load(os.path.join(os.path.dirname(__file__), "..", "conf", "controller", "bgs.yaml"))
    assert yaml.checkpoint == "controllers/bgs/checkpoints/bgs_sim.npz"
    assert "_target_" not in yaml and "/_schema/controller/bgs@_here_" in yaml.defaults  # target: the plugin's
    body = OmegaConf.masked_copy(yaml, [k for k in yaml if k != "defaults"])
    schema = config.schema_of(BGSControllerConfig, "controllers.bgs.BGSController")
    node = OmegaConf.merge(OmegaConf.structured(schema), body, {"checkpoint": path})
    values = OmegaConf.to_container(node, resolve=True)
    target = values.pop("_target_")
    domain = config.to_domain(BGSControllerConfig, values)
    assert domain.arch() == ARCH
    c = run_mod.build_controller(SimpleNamespace(controller_target=target, controller=domain), ROBOT, PRED)
    assert isinstance(c, BGSController) and c.arch == ARCH and c.name == "bgs"
    with pytest.raises(ValueError, match=r"controller\.inference"):
        BGSControllerConfig(inference="tensorflow")
    with pytest.raises(ValueError, match=r"controller\.n_pred"):
        BGSControllerConfig(n_pred=3)


def _manual_velocity(theta, n: nz.Normaliser, hist: np.ndarray, obs: Observation) -> np.ndarray:
    """The policy's q̇ computed independently of the controller's assembly code."""
    mj, sj = nz.stats_mean_std(n.joints)
    mb, sb = nz.stats_mean_std(n.ball)
    hist_n = nz.normalise(hist, mj, sj, ARCH.obs_clip)
    if obs.ball is None:
        ball_n = np.zeros((ARCH.n_pred, 6))
    else:
        times = obs.t + np.linspace(0.0, ARCH.pred_horizon_s, ARCH.n_pred)
        flight = PRED.predict(obs.ball.position, obs.ball.velocity, obs.ball.stamp, times)
        p, v = flight.position, flight.velocity
        ball_n = nz.normalise(np.concatenate([p, v], axis=1), mb, sb, ARCH.obs_clip)
    out = _apply(params_from_flat(theta, ARCH), hist_n.astype(np.float32), ball_n.astype(np.float32), (ROBOT.qd_max * ARCH.qd_scale).astype(np.float32))
    return np.asarray(out, float)


@pytest.mark.parametrize("inference", ["numpy", "jax"])
def test_observation_assembly_and_inference_match_a_manual_forward_pass(theta, inference):
    n = _normaliser()
    c = BGSController.from_params(theta, n, ARCH, ROBOT, PRED, inference=inference)
    q0 = ROBOT.home.copy()
    c.reset(_obs(0.0, q0))
    assert c.stats().mode == "no_ball"
    rng = np.random.default_rng(1)
    hist = np.tile(q0, (ARCH.n_hist, 1))
    for i in range(1, 14):
        t = i * DT
        q = q0 + rng.normal(0, 0.05, 7)
        obs = _obs(t, q, _ball(t - 0.004) if i >= 5 else None)
        hist = np.vstack([hist[1:], q])
        got = c.policy_velocity(obs)
        np.testing.assert_allclose(got, _manual_velocity(theta, n, hist, obs), rtol=1e-4, atol=1e-4)
        assert c.stats().mode == ("tracking" if i >= 5 else "no_ball")


def test_act_integrates_the_policy_velocity_against_the_previous_command(theta):
    c = BGSController.from_params(theta, _normaliser(), ARCH, ROBOT, PRED)
    q0 = ROBOT.home.copy()
    c.reset(_obs(0.0, q0))
    obs = _obs(DT, q0, _ball(DT))
    # what the policy asks for on this first tick (the history after pushing q0 again is all q0)
    probe = BGSController.from_params(theta, _normaliser(), ARCH, ROBOT, PRED)
    probe.reset(_obs(0.0, q0))
    qd_des = probe.policy_velocity(obs)
    cmd = c.act(obs)
    qd_expected = np.clip(np.clip(qd_des, -ROBOT.qd_max, ROBOT.qd_max), -ROBOT.qdd_max * DT, ROBOT.qdd_max * DT)
    np.testing.assert_allclose(cmd.qd, qd_expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(cmd.q, q0 + qd_expected * DT, rtol=1e-12)
    assert len(c.stats().solve_times_s) == 1 and c.stats().status_counts == {"ok": 1}


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(0.1, 50.0))
def test_commands_respect_position_velocity_and_acceleration_limits(seed, scale):
    theta = np.asarray(init_flat(jax.random.PRNGKey(seed), ARCH, out_scale=scale))
    c = BGSController.from_params(theta, _normaliser(seed % 3), ARCH, ROBOT, PRED)
    rng = np.random.default_rng(seed)
    q = rng.uniform(ROBOT.q_min, ROBOT.q_max)
    c.reset(_obs(0.0, q))
    prev_qd = np.zeros(7)
    for i in range(1, 60):
        q = np.clip(q + rng.normal(0, 0.2, 7), ROBOT.q_min, ROBOT.q_max)
        cmd = c.act(_obs(i * DT, q, _ball(i * DT) if i > 10 else None))
        assert np.all(cmd.q >= ROBOT.q_min - 1e-12) and np.all(cmd.q <= ROBOT.q_max + 1e-12)
        assert np.all(np.abs(cmd.qd) <= ROBOT.qd_max + 1e-9)
        # acceleration limit holds except where a joint was stopped at its position bound
        at_bound = (np.abs(cmd.q - ROBOT.q_min) < 1e-12) | (np.abs(cmd.q - ROBOT.q_max) < 1e-12)
        ok = np.abs(cmd.qd - prev_qd) <= ROBOT.qdd_max * DT + 1e-9
        assert np.all(ok | at_bound)
        prev_qd = cmd.qd


def test_from_params_rejects_a_wrong_theta_and_unknown_inference():
    with pytest.raises(ValueError, match=str(num_params(ARCH))):
        BGSController.from_params(np.zeros(10), _normaliser(), ARCH, ROBOT, PRED)
    with pytest.raises(ValueError, match="controller.inference"):
        BGSController.from_params(np.zeros(num_params(ARCH)), _normaliser(), ARCH, ROBOT, PRED, inference="tf")


def test_runs_with_the_project_robot_model(theta):
    from harness.robot import load_robot

    robot = load_robot()
    c = BGSController.from_params(theta, _normaliser(), ARCH, robot, PRED)
    q = np.asarray(robot.home, float)
    c.reset(_obs(0.0, q))
    for i in range(1, 30):
        cmd = c.act(_obs(i * DT, q, _ball(i * DT) if i > 3 else None))
        q = cmd.q
        assert np.all((cmd.q >= robot.q_min) & (cmd.q <= robot.q_max))
        assert np.all(np.abs(cmd.qd) <= robot.qd_max + 1e-9)


def test_relative_checkpoint_paths_fall_back_to_the_repository_root(tmp_path, monkeypatch):
    from controllers.bgs.controller import resolve_checkpoint

    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    monkeypatch.chdir(tmp_path)  # e.g. a Hydra job directory
    assert resolve_checkpoint("conf/controller/bgs.yaml") == os.path.join(repo, "conf/controller/bgs.yaml")
    (tmp_path / "local.npz").write_bytes(b"")
    assert resolve_checkpoint("local.npz") == "local.npz"
    with pytest.raises(FileNotFoundError, match="controller.checkpoint"):
        resolve_checkpoint("controllers/bgs/checkpoints/none.npz")
