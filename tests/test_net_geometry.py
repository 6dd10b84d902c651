"""The head's geometry in one place (harness/pocket_geometry.py): the frame boxes both backends
use are the URDF's, posed as PyBullet poses them for sim, and sim.net takes its pocket geometry
from there."""

import dataclasses

import numpy as np
import pybullet as p
import pytest

from harness.pocket_geometry import (
    FRAME_BOXES,
    FrameBox,
    PocketGeometry,
    load_frame_boxes,
    load_pocket_geometry,
    sphere_box_contact,
)
from harness.robot import load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_sim_takes_the_pocket_geometry_from_the_one_source(robot):
    import sim.net

    assert sim.net.PocketGeometry is PocketGeometry and sim.net.load_pocket_geometry is load_pocket_geometry
    assert sim.net.FRAME_BOXES is FRAME_BOXES
    g = load_pocket_geometry(robot.urdf_path, robot.yaml_path)
    assert dataclasses.astuple(g)[:6] == pytest.approx((-0.125, 0.125, -0.08, 0.08, 0.040, 0.065))


def test_the_emulators_frame_is_the_frame_pybullet_gives_sim(robot):
    """Each of the frame link's collision boxes, in world coordinates at a non-trivial pose: the
    emulator's (head FK x load_frame_boxes) equals PyBullet's for the URDF sim loads."""
    from harness.ball import BallParams
    from hardware.emulate.world import World

    world = World(BallParams())
    assert _same_boxes(world.frame, load_frame_boxes(robot.urdf_path, robot.yaml_path))
    assert {b.name for b in world.frame} == set(FRAME_BOXES) | {"shaft"}
    q = robot.home + np.array([0.2, 0.3, -0.2, 0.1, 0.4, -0.3, 0.5])
    head_p, head_r = robot.fk(q)
    c = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(robot.urdf_path), useFixedBase=True, physicsClientId=c)
        names = [p.getJointInfo(body, j, physicsClientId=c)[12].decode() for j in range(p.getNumJoints(body, physicsClientId=c))]
        for j, qj in enumerate(q):
            p.resetJointState(body, j, float(qj), physicsClientId=c)
        link = names.index("lacrosse_frame")
        s = p.getLinkState(body, link, computeForwardKinematics=1, physicsClientId=c)
        link_p, link_r = np.asarray(s[4]), np.asarray(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        shapes = p.getCollisionShapeData(body, link, physicsClientId=c)
    finally:
        p.disconnect(c)
    assert len(shapes) == len(world.frame) == 5
    for shape, box in zip(shapes, world.frame):
        assert shape[2] == p.GEOM_BOX
        np.testing.assert_allclose(np.asarray(shape[3]) / 2, box.half_extents, atol=1e-9)
        pb_centre = link_p + link_r @ np.asarray(shape[5])
        pb_axes = link_r @ np.asarray(p.getMatrixFromQuaternion(shape[6])).reshape(3, 3)
        np.testing.assert_allclose(head_p + head_r @ box.centre, pb_centre, atol=1e-6)
        np.testing.assert_allclose(head_r @ box.rotation, pb_axes, atol=1e-6)


def _same_boxes(a: tuple[FrameBox, ...], b: tuple[FrameBox, ...]) -> bool:
    return len(a) == len(b) and all(
        x.name == y.name and np.array_equal(x.centre, y.centre) and np.array_equal(x.rotation, y.rotation)
        and np.array_equal(x.half_extents, y.half_extents) for x, y in zip(a, b))


def test_sphere_box_contact():
    box = FrameBox("b", centre=np.array([0.0, 0.0, 0.0]), rotation=np.eye(3), half_extents=np.array([0.1, 0.02, 0.05]))
    assert sphere_box_contact(np.array([0.0, -0.06, 0.0]), 0.03, box) is None  # 10 mm clear of the face
    face = sphere_box_contact(np.array([0.0, -0.04, 0.0]), 0.03, box)
    np.testing.assert_allclose(face.normal, [0, -1, 0])
    assert face.penetration_m == pytest.approx(0.01)
    np.testing.assert_allclose(face.point, [0, -0.02, 0])
    edge = sphere_box_contact(np.array([0.11, -0.03, 0.0]), 0.03, box)  # past the edge: a slanted normal
    np.testing.assert_allclose(edge.normal, np.array([1, -1, 0]) / np.sqrt(2))
    assert edge.penetration_m == pytest.approx(0.03 - 0.01 * np.sqrt(2))
    inside = sphere_box_contact(np.array([0.0, 0.015, 0.0]), 0.03, box)  # centre inside: nearest face
    np.testing.assert_allclose(inside.normal, [0, 1, 0])
    assert inside.penetration_m == pytest.approx(0.005 + 0.03)
    tilted = FrameBox("t", centre=np.zeros(3), rotation=np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]]),
                      half_extents=np.array([0.1, 0.02, 0.05]))  # its x along head y
    np.testing.assert_allclose(sphere_box_contact(np.array([-0.04, 0.0, 0.0]), 0.03, tilted).normal, [-1, 0, 0])
