"""harness.robot against PyBullet (an independent URDF parser and kinematics), finite differences,
its own CasADi functions, and constructed cases."""

from __future__ import annotations

import math
import re

import numpy as np
import pybullet as pb
import pytest

from harness.robot import DEFAULT_URDF, RobotModel, Workspace, load_robot
from harness.urdf import rpy_to_matrix

N_PYBULLET = 1000


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return load_robot()


def _random_q(robot: RobotModel, n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(robot.q_min, robot.q_max, size=(n, robot.n_joints))


class _Bullet:
    """One DIRECT client with the robot loaded (fixed base)."""

    def __init__(self, urdf_path, flags: int = 0):
        self.cid = pb.connect(pb.DIRECT)
        self.body = pb.loadURDF(str(urdf_path), useFixedBase=True, flags=flags,
                                physicsClientId=self.cid)
        self.n = pb.getNumJoints(self.body, physicsClientId=self.cid)
        self.info = [pb.getJointInfo(self.body, i, physicsClientId=self.cid)
                     for i in range(self.n)]
        self.movable = [i for i in range(self.n) if self.info[i][2] != pb.JOINT_FIXED]

    def set_q(self, q):
        for i, v in zip(self.movable, q):
            pb.resetJointState(self.body, i, float(v), 0.0, physicsClientId=self.cid)

    def link_frame(self, link: int):
        """(p (3,), R (3, 3), raw getLinkState) of the link's URDF frame (not its COM frame)."""
        s = pb.getLinkState(self.body, link, computeForwardKinematics=True,
                            physicsClientId=self.cid)
        R = np.array(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        return np.array(s[4]), R, s

    def jacobian(self, link: int, q, point_in_link=(0.0, 0.0, 0.0)):
        """PyBullet Jacobian (6, 7) of a point fixed to ``link``, given in the link's URDF frame.

        Measured on PyBullet 3.2.7 (and bullet3 issue #4668): ``localPosition`` is the point's
        offset from the link's URDF frame origin, expressed in the link's inertial-frame
        orientation, NOT an offset from the COM (the docs' wording). The URDF frame origin is
        therefore localPosition = [0, 0, 0] whatever the inertial origin.
        """
        _, _, s = self.link_frame(link)
        Rc = np.array(pb.getMatrixFromQuaternion(s[3])).reshape(3, 3)
        local = Rc.T @ np.asarray(point_in_link, dtype=float)
        zeros = [0.0] * len(self.movable)
        lin, ang = pb.calculateJacobian(self.body, link, local.tolist(), [float(v) for v in q],
                                        zeros, zeros, physicsClientId=self.cid)
        return np.vstack([np.array(lin), np.array(ang)])

    def close(self):
        pb.disconnect(self.cid)


@pytest.fixture(scope="module")
def bullet():
    b = _Bullet(DEFAULT_URDF)
    yield b
    b.close()


# ------------------------------------------------------------------ parsing, limits, indices


def test_names_and_pybullet_indices(robot, bullet):
    assert robot.joint_names == ("rail", "a1", "a2", "a3", "a4", "a5", "a6")
    assert robot.link_names == ("carriage", "link1", "link2", "link3", "link4", "link5",
                                "link6", "head")
    assert robot.head_link == "head"
    assert robot.root_link == "pedestal"
    assert pb.getBodyInfo(bullet.body, physicsClientId=bullet.cid)[0].decode() == "pedestal"
    chain = [info for info in bullet.info if info[1].decode() in robot.pybullet_index]
    for i, info in enumerate(chain):
        assert bullet.info[i] == info  # the chain's joints come first, in order
        assert robot.pybullet_index[info[1].decode()] == i  # joint name
        assert robot.pybullet_index[info[12].decode()] == i  # child link name
    # beyond the chain only the lacrosse frame: a fixed child of the head (sim.net)
    assert [(info[1].decode(), info[2], info[16]) for info in bullet.info[len(chain):]] == [
        ("frame_mount", pb.JOINT_FIXED, robot.pybullet_index["head"])]
    assert [bullet.info[i][1].decode() for i in bullet.movable] == list(robot.joint_names)
    assert robot.pybullet_index["head"] == 7


def test_limits_match_urdf_and_table(robot, bullet):
    # PyBullet's own URDF parser: lower, upper, max force, max velocity
    for k, i in enumerate(bullet.movable):
        info = bullet.info[i]
        assert robot.q_min[k] == pytest.approx(info[8], abs=1e-12)
        assert robot.q_max[k] == pytest.approx(info[9], abs=1e-12)
        assert robot.effort_max[k] == pytest.approx(info[10], abs=1e-12)
        assert robot.qd_max[k] == pytest.approx(info[11], abs=1e-12)
    assert bullet.info[0][2] == pb.JOINT_PRISMATIC
    assert all(bullet.info[i][2] == pb.JOINT_REVOLUTE for i in bullet.movable[1:])
    # parameters.md table
    np.testing.assert_allclose(robot.q_min, [-0.9, -2.880, -1.920, -1.920, -2.793, -2.094, -6.981])
    np.testing.assert_allclose(robot.q_max, [0.9, 2.880, 1.920, 1.222, 2.793, 2.094, 6.981])
    np.testing.assert_allclose(robot.qd_max, [2.5, 4.363, 4.363, 4.363, 7.330, 10.297, 10.472])
    np.testing.assert_allclose(robot.qdd_max, [25, 20, 20, 20, 60, 60, 60])
    assert np.all(robot.jerk_max > robot.qdd_max)
    assert np.all(robot.effort_max > 0)
    # every limit field is read-only (the model is shared through load_robot's cache)
    with pytest.raises(ValueError):
        robot.q_min[0] = 0.0


def test_load_robot_is_cached(robot):
    assert load_robot() is robot
    assert load_robot(DEFAULT_URDF) is robot


def test_rpy_convention_matches_pybullet():
    rng = np.random.default_rng(3)
    for rpy in rng.uniform(-math.pi, math.pi, size=(20, 3)):
        R_pb = np.array(pb.getMatrixFromQuaternion(pb.getQuaternionFromEuler(rpy.tolist())))
        np.testing.assert_allclose(rpy_to_matrix(tuple(rpy)), R_pb.reshape(3, 3), atol=1e-12)


def test_urdf_geometry_facts(robot):
    poses = robot.link_poses(np.zeros(7))
    np.testing.assert_allclose(poses["carriage"][0], [0, 0, 0.70], atol=1e-12)
    np.testing.assert_allclose(poses["link1"][0], [0, 0, 0.75], atol=1e-12)  # arm base
    np.testing.assert_allclose(poses["link2"][0], [0, 0, 1.04], atol=1e-12)  # A2
    np.testing.assert_allclose(poses["link6"][0], [0.374, 0, 1.38], atol=1e-12)  # flange
    np.testing.assert_allclose(poses["head"][0], [0.574, 0, 1.38], atol=1e-12)
    np.testing.assert_allclose(poses["head"][1], np.eye(3), atol=1e-12)
    # all pocket boxes >= 12 mm thick (PyBullet needs >= 10 mm at these speeds)
    text = DEFAULT_URDF.read_text()
    head = text[text.index('<link name="head">'):text.index('<joint name="frame_mount"')]
    sizes = [tuple(map(float, s.split())) for s in re.findall(r'box size="([^"]+)"', head)]
    assert len(sizes) == 12  # 6 visual + 6 collision
    assert min(min(s) for s in sizes) >= 0.012 - 1e-12


# ------------------------------------------------------------------ FK and Jacobian vs PyBullet


def test_fk_matches_pybullet(robot, bullet):
    Q = _random_q(robot, N_PYBULLET, seed=1)
    head = robot.pybullet_index["head"]
    err_p = err_R = 0.0
    for k, q in enumerate(Q):
        bullet.set_q(q)
        p_pb, R_pb, _ = bullet.link_frame(head)
        p, R = robot.fk(q)
        err_p = max(err_p, float(np.abs(p - p_pb).max()))
        err_R = max(err_R, float(np.abs(R - R_pb).max()))
        if k % 50 == 0:  # every link frame on a subset
            for name, (pl, Rl) in robot.link_poses(q).items():
                pl_pb, Rl_pb, _ = bullet.link_frame(robot.pybullet_index[name])
                np.testing.assert_allclose(pl, pl_pb, atol=1e-6)
                np.testing.assert_allclose(Rl, Rl_pb, atol=1e-6)
    assert err_p < 1e-6 and err_R < 1e-6, (err_p, err_R)


def test_jacobian_matches_pybullet(robot, bullet):
    Q = _random_q(robot, N_PYBULLET, seed=2)
    head = robot.pybullet_index["head"]
    err = 0.0
    for q in Q:
        bullet.set_q(q)
        err = max(err, float(np.abs(robot.jacobian(q) - bullet.jacobian(head, q)).max()))
    assert err < 1e-6, err


def test_pybullet_jacobian_convention_with_file_inertia(robot):
    """With URDF_USE_INERTIA_FROM_FILE the head's inertial frame is rotated (principal axes of
    the URDF tensor) and offset; the frame-origin and off-origin point Jacobians still match."""
    b = _Bullet(DEFAULT_URDF, flags=pb.URDF_USE_INERTIA_FROM_FILE)
    try:
        head = robot.pybullet_index["head"]
        b.set_q(robot.home)
        _, _, s = b.link_frame(head)
        assert abs(s[3][3]) < 1 - 1e-6  # rotated inertial frame
        assert np.linalg.norm(s[2]) > 0.01  # offset COM
        floor_centre = np.array([0.0, 0.066, 0.0])  # a point on the pocket floor, head frame
        for q in _random_q(robot, 50, seed=12):
            b.set_q(q)
            J = robot.jacobian(q)
            np.testing.assert_allclose(J, b.jacobian(head, q), atol=1e-6)
            _, R = robot.fk(q)
            r = R @ floor_centre
            skew = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
            J_pt = np.vstack([J[:3] - skew @ J[3:], J[3:]])  # v_pt = v + w x r
            np.testing.assert_allclose(J_pt, b.jacobian(head, q, floor_centre), atol=1e-6)
    finally:
        b.close()


def test_general_urdf_paths_match_pybullet(robot, tmp_path):
    """Non-zero origin rpy and a non-axis-aligned axis exercise the general chain code."""
    text = DEFAULT_URDF.read_text()
    text = text.replace('<origin xyz="0 0 0.070" rpy="0 0 0"/>',
                        '<origin xyz="0.01 0.02 0.070" rpy="0.1 -0.2 0.3"/>', 1)
    text = text.replace('<origin xyz="0.302 0 0" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>',
                        '<origin xyz="0.302 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0.6 0.8"/>', 1)
    text = text.replace('<axis xyz="0 1 0"/>\n    <limit lower="-0.9"',
                        '<axis xyz="0 -1 0"/>\n    <limit lower="-0.9"', 1)  # flipped rail
    text = text.replace('<axis xyz="0 0 1"/>', '<axis xyz="0 0 -1"/>', 1)  # flipped A1
    assert text.count("0.6 0.8") == 1 and text.count("0.1 -0.2 0.3") == 1
    assert text.count('<axis xyz="0 0 -1"/>') == 1 and text.count('<axis xyz="0 -1 0"/>') == 1
    path = tmp_path / "variant.urdf"
    path.write_text(text)
    model = RobotModel(path)
    b = _Bullet(path)
    try:
        for q in _random_q(model, 100, seed=5):
            b.set_q(q)
            p_pb, R_pb, _ = b.link_frame(7)
            p, R = model.fk(q)
            np.testing.assert_allclose(p, p_pb, atol=1e-6)
            np.testing.assert_allclose(R, R_pb, atol=1e-6)
            np.testing.assert_allclose(model.jacobian(q), b.jacobian(7, q), atol=1e-6)
            P, RB = model.fk_pose_batch(q[None])
            np.testing.assert_allclose(P[0], p, atol=1e-12)
            np.testing.assert_allclose(RB[0], R, atol=1e-12)
        fk = model.casadi_fk()
        pc, Rc = fk(q)
        np.testing.assert_allclose(np.array(pc).ravel(), p, atol=1e-12)
        np.testing.assert_allclose(np.array(Rc), R, atol=1e-12)
    finally:
        b.close()


# ------------------------------------------------------------------ self-consistency


def _skew_inv(S):
    return np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]]) / 2


