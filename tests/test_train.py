"""BGS training entry point (harness/train.py) and the kinematic pre-training model."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from harness.config import ConfigError
from harness.train import STATE_FILE, TrainConfig, iteration_throws, train, train_config
from harness.tune.evaluator import WorkerSpec, close_worker, init_worker, rollouts

CONF = Path(__file__).resolve().parents[1] / "conf"

TINY = [
    "train.num_directions=2", "train.top_k=1", "train.throws_per_direction=1", "train.eval_every=0",
    "train.checkpoint_every=1", "train.n_workers=0", "train.pretrain.iterations=0",
]


def composed(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="train", overrides=list(overrides))


def quiet(_msg):
    pass


@pytest.mark.parametrize(
    "override, field",
    [
        ("train.sigma=-1", "train.sigma"),
        ("train.top_k=99", "train.top_k"),
        ("train.optimizer=rmsprop", "train.optimizer"),
        ("train.workers=dask", "train.workers"),
        ("train.n_workers=-1", "train.n_workers"),
        ("train.eval_trials=0", "train.eval_trials"),
        ("train.max_episodes=0", "train.max_episodes"),
        ("train.init_checkpoint=foo.pt", "train.init_checkpoint"),
        ("train.reward.kind=bogus", "train.reward.kind"),
        ("train.pretrain.method=sgd", "train.pretrain.method"),
    ],
)
def test_validation_errors_name_the_field(override, field):
    cfg = composed(override, "train.pretrain.iterations=5")
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        train_config(cfg.train)


def test_default_config_validates():
    tc = train_config(composed().train)
    assert isinstance(tc, TrainConfig)
    assert tc.seed >= 1  # disjoint from the harness's default evaluation ledger (seed 0)
    assert tc.common_random_numbers and tc.workers == "local"
    cfg = composed()
    assert cfg.loop.latency_mode == "modelled"


def test_common_random_numbers_share_throws():
    from harness.ball import LACROSSE
    from harness.robot import load_robot

    cfg = composed(*TINY)
    tc = train_config(cfg.train)
    from harness.config import validate

    run = validate(cfg)
    ws = load_robot().workspace()
    plus, minus = iteration_throws(tc, 3, run.thrower, ws, LACROSSE)
    assert [[t.trial for t in p] for p in plus] == [[t.trial for t in m] for m in minus]
    later, _ = iteration_throws(tc, 4, run.thrower, ws, LACROSSE)
    assert {t.trial for p in plus for t in p}.isdisjoint({t.trial for p in later for t in p})
    tc2 = train_config(composed(*TINY, "train.common_random_numbers=false").train)
    p2, m2 = iteration_throws(tc2, 3, run.thrower, ws, LACROSSE)
    assert {t.trial for p in p2 for t in p}.isdisjoint({t.trial for m in m2 for t in m})
    # the same throw rows -> the same episode (perception noise and world draws included)
    from controllers.bgs.policy import init_flat
    from controllers.bgs import pretrain as pt

    from controllers.bgs.tunable import BGSPolicyTunable
    from harness.tune.objectives import RewardObjective

    arch = run.controller.arch()
    theta = np.asarray(init_flat(jax.random.PRNGKey(1), arch, 0.5), np.float32)
    robot = load_robot()
    bp, bv = pt.ball_truth(plus[0], LACROSSE, 20)
    norm = pt.default_normaliser(robot, arch, bp, bv)
    spec = WorkerSpec(run.backend_target, run.backend, run.ball, run.predictor_model, run.loop,
                      BGSPolicyTunable(arch, norm, theta), RewardObjective(tc.reward))
    init_worker(spec)
    try:
        a, b = rollouts(theta, plus[0]), rollouts(theta, minus[0])
    finally:
        close_worker()
    assert a == b and all(np.isfinite(r.objective) for r in a)


def test_tiny_run_checkpoint_and_log(tmp_path):
    from harness.training_log import read_training_log

    cfg = composed(*TINY, "train.iterations=2", "train.n_workers=1", "train.eval_every=2",
                   "train.eval_trials=2")
    out = train(cfg, tmp_path, log=quiet)
    assert out["iteration"] == 2
    for name in (STATE_FILE, "policy.npz", "best.npz", "train_log.csv"):
        assert (tmp_path / name).exists(), name
    log = read_training_log(tmp_path / "train_log.csv")
    df = log.frame
    assert list(df["iteration"]) == [0, 1, 2]
    assert df["episodes"].iloc[-1] == 2 + 4 + 4 + 2  # eval 2, 2 x (2 dirs x 2 signs), eval 2
    assert np.isfinite(df["eval_catch_rate"].iloc[-1])
    from controllers.bgs.controller import load_checkpoint

    ck = load_checkpoint(tmp_path / "policy.npz")
    assert np.array_equal(ck.theta, out["theta"].astype(np.float32))


def test_resume_is_exact(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    straight = train(composed(*TINY, "train.iterations=3"), a, log=quiet)
    train(composed(*TINY, "train.iterations=2"), b, log=quiet)
    resumed = train(composed(*TINY, "train.iterations=3"), b, log=quiet)
    assert resumed["iteration"] == 3
    assert np.array_equal(straight["theta"], resumed["theta"])  # bit for bit
    assert (a / "train_log.csv").read_text().count("\n") == (b / "train_log.csv").read_text().count("\n")


def test_resume_refuses_a_different_config(tmp_path):
    train(composed(*TINY, "train.iterations=1"), tmp_path, log=quiet)
    with pytest.raises(ConfigError, match="different config"):
        train(composed(*TINY, "train.iterations=2", "train.sigma=0.05"), tmp_path, log=quiet)


def test_pretrain_fk_and_head_path_match_pybullet():
    """The kinematic model's FK equals PyBullet's head pose; its tracking (commands followed
    exactly) keeps the head within a few cm of PyBullet's for a fixed command sequence."""
    from controllers.bgs import pretrain as pt
    from harness.ball import LACROSSE
    from harness.protocols import CONTROL_PERIOD_S, Command
    from harness.robot import load_robot
    from harness.throws import ThrowerConfig, make_ledger
    from sim.backend import PyBulletBackend, SimConfig

    robot = load_robot()
    throw = make_ledger(ThrowerConfig(), 7, 1, robot.workspace(), LACROSSE)[0]
    from sim.sensors import JointSensorConfig
    from sim.servo import ActuatorConfig

    # The kinematic pre-training model assumes the head follows the command (track_alpha = 1), as
    # the legacy PD arm does; the servo lags it by its dead time (BGS fine-tuning in PyBullet
    # absorbs that), so this check of the model runs on the PD arm with exact joint readings.
    backend = PyBulletBackend(SimConfig(actuator=ActuatorConfig(model="pd"), joint_sensor=JointSensorConfig(model="ideal")),
                              LACROSSE, robot)
    try:
        obs = backend.reset(throw)
        dt = CONTROL_PERIOD_S
        amp = np.array([1.0, 1.5, 1.0, -1.0, 2.0, 1.5, 2.0])
        q_cmd, qd_prev = robot.home.copy(), np.zeros(7)
        cmds, meas, heads = [], [obs.q], [backend.ground_truth().head_pos]
        for k in range(45):
            qd = np.clip(amp * np.sin(2 * np.pi * k * dt / 0.8), qd_prev - robot.qdd_max * dt, qd_prev + robot.qdd_max * dt)
            q_new = q_cmd + qd * dt
            qd_prev, q_cmd = (q_new - q_cmd) / dt, q_new
            cmds.append(q_cmd.copy())
            obs = backend.step(Command(q=q_cmd.copy(), qd=qd_prev.copy()), 0.001)
            meas.append(obs.q)
            heads.append(backend.ground_truth().head_pos)
    finally:
        backend.close()
    fk = jax.vmap(pt.make_fk(robot))
    heads = np.array(heads)
    p_meas = np.asarray(fk(jnp.asarray(np.array(meas), jnp.float32))[0])
    assert np.abs(p_meas - heads).max() < 1e-4  # same kinematic chain
    q_model = np.array([robot.home] + cmds)  # track_alpha = 1: the head follows the command
    p_model = np.asarray(fk(jnp.asarray(q_model, jnp.float32))[0])
    assert np.linalg.norm(p_model - heads, axis=1).max() < 0.04


