"""The lacrosse pocket (sim.net): the mesh law against closed forms, time-step convergence of a
drop in PyBullet, a ball settling in a still upward head, a rim hit, the rigid model left as it
was, the geometry read from the URDF, and config validation."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pybullet as p
import pytest

from benchmarks.net_response import PARKED, head_pose, impact, make_backend
from harness.robot import load_robot
from sim.net import (
    FRAME_BOXES,
    NetConfig,
    contact_substeps,
    integrate_contact,
    linear_restitution,
    load_pocket_geometry,
    normal_force,
    rest_surface,
)

BALL_MASS, BALL_RADIUS = 0.145, 0.0318


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def geom(robot):
    return load_pocket_geometry(robot.urdf_path, robot.yaml_path)


def centre_rebound(geom, cfg: NetConfig, speed: float, dt: float = 1 / 600, n_sub: int = 64) -> float:
    """Restitution of a ball hitting the pocket centre along the head's y axis, no gravity, by
    :func:`sim.net.integrate_contact` (the model's own integrator)."""
    pos = (0.0, geom.depth_m - BALL_RADIUS, 0.0)  # touching the rest surface
    vel, spin, touched = (0.0, speed, 0.0), (0.0, 0.0, 0.0), False
    for _ in range(10_000):
        step = integrate_contact(pos, vel, spin, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1, dt, n_sub,
                                 geom, cfg, BALL_MASS, BALL_RADIUS)
        pos, vel, spin = step.position, step.velocity, step.spin
        touched |= step.touched
        if touched and not step.touched:
            return -vel[1] / speed
    raise AssertionError("the ball never left the mesh")


@pytest.mark.parametrize("zeta", [0.05, 0.2, 0.5])
@pytest.mark.parametrize("speed", [1.0, 6.0])
def test_linear_spring_damper_rebound_matches_closed_form(geom, zeta, speed):
    """Linear case (no stiffening, no Hunt-Crossley term): e = exp(-zeta (pi - 2 asin zeta) /
    sqrt(1 - zeta^2)), independent of speed. The mesh cannot pull, so contact ends where the
    force reaches zero, not at zero penetration; the textbook exp(-zeta pi / sqrt(1 - zeta^2))
    (spring pulling until x = 0) is its small-zeta limit and differs measurably at zeta 0.5."""
    k = 2000.0
    c = 2.0 * zeta * math.sqrt(k * BALL_MASS)
    cfg = NetConfig(model="mesh", stiffness_n_per_m=k, stiffening_per_m2=0.0, damping_n_s_per_m=c,
                    hunt_crossley_n_s_per_m2=0.0)
    assert rest_surface(0.0, 0.0, geom, cfg).stiffness_n_per_m == pytest.approx(k)
    e = centre_rebound(geom, cfg, speed)
    expected = linear_restitution(k, c, BALL_MASS)
    assert e == pytest.approx(expected, abs=2e-3)
    textbook = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    if zeta >= 0.5:
        assert abs(e - textbook) > 0.05  # the test tells the two separation rules apart


@pytest.mark.parametrize("hunt_crossley", [1000.0, 3000.0])  # the a-priori value, the calibrated one
def test_restitution_falls_with_speed_and_rises_toward_the_rim(geom, hunt_crossley):
    """The mesh law: the Hunt-Crossley term takes a larger share at higher impact speed, and the
    stiffer (string-tension) rim is livelier; both along the local normal, 1-D, by an
    independent fine explicit integration of :func:`sim.net.normal_force`."""
    cfg = NetConfig(model="mesh", hunt_crossley_n_s_per_m2=hunt_crossley)

    def normal_rebound(stiffness: float, speed: float, h: float = 2e-6) -> float:
        x, v = 0.0, speed
        while True:
            v -= normal_force(x, v, stiffness, cfg) / BALL_MASS * h
            x += v * h
            if x <= 0.0 and v < 0.0:
                return -v / speed

    k_centre = rest_surface(0.0, 0.0, geom, cfg).stiffness_n_per_m
    k_sidewall = rest_surface(0.0, 0.9 * (geom.z_max - BALL_RADIUS), geom, cfg).stiffness_n_per_m
    k_scoop = rest_surface(0.9 * (geom.x_max - BALL_RADIUS), 0.0, geom, cfg).stiffness_n_per_m
    assert k_centre < 1.15 * k_centre < k_sidewall < k_scoop  # the long strings rise more
    e = [normal_rebound(k_centre, v) for v in (1.0, 3.0, 5.5, 8.0)]
    assert all(a > b + 0.02 for a, b in zip(e, e[1:])), e
    assert e[2] + 0.02 < normal_rebound(k_sidewall, 5.5) < normal_rebound(k_scoop, 5.5)
    assert 0.05 < e[-1] and e[0] < 0.8  # a dead pocket, not a trampoline


def test_substeps_follow_substep_hz_and_stiffer_materials(geom):
    """Defaults: substep_hz alone sets the sub-steps (4800 Hz); a 50x stiffer or 30x more damped
    mesh gets more of them, and its rebound then matches a 20x finer integration."""
    dt = 1 / 600
    assert [contact_substeps(NetConfig(), BALL_MASS, BALL_RADIUS, 1 / r) for r in (600, 1200, 2400)] == [8, 4, 2]
    for cfg in (NetConfig(model="mesh", stiffness_n_per_m=1e5),
                NetConfig(model="mesh", hunt_crossley_n_s_per_m2=3e4)):
        n = contact_substeps(cfg, BALL_MASS, BALL_RADIUS, dt)
        assert n > 8
        assert centre_rebound(geom, cfg, 5.5, dt, n) == pytest.approx(centre_rebound(geom, cfg, 5.5, dt, 20 * n), abs=1e-3)


def test_drop_converges_in_the_time_step(robot):
    """The same centre drop into a still, upward head at 600 / 1200 / 2400 Hz: the same rebound
    (restitution within 0.003) and the same deepest deflection (within 0.1 mm)."""
    q = head_pose(robot, "up")
    results = {}
    for rate in (600.0, 1200.0, 2400.0):
        b = make_backend(rate, NetConfig(model="mesh"), robot)
        results[rate] = [impact(b, q, v, duration_s=0.3) for v in (1.0, 5.5)]
        b.close()
    for i in range(2):
        ref = results[2400.0][i]
        assert ref.first_touch == "net" and ref.max_deflection_m > 0.005
        for rate in (600.0, 1200.0):
            r = results[rate][i]
            assert r.e_normal == pytest.approx(ref.e_normal, abs=0.003), (rate, r, ref)
            assert r.max_deflection_m == pytest.approx(ref.max_deflection_m, abs=1e-4)


def test_ball_comes_to_rest_in_the_centre_of_an_upward_head(robot):
    b = make_backend(600.0, NetConfig(model="mesh"), robot)
    q = head_pose(robot, "up")
    b.reset(PARKED, q0=q)
    hp, R = robot.fk(q)
    geom, cfg = b.pocket.geom, b.cfg.net
    start = hp + R @ np.array([0.05, geom.depth_m - BALL_RADIUS - 0.05, 0.03])  # off-centre, 5 cm up
    p.resetBasePositionAndOrientation(b._ball_id, start.tolist(), [0, 0, 0, 1], physicsClientId=b.client)
    p.resetBaseVelocity(b._ball_id, [0, 0, 0], [0, 0, 0], physicsClientId=b.client)
    for _ in range(int(1.5 * 600)):
        b._physics_step()
    pos = np.array(p.getBasePositionAndOrientation(b._ball_id, physicsClientId=b.client)[0])
    speed = np.linalg.norm(p.getBaseVelocity(b._ball_id, physicsClientId=b.client)[0])
    b.close()
    local = R.T @ (pos - hp)
    sag = BALL_MASS * 9.81 / cfg.stiffness_n_per_m
    assert np.hypot(local[0], local[2]) < 0.005, local
    assert local[1] == pytest.approx(geom.depth_m - BALL_RADIUS + sag, abs=0.002)
    assert speed < 0.02
    assert robot.in_pocket(pos, hp, R)


def throw_at_held_head(robot, model: str, start_local, velocity_local, seconds: float = 0.05):
    """Hold the head in the home pose (servo), launch a ball from head-frame ``start_local`` with
    head-frame ``velocity_local``; returns (touched frame, touched pocket, final velocity in the
    head frame)."""
    b = make_backend(600.0, NetConfig(model=model), robot)
    q = head_pose(robot, "facing")
    b.reset(PARKED, q0=q)
    hp, R = robot.fk(q)
    start = hp + R @ np.asarray(start_local)
    p.resetBasePositionAndOrientation(b._ball_id, start.tolist(), [0, 0, 0, 1], physicsClientId=b.client)
    p.resetBaseVelocity(b._ball_id, (R @ np.asarray(velocity_local)).tolist(), [0, 0, 0], physicsClientId=b.client)
    b.pocket.take_contacts()
    frame = net = False
    for _ in range(int(seconds * 600)):
        b._physics_step()
        touched = b.pocket.take_contacts()
        frame |= touched.frame
        net |= touched.net
    v = np.array(p.getBaseVelocity(b._ball_id, physicsClientId=b.client)[0])
    b.close()
    return frame, net, R.T @ v


def test_rim_hit_bounces_off_the_frame(robot):
    """A ball onto the top of a sidewall (the rigid frame) of a head facing the thrower (held by
    the servo: near-rigid) keeps most of its normal speed (frame restitution 0.7) and touches
    no mesh."""
    z_wall = 0.5 * (0.080 + 0.092)  # the sidewall's centre line (robot.urdf)
    frame, net, v = throw_at_held_head(robot, "mesh", [0.0, -BALL_RADIUS - 0.05, z_wall], [0.0, 4.0, 0.0])
    assert frame and not net
    assert -v[1] > 0.6 * 4.0  # rebounds out of the mouth with most of its speed


@pytest.mark.parametrize("model", ["mesh", "rigid"])
def test_a_ball_hitting_the_back_of_the_pocket_touches_the_head_not_the_pocket(robot, model):
    behind = [0.0, 0.072 + BALL_RADIUS + 0.04, 0.0]  # behind the bucket's floor / the mesh
    frame, net, v = throw_at_held_head(robot, model, behind, [0.0, -3.0, 0.0])
    assert frame and not net
    assert v[1] > 0.0  # pushed back out behind the head


def test_rim_hit_is_classified_by_the_taxonomy(robot):
    """The same kind of hit through the benchmark's trial of a motionless head: harness.metrics
    calls it rim_hit (first touch on the frame)."""
    b = make_backend(600.0, NetConfig(model="mesh"), robot)
    q = head_pose(robot, "facing")
    g = b.pocket.geom
    r = impact(b, q, 4.0, offset=(g.x_max + 0.006, 0.0), duration_s=0.5)  # onto the scoop
    b.close()
    assert r.first_touch == "frame" and r.outcome == "rim_hit"


def test_rigid_model_keeps_the_bucket_and_mesh_model_removes_it(robot):
    """net.model=rigid: the ball stops on the bucket's floor (inner face y = 0.06), the mesh
    computes nothing, the floor contact is reported as the pocket; net.model=mesh: the same drop
    sinks past where that floor was."""
    q = head_pose(robot, "up")
    floor_centre_y = 0.06 - BALL_RADIUS
    depth = {}
    for model in ("rigid", "mesh"):
        b = make_backend(600.0, NetConfig(model=model), robot)
        b.reset(PARKED, q0=q)
        hp, R = robot.fk(q)
        start = hp + R @ np.array([0.0, -0.02, 0.0])
        p.resetBasePositionAndOrientation(b._ball_id, start.tolist(), [0, 0, 0, 1], physicsClientId=b.client)
        p.resetBaseVelocity(b._ball_id, (R[:, 1] * 5.5).tolist(), [0, 0, 0], physicsClientId=b.client)
        deepest, net = -1.0, False
        for _ in range(60):
            b._physics_step()
            pos = np.array(p.getBasePositionAndOrientation(b._ball_id, physicsClientId=b.client)[0])
            deepest = max(deepest, float((R.T @ (pos - hp))[1]))
            net |= b.pocket.take_contacts().net
        assert net, model
        depth[model] = deepest
        if model == "rigid":
            assert b.pocket.contact_steps == 0 and math.isnan(b.pocket.diagnostics()["max_deflection_m"])
        b.close()
    # rigid contact starts up to one step's travel (5.5 m/s / 600 Hz = 9 mm) into the floor
    assert depth["rigid"] < floor_centre_y + 0.012
    assert depth["mesh"] > floor_centre_y + 0.02  # ~26 mm of mesh deflection


def test_geometry_from_the_urdf_frame_link(robot, geom):
    assert (geom.x_min, geom.x_max, geom.z_min, geom.z_max) == pytest.approx((-0.125, 0.125, -0.08, 0.08))
    assert geom.tie_depth_m == pytest.approx(0.040) and geom.depth_m == pytest.approx(0.065)
    root = ET.parse(robot.urdf_path).getroot()

    def boxes(link_name: str, names=None) -> list[tuple[np.ndarray, np.ndarray]]:
        link = next(ln for ln in root.iter("link") if ln.get("name") == link_name)
        out = []
        for col in link.iter("collision"):
            if names is None or col.get("name") in names:
                c = np.array([float(v) for v in col.find("origin").get("xyz").split()])
                s = np.array([float(v) for v in col.find("geometry/box").get("size").split()])
                out.append((c - s / 2, c + s / 2))
        return out

    frame = boxes(geom.frame_link)
    bucket = boxes("head")
    assert len(boxes(geom.frame_link, FRAME_BOXES)) == 4 and len(frame) == 5
    for lo, hi in frame:
        assert min(hi - lo) >= 0.010 - 1e-12  # PyBullet needs >= 10 mm at these speeds
        # inside one of the rigid bucket's boxes: the rigid model's world is unchanged
        assert any(np.all(lo >= blo - 1e-12) and np.all(hi <= bhi + 1e-12) for blo, bhi in bucket)


def test_bad_net_config_is_refused_with_its_name():
    with pytest.raises(ValueError, match=r"backend\.net\.model must be one of \['rigid', 'mesh'\]"):
        NetConfig(model="trampoline")
    with pytest.raises(ValueError, match=r"backend\.net\.friction must be in \[0, 2\]"):
        NetConfig(friction=3.0)
    with pytest.raises(ValueError, match=r"backend\.net\.substep_hz"):
        NetConfig(substep_hz=float("nan"))


def test_bad_net_override_fails_before_any_trial():
    from hydra import compose, initialize_config_dir

    from harness.config import ConfigError, register, validate
    from tests.test_config import CONF

    register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["backend.net.model=foo"])
        with pytest.raises(ConfigError, match=r"backend\.net\.model"):
            validate(cfg)
        ok = validate(compose(config_name="config", overrides=["backend.net.model=rigid"]))
    assert ok.backend.net.model == "rigid"  # the legacy bucket stays selectable
    assert validate(compose_default()).backend.net.model == "mesh"  # the default since the flip


def compose_default():
    from hydra import compose, initialize_config_dir

    from tests.test_config import CONF

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="config")