def test_jacobian_matches_finite_differences(robot):
    h = 1e-6
    for q in _random_q(robot, 50, seed=4):
        J = robot.jacobian(q)
        _, R0 = robot.fk(q)
        Jfd = np.zeros((6, 7))
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = h
            pp, Rp = robot.fk(q + dq)
            pm, Rm = robot.fk(q - dq)
            Jfd[:3, i] = (pp - pm) / (2 * h)
            Jfd[3:, i] = _skew_inv((Rp - Rm) / (2 * h) @ R0.T)  # w^ = dR R^T
        np.testing.assert_allclose(J, Jfd, atol=1e-7)


def test_rotation_is_proper(robot):
    _, R = robot.fk_pose_batch(_random_q(robot, 200, seed=6))
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_batch_fk_matches_fk(robot):
    Q = _random_q(robot, 64, seed=7)
    P, R = robot.fk_pose_batch(Q)
    assert P.shape == (64, 3) and R.shape == (64, 3, 3)
    for k, q in enumerate(Q):
        p, Rk = robot.fk(q)
        np.testing.assert_allclose(P[k], p, atol=1e-12)
        np.testing.assert_allclose(R[k], Rk, atol=1e-12)
    p, Rk, J = robot.fk_and_jacobian(Q[0])
    np.testing.assert_allclose(J, robot.jacobian(Q[0]), atol=0)
    np.testing.assert_allclose(p, P[0], atol=1e-12)


