"""The simulator's speed paths against the full path they replace (issue 14): the ball-only world
steps the ball bit for bit as the main world does, ``fast_flight`` and ``reuse_world`` keep every
contact, pocket and perception outcome of the full path, and both switches are validated."""

import math

import numpy as np
import pybullet as p
import pytest

from harness.ball import LACROSSE
from harness.protocols import CONTROL_PERIOD_S, Command
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger
from sim.backend import OCCLUSION_RAY_MASK, PyBulletBackend, SimConfig, link_levers

ROBOT = load_robot()
THROWS = make_ledger(ThrowerConfig(), 0, 3, ROBOT.workspace(), LACROSSE)


def sweep(k: int) -> Command:
    """The speed benchmark's joint sweep (rail and shoulder), so the arm moves while the ball flies."""
    w = 2 * math.pi / 1.6
    t = k * CONTROL_PERIOD_S
    q, qd = ROBOT.home.copy(), np.zeros(7)
    q[0] += 0.3 * math.sin(w * t)
    q[1] += 0.4 * math.sin(w * t)
    qd[0] = 0.3 * w * math.cos(w * t)
    qd[1] = 0.4 * w * math.cos(w * t)
    return Command(q=q, qd=qd)


def run_ticks(cfg: SimConfig, throws, ticks: int = 120):
    """Per trial: per-tick contact/sensor flags, truth rows (ball position, velocity, head
    position, joints), perception rows (estimate, its measurement count), the perception
    counters, and per tick whether it ran in the ball-only world."""
    backend = PyBulletBackend(cfg, robot=ROBOT)
    out = []
    try:
        for throw in throws:
            backend.reset(throw)
            flags, truth, seen, free = [], [], [], []
            for k in range(ticks):
                obs = backend.step(sweep(k), compute_time_s=0.001)
                g = backend.ground_truth()
                flags.append((g.ball_in_pocket, g.touched_frame, g.touched_net, g.ball_on_floor, obs.proximity))
                truth.append(np.concatenate([g.ball_pos, g.ball_vel, g.head_pos, obs.q]))
                seen.append(np.full(7, np.nan) if obs.ball is None else
                            np.concatenate([obs.ball.position, obs.ball.velocity, [obs.ball.n_measurements]]))
                free.append(backend._free_tick)
            out.append((flags, np.array(truth), np.array(seen), backend.diagnostics()["perception"], free))
    finally:
        backend.close()
    return out


@pytest.fixture(scope="module")
def full_path():
    return run_ticks(SimConfig(fast_flight=False, reuse_world=False), THROWS)


def test_ball_only_world_steps_the_ball_bit_for_bit_as_the_main_world():
    """Free flight, a floor bounce and rolling: the same calls in both worlds give the same bits
    (position, orientation, velocity, spin) at every step."""
    backend = PyBulletBackend(SimConfig(fast_flight=True), robot=ROBOT)
    try:
        backend.reset(THROWS[0])
        worlds = [(backend.client, backend._ball_id), (backend._free_client, backend._free_ball)]
        for client, ball in worlds:  # far from the robot, falling onto the floor with spin
            p.resetBasePositionAndOrientation(ball, [3.0, 0.5, 0.1], [0, 0, 0, 1], physicsClientId=client)
            p.resetBaseVelocity(ball, [-1.0, 0.5, -0.3], [5.0, -3.0, 20.0], physicsClientId=client)
        touched = 0
        for _ in range(600):
            states = []
            for client, ball in worlds:
                v, w = p.getBaseVelocity(ball, physicsClientId=client)
                x, _ = p.getBasePositionAndOrientation(ball, physicsClientId=client)
                p.applyExternalForce(ball, -1, backend._aero_force(v, w), x, p.WORLD_FRAME, physicsClientId=client)
                p.stepSimulation(physicsClientId=client)
                states.append(p.getBasePositionAndOrientation(ball, physicsClientId=client)
                              + p.getBaseVelocity(ball, physicsClientId=client))
            assert states[0] == states[1]
            touched += states[0][0][2] < LACROSSE.radius_m + 1e-3
        assert touched > 200, "the ball should bounce and roll on the floor"
    finally:
        backend.close()


