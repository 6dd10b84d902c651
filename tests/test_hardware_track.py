"""The rim-hit evidence of the tracker's track (hardware/track.py), on the emulated world's own
ball: a rim hit turns back at the head, a ball beside the head flies on, a caught one is the
catch rule's, a track hidden at the head cannot tell."""

import numpy as np
import pytest

from harness.ball import BallParams
from harness.robot import load_robot

from hardware.emulate.world import WORLD_DT_S, World
from hardware.track import track_at_head

FRAME_S = 1 / 125


@pytest.fixture(scope="module")
def head():
    robot = load_robot()
    return robot.fk(robot.home)


def observed(head, start_local, hidden=(np.inf, np.inf), frame_contact=True, pocket_model="mesh"):
    """The world's ball from ``start_local`` (head frame) at 5 m/s into the mouth, a still head:
    detections every 8 ms except in ``hidden`` (trial time, s), and the 75 Hz head samples."""
    hp, hr = head
    world = World(BallParams(), frame_contact=frame_contact, pocket_model=pocket_model)
    world.release(0.0, hp + hr @ np.asarray(start_local), hr @ np.array([0.0, 5.0, 0.0]), np.zeros(3))
    det_t, det_p = [], []
    for k in range(1, 125):
        world.step(WORLD_DT_S, hp, hr)
        t = k * WORLD_DT_S
        if k % 4 == 0 and not hidden[0] <= t <= hidden[1]:
            det_t.append(t)
            det_p.append(world.p.copy())
    ticks = np.arange(0.0, 0.25, 1 / 75)
    return (np.array(det_t), np.array(det_p), ticks, np.tile(hp, (len(ticks), 1)),
            np.tile(hr[:, 1], (len(ticks), 1)), world)


def test_a_rim_hit_turns_back_at_the_head(head):
    *track, world = observed(head, [0.115, -0.2, 0.0])
    got = track_at_head(*track, sensor_saw_ball=False)
    assert world.frame_hits >= 1 and world.caught_local is None
    assert got.struck_head is True and got.closest_m < 0.2
    assert got.approach_mps == pytest.approx(5.0, abs=0.3) and got.leave_mps < -2.0


def test_a_ball_beside_the_head_flies_on(head):
    *track, world = observed(head, [0.0, -0.2, 0.14])  # 14 cm off the centre: past the sidewall
    got = track_at_head(*track, sensor_saw_ball=False)
    assert world.frame_hits == 0 and got.struck_head is False and got.leave_mps > 4.0


def test_the_sensor_decides_a_ball_that_reached_the_pocket(head):
    *track, world = observed(head, [0.0, -0.2, 0.0], pocket_model="kinematic")
    assert world.caught_local is not None
    assert track_at_head(*track, sensor_saw_ball=True).struck_head is False


def test_a_track_hidden_at_the_head_cannot_tell(head):
    *track, _ = observed(head, [0.115, -0.2, 0.0], hidden=(0.02, 0.2))
    got = track_at_head(*track, sensor_saw_ball=False)
    assert got.struck_head is None and got.as_record()["leave_mps"] is None
    empty = track_at_head(np.zeros(0), np.zeros((0, 3)), *track[2:], sensor_saw_ball=False)
    assert empty.struck_head is None and empty.as_record()["closest_m"] is None
