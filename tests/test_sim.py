"""PyBullet backend: physics sanity (issue: sim world, item 7) and the Backend contract."""

import numpy as np
import pybullet as pb
import pytest

from harness.ball import LACROSSE
from harness.protocols import CONTROL_PERIOD_S, Command
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger
from sim.backend import PyBulletBackend, SimConfig
from sim.sensors import JointSensorConfig
from sim.servo import ActuatorConfig
from sim.stereo import PerceptionConfig

PERFECT = dict(perception=PerceptionConfig(perfect=True))


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def backend(robot):
    b = PyBulletBackend(SimConfig(**PERFECT), robot=robot)
    yield b
    b.close()


def static_catch_pose(robot, throw, tilt_deg=0.0):
    """IK pose putting the head's mouth on the true ball path, net normal along its velocity."""
    from harness.ball import integrate

    t_mid = 0.5 * (throw.intercept_t0 + throw.intercept_t1)
    flight = integrate(throw.release_pos, throw.release_vel, throw.spin, [t_mid], LACROSSE)
    pos, vel = flight.position, flight.velocity
    pos, vel = pos[0], vel[0]
    y_axis = vel / np.linalg.norm(vel)
    if tilt_deg:
        # rotate the desired net normal about a horizontal axis perpendicular to it
        axis = np.cross(y_axis, [0.0, 0.0, 1.0])
        axis /= np.linalg.norm(axis)
        a = np.radians(tilt_deg)
        y_axis = (y_axis * np.cos(a) + np.cross(axis, y_axis) * np.sin(a)
                  + axis * (axis @ y_axis) * (1 - np.cos(a)))
    best = None
    for seed_q in (robot.home, robot.home * np.array([1, 1, 1, 1, 1, 1, -1])):
        q, ok = robot.ik(pos, y_axis, q0=seed_q)
        if ok:
            best = q
            break
    return best


def run_static(backend, robot, throw, q, seconds=1.5):
    obs = backend.reset(throw, q0=q)
    cmd = Command(q=q, qd=np.zeros(7))
    held = 0
    need = int(0.25 / CONTROL_PERIOD_S) + 1
    while obs.t < seconds:
        obs = backend.step(cmd)
        held = held + 1 if backend.ground_truth().ball_in_pocket else 0
        if held >= need:
            return True
    return False


def mechanical_throws(n):
    robot = load_robot()
    return [t for t in make_ledger(ThrowerConfig(), 7, n, robot.workspace(), LACROSSE) if t.reachable]


def test_static_aligned_head_catches(backend, robot):
    throws = mechanical_throws(40)
    results = []
    for th in throws:
        q = static_catch_pose(robot, th)
        results.append(q is not None and run_static(backend, robot, th, q))
    assert np.mean(results) >= 0.95, f"caught {sum(results)}/{len(results)}"


def test_static_tilted_head_mostly_misses(backend, robot):
    throws = mechanical_throws(40)
    results, solved = [], 0
    for th in throws:
        q = static_catch_pose(robot, th, tilt_deg=60.0)
        if q is None:
            continue  # no pose: not evidence either way
        solved += 1
        results.append(run_static(backend, robot, th, q))
    assert solved >= 0.9 * len(throws), "IK must place the tilted head for most throws"
    assert np.mean(results) <= 0.20, f"caught {sum(results)}/{len(results)}"


def test_floor_rebound_height(backend, robot):
    th = mechanical_throws(1)[0]
    backend.reset(th)
    ball, c = backend._ball_id, backend.client
    h0 = 1.0
    pb.resetBasePositionAndOrientation(ball, [2.0, 0.0, h0 + LACROSSE.radius_m], [0, 0, 0, 1], physicsClientId=c)
    pb.resetBaseVelocity(ball, [0, 0, 0], [0, 0, 0], physicsClientId=c)
    zs, went_down = [], False
    for _ in range(int(1.5 / backend.dt)):
        backend._physics_step()
        z = pb.getBasePositionAndOrientation(ball, physicsClientId=c)[0][2]
        v = pb.getBaseVelocity(ball, physicsClientId=c)[0][2]
        went_down |= v < -1.0
        if went_down and v > 0:
            zs.append(z)
    rebound = max(zs) - LACROSSE.radius_m
    # drag takes a little of the energy both ways; e^2 within 5 %
    assert rebound == pytest.approx(LACROSSE.restitution**2 * h0, rel=0.05)