def test_fast_flight_keeps_every_outcome_of_the_full_path(full_path):
    """Most ticks run off the main world and change no contact, pocket or proximity outcome;
    the ball's state differs by float round-off only, from the first free tick on (the compiled
    flight is PyBullet's update to round-off; a hand-back rounds the orientation through a
    rotation matrix). Until then everything, perception included, is bit-identical.
    (Afterwards a sight line grazing the frame of a touching ball can flip a frame's occlusion:
    perception may differ from there on.)"""
    fast = run_ticks(SimConfig(fast_flight=True), THROWS)
    for (flags0, truth0, seen0, _, free0), (flags1, truth1, seen1, _, free1) in zip(full_path, fast):
        assert not any(free0) and sum(free1) > 60
        assert flags1 == flags0
        assert np.max(np.abs(truth1[:, :3] - truth0[:, :3])) < 1e-12  # ball position, m
        assert np.allclose(truth1, truth0, rtol=0.0, atol=1e-9)
        first_free = free1.index(True)
        np.testing.assert_array_equal(truth1[:first_free], truth0[:first_free])
        np.testing.assert_array_equal(seen1[:first_free], seen0[:first_free])


def test_compiled_flight_is_pybullets_update_to_round_off():
    """sim.compiled.fly_ball against PyBullet's own stepping of the ball (aerodynamic force
    applied each step, spin, a turned start orientation), 0.8 s in control ticks of 8 steps:
    position, velocity, orientation (up to the quaternion's sign) and spin agree to round-off."""
    from sim.compiled import fly_ball

    backend = PyBulletBackend(SimConfig(fast_flight=True, drag_scale=1.3), robot=ROBOT)
    try:
        backend.reset(THROWS[0])
        client, ball = backend._free_client, backend._free_ball
        start = [0.0, 0.0, 2.5, 0.1, 0.2, 0.3, math.sqrt(0.86), -5.0, 0.3, 2.0, 5.0, -30.0, 10.0]
        p.resetBasePositionAndOrientation(ball, start[0:3], start[3:7], physicsClientId=client)
        p.resetBaseVelocity(ball, start[7:10], start[10:13], physicsClientId=client)
        state, out, world = np.array(start), np.zeros((8, 13)), backend.world_ball
        worst = np.zeros(4)
        for _ in range(60):
            for _ in range(8):
                v, w = p.getBaseVelocity(ball, physicsClientId=client)
                x, _ = p.getBasePositionAndOrientation(ball, physicsClientId=client)
                p.applyExternalForce(ball, -1, backend._aero_force(v, w), x, p.WORLD_FRAME, physicsClientId=client)
                p.stepSimulation(physicsClientId=client)
            fly_ball(state, 8, backend.dt, -9.81, world.mass_kg, backend._aero_q, world.drag_coefficient,
                     world.lift_scale, world.radius_m, 1.3, out)
            np.testing.assert_array_equal(out[-1], state)
            x, o = (np.array(a) for a in p.getBasePositionAndOrientation(ball, physicsClientId=client))
            v, w = (np.array(a) for a in p.getBaseVelocity(ball, physicsClientId=client))
            worst = np.maximum(worst, [np.abs(x - state[0:3]).max(), np.abs(v - state[7:10]).max(),
                                       min(np.abs(o - state[3:7]).max(), np.abs(o + state[3:7]).max()),
                                       np.abs(w - state[10:13]).max()])
        assert state[2] < 1.0 and np.abs(state[0:3] - start[0:3]).max() > 3.0  # it flew
        assert worst[0] < 1e-13 and worst[1] < 1e-13 and worst[2] < 1e-13 and worst[3] < 1e-12, worst
    finally:
        backend.close()


