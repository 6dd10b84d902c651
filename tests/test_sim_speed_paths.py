"""The simulator's fast paths give the same numbers as the plain model they replace: the compiled
servo, mesh-contact, EKF and stereo kernels against their interpreted selves, the sensors' block-drawn variates against one
draw per sample, the head-distance gate against forward kinematics; and ``backend=sim`` takes
every default from the dataclasses (issue 10)."""

import contextlib
import dataclasses
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml
from omegaconf import OmegaConf

from harness.robot import load_robot
from sim.backend import SimConfig, head_speed_bound
from sim.sensors import JointSensor, JointSensorConfig, ProximityConfig, ProximitySensor

ROOT = Path(__file__).resolve().parent.parent
ROBOT = load_robot()

# A servo run with limits, late commands and commands between ticks; prints its trajectory.
SERVO_RUN = r"""
import json, sys
import numpy as np
from harness.robot import load_robot
from sim.servo import ActuatorConfig, Servo, ServoLimits
robot = load_robot()
rng = np.random.default_rng(11)
servo = Servo(ActuatorConfig(dead_time_s=0.0371, bandwidth_hz=13.0, velocity_feedforward=0.7),
              ServoLimits.from_robot(robot, 1.0, 0.5))
servo.reset(robot.home)
t, out = 0.0, []
for k in range(300):
    if rng.random() < 0.25:
        servo.issue(t + rng.uniform(-0.01, 0.013), robot.home + rng.normal(0, 1.0, 7), rng.normal(0, 2.0, 7))
    t += float(rng.choice([1 / 600, 1 / 1200, 0.004]))
    q, qd = servo.sample(t)
    out.append([x.hex() for x in q + qd])
out.append([servo.counts().ticks, servo.counts().limited_ticks])
print(json.dumps(out))
"""


def _run(script: str, disable_jit: bool):
    """``script``'s JSON output, with the numba kernels compiled or run by the interpreter."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_DISABLE_JIT="1" if disable_jit else "0")
    res = subprocess.run([sys.executable, "-c", script], env=env, cwd=ROOT, capture_output=True, text=True,
                         check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def _run_here(script: str):
    """``script``'s JSON output, run in this process (its numba kernels compiled, as imported)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(script, "<script>", "exec"), {"__name__": "__script__"})
    return json.loads(out.getvalue().strip().splitlines()[-1])


def test_compiled_servo_is_bit_identical_to_its_interpreted_kernels():
    """Numba must not reorder or fuse the float operations (no fastmath, no FMA contraction):
    the same source run by the interpreter gives the same bits, limits and late commands included."""
    compiled, interpreted = _run(SERVO_RUN, False), _run(SERVO_RUN, True)
    assert compiled[-1][1] > 0, "the run should hit a limit"
    assert compiled == interpreted


# The mesh contact over random states near and in the pocket; prints every ContactStep's floats.
MESH_RUN = r"""
import json
import numpy as np
from harness.robot import load_robot
from sim.net import NetConfig, contact_substeps, integrate_contact, load_pocket_geometry
robot = load_robot()
geom = load_pocket_geometry(robot.urdf_path, robot.yaml_path)
cfg = NetConfig()
rng = np.random.default_rng(3)
out, hits = [], 0
for _ in range(400):
    pos = (rng.uniform(geom.x_min - 0.01, geom.x_max + 0.01), rng.uniform(0.0, 0.1), rng.uniform(geom.z_min - 0.01, geom.z_max + 0.01))
    vel, spin, head_spin = rng.normal(0, 3, 3), rng.normal(0, 30, 3), rng.normal(0, 3, 3)
    accel = (0.0, -9.81, 0.0)
    side = int(rng.choice([1, -1]))
    step = integrate_contact(pos, tuple(vel.tolist()), tuple(spin.tolist()), tuple(head_spin.tolist()), accel, side,
                             1 / 600, contact_substeps(cfg, 0.15, 0.032, 1 / 600), geom, cfg, 0.15, 0.032)
    hits += step.touched
    out.append([float(x).hex() for x in (*step.position, *step.velocity, *step.spin, *step.impulse,
                                         *step.angular_impulse, step.max_deflection_m)] + [bool(step.touched)])
print(json.dumps({"hits": hits, "steps": out}))
"""


def test_compiled_mesh_contact_is_bit_identical_to_its_interpreted_kernels():
    compiled, interpreted = _run(MESH_RUN, False), _run(MESH_RUN, True)
    assert compiled["hits"] > 50
    assert compiled == interpreted


