"""The emulated head's pocket (hardware/emulate/world.py, ``pocket_model=mesh``): sim's compliant
mesh law (harness.pocket_contact) stepped by the emulated world. A ball dropped or thrown into
a still head's centre comes to rest in the pocket; a fast ball on a stiff, undamped mesh bounces
out; the emulator's contact step is sim's law (the same function, and one step of the world
against a direct call); a head carrying a held ball keeps it; bad configuration names its key."""

import numpy as np
import pytest

from harness.ball import GRAVITY, BallParams, aero_force_point

from hardware.config import EmulatedMeshConfig, EmulatorConfig
from hardware.emulate.world import WORLD_DT_S, World, rotation_rate

# head y (into the pocket) points down: a pocket held open to the sky; x cross y = z holds
UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
HEAD = np.array([0.3, -0.2, 1.2])
STIFF = EmulatedMeshConfig(stiffness_n_per_m=50_000.0, damping_n_s_per_m=0.0, hunt_crossley_n_s_per_m2=0.0)


def run(world: World, start_local, v_local, seconds: float):
    """Release at ``start_local`` (head frame) with ``v_local`` and step ``seconds`` with the head
    still at ``HEAD``, ``UP``; returns the ball's local positions per step."""
    world.release(0.0, HEAD + UP @ np.asarray(start_local, float), UP @ np.asarray(v_local, float), np.zeros(3))
    return carry(world, seconds, np.zeros(3))


def carry(world: World, seconds: float, head_vel) -> np.ndarray:
    """Step ``seconds`` with the head moving from ``HEAD`` at ``head_vel`` (world, m/s); returns
    the ball's local positions per step."""
    track = []
    for k in range(int(round(seconds / WORLD_DT_S))):
        pos = HEAD + head_vel * (k + 1) * WORLD_DT_S
        world.step(WORLD_DT_S, pos, UP)
        track.append(UP.T @ (world.p - pos))
    return np.asarray(track)


@pytest.fixture(scope="module")
def centre():
    g = World(BallParams()).mesh.geom
    return 0.5 * (g.x_min + g.x_max), 0.5 * (g.z_min + g.z_max)


@pytest.mark.parametrize("drop_m, speed", [(0.3, 0.0), (0.2, 6.0)])
def test_a_ball_into_a_still_head_comes_to_rest_in_the_pocket(centre, drop_m, speed):
    world = World(BallParams())
    track = run(world, [centre[0], -drop_m, centre[1]], [0.0, speed, 0.0], seconds=1.5)
    assert world.mesh.contact_steps > 0 and world.flying and world.caught_local is None  # no kinematic capture
    assert world.robot.in_pocket(world.p, HEAD, UP)
    assert np.linalg.norm(world.v) < 0.01  # at rest
    rest = world.mesh.geom.depth_m - world.ball.radius_m  # on the mesh's lowest point, a little sag
    assert rest < track[-1, 1] < world.mesh.geom.depth_m


def test_a_fast_ball_on_a_stiff_pocket_bounces_out(centre):
    world = World(BallParams(), mesh=STIFF)
    track = run(world, [centre[0], -0.2, centre[1]], [0.0, 6.0, 0.0], seconds=0.1)
    assert world.mesh.contact_steps > 0
    assert not world.robot.in_pocket(world.p, HEAD, UP)
    assert (UP.T @ world.v)[1] < -4.0 and track[-1, 1] < -0.15  # back out of the mouth, fast
    soft = World(BallParams())  # the same throw on sim's default material stays
    run(soft, [centre[0], -0.2, centre[1]], [0.0, 6.0, 0.0], seconds=0.3)
    assert soft.robot.in_pocket(soft.p, HEAD, UP)


def test_a_moving_head_carries_the_ball_it_holds(centre):
    """A ball at rest in the pocket, then the head jumps to 1 m/s sideways for 0.5 s: the mesh
    (its friction and its slope) and the throat's wall take the ball along, inside the volume."""
    world = World(BallParams())
    run(world, [centre[0], -0.1, centre[1]], [0.0, 0.0, 0.0], seconds=0.6)
    head_vel = np.array([1.0, 0.0, 0.0])
    track = carry(world, 0.5, head_vel)
    lo, hi = world.robot.pocket_volume
    assert np.all((track > lo) & (track < hi))
    assert track[:, 0].min() < centre[0] - 0.02  # it sloshes toward the throat (up to its wall), then back
    assert world.frame_hits > 0  # the throat's wall pushed it along


def test_the_emulators_contact_step_is_sims_law(centre):
    import harness.pocket_contact
    import hardware.emulate.world
    import sim.net

    assert hardware.emulate.world.integrate_contact is sim.net.integrate_contact is harness.pocket_contact.integrate_contact
    assert sim.net.NetConfig is harness.pocket_contact.NetConfig and issubclass(EmulatedMeshConfig, sim.net.NetConfig)
    # one world step of a ball 2 mm into the mesh at 1.5 m/s, the head still: the law called directly
    world = World(BallParams())
    world.step(WORLD_DT_S, HEAD, UP)  # the head pose before the step
    geom, ball = world.mesh.geom, world.ball
    local = np.array([centre[0] + 0.01, geom.depth_m - ball.radius_m + 0.002, centre[1] - 0.02])
    v, spin = UP @ np.array([0.3, 1.5, -0.2]), np.array([4.0, -2.0, 7.0])
    world.release(world.t, HEAD + UP @ local, v, spin)
    world.step(WORLD_DT_S, HEAD, UP)
    accel = GRAVITY + np.asarray(aero_force_point(v, spin, ball)) / ball.mass_kg
    cfg = sim.net.NetConfig()
    n_sub = sim.net.contact_substeps(cfg, ball.mass_kg, ball.radius_m, WORLD_DT_S)
    want = sim.net.integrate_contact(tuple(local), tuple(UP.T @ v), tuple(UP.T @ spin), (0.0, 0.0, 0.0),
                                     tuple(UP.T @ accel), 1, WORLD_DT_S, n_sub, geom, cfg, ball.mass_kg,
                                     ball.radius_m)
    assert want.touched and world.mesh.contact_steps == 1 and n_sub == world.mesh.n_sub == 10
    np.testing.assert_allclose(UP.T @ (world.p - HEAD), want.position, rtol=0, atol=1e-15)
    np.testing.assert_allclose(UP.T @ world.v, want.velocity, rtol=0, atol=1e-14)
    np.testing.assert_allclose(UP.T @ world.spin, want.spin, rtol=0, atol=1e-12)


def test_rotation_rate():
    angle, axis = 0.03, np.array([2.0, -1.0, 2.0]) / 3.0
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    turn = np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * k @ k  # Rodrigues
    np.testing.assert_allclose(rotation_rate(UP, turn @ UP, 0.002), axis * angle / 0.002, rtol=1e-9)
    np.testing.assert_array_equal(rotation_rate(UP, UP, 0.002), np.zeros(3))


def test_bad_pocket_config_is_refused_naming_the_key():
    with pytest.raises(ValueError, match=r"backend\.emulator\.pocket_model must be one of \['mesh', 'kinematic'\]"):
        EmulatorConfig(pocket_model="foam")
    with pytest.raises(ValueError, match=r"backend\.emulator\.mesh\.stiffness_n_per_m"):
        EmulatorConfig(mesh=EmulatedMeshConfig(stiffness_n_per_m=0.0))
