"""harness.rewards: reward terms on hand-made episodes whose answers are known in closed form."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from harness.limits import JointLimits
from harness.rewards import (
    RewardConfig,
    catch_reward,
    episode_reward,
    fault_reward,
    limit_rewards,
    orientation_reward,
    position_reward,
    stability_reward,
)
from harness.protocols import EpisodeTrace

DT = 1.0 / 75.0
CFG = RewardConfig()
LIMITS = JointLimits(
    q_min=np.full(7, -2.0),
    q_max=np.full(7, 2.0),
    qd_max=np.full(7, 5.0),
    qdd_max=np.full(7, 20.0),
    jerk_max=np.full(7, 100.0),
)


def make_trace(T: int = 60, **over) -> EpisodeTrace:
    """Robot at rest at q = 0, head at the origin with identity rotation, ball far away at rest."""
    fields = dict(
        t=np.arange(T) * DT,
        q_cmd=np.zeros((T, 7)),
        qd_cmd=np.zeros((T, 7)),
        q=np.zeros((T, 7)),
        qd=np.zeros((T, 7)),
        head_pos=np.zeros((T, 3)),
        head_rot=np.tile(np.eye(3), (T, 1, 1)),
        ball_pos=np.tile([5.0, 0.0, 0.0], (T, 1)),
        ball_vel=np.zeros((T, 3)),
        in_pocket=np.zeros(T, bool),
        proximity=np.zeros(T, bool),
        fault=np.zeros(T, bool),
    )
    fields.update(over)
    return EpisodeTrace(**fields)


def ball_line(T: int, closest: float, speed: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """Ball flying along -x, passing the origin at lateral offset ``closest`` at tick T // 2."""
    t = np.arange(T) * DT
    tc = t[T // 2]
    pos = np.stack([-speed * (t - tc), np.full(T, closest), np.zeros(T)], axis=1)
    vel = np.tile([-speed, 0.0, 0.0], (T, 1))
    return pos, vel


# ----------------------------------------------------------------------------- position


def test_position_is_one_inside_20cm_and_exponential_outside():
    pos, vel = ball_line(60, closest=0.10)
    assert position_reward(make_trace(ball_pos=pos, ball_vel=vel), CFG) == 1.0
    pos, vel = ball_line(60, closest=0.50)
    assert position_reward(make_trace(ball_pos=pos, ball_vel=vel), CFG) == pytest.approx(math.exp(-0.3 / 0.3), rel=1e-9)
    pos, vel = ball_line(60, closest=0.80)
    assert position_reward(make_trace(ball_pos=pos, ball_vel=vel), CFG) == pytest.approx(math.exp(-0.6 / 0.3), rel=1e-9)


def test_position_is_zero_when_the_ball_is_never_known():
    assert position_reward(make_trace(ball_pos=np.full((60, 3), np.nan)), CFG) == 0.0


# ----------------------------------------------------------------------------- orientation


def _entering_ball(T: int, i0: int, direction: np.ndarray, speed: float = 5.0):
    """Ball at 0.5 m before tick i0, 0.1 m from the head from tick i0 on, moving along ``direction``."""
    pos = np.tile([0.5, 0.0, 0.0], (T, 1))
    pos[i0:] = [0.1, 0.0, 0.0]
    vel = np.tile(speed * np.asarray(direction, float), (T, 1))
    return pos, vel


@pytest.mark.parametrize(
    "direction,expected",
    [([0, 1, 0], 1.0), ([0, -1, 0], 0.0), ([1, 0, 0], 0.5), ([0, 1, 1] / np.sqrt(2), 0.5 * (1 + 1 / np.sqrt(2)))],
)
def test_orientation_scores_the_velocity_against_head_y(direction, expected):
    pos, vel = _entering_ball(40, 20, direction)
    assert orientation_reward(make_trace(T=40, ball_pos=pos, ball_vel=vel), CFG) == pytest.approx(expected, abs=1e-12)


def test_orientation_uses_the_first_close_tick_only():
    pos, vel = _entering_ball(40, 20, [0, 1, 0])
    rot = np.tile(np.eye(3), (40, 1, 1))
    rot[21:] = np.diag([1.0, -1.0, -1.0])  # net flipped after the first close tick
    assert orientation_reward(make_trace(T=40, ball_pos=pos, ball_vel=vel, head_rot=rot), CFG) == 1.0
    rot[20] = np.diag([1.0, -1.0, -1.0])
    assert orientation_reward(make_trace(T=40, ball_pos=pos, ball_vel=vel, head_rot=rot), CFG) == 0.0


def test_orientation_is_zero_if_never_close():
    pos, vel = ball_line(60, closest=0.5)
    assert orientation_reward(make_trace(ball_pos=pos, ball_vel=vel), CFG) == 0.0


# ----------------------------------------------------------------------------- stability

N_WIN = 19  # round(0.25 s * 75 Hz)


def _stability_trace(T: int, i0: int, speeds: np.ndarray, leave_at: int | None = None) -> EpisodeTrace:
    pos = np.tile([1.0, 0.0, 0.0], (T, 1))
    pos[i0:] = [0.05, 0.0, 0.0]
    if leave_at is not None:
        pos[leave_at:] = [1.0, 0.0, 0.0]
    vel = np.zeros((T, 3))
    vel[:, 0] = speeds
    return make_trace(T=T, ball_pos=pos, ball_vel=vel)


def test_stability_full_score_for_a_ball_at_rest_in_the_net():
    assert stability_reward(_stability_trace(60, 10, np.zeros(60)), CFG) == pytest.approx(1.0)


def test_stability_flat_part_needs_staying_to_the_end():
    # slow in the window, but leaves after 30 ticks: only the 0.8 speed part
    assert stability_reward(_stability_trace(60, 10, np.full(60, 0.1), leave_at=40), CFG) == pytest.approx(0.8)


def test_stability_speed_part_is_exponential_above_0p2():
    speeds = np.full(60, 1.2)  # exp(-(1.2 - 0.2) / 1.0) per tick
    expected = 0.2 + 0.8 * math.exp(-1.0)
    assert stability_reward(_stability_trace(60, 10, speeds), CFG) == pytest.approx(expected)


def test_stability_ticks_count_equally_and_not_when_away():
    # at rest for 5 window ticks, then bounced out: 0.8 * 5 / 19, no flat part
    assert stability_reward(_stability_trace(60, 10, np.zeros(60), leave_at=15), CFG) == pytest.approx(0.8 * 5 / N_WIN)
    # mixed speeds inside the window: first 10 ticks fast (3.2 m/s), the rest at rest
    speeds = np.zeros(60)
    speeds[10:20] = 3.2
    expected = 0.2 + 0.8 * (10 * math.exp(-3.0) + 9) / N_WIN
    assert stability_reward(_stability_trace(60, 10, speeds), CFG) == pytest.approx(expected)


def test_stability_window_past_the_episode_end_scores_zero():
    # episode ends 10 ticks after entering: stayed to the end (flat 0.2), 10 of 19 ticks scored
    assert stability_reward(_stability_trace(30, 20, np.zeros(30)), CFG) == pytest.approx(0.2 + 0.8 * 10 / N_WIN)


def test_stability_zero_if_never_close():
    assert stability_reward(make_trace(), CFG) == 0.0


# ----------------------------------------------------------------------------- catch / fault


def test_catch_needs_more_than_0p25s_continuously():
    prox = np.zeros(80, bool)
    prox[30:50] = True  # 20 samples: first and last 0.253 s apart
    assert catch_reward(make_trace(T=80, proximity=prox), CFG) == 1.0
    prox[49] = False  # 19 samples: 0.240 s apart
    assert catch_reward(make_trace(T=80, proximity=prox), CFG) == 0.0
    prox[:] = False
    prox[10:20] = prox[21:31] = True  # two short runs
    assert catch_reward(make_trace(T=80, proximity=prox), CFG) == 0.0


def test_fault_is_binary():
    assert fault_reward(make_trace()) == 1.0
    f = np.zeros(60, bool)
    f[33] = True
    assert fault_reward(make_trace(fault=f)) == 0.0


# ----------------------------------------------------------------------------- limits


def test_limits_all_one_inside():
    t = np.arange(60) * DT
    qd = np.tile(np.sin(2 * t)[:, None], (1, 7))  # |a| <= 2, |j| <= 4
    q = np.tile((0.5 * (1 - np.cos(2 * t)))[:, None], (1, 7))
    terms = limit_rewards(make_trace(q_cmd=q, q=q, qd_cmd=qd, qd=qd), LIMITS, CFG)
    assert terms == {"position_limit": 1.0, "velocity_limit": 1.0, "acceleration_limit": 1.0, "jerk_limit": 1.0}


def test_velocity_violation_amount_and_duration():
    qd = np.zeros((60, 7))
    qd[10:20, 2] = 5.5  # 10 % over for 10 ticks
    term = limit_rewards(make_trace(qd_cmd=qd), LIMITS, dataclasses.replace(CFG))["velocity_limit"]
    assert term == pytest.approx(math.exp(-0.1 * 10 * DT / CFG.limit_scale))
    qd[10:30, 2] = 5.5  # twice as long
    longer = limit_rewards(make_trace(qd_cmd=qd), LIMITS, CFG)["velocity_limit"]
    qd[10:30, 2] = 6.0  # and twice as much
    worse = limit_rewards(make_trace(qd_cmd=qd), LIMITS, CFG)["velocity_limit"]
    assert worse < longer < term < 1.0
    assert longer == pytest.approx(term**2)


def test_position_violation_uses_the_worse_of_commanded_and_measured():
    q_cmd = np.zeros((60, 7))
    q = np.zeros((60, 7))
    q_cmd[5:10, 0] = 2.4  # 0.4 over = 10 % of the 4.0 range, 5 ticks
    q[5:10, 0] = 2.0  # measured at the bound
    q[40:45, 6] = -2.8  # measured 0.8 under = 20 %, 5 ticks (command fine)
    term = limit_rewards(make_trace(q_cmd=q_cmd, q=q), LIMITS, CFG)["position_limit"]
    assert term == pytest.approx(math.exp(-(0.1 * 5 + 0.2 * 5) * DT / CFG.limit_scale))


def test_acceleration_from_commanded_velocity_differences():
    t = np.arange(60) * DT
    qd = np.zeros((60, 7))
    qd[:, 1] = 30.0 * t  # constant 30 rad/s^2 = 50 % over, zero jerk
    qd[:, 1] = np.minimum(qd[:, 1], 4.9)  # ...until it saturates just under qd_max
    tr = make_trace(qd_cmd=qd)
    n_over = int(np.sum(np.diff(qd[:, 1]) / DT > 20.0 + 1e-9))
    terms = limit_rewards(tr, LIMITS, CFG)
    expected_v = sum(max(a - 20.0, 0) / 20.0 for a in np.diff(qd[:, 1]) / DT) * DT
    assert n_over > 5
    assert terms["acceleration_limit"] == pytest.approx(math.exp(-expected_v / CFG.limit_scale), rel=1e-9)
    assert terms["velocity_limit"] == 1.0


def test_jerk_from_second_differences():
    t = np.arange(40) * DT
    qd = np.zeros((40, 7))
    qd[:, 4] = 100.0 * t**2  # jerk = 200 rad/s^3 = 100 % over everywhere; acc = 200 t < 200 rad/s^2
    lim = dataclasses.replace(LIMITS, qd_max=np.full(7, 50.0), qdd_max=np.full(7, 200.0))
    terms = limit_rewards(make_trace(T=40, qd_cmd=qd), lim, CFG)
    assert terms["acceleration_limit"] == 1.0
    assert terms["jerk_limit"] == pytest.approx(math.exp(-1.0 * 38 * DT / CFG.limit_scale), rel=1e-6)


def test_derivative_source_measured_sees_sensor_noise_commanded_does_not():
    rng = np.random.default_rng(0)
    qd_meas = rng.normal(0, 0.05, size=(60, 7))  # 0.05 rad/s noise -> ~1e3 rad/s^3 of "jerk"
    tr = make_trace(qd=qd_meas)
    assert limit_rewards(tr, LIMITS, CFG)["jerk_limit"] == 1.0
    measured = limit_rewards(tr, LIMITS, dataclasses.replace(CFG, derivative_source="measured"))
    assert measured["jerk_limit"] < 0.5


# ----------------------------------------------------------------------------- totals


def test_episode_reward_sim_sums_weighted_terms():
    pos, vel = _entering_ball(60, 30, [0, 1, 0], speed=0.0)
    vel[:, 1] = np.where(np.arange(60) <= 30, 5.0, 0.0)  # arrives along +y_head, then rests
    tr = make_trace(ball_pos=pos, ball_vel=vel)
    r = episode_reward(tr, CFG, LIMITS)
    assert (r.position, r.orientation) == (1.0, 1.0)
    stability = 0.2 + 0.8 * (math.exp(-4.8) + 18) / N_WIN  # first close tick still at 5 m/s
    assert r.stability == pytest.approx(stability)
    assert r.total == pytest.approx(6.0 + stability)
    assert math.isnan(r.catch) and math.isnan(r.fault)
    assert r.closest_distance_m == pytest.approx(0.1)
    cfg = dataclasses.replace(CFG, w_orientation=2.0, w_jerk_limit=0.0)
    assert episode_reward(tr, cfg, LIMITS).total == pytest.approx(6.0 + stability)


def test_episode_reward_real_uses_position_catch_fault():
    prox = np.zeros(60, bool)
    prox[20:45] = True
    fault = np.zeros(60, bool)
    pos, vel = ball_line(60, closest=0.5)
    cfg = RewardConfig(kind="real", w_catch=3.0)
    r = episode_reward(make_trace(proximity=prox, ball_pos=pos, ball_vel=vel), cfg, LIMITS)
    assert (r.catch, r.fault) == (1.0, 1.0)
    assert r.total == pytest.approx(math.exp(-1.0) + 3.0 + 1.0)
    for name in ("orientation", "stability", "position_limit", "jerk_limit"):
        assert math.isnan(getattr(r, name))
    fault[50] = True
    r = episode_reward(make_trace(proximity=prox, fault=fault, ball_pos=np.full((60, 3), np.nan)), cfg, LIMITS)
    assert (r.position, r.catch, r.fault, r.total) == (0.0, 1.0, 0.0, 3.0)


@pytest.mark.parametrize(
    "field,value",
    [("kind", "hardware"), ("position_scale_m", 0.0), ("stability_flat", 1.5), ("limit_scale", -1.0), ("derivative_source", "x")],
)
def test_reward_config_validation_names_the_field(field, value):
    with pytest.raises(ValueError, match=rf"reward\.{field}"):
        RewardConfig(**{field: value})


def test_joint_limits_validation():
    with pytest.raises(ValueError, match="limits.qd_max"):
        dataclasses.replace(LIMITS, qd_max=np.zeros(7))
    with pytest.raises(ValueError, match="shape"):
        JointLimits(np.zeros(6), np.ones(6), np.ones(6), np.ones(6), np.ones(6))