def test_head_velocity(robot):
    rng = np.random.default_rng(8)
    q = _random_q(robot, 1, seed=8)[0]
    qd = rng.uniform(-robot.qd_max, robot.qd_max)
    v, w = robot.head_velocity(q, qd)
    h = 1e-6
    pp, Rp = robot.fk(q + h * qd)
    pm, Rm = robot.fk(q - h * qd)
    _, R0 = robot.fk(q)
    np.testing.assert_allclose(v, (pp - pm) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(w, _skew_inv((Rp - Rm) / (2 * h) @ R0.T), atol=1e-6)


def test_casadi_functions_agree(robot):
    import casadi as ca

    fk, jac, hv = robot.casadi_fk(), robot.casadi_jacobian(), robot.casadi_head_velocity()
    assert robot.casadi_fk() is fk and robot.casadi_jacobian() is jac  # cached
    assert fk.name() == "fk" and fk.n_in() == 1 and fk.n_out() == 2
    assert fk.size_out(0) == (3, 1) and fk.size_out(1) == (3, 3) and jac.size_out(0) == (6, 7)
    rng = np.random.default_rng(9)
    for q in _random_q(robot, 50, seed=9):
        p, R = robot.fk(q)
        pc, Rc = fk(q)
        np.testing.assert_allclose(np.array(pc).ravel(), p, atol=1e-12)
        np.testing.assert_allclose(np.array(Rc), R, atol=1e-12)
        np.testing.assert_allclose(np.array(jac(q)), robot.jacobian(q), atol=1e-12)
        qd = rng.normal(size=7)
        v, w = robot.head_velocity(q, qd)
        vc, wc = hv(q, qd)
        np.testing.assert_allclose(np.array(vc).ravel(), v, atol=1e-12)
        np.testing.assert_allclose(np.array(wc).ravel(), w, atol=1e-12)
    # usable on MX symbols inside an optimisation problem
    opti = ca.Opti()
    qs = opti.variable(7)
    target, _ = robot.fk(robot.home + 0.1)
    ps, Rs = fk(qs)
    opti.minimize(ca.sumsqr(ps - target) + 1e-6 * ca.sumsqr(qs - robot.home))
    opti.subject_to(opti.bounded(robot.q_min, qs, robot.q_max))
    opti.set_initial(qs, robot.home)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    sol = opti.solve()
    assert np.linalg.norm(robot.fk(sol.value(qs))[0] - target) < 1e-5
    Jm = jac(qs)
    assert isinstance(Jm, ca.MX) and Jm.shape == (6, 7)


# ------------------------------------------------------------------ IK, home, workspace, pocket


def test_ik_reaches_random_targets(robot):
    # targets = FK of q drawn over the full joint ranges (includes folded, odd poses)
    Q = _random_q(robot, 30, seed=10)
    P, R = robot.fk_pose_batch(Q)
    for k in range(len(Q)):
        q, ok = robot.ik(P[k])
        assert ok, k
        assert np.linalg.norm(robot.fk(q)[0] - P[k]) < 1e-3
        assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max)
    # position + head-y axis, targets from catch-like poses around home
    rng = np.random.default_rng(13)
    half = 0.4 * (robot.q_max - robot.q_min) / 2
    Qc = np.clip(robot.home + rng.uniform(-half, half, size=(30, 7)), robot.q_min, robot.q_max)
    P, R = robot.fk_pose_batch(Qc)
    for k in range(len(Qc)):
        q, ok = robot.ik(P[k], R[k][:, 1])
        assert ok, k
        p, Rq = robot.fk(q)
        assert np.linalg.norm(p - P[k]) < 1e-3
        assert Rq[:, 1] @ R[k][:, 1] > math.cos(2e-3)
        assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max)