# The framework EKF (harness.estimation) on one measurement stream: drag and ballistic models, gaps
# of several frames, outliers that are gated and re-initialise the track; every estimate's floats.
FILTER_RUN = r"""
import json
import numpy as np
from harness.ball import LACROSSE
from harness.estimation import BallKalmanFilter, FilterConfig, Measurement, StereoNoiseModel, propagate
rng = np.random.default_rng(5)
noise = StereoNoiseModel()
origin, axis = np.array([4.5, 0.0, 1.2]), np.array([-0.96, 0.0, -0.28])
axis = axis / np.linalg.norm(axis)
out = []
for model in ("drag", "ballistic"):
    kf = BallKalmanFilter(LACROSSE, FilterConfig(model=model), 1 / 125)
    p, v, t = np.array([3.9, 0.1, 0.7]), np.array([-4.5, 0.2, 4.6]), 0.0
    for k in range(160):
        dt = 0.008 * (1 + (k % 7 == 0) * 3)
        t += dt
        v = v + np.array([0.0, 0.0, -9.81]) * dt
        p = p + v * dt
        if k == 80:
            kf.reset()
        z = p + rng.normal(0, 0.003, 3) + (rng.normal(0, 0.5, 3) if rng.random() < 0.08 else 0.0)
        fusion = kf.update(Measurement(t, z, noise.covariance(z, origin, axis)))
        est = kf.estimate()
        row = [fusion.value]
        if est is not None:
            row += [float(x).hex() for x in np.concatenate([est.position, est.velocity, est.covariance.ravel()])]
        out.append(row)
    out.append([kf.n_rejected, kf.n_reinit, kf.n_fused_total])
x1, p1 = propagate(np.array([1.0, 2.0, 3.0, -4.0, 0.5, 3.0]), np.eye(6) * 1e-3, 0.05, LACROSSE.drag_k, 0.7, 0.008)
out.append([float(v).hex() for v in np.concatenate([x1, p1.ravel()])])
print(json.dumps(out))
"""


def test_compiled_filter_is_bit_identical_to_its_interpreted_kernels():
    """The EKF's compiled propagation, innovation and Joseph update give the bits of numpy's own
    operations (the matrix products are the same BLAS calls)."""
    compiled, interpreted = _run_here(FILTER_RUN), _run(FILTER_RUN, True)
    fusions = [row[0] for row in compiled[:-1] if isinstance(row[0], str)]
    assert {"accepted", "rejected", "reinitialised"} <= set(fusions)  # the stream exercises every branch
    assert compiled == interpreted


# The stereo rig's measurement in and out of view, with and without a field-of-view limit.
STEREO_RUN = r"""
import json
import numpy as np
from sim.stereo import PerceptionConfig, StereoCamera
rng = np.random.default_rng(3)
out = []
for cfg in (PerceptionConfig(), PerceptionConfig(image_width_px=0.0, image_height_px=0.0, noise_scale=3.0)):
    cam = StereoCamera.from_config(cfg)
    for _ in range(600):
        p = cam.position + rng.normal(0.0, 2.0, 3) + 3.0 * cam.axis
        z = cam.observe(p, rng)
        row = [bool(cam.in_view(p)), None if z is None else [float(x).hex() for x in z]]
        if cam.depth(p) > 0.1:
            row.append([float(x).hex() for x in cam.noise_factor(p).ravel()])
        out.append(row)
print(json.dumps(out))
"""


def test_compiled_stereo_kernels_are_bit_identical_to_their_interpreted_selves():
    compiled, interpreted = _run_here(STEREO_RUN), _run(STEREO_RUN, True)
    seen = [row[0] for row in compiled]
    assert 0.1 * len(seen) < sum(seen) < 0.9 * len(seen)  # points in and out of view
    assert all((row[1] is not None) == row[0] for row in compiled)  # observe agrees with in_view
    assert compiled == interpreted