def test_reused_world_is_bit_identical_to_a_rebuilt_one(full_path):
    reused = run_ticks(SimConfig(fast_flight=False, reuse_world=True), THROWS)
    for (flags0, truth0, seen0, stats0, _), (flags1, truth1, seen1, stats1, _) in zip(full_path, reused):
        assert flags1 == flags0 and stats1 == stats0
        np.testing.assert_array_equal(truth1, truth0)
        np.testing.assert_array_equal(seen1, seen0)


@pytest.mark.parametrize("key", ["fast_flight", "reuse_world"])
def test_speed_switches_are_validated(key):
    with pytest.raises(ValueError, match=f"backend.{key} must be true or false"):
        SimConfig(**{key: "yes"})


def test_link_levers_bound_every_collision_point_speed():
    """The chain links' frame origins (points within each link's reach), moved by PyBullet's own
    forward kinematics, never move faster than the lever bound at the joint speeds used (a
    chord over 10 ms is no longer than the arc; PyBullet reports link positions to ~1e-7 m)."""
    c = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(ROBOT.urdf_path), useFixedBase=True, physicsClientId=c)
        joints = list(range(7))
        levers = link_levers(ROBOT, c, body)
        rng = np.random.default_rng(1)
        h = 1e-2
        worst = 0.0
        for _ in range(200):
            q = rng.uniform(ROBOT.q_min, ROBOT.q_max)
            qd = ROBOT.qd_max * rng.uniform(-1.0, 1.0, 7)
            frames = []
            for qq in (q, q + h * qd):
                for j, x in zip(joints, qq):
                    p.resetJointState(body, j, float(x), physicsClientId=c)
                frames.append([np.asarray(p.getLinkState(body, link, computeForwardKinematics=1, physicsClientId=c)[4])
                               for link in range(8)])
            for link in range(8):
                speed = np.linalg.norm(frames[1][link] - frames[0][link]) / h
                bound = float(levers[link] @ np.abs(qd))
                assert speed <= bound + 1e-4
                worst = max(worst, speed / bound if bound else 0.0)
        assert worst > 0.2, "the bound should not be vacuous"
    finally:
        p.disconnect(c)


def test_sight_probe_clears_only_lines_that_miss_the_robot():
    """Where the capsule probe calls both cameras' sight lines to a point clear, PyBullet's ray
    casts from the cameras to that point (with the occlusion rays' mask: the mesh pocket's
    bucket is no occluder) hit no part of the robot (arm poses and points drawn at random around
    the head); the probe is not vacuous."""
    backend = PyBulletBackend(SimConfig(fast_flight=True), robot=ROBOT)
    rng = np.random.default_rng(6)
    clear = blocked = 0
    try:
        backend.reset(THROWS[0])
        c = backend.client
        for _ in range(40):
            q = np.clip(ROBOT.home + rng.normal(0.0, 0.4, 7), ROBOT.q_min, ROBOT.q_max)
            p.resetJointStatesMultiDof(backend._robot_id, backend._joints, [[x] for x in q], [[0.0]] * 7,
                                       physicsClientId=c)
            backend._arm_posed_t = backend.t - backend.dt  # posed now: no motion allowance
            backend._arm_boxes = None
            backend._tick_speeds = np.zeros(7)
            head = ROBOT.fk(q)[0]
            for point in head + rng.normal(0.0, 0.5, (25, 3)):
                target = point.tolist()
                # the occlusion rays' mask: with the mesh pocket the head link's bucket is no occluder
                hits = p.rayTestBatch(backend._cam_list, [target] * 2, collisionFilterMask=OCCLUSION_RAY_MASK,
                                      physicsClientId=c)
                robot_hit = any(h[0] == backend._robot_id for h in hits)
                if backend._sight_surely_clear(point):
                    clear += 1
                    assert not robot_hit
                blocked += robot_hit
    finally:
        backend.close()
    assert clear > 200 and blocked > 50