def test_ik_unreachable_reports_failure(robot):
    q, ok = robot.ik(np.array([3.0, 0.0, 1.0]), iters=50)
    assert not ok
    assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max)


def test_home_pose(robot):
    assert np.all(robot.home > robot.q_min) and np.all(robot.home < robot.q_max)
    p, R = robot.fk(robot.home)
    ws = robot.workspace()
    np.testing.assert_allclose(R[:, 1], [-1, 0, 0], atol=1e-12)  # pocket opening faces thrower
    assert p[0] > 0.3 and abs(p[1]) < 1e-12
    assert abs(p[2] - ws.shoulder_z) < 0.1  # about shoulder height
    sv = np.linalg.svd(robot.jacobian(robot.home), compute_uv=False)
    assert sv[-1] > 0.05  # well away from singularities


def test_workspace(robot):
    ws = robot.workspace()
    assert isinstance(ws, Workspace)
    assert (ws.rail_min_y, ws.rail_max_y) == (-0.9, 0.9)
    assert ws.shoulder_x == pytest.approx(0.0, abs=1e-12)
    assert ws.shoulder_z == pytest.approx(1.04, abs=1e-12)
    full = 0.270 + math.hypot(0.070, 0.302) + 0.272
    assert ws.reach_max_m == pytest.approx(full - 0.12, abs=1e-9)
    assert 0 < ws.reach_min_m < ws.reach_max_m
    assert ws.x_min_m < 0 < ws.z_min_m
    # the head never gets farther from the shoulder than the stretched arm
    Q = _random_q(robot, 4000, seed=11)
    P, _ = robot.fk_pose_batch(Q)
    shoulder = np.stack([np.full(len(Q), ws.shoulder_x), Q[:, 0], np.full(len(Q), ws.shoulder_z)],
                        axis=1)
    d = np.linalg.norm(P - shoulder, axis=1)
    assert d.max() <= full + 1e-9
    assert d.max() > ws.reach_max_m  # the conservative radius is inside what the arm reaches
    # the home head position is inside the workspace
    p, _ = robot.fk(robot.home)
    r = math.dist(p, (ws.shoulder_x, p[1], ws.shoulder_z))
    assert ws.reach_min_m <= r <= ws.reach_max_m