def test_joint_sensor_block_draws_equal_one_draw_per_sample():
    cfg = JointSensorConfig(position_sigma=1e-3, velocity_sigma=1e-2)
    sensor = JointSensor(cfg)
    sensor.reset(np.random.default_rng(5), np.zeros(7))
    n_rest = sensor.counts().samples  # taken at rest by reset
    for k in range(600):  # past two blocks of variates
        sensor.sample(np.full(7, 0.1 * k), np.ones(7))
    ref = np.random.default_rng(5)
    ref.random()  # the phase draw
    for i in range(sensor.counts().samples):
        reading = sensor.reading_at_index(i)
        noise = ref.standard_normal(14)
        k = i - n_rest
        q, qd = (np.zeros(7), np.zeros(7)) if k < 0 else (np.full(7, 0.1 * k), np.ones(7))
        np.testing.assert_array_equal(reading.q, q + cfg.position_sigma * noise[:7])
        np.testing.assert_array_equal(reading.qd, qd + cfg.velocity_sigma * noise[7:])


def test_proximity_block_draws_equal_one_draw_per_sample():
    sensor = ProximitySensor(ProximityConfig(false_negative_prob=0.5))
    sensor.reset(np.random.default_rng(9))
    for _ in range(700):
        sensor.sample(True)
    ref = np.random.default_rng(9)
    assert sensor._present == [float(ref.random()) >= 0.5 for _ in range(700)]


def test_head_speed_bound_bounds_the_head_speed_within_the_velocity_limits():
    bound = head_speed_bound(ROBOT)
    rng = np.random.default_rng(2)
    worst = 0.0
    for _ in range(2000):
        q = rng.uniform(ROBOT.q_min, ROBOT.q_max)
        qd = ROBOT.qd_max * rng.choice([-1.0, 1.0], 7)
        v, _ = ROBOT.head_velocity(q, qd)
        worst = max(worst, float(np.linalg.norm(v)))
    assert worst <= bound
    assert worst > 0.3 * bound, "the bound should not be vacuous"


def test_head_gate_never_skips_a_ball_inside_the_proximity_volume():
    """The proximity gate answers "surely outside" only where forward kinematics agrees."""
    from harness.ball import LACROSSE
    from harness.protocols import Command
    from harness.throws import ThrowerConfig, make_ledger
    from sim.backend import PyBulletBackend

    backend = PyBulletBackend(SimConfig(), robot=ROBOT)
    gated = exact_inside = 0
    try:
        throw = make_ledger(ThrowerConfig(), 0, 1, ROBOT.workspace(), LACROSSE)[0]
        backend.reset(throw)
        rng = np.random.default_rng(4)
        for k in range(40):
            backend.step(Command(q=ROBOT.home + rng.normal(0, 0.3, 7), qd=rng.normal(0, 1.0, 7)))
            head_pos, head_rot = ROBOT.fk(backend._joint_state()[0])
            for offset in rng.normal(0, 0.4, (20, 3)):
                point = head_pos + offset
                inside = ROBOT.in_pocket(point, head_pos, head_rot, ROBOT.proximity_volume)
                near = np.linalg.norm(offset) <= backend._proximity_radius
                if backend._head_surely_beyond(point.tolist(), backend._proximity_radius):
                    gated += 1
                    assert not inside and not near
                exact_inside += inside
    finally:
        backend.close()
    assert gated > 100 and exact_inside > 0


def test_sim_yaml_sets_no_default_and_documents_every_key():
    """conf/backend/sim.yaml carries the name and comments only; SimConfig and its nested
    dataclasses hold every value, and the YAML's comments name every key."""
    path = ROOT / "conf" / "backend" / "sim.yaml"
    assert set(yaml.safe_load(path.read_text())) == {"defaults", "name"}
    from tests.test_config import composed

    composed_backend = OmegaConf.to_container(composed("backend=sim").backend)
    assert composed_backend.pop("_target_") == "sim.backend.PyBulletBackend"
    assert composed_backend == dataclasses.asdict(SimConfig())
    text = path.read_text()

    def keys(obj, prefix=""):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                yield from keys(value, f"{f.name}.")
            else:
                yield f.name

    undocumented = [k for k in keys(SimConfig()) if k not in text and not (k.startswith("rig_") and "rig_*" in text)]
    assert undocumented == []