def test_same_seed_and_commands_bit_identical(robot):
    th = mechanical_throws(2)[1]
    runs = []
    for _ in range(2):
        b = PyBulletBackend(SimConfig(), robot=robot)
        obs = b.reset(th)
        traj = []
        for k in range(90):
            q = robot.home + 0.2 * np.sin(0.05 * k) * np.ones(7) * np.array([1, 1, 0, 0, 0, 0, 1])
            obs = b.step(Command(q=q, qd=np.zeros(7)), compute_time_s=0.003)
            gt = b.ground_truth()
            est = obs.ball.position if obs.ball is not None else np.zeros(3)
            traj.append(np.concatenate([obs.q, obs.qd, gt.ball_pos, gt.ball_vel, est]))
        b.close()
        runs.append(np.array(traj))
    assert np.array_equal(runs[0], runs[1])


def test_physics_rate_must_divide_control_rate():
    with pytest.raises(ValueError, match="physics_rate_hz"):
        SimConfig(physics_rate_hz=1000.0)
    SimConfig(physics_rate_hz=900.0)


def test_compute_time_delays_the_command(robot):
    """A command computed in 10 ms moves the arm later than one computed in 0 ms."""
    th = mechanical_throws(1)[0]
    moved = []
    for compute in (0.0, 0.010):  # a servo without dead time: the 13 ms period shows the 10 ms
        b = PyBulletBackend(SimConfig(**PERFECT, actuator=ActuatorConfig(dead_time_s=0.0),
                                      joint_sensor=JointSensorConfig(model="ideal")), robot=robot)
        obs = b.reset(th)
        target = robot.home.copy()
        target[0] = 0.05
        obs = b.step(Command(q=target, qd=np.zeros(7)), compute_time_s=compute)
        moved.append(obs.q[0])
        b.close()
    assert moved[0] > moved[1] > -1e-6


def test_simulated_flight_matches_the_ball_model(backend, robot):
    """PyBullet's ball (gravity by Bullet, drag + Magnus applied every step) against
    harness.ball.integrate of the nominal ball: within 1 cm after 0.6 s (the trial draws its own C_D, lift)."""
    from harness.ball import integrate

    th = mechanical_throws(1)[0]
    obs = backend.reset(th)
    while obs.t < 0.6 - 1e-9:
        obs = backend.step(Command(q=robot.home, qd=np.zeros(7)))
    p_model = integrate(th.release_pos, th.release_vel, th.spin, [obs.t], LACROSSE).position
    err = np.linalg.norm(backend.ground_truth().ball_pos - p_model[0])
    assert err < 0.01, f"{err * 1e3:.1f} mm"


def _ball_after(robot, throw, rate_hz: float, t_end: float) -> tuple[np.ndarray, object]:
    b = PyBulletBackend(SimConfig(physics_rate_hz=rate_hz, **PERFECT), robot=robot)
    try:
        obs = b.reset(throw)
        while obs.t < t_end - 1e-9:
            obs = b.step(Command(q=robot.home, qd=np.zeros(7)))
        return np.array(b.ground_truth().ball_pos), b.world_ball
    finally:
        b.close()


def test_ball_flight_converges_in_the_time_step(robot):
    """Released with the half-step velocity, PyBullet's step is a leapfrog: the free flight at
    600 and 1200 Hz agrees to 0.2 mm after 0.6 s, and with the RK4 model of the trial's own
    ball to 0.5 mm (started from v0 it was g t dt / 2 low: 4.9 mm at 600 Hz, 2.5 mm at 1200 Hz)."""
    from harness.ball import integrate

    th = mechanical_throws(1)[0]
    p600, ball = _ball_after(robot, th, 600.0, 0.6)
    p1200, _ = _ball_after(robot, th, 1200.0, 0.6)
    p_model = integrate(th.release_pos, th.release_vel, th.spin, [0.6], ball).position[0]
    assert np.linalg.norm(p600 - p1200) < 2e-4, (p600 - p1200) * 1e3
    assert np.linalg.norm(p600 - p_model) < 5e-4, (p600 - p_model) * 1e3


def test_scalar_aero_force_equals_array_version():
    from harness.ball import TENNIS, aero_force, aero_force_point

    rng = np.random.default_rng(0)
    for _ in range(50):
        v, w = rng.normal(0, 5, 3), rng.normal(0, 60, 3)
        for ball in (LACROSSE, TENNIS):
            np.testing.assert_allclose(aero_force_point(v, w, ball), aero_force(v, w, ball), rtol=1e-12, atol=1e-15)