def test_in_pocket(robot):
    lo, hi = robot.pocket_volume
    np.testing.assert_allclose(lo, [-0.125, -0.005, -0.08])
    np.testing.assert_allclose(hi, [0.125, 0.06, 0.08])
    p, R = robot.fk(robot.home)
    local_in = np.array([[0, 0.03, 0], [0.12, 0.0, 0.07], [-0.12, 0.059, -0.079],
                         [0, -0.004, 0]])
    local_out = np.array([[0, -0.01, 0], [0, 0.065, 0], [0.13, 0.03, 0], [0, 0.03, -0.085],
                          [-0.2, 0.0, 0.0]])
    world_in = p + local_in @ R.T
    world_out = p + local_out @ R.T
    assert all(robot.in_pocket(b, p, R) for b in world_in)
    assert not any(robot.in_pocket(b, p, R) for b in world_out)
    assert isinstance(robot.in_pocket(world_in[0], p, R), bool)
    mask = robot.in_pocket(np.vstack([world_in, world_out]), p, R)
    assert mask.tolist() == [True] * 4 + [False] * 5
    # at home the pocket faces the thrower: a ball 3 cm behind the mouth along -x is inside
    assert robot.in_pocket(p + np.array([-0.03, 0, 0]), p, R)
    assert not robot.in_pocket(p + np.array([0.03, 0, 0]), p, R)