def test_deferred_joint_samples_are_the_bits_of_eager_ones():
    """A deferred sample (value computed only when a reading returns it) equals the sample taken
    with the true state at its time, noise row included, read in any order."""
    cfg = JointSensorConfig(position_sigma=1e-3, velocity_sigma=1e-2)

    def state_at(t):
        return [0.3 * t + i for i in range(7)], [np.sin(t) * i for i in range(7)]

    eager, lazy = JointSensor(cfg), JointSensor(cfg)
    for sensor in (eager, lazy):
        sensor.reset(np.random.default_rng(7), np.zeros(7))
    for k in range(700):  # past two blocks of variates
        eager.sample(*state_at(eager.next_due))
        if k % 5 == 0:
            lazy.sample(*state_at(lazy.next_due))  # some evaluated at once, as at a servo tick boundary
        else:
            lazy.defer(state_at)
    assert lazy.counts() == eager.counts()
    for t_now in np.linspace(0.0, 3.0, 97)[::-1]:  # newest first: blocks drawn ahead of older rows
        a, b = eager.reading(t_now), lazy.reading(t_now)
        assert a.stamp == b.stamp
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.qd, b.qd)


def test_proximity_absent_batch_equals_per_sample_absent():
    """``sample_absent_until`` takes the same samples and variates as ``sample(False)`` per
    sample, so the misses of later samples with the ball inside are the same."""
    cfg = ProximityConfig(false_negative_prob=0.5)
    one, batch = ProximitySensor(cfg), ProximitySensor(cfg)
    for sensor in (one, batch):
        sensor.reset(np.random.default_rng(9))
    t = 0.0
    for k in range(200):
        t += [0.0013, 0.0, 0.09, 0.002][k % 4]
        while one.next_due <= t + 1e-12:
            one.sample(False)
        batch.sample_absent_until(t + 1e-12)
        assert batch.next_due == one.next_due
        for _ in range(k % 3):
            one.sample(True)
            batch.sample(True)
    assert one.counts() == batch.counts() and one.counts().false_negatives > 0
    times = np.linspace(t - 0.2, t, 200)
    assert [one.reading(x) for x in times] == [batch.reading(x) for x in times]


def test_compiled_covariance_terms_are_the_bits_of_numpys_expression():
    """harness.estimation's measurement covariance, compiled element by element, against the
    numpy expression it replaces (np.outer-like broadcast, scale, projector), on random points."""
    from harness.estimation import StereoNoiseModel, lateral_projector

    noise, rng = StereoNoiseModel(), np.random.default_rng(11)
    origin, axis = np.array([-1.2, 0.0, 1.9]), np.array([math.cos(0.2), 0.0, -math.sin(0.2)])
    for z in rng.uniform([-1.0, -2.0, -0.5], [8.0, 2.0, 3.0], (500, 3)):
        r = z - origin
        depth = max(float(r @ axis), 0.01)
        scale = depth / noise.reference_depth_m
        sig_depth, sig_lat = noise.depth_sigma_m * scale * scale, noise.lateral_sigma_m * scale
        expected = (r[:, None] * r[None, :]) * (sig_depth / depth) ** 2 + sig_lat * sig_lat * lateral_projector(axis)
        np.testing.assert_array_equal(noise.covariance(z, origin, axis), expected)


def test_pocket_skips_only_steps_the_mesh_cannot_push():
    """sim.net.PocketPhysics skips the contact integration of a step only where it pushes
    nowhere: wherever _clear_of_mesh holds for a random ball state about the head (front or
    behind, up to 8 m/s), integrate_contact over the step finds no touch; the skip is not
    vacuous, nor the touches."""
    from harness.ball import LACROSSE
    from sim.net import NetConfig, PocketPhysics, front_side, integrate_contact, load_pocket_geometry

    robot = load_robot()
    geom, net = load_pocket_geometry(robot.urdf_path, robot.yaml_path), NetConfig()
    pocket = PocketPhysics(net, geom, LACROSSE.mass_kg, LACROSSE.radius_m, 1 / 600, 8)
    rng = np.random.default_rng(4)
    skipped = touched = 0
    zero = (0.0, 0.0, 0.0)
    for _ in range(20000):
        r0 = tuple(rng.uniform([-0.25, -0.15, -0.2], [0.25, 0.25, 0.2]).tolist())
        vel = tuple(rng.uniform(-8.0, 8.0, 3).tolist())
        acc = (0.0, -9.81, float(rng.uniform(-5.0, 5.0)))
        step = integrate_contact(r0, vel, zero, zero, acc, front_side(r0, geom), pocket.dt, pocket.n_sub, geom, net,
                                 LACROSSE.mass_kg, LACROSSE.radius_m)
        touched += step.touched
        if pocket._clear_of_mesh(r0, vel, acc):
            skipped += 1
            assert not step.touched, (r0, vel)
    assert skipped > 5000 and touched > 500
