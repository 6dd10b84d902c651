"""The framework's shared pieces, used without any plugin: joint limits and the limit-respecting
velocity integration (harness.limits), policy-input assembly (harness.policy_inputs) and the
cradle primitive's parameters (harness.cradle). Rewards: tests/test_rewards.py; the cradle's
dynamics against the robot model: tests/test_sqp.py."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.ball import Predictor
from harness.cradle import Cradle, CradleParams
from harness.limits import JointLimits, integrate_velocity
from harness.policy_inputs import InputAssembler, InputScaling
from harness.protocols import CONTROL_PERIOD_S, BallEstimate, Command, Observation
from harness.robot import load_robot

ROBOT = load_robot()
LIMITS = JointLimits.from_robot(ROBOT)
DT = CONTROL_PERIOD_S


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.floats(0.0, 20.0))
def test_integrate_velocity_respects_every_limit_and_commands_the_realised_step(seed, scale):
    rng = np.random.default_rng(seed)
    q = rng.uniform(LIMITS.q_min, LIMITS.q_max)
    prev = Command(q=q, qd=rng.uniform(-LIMITS.qd_max, LIMITS.qd_max))
    before = (prev.q.copy(), prev.qd.copy())
    nxt = integrate_velocity(prev, rng.normal(0.0, 1.0, 7) * LIMITS.qd_max * scale, LIMITS, DT)
    assert np.all(nxt.q >= LIMITS.q_min) and np.all(nxt.q <= LIMITS.q_max)
    assert np.all(np.abs(nxt.qd) <= LIMITS.qd_max * (1 + 1e-12))
    np.testing.assert_allclose(nxt.qd, (nxt.q - prev.q) / DT)
    at_bound = (nxt.q == LIMITS.q_min) | (nxt.q == LIMITS.q_max)
    within = np.abs(nxt.qd - prev.qd) <= LIMITS.qdd_max * DT * (1 + 1e-9)
    assert np.all(within | at_bound)  # the acceleration limit, except where a bound stopped a joint
    np.testing.assert_array_equal(prev.q, before[0])  # pure: the previous command is untouched
    np.testing.assert_array_equal(prev.qd, before[1])


def test_joint_limits_validate_and_scale():
    with pytest.raises(ValueError, match=r"limits\.q_min must have shape \(7,\)"):
        JointLimits(np.zeros(6), np.ones(7), np.ones(7), np.ones(7), np.ones(7))
    with pytest.raises(ValueError, match=r"limits\.qd_max must be > 0"):
        JointLimits(np.zeros(7), np.ones(7), np.zeros(7), np.ones(7), np.ones(7))
    half = LIMITS.with_acceleration_scale(0.5)
    np.testing.assert_allclose(half.qdd_max, 0.5 * np.asarray(ROBOT.qdd_max))
    np.testing.assert_array_equal(half.qd_max, LIMITS.qd_max)
    with pytest.raises(ValueError, match=r"\(0, 1\]"):
        LIMITS.with_acceleration_scale(1.5)


def _scaling(clip: float = 5.0) -> InputScaling:
    return InputScaling(np.asarray(ROBOT.home), np.full(7, 0.3), np.array([2.0, 0.0, 1.0, -4.0, 0.0, 1.0]),
                        np.array([0.5, 0.5, 0.5, 1.0, 1.0, 1.0]), clip)


def test_input_assembler_history_ball_image_and_normalisation():
    pred = Predictor("ballistic")
    offsets = np.linspace(0.0, 1.0, 16)
    sc = _scaling()
    asm = InputAssembler(4, offsets, pred, sc)
    q0 = np.asarray(ROBOT.home, float)
    asm.reset(q0)
    qs = [q0 + 0.01 * k for k in range(1, 4)]
    for k, q in enumerate(qs[:2], start=1):
        x = asm.assemble(Observation(k * DT, q, np.zeros(7), k * DT, None, False))
        assert not x.tracking
        np.testing.assert_array_equal(x.ball, np.zeros(16 * 6))  # the normalised zero image
    ball = BallEstimate(0.03, np.array([3.0, 0.1, 1.2]), np.array([-4.5, 0.0, 2.0]), np.eye(6), 9)
    x = asm.assemble(Observation(3 * DT, qs[2], np.zeros(7), 3 * DT, ball, False))
    assert x.tracking
    hist = np.vstack([q0, *qs])  # oldest row first: q0 (from reset), then the three pushed
    np.testing.assert_allclose(x.joints, np.clip((hist - sc.mean_joints) / sc.std_joints, -5, 5).ravel())
    flight = pred.predict(ball.position, ball.velocity, ball.stamp, 3 * DT + offsets)
    p, v = flight.position, flight.velocity
    rows = np.concatenate([p, v], axis=1)
    np.testing.assert_allclose(x.ball, np.clip((rows - sc.mean_ball) / sc.std_ball, -5, 5).ravel())
    with pytest.raises(ValueError, match="stds must be > 0"):
        InputScaling(np.zeros(7), np.zeros(7), np.zeros(6), np.ones(6), 5.0)
    with pytest.raises(ValueError, match="mean_ball must be"):
        InputScaling(np.zeros(7), np.ones(7), np.zeros(5), np.ones(6), 5.0)


def test_cradle_is_usable_on_its_own_and_validates_its_parameters():
    params = CradleParams(t_s=0.3, k_v=20.0, k_w=20.0, v_c=0.5, damping=0.05)
    cradle = Cradle(ROBOT, params, LIMITS)
    assert not cradle.active
    cradle.start(0.5, np.asarray(ROBOT.home, float), np.zeros(7))
    cmd = cradle.advance(0.5 + 3 * DT)
    assert cradle.active and isinstance(cmd, Command) and cmd.q.shape == (7,)
    cradle.reset()
    assert not cradle.active
    with pytest.raises(ValueError, match=r"cradle\.t_s must be > 0, got 0\.0"):
        CradleParams(t_s=0.0, k_v=20.0, k_w=20.0, v_c=0.5, damping=0.05)
    with pytest.raises(ValueError, match=r"cradle\.k_v must be > 0, got -1\.0"):
        CradleParams(t_s=0.3, k_v=-1.0, k_w=20.0, v_c=0.5, damping=0.05)