def test_box_helpers_agree_with_sampling():
    """The slab test never calls a segment clear that passes through the grown box, and the
    point-box distance is that of the nearest box point (sampled segments and clamped points)."""
    from sim.compiled import box_distance, segment_misses_box

    rng = np.random.default_rng(8)
    lo, hi = np.array([-0.2, -0.1, 0.5]), np.array([0.3, 0.4, 1.2])
    misses = hits = 0
    for _ in range(2000):
        a, b = rng.uniform(-1.5, 1.5, 3) + [0, 0, 0.8], rng.uniform(-1.5, 1.5, 3) + [0, 0, 0.8]
        margin = float(rng.uniform(0.0, 0.2))
        points = a + np.linspace(0.0, 1.0, 400)[:, None] * (b - a)
        inside = np.any(np.all((points >= lo - margin) & (points <= hi + margin), axis=1))
        if segment_misses_box(a, b, lo, hi, margin):
            misses += 1
            assert not inside
        else:
            hits += 1
        d = box_distance(a, lo, hi)
        assert d == pytest.approx(float(np.linalg.norm(a - np.clip(a, lo, hi))), abs=1e-12)
    assert misses > 300 and hits > 300


def test_free_gate_box_holds_every_ball_the_mesh_can_touch():
    """Every ball centre (head frame) at which the mesh starts to push the ball, from the front
    or from behind (sim.net.integrate_contact over a vanishing step, with the side the pocket
    gives a ball not in contact: sim.net.front_side), lies inside the free-ball gate's box, and
    so do the proximity sensor's and the pocket's volumes; the box is not vacuous (the opening,
    a few cm either side of the mesh)."""
    from sim.backend import _free_gate_box
    from sim.net import NetConfig, front_side, integrate_contact, load_pocket_geometry, touch_box

    geom, net = load_pocket_geometry(ROBOT.urdf_path, ROBOT.yaml_path), NetConfig()
    r = LACROSSE.radius_m
    lo, hi = _free_gate_box(touch_box(geom, r), (np.zeros(3), np.eye(3)), ROBOT.proximity_volume, ROBOT.pocket_volume)
    for v_lo, v_hi in (ROBOT.proximity_volume, ROBOT.pocket_volume):
        assert np.all(lo <= v_lo) and np.all(v_hi <= hi)
    assert hi[1] - lo[1] < 0.15 and np.all(hi[[0, 2]] - lo[[0, 2]] < 0.3)
    rng = np.random.default_rng(3)
    touched = {1: 0, -1: 0}
    zero = (0.0, 0.0, 0.0)
    for point in rng.uniform(lo - 0.05, hi + 0.05, (40000, 3)):
        at = tuple(point.tolist())
        side = front_side(at, geom)
        if integrate_contact(at, zero, zero, zero, zero, side, 1e-9, 1, geom, net, LACROSSE.mass_kg, r).touched:
            touched[side] += 1
            assert np.all(point >= lo) and np.all(point <= hi), (point, side)
    assert touched[1] > 300 and touched[-1] > 300, touched


def test_a_reused_world_bounds_a_new_trial_by_its_own_arm_pose():
    """``reset`` poses the arm at home: the robot boxes the free-flight gate uses are read again,
    not the previous trial's last pose (a stale box is no bound on where the arm is)."""
    backend = PyBulletBackend(SimConfig(), robot=ROBOT)
    try:
        backend.reset(THROWS[0])
        home = [b.copy() for b in backend._boxes()]
        for k in range(60):
            backend.step(sweep(k), compute_time_s=0.001)
        assert not np.allclose(backend._boxes()[1], home[1])  # the sweep moved the arm
        backend.reset(THROWS[1])
        for got, want in zip(backend._boxes(), home):
            np.testing.assert_array_equal(got, want)
    finally:
        backend.close()
