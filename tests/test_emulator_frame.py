"""The emulated world's rigid frame (hardware/emulate/world.py): a ball aimed at the rim is
deflected and never reaches the pocket volume (the frameless kinematic pocket caught the same ball), a
ball aimed at the pocket's centre still enters, a moving frame hits a ball with its own speed."""

import numpy as np
import pytest

from harness.ball import BallParams
from harness.robot import load_robot

from hardware.emulate.world import WORLD_DT_S, World, frame_rebound

SPEED = 5.0  # m/s, the mechanical thrower's


@pytest.fixture(scope="module")
def head():
    robot = load_robot()
    return robot.fk(robot.home)


def fly(world: World, head, start_local, v_local, seconds: float = 0.15, head_vel=np.zeros(3)):
    """Release the ball at ``start_local`` (head frame) with ``v_local`` and step the world with
    the head moving at ``head_vel`` (world, m/s); returns (the ball's local positions per step,
    whether its centre was ever in the pocket volume before capture)."""
    hp, hr = head
    world.release(0.0, hp + hr @ np.asarray(start_local), hr @ np.asarray(v_local), np.zeros(3))
    locals_, in_volume = [], False
    for k in range(int(round(seconds / WORLD_DT_S))):
        pos = hp + head_vel * (k + 1) * WORLD_DT_S
        world.step(WORLD_DT_S, pos, hr)
        in_volume |= world.robot.in_pocket(world.p, pos, hr)
        locals_.append(hr.T @ (world.p - pos))
    return np.asarray(locals_), in_volume


def test_a_ball_on_the_rim_is_deflected_and_never_reaches_the_pocket(head):
    """Centre 10 mm inside the scoop's inner face: the frameless pocket takes it; the frame
    (scoop edge, y = 0) throws it back before its centre reaches the volume (y > -5 mm)."""
    aim, v = [0.115, -0.1, 0.0], [0.0, SPEED, 0.0]  # 20 ms out (head x points down: 2 mm of drop)
    frameless = World(BallParams(), frame_contact=False, pocket_model="kinematic")
    _, entered = fly(frameless, head, aim, v)
    assert entered and frameless.caught_local is not None
    world = World(BallParams())
    _, _ = fly(world, head, aim, v, seconds=0.04)
    v_after = head[1].T @ world.v  # ~20 ms after the hit: back out, off the edge toward the throat
    assert world.frame_hits >= 1 and v_after[1] < -0.5 * SPEED and v_after[0] < -0.3
    track, entered = fly(world, head, aim, v)
    assert not entered and world.frame_hits >= 1 and world.mesh.contact_steps == 0
    assert track[:, 1].max() < -0.005  # never past the volume's front face


def test_a_ball_on_the_sidewall_is_deflected(head):
    world = World(BallParams())
    _, entered = fly(world, head, [0.0, -0.1, 0.086], [0.0, SPEED, 0.0])  # straight onto the left sidewall
    assert not entered and world.frame_hits >= 1 and world.mesh.contact_steps == 0
    assert (head[1].T @ world.v)[1] == pytest.approx(-0.7 * SPEED, abs=0.1)  # frame_restitution 0.7


@pytest.mark.parametrize("pocket_model", ["mesh", "kinematic"])
def test_a_ball_at_the_pocket_centre_still_enters(head, pocket_model):
    world = World(BallParams(), pocket_model=pocket_model)
    _, entered = fly(world, head, [0.0, -0.1, 0.0], [0.0, SPEED, 0.0])
    assert entered and world.frame_hits == 0
    assert (world.caught_local is not None) if pocket_model == "kinematic" else world.mesh.contact_steps > 0


def test_a_moving_frame_hits_the_ball_with_its_speed(head):
    """A slow ball in front of the scoop, the head swinging into it at 2 m/s along -y (head):
    the ball leaves at ~(1 + e) x 2 m/s relative to where it was (restitution 0.7, no friction)."""
    world = World(BallParams(), frame_friction=0.0)
    head_vel = head[1] @ np.array([0.0, -2.0, 0.0])
    fly(world, head, [0.131, -0.06, 0.0], [0.0, 0.0, 0.0], seconds=0.03, head_vel=head_vel)
    assert world.frame_hits >= 1
    assert (head[1].T @ world.v)[1] == pytest.approx(-1.7 * 2.0, abs=0.15)


def test_frame_rebound():
    n = np.array([0.0, -1.0, 0.0])
    np.testing.assert_allclose(frame_rebound(np.array([0.0, 5.0, 0.0]), n, 0.7, 0.5), [0.0, -3.5, 0.0])
    # friction takes (1 + e) mu |v_n| = 0.85 of a 2 m/s slide: 1.15 left
    np.testing.assert_allclose(frame_rebound(np.array([2.0, 1.0, 0.0]), n, 0.7, 0.5), [1.15, -0.7, 0.0])
    np.testing.assert_allclose(frame_rebound(np.array([0.5, 1.0, 0.0]), n, 0.7, 0.5), [0.0, -0.7, 0.0])  # stops
    v = np.array([1.0, -2.0, 0.0])  # leaving the surface: untouched
    np.testing.assert_array_equal(frame_rebound(v, n, 0.7, 0.5), v)


def test_bad_frame_config_is_refused_with_its_name():
    from hardware.config import EmulatorConfig

    with pytest.raises(ValueError, match=r"backend\.emulator\.frame_restitution must be in \[0, 1\]"):
        EmulatorConfig(frame_restitution=1.5)
    with pytest.raises(ValueError, match=r"backend\.emulator\.frame_friction must be in \[0, 2\]"):
        EmulatorConfig(frame_friction=-0.1)
    with pytest.raises(ValueError, match=r"backend\.emulator\.frame_contact must be a bool"):
        EmulatorConfig(frame_contact="yes")