def test_pretrain_rollout_runs_the_controller_integration():
    """A pre-training episode obeys the controller's velocity/acceleration clipping and scores finite."""
    from controllers.bgs import pretrain as pt
    from controllers.bgs.policy import PolicyArch, init_flat
    from harness.ball import LACROSSE
    from harness.robot import load_robot
    from harness.throws import ThrowerConfig, make_ledger

    robot = load_robot()
    arch = PolicyArch()
    cfg = pt.PretrainConfig(iterations=0, time_limit_s=0.5)
    throws = make_ledger(ThrowerConfig(), 5000, 2, robot.workspace(), LACROSSE)
    model_n = int(round(cfg.time_limit_s * 75)) + 1
    bp, bv = pt.ball_truth(throws, LACROSSE, model_n)
    model = pt.make_model(robot, arch, cfg, pt.default_normaliser(robot, arch, bp, bv))
    theta = init_flat(jax.random.PRNGKey(0), arch, 3.0)
    ep = pt.rollout(model, theta, jnp.asarray(bp[0]), jnp.asarray(bv[0]), jax.random.PRNGKey(0))
    qd = np.asarray(ep["qd_cmd"])
    assert np.all(np.abs(qd) <= robot.qd_max + 1e-3)
    q = np.asarray(ep["q_cmd"])
    at_bound = (q[1:] <= robot.q_min + 1e-5) | (q[1:] >= robot.q_max - 1e-5)  # stops there
    jump = np.abs(np.diff(qd, axis=0))
    assert np.all((jump <= robot.qdd_max / 75.0 + 1e-3) | at_bound)
    s, c = pt.score_batch(model, theta[None], jnp.asarray(bp), jnp.asarray(bv), jax.random.split(jax.random.PRNGKey(0), 2))
    assert s.shape == (1, 2) and np.all(np.isfinite(np.asarray(s)))


def test_ray_workers_need_ray_or_say_so():
    try:
        import ray  # noqa: F401
    except ImportError:
        from harness.tune.evaluator import RayPool

        with pytest.raises(ConfigError, match=r"train\.workers=ray needs .*pip install -e \.\[ray\]"):
            RayPool(None, 1)
    else:
        pytest.skip("ray is installed; the actor pool is exercised by the slow suite")


@pytest.mark.slow
def test_ray_pool_matches_local_pool(tmp_path):
    """train.workers=ray (optional extra) gives the same run as the local spawn pool."""
    pytest.importorskip("ray")
    base = (*TINY, "train.iterations=2", "train.n_workers=2", "train.eval_every=2", "train.eval_trials=2")
    local = train(composed(*base), tmp_path / "local", log=quiet)
    ray_run = train(composed(*base, "train.workers=ray"), tmp_path / "ray", log=quiet)
    assert np.array_equal(local["theta"], ray_run["theta"])
