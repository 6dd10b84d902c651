"""The emulated world's rigid frame (hardware/emulate/world.py): a ball aimed at the rim is
deflected and never reaches the pocket volume (the frameless kinematic pocket caught the same ball), a
ball aimed at the pocket's centre still enters, a moving frame hits a ball with its own speed, and
an impact turns the ball's spin and velocity as PyBullet's contact (sim's frame) does: a ball that
rolls into the scoop climbs it instead of settling there (the frame_replay disagreement of session 6)."""

import numpy as np
import pytest

from harness.ball import BallParams
from harness.robot import load_robot

from hardware.emulate.world import WORLD_DT_S, World, frame_impact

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


def _impact(v, spin=(0.0, 0.0, 0.0), normal=(0.0, -1.0, 0.0), restitution=0.7, friction=0.5):
    r = frame_impact(np.asarray(v, float), np.asarray(spin, float), np.zeros(3), np.asarray(normal, float),
                     BallParams().radius_m, restitution, friction)
    return r.velocity, r.spin


def test_frame_impact():
    v, w = _impact([0.0, 5.0, 0.0])
    np.testing.assert_allclose(v, [0.0, -3.5, 0.0])
    np.testing.assert_array_equal(w, 0.0)
    # a 2 m/s slide: friction's impulse (1 + e) mu |v_n| = 0.85 m/s exceeds what ends the slip
    # (2 / 3.5 m/s, a solid sphere), so the ball leaves rolling: 2 - 2 / 3.5 m/s, spin = v / r
    v, w = _impact([2.0, 1.0, 0.0])
    np.testing.assert_allclose(v, [2.0 - 2.0 / 3.5, -0.7, 0.0])
    np.testing.assert_allclose(w[2] * BallParams().radius_m, v[0])  # contact point at rest: rolls
    # a slow approach (below Bullet's restitution threshold, 0.05 m/s) is a resting contact
    np.testing.assert_allclose(_impact([0.0, 0.04, 0.0])[0], 0.0, atol=1e-12)
    v = np.array([1.0, -2.0, 0.0])  # leaving the surface: untouched
    np.testing.assert_array_equal(_impact(v, spin=[0.0, 0.0, 30.0])[0], v)


IMPACTS = [  # (velocity (3,) m/s, spin (3,) rad/s) of a ball meeting the scoop's inner face (normal -x)
    ((1.0, -0.3, -0.1), (3.0, -3.0, 27.0)),  # rolling along the pocket into the scoop (frame_replay, SQP)
    ((0.9, 0.5, 0.0), (0.0, 0.0, 0.0)),  # sliding, no spin
    ((2.0, 1.5, 0.5), (0.0, 10.0, -20.0)),
    ((0.5, -0.3, 0.0), (0.0, 0.0, 30.0)),
]


def test_frame_impact_is_pybullets_contact():
    """The same ball (sim's body and engine settings, sim/backend.py) thrown at a box of the
    scoop's size with sim's frame material in PyBullet at sim's 600 Hz: after the contact its
    velocity and spin are :func:`frame_impact`'s, to the rolling / spinning resistance that
    Bullet adds (<= 4 rad/s here). Speculative contacts off (the ball's contactProcessingThreshold
    0): with them Bullet's rebound depends on where in a physics step the ball meets the box
    (0.12-0.7 m/s from 1 m/s, checked below), which no per-impact law reproduces."""
    pybullet = pytest.importorskip("pybullet")
    from harness.pocket_contact import NetConfig
    from sim.backend import SimConfig, _add_ball, _configure_engine

    ball, net, sim = BallParams(), NetConfig(), SimConfig()
    c = pybullet.connect(pybullet.DIRECT)
    try:
        _configure_engine(c, 1.0 / 600.0, sim.solver_iterations)
        pybullet.setGravity(0, 0, 0, physicsClientId=c)
        body = _add_ball(c, ball, sim.rolling_friction)
        scoop = next(b for b in load_frame_boxes_() if b.name == "scoop")
        shape = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=scoop.half_extents.tolist(),
                                              physicsClientId=c)
        wall = pybullet.createMultiBody(0, shape, basePosition=[float(scoop.centre[0]), 0.0, 0.0], physicsClientId=c)
        pybullet.changeDynamics(wall, -1, restitution=net.frame_restitution, lateralFriction=net.frame_friction,
                                physicsClientId=c)
        inner = float(scoop.centre[0] - scoop.half_extents[0])

        def bullet(v, w, gap=0.01):
            pybullet.resetBasePositionAndOrientation(body, [inner - ball.radius_m - gap, 0, 0], [0, 0, 0, 1],
                                                     physicsClientId=c)
            pybullet.resetBaseVelocity(body, v, w, physicsClientId=c)
            for _ in range(120):
                pybullet.stepSimulation(physicsClientId=c)
            return [np.asarray(x) for x in pybullet.getBaseVelocity(body, physicsClientId=c)]

        phases = [bullet((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), gap)[0][0] for gap in 0.01 + np.arange(5) / 600 / 5]
        assert max(phases) - min(phases) > 0.3  # speculative contacts: the rebound depends on the phase
        pybullet.changeDynamics(body, -1, contactProcessingThreshold=0.0, physicsClientId=c)
        for v, w in IMPACTS:
            v_b, w_b = bullet(v, w)
            v_e, w_e = _impact(v, w, normal=(-1.0, 0.0, 0.0), friction=net.frame_friction)
            np.testing.assert_allclose(v_e, v_b, atol=0.08)
            np.testing.assert_allclose(w_e, w_b, atol=4.0)
        # the frame contact of session 6 (spin left alone, friction without the stick limit) is not
        v_b, w_b = bullet(*IMPACTS[0])
        assert abs(IMPACTS[0][1][2] - w_b[2]) > 10.0
    finally:
        pybullet.disconnect(c)


def load_frame_boxes_():
    from harness.pocket_geometry import load_frame_boxes

    robot = load_robot()
    return load_frame_boxes(robot.urdf_path, robot.yaml_path)


def test_bad_frame_config_is_refused_with_its_name():
    from hardware.config import EmulatorConfig

    with pytest.raises(ValueError, match=r"backend\.emulator\.frame_restitution must be in \[0, 1\]"):
        EmulatorConfig(frame_restitution=1.5)
    with pytest.raises(ValueError, match=r"backend\.emulator\.frame_friction must be in \[0, 2\]"):
        EmulatorConfig(frame_friction=-0.1)
    with pytest.raises(ValueError, match=r"backend\.emulator\.frame_contact must be a bool"):
        EmulatorConfig(frame_contact="yes")


def test_the_worlds_flight_step_is_the_harness_rk4():
    """The scalar RK4 the emulated world flies its ball with gives harness.ball.rk4_step's numbers."""
    from harness.ball import draw_trial_ball, rk4_step, rk4_step_point

    ball = draw_trial_ball(BallParams(), np.random.default_rng(1))
    spin = np.array([0.0, -20.0, 3.0])
    a = b = (np.array([3.9, 0.0, 0.7]), np.array([-4.4, 0.2, 4.6]))
    for _ in range(400):
        a, b = rk4_step(*a, spin, WORLD_DT_S, ball), rk4_step_point(*b, spin, WORLD_DT_S, ball)
    np.testing.assert_allclose(np.concatenate(b), np.concatenate(a), rtol=0, atol=1e-12)
