"""Robot model from the URDF (one source of truth): limits, FK, Jacobians, CasADi functions.

:func:`load_robot` parses ``assets/robot.urdf`` (joint origins, axes, position/velocity/effort
limits) and ``assets/robot.yaml`` (acceleration/jerk limits, home pose, pocket sensor volume,
workspace margins) into a :class:`RobotModel`. PyBullet loads the same URDF, so the simulator,
the SQP problem and the hardware safety layer all see one kinematic model.

Frames and conventions (see :mod:`harness.protocols`):

* World: z up, rail along world y, the robot faces the thrower at +x; the robot's left is +y.
* ``q[0]`` rail (m, prismatic along world y, rail top at z = 0.70 m), ``q[1:7]`` IRB 120T
  A1..A6 (rad). At ``q = 0`` the upper arm is vertical and the forearm/flange point along +x.
* The head frame (link ``head``) has the flange's orientation, its origin 0.20 m beyond the
  flange along the flange x axis at the centre of the pocket's mouth: head x along the shaft,
  head y = the catching-plane normal (the paper's e2) pointing INTO the pocket (along the ball's
  velocity as it enters), head z = x cross y. ``fk`` returns ``(p, R)`` with ``R``'s columns the
  head x, y, z axes in world coordinates, so ``R[:, 1]`` is the paper's ``R_h(q) e2``.
* Jacobians are geometric, in the world frame, for the head frame's origin: rows
  ``[v (3); w (3)]``, ``v = J[:3] @ qd`` (m/s), ``w = J[3:] @ qd`` (rad/s).

Design note (one chain, written once): the chain is written once over scalars in
:mod:`harness.kinematics` (URDF parsing: :mod:`harness.urdf`) and evaluated with casadi (the
symbolic FK), numpy (batched FK), JAX (:meth:`RobotModel.head_pose_scalars`) or traced once
into straight-line float code (the single-configuration :meth:`RobotModel.fk` /
:meth:`RobotModel.jacobian`).

PyBullet notes (tested in tests/test_robot.py): loaded with ``useFixedBase=True`` the joint and
link indices follow the chain: 0 rail/carriage, 1 a1/link1, ..., 6 a6/link6, 7 head (fixed
joint ``head_mount``), base = pedestal (-1); :attr:`RobotModel.pybullet_index` holds the map.
``getLinkState(...)[4:6]`` (URDF link frame) equals :meth:`RobotModel.fk` / ``link_poses``.
``calculateJacobian``'s ``localPosition`` is, in PyBullet 3.2.7, the point's offset from the
link's URDF frame origin expressed in the inertial frame's orientation (not an offset from the
COM): pass ``[0, 0, 0]`` for the head frame origin. PyBullet computes link inertias from the
collision shapes unless loaded with ``flags=URDF_USE_INERTIA_FROM_FILE``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from harness.kinematics import chain_pose, compile_chain, rows_of, trace_chain
from harness.urdf import JointSpec, parse_urdf_chain

ASSETS_DIR = Path(__file__).resolve().parent / "assets"
DEFAULT_URDF = ASSETS_DIR / "robot.urdf"
DEFAULT_YAML = ASSETS_DIR / "robot.yaml"


@dataclass(frozen=True)
class Workspace:
    """Coarse catch workspace used to flag unreachable throws (m, world frame).

    The head can reach points whose distance from the shoulder line (the A2 axis point, which
    slides with the rail along y from ``rail_min_y`` to ``rail_max_y`` at x = ``shoulder_x``,
    z = ``shoulder_z``) lies in [reach_min_m, reach_max_m], in front of x_min_m, above z_min_m.
    """

    rail_min_y: float
    rail_max_y: float
    shoulder_x: float
    shoulder_z: float
    reach_min_m: float
    reach_max_m: float
    x_min_m: float
    z_min_m: float


# --------------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScalarPose:
    """Head pose as scalars of some math module: ``position`` [x, y, z] (m) and ``columns``
    (R's columns = head x, y, z axes, each [x, y, z] in world)."""

    position: list
    columns: list


def _frozen(a: Any) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


class RobotModel:
    """Kinematic model of the 7-DOF rail + IRB 120T + lacrosse head (static parameters only).

    Attributes (all numpy arrays read-only, joint order ``joint_names``):
        joint_names: ("rail", "a1", ..., "a6").
        q_min, q_max: (7,) position limits, m (rail) / rad, from the URDF.
        qd_max: (7,) velocity limits, m/s / rad/s, from the URDF.
        qdd_max: (7,) symmetric acceleration limits (robot.yaml; assumptions).
        jerk_max: (7,) jerk limits (robot.yaml; assumption).
        effort_max: (7,) N / N·m, from the URDF (assumption values).
        home: (7,) home / ready configuration (robot.yaml).
        pocket_volume: (min (3,), max (3,)) corners of the pocket sensor box in the head frame.
        proximity_volume: (min (3,), max (3,)) the modelled proximity sensor's detection box in
            the head frame (robot.yaml ``proximity_sensor_volume``).
        urdf_path, yaml_path: Path of the sources.
        head_link: "head".
        link_names: links along the chain after the root, ("carriage", "link1".."link6", "head").
        pybullet_index: {joint or link name: PyBullet joint/link index} for a body loaded from
            ``urdf_path`` with ``useFixedBase=True`` (the serial chain's order: rail 0 ..
            a6 6, head 7; the root ``pedestal`` is -1). Tested against ``getJointInfo``.
    """

    def __init__(self, urdf_path: Path | str = DEFAULT_URDF, yaml_path: Path | str = DEFAULT_YAML):
        self.yaml_path = Path(yaml_path)
        with open(self.yaml_path) as f:
            cfg = yaml.safe_load(f)
        self.urdf_path = Path(urdf_path)
        self.head_link: str = cfg.get("head_link", "head")
        self.chain: tuple[JointSpec, ...] = tuple(parse_urdf_chain(self.urdf_path, self.head_link))
        self.root_link: str = self.chain[0].parent
        movable = [j for j in self.chain if j.kind != "fixed"]
        self.joint_names: tuple[str, ...] = tuple(j.name for j in movable)
        self.n_joints = len(movable)
        self.link_names: tuple[str, ...] = tuple(j.child for j in self.chain)
        self.pybullet_index: dict[str, int] = {}
        for i, j in enumerate(self.chain):
            self.pybullet_index[j.name] = i
            self.pybullet_index[j.child] = i
        self.pybullet_index[self.root_link] = -1

        self.q_min = _frozen([j.lower for j in movable])
        self.q_max = _frozen([j.upper for j in movable])
        self.qd_max = _frozen([j.velocity for j in movable])
        self.effort_max = _frozen([j.effort for j in movable])

        def per_joint(key: str) -> np.ndarray:
            d = cfg[key]
            missing = set(self.joint_names) - set(d)
            if missing:
                raise ValueError(f"{self.yaml_path}: {key} lacks {sorted(missing)}")
            return _frozen([d[n] for n in self.joint_names])

        self.qdd_max = per_joint("acceleration_limits")
        self.jerk_max = per_joint("jerk_limits")
        self.home = per_joint("home")
        if np.any(self.home < self.q_min) or np.any(self.home > self.q_max):
            raise ValueError(f"{self.yaml_path}: home {self.home} outside the URDF limits")
        pv = cfg["pocket_sensor_volume"]
        self.pocket_volume: tuple[np.ndarray, np.ndarray] = (_frozen(pv["min"]),
                                                             _frozen(pv["max"]))
        sv = cfg["proximity_sensor_volume"]
        self.proximity_volume: tuple[np.ndarray, np.ndarray] = (_frozen(sv["min"]), _frozen(sv["max"]))
        self._ws_cfg = dict(cfg["workspace"])

        self._steps = compile_chain(list(self.chain))
        self._casadi_cache: dict[str, Any] = {}
        # Float fast paths: chain_pose traced once into straight-line Python (see Tracer).
        self._fk_float = trace_chain(self._steps, self.n_joints, jacobian=False)
        self._fkj_float = trace_chain(self._steps, self.n_joints, jacobian=True)

    # ---------------------------------------------------------------- numeric kinematics

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Head frame in world: q (7,) -> (p (3,) m, R (3, 3) columns = head x, y, z axes)."""
        p, R = self._fk_float(np.asarray(q, dtype=float).tolist())
        return np.array(p), np.array(R)

    def link_poses(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World pose (p (3,), R (3, 3)) of every link frame on the chain (URDF link frames,
        not COM frames), keyed by link name (``link_names``)."""
        _, _, frames = chain_pose(np.asarray(q, dtype=float).tolist(), self._steps, math, True)
        return {st.child: (np.array(p), np.array(rows_of(cols))) for st, p, cols, _ in frames}

    def fk_pose_batch(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised FK: Q (B, 7) -> (P (B, 3), R (B, 3, 3)); same chain code as :meth:`fk`."""
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self.n_joints:
            raise ValueError(f"Q must be (B, {self.n_joints}), got {Q.shape}")
        B = Q.shape[0]
        p, cols, _ = chain_pose(list(Q.T), self._steps, np)
        P = np.stack([np.broadcast_to(x, (B,)) for x in p], axis=-1)
        R = np.stack([np.stack([np.broadcast_to(x, (B,)) for x in col], axis=-1)
                      for col in cols], axis=-1)
        return P, R

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """World-frame geometric Jacobian (6, 7) of the head frame origin, rows [linear (m/s per
        unit qd); angular (rad/s per unit qd)]."""
        return np.array(self._fkj_float(np.asarray(q, dtype=float).tolist())[2])

    def fk_and_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(p (3,), R (3, 3), J (6, 7)) from one pass over the chain."""
        p, R, J = self._fkj_float(np.asarray(q, dtype=float).tolist())
        return np.array(p), np.array(R), np.array(J)

    def head_velocity(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Head frame origin velocity in world: (v (3,) m/s, w (3,) rad/s) = J(q) qd."""
        t = self.jacobian(q) @ np.asarray(qd, dtype=float)
        return t[:3], t[3:]

    def head_pose_scalars(self, q: Any, math_module: Any) -> ScalarPose:
        """The head pose as expressions over any math module's scalars, from the same chain
        code as :meth:`fk`: ``q`` indexable of 7 scalars (floats, numpy (B,) arrays, casadi
        SX/MX, JAX tracers), ``math_module`` supplies ``cos``/``sin`` (``math``, ``numpy``,
        ``casadi``, ``jax.numpy``). For batched / differentiable kinematics outside this class
        (e.g. the BGS kinematic pre-training in JAX)."""
        p, cols, _ = chain_pose(q, self._steps, math_module)
        return ScalarPose(position=p, columns=cols)

    # ---------------------------------------------------------------- CasADi

    def casadi_fk(self):
        """Cached ``casadi.Function('fk', [q (7)], [p (3), R (3x3)])`` built with SX from the
        same chain code as :meth:`fk`; call it on DM, SX or MX arguments."""
        if "fk" not in self._casadi_cache:
            import casadi as ca

            q = ca.SX.sym("q", self.n_joints)
            p, cols, _ = chain_pose([q[i] for i in range(self.n_joints)], self._steps, ca)
            P = ca.vertcat(*p)
            R = ca.horzcat(*[ca.vertcat(*col) for col in cols])
            self._casadi_cache["fk"] = ca.Function("fk", [q], [P, R], ["q"], ["p", "R"])
        return self._casadi_cache["fk"]

    def casadi_jacobian(self):
        """Cached ``casadi.Function('jac', [q (7)], [J (6x7)])``: linear rows = casadi.jacobian
        of the head position, angular rows = world joint axes (0 for the prismatic rail)."""
        if "jac" not in self._casadi_cache:
            import casadi as ca

            q = ca.SX.sym("q", self.n_joints)
            p, _, frames = chain_pose([q[i] for i in range(self.n_joints)], self._steps, ca, True)
            P = ca.vertcat(*p)
            ang = [ca.vertcat(*z) if st.kind == "revolute" else ca.SX.zeros(3, 1)
                   for st, _, _, z in frames if st.kind != "fixed"]
            J = ca.vertcat(ca.jacobian(P, q), ca.horzcat(*ang))
            self._casadi_cache["jac"] = ca.Function("head_jacobian", [q], [J], ["q"], ["J"])
        return self._casadi_cache["jac"]

    def casadi_head_velocity(self):
        """Cached ``casadi.Function('head_vel', [q (7), qd (7)], [v (3), w (3)])``."""
        if "head_vel" not in self._casadi_cache:
            import casadi as ca

            q = ca.SX.sym("q", self.n_joints)
            qd = ca.SX.sym("qd", self.n_joints)
            t = ca.mtimes(self.casadi_jacobian()(q), qd)
            self._casadi_cache["head_vel"] = ca.Function(
                "head_vel", [q, qd], [t[:3], t[3:]], ["q", "qd"], ["v", "w"])
        return self._casadi_cache["head_vel"]

    # ---------------------------------------------------------------- IK, limits, workspace

    def clip(self, q: np.ndarray) -> np.ndarray:
        """q (7,) clipped into [q_min, q_max]."""
        return np.clip(np.asarray(q, dtype=float), self.q_min, self.q_max)

    def ik(
        self,
        target_pos: np.ndarray,
        target_y_axis: np.ndarray | None = None,
        q0: np.ndarray | None = None,
        iters: int = 100,
        damping: float = 0.02,
        pos_tol: float = 1e-4,
        axis_tol: float = 1e-3,
        axis_weight: float = 0.3,
        max_step: float = 0.3,
        restarts: int = 4,
        seed: int = 0,
    ) -> tuple[np.ndarray, bool]:
        """Damped-least-squares (Levenberg-Marquardt) IK for the head origin (+ head y axis).

        target_pos (3,) m, world; target_y_axis (3,) world direction for head y (normalised
        here; None = position only); q0 (7,) start (default ``home``). Each iteration solves
        ``dq = A^T (A A^T + lam^2 I)^-1 e`` with ``e = [p* - p; axis_weight (y* - y)]`` and
        ``A = [J_v; -axis_weight [y]x J_w]`` (d y / dt = w x y), limits the step to
        ``max_step`` (inf-norm, rad|m) and clips q into the joint limits; a step that does not
        lower |e| is rejected and lam grows (x4), an accepted one shrinks it (/2, floor
        ``damping``/100). When ``iters`` iterations from a start fail (a joint-limit local
        minimum), up to ``restarts`` more starts are drawn uniformly within the limits from
        ``numpy.random.default_rng(seed)`` (deterministic). Returns (q (7,), converged);
        converged when ``|p* - p| < pos_tol`` m and the head-y angle error < ``axis_tol`` rad.
        On failure q is the best configuration found.
        """
        target = np.asarray(target_pos, dtype=float)
        y_t = None
        if target_y_axis is not None:
            y_t = np.asarray(target_y_axis, dtype=float)
            y_t = y_t / np.linalg.norm(y_t)

        def residual(q: np.ndarray):
            p, R, J = self.fk_and_jacobian(q)
            e = target - p
            ok = float(np.linalg.norm(e)) < pos_tol
            if y_t is None:
                return e, J[:3], ok
            y = R[:, 1]
            ang = math.atan2(float(np.linalg.norm(np.cross(y, y_t))), float(y @ y_t))
            skew = np.array([[0.0, -y[2], y[1]], [y[2], 0.0, -y[0]], [-y[1], y[0], 0.0]])
            A = np.vstack([J[:3], -axis_weight * (skew @ J[3:])])
            return np.concatenate([e, axis_weight * (y_t - y)]), A, ok and ang < axis_tol

        rng = None
        best_q, best_err = None, math.inf
        start = self.clip(self.home if q0 is None else q0)
        for attempt in range(restarts + 1):
            if attempt > 0:
                rng = rng if rng is not None else np.random.default_rng(seed)
                start = rng.uniform(self.q_min, self.q_max)
            q = start
            e, A, ok = residual(q)
            err = float(e @ e)
            lam2 = damping * damping
            for _ in range(iters):
                if ok:
                    return q, True
                dq = A.T @ np.linalg.solve(A @ A.T + lam2 * np.eye(A.shape[0]), e)
                m = float(np.max(np.abs(dq)))
                if m > max_step:
                    dq *= max_step / m
                q_new = self.clip(q + dq)
                e_new, A_new, ok_new = residual(q_new)
                err_new = float(e_new @ e_new)
                if err_new < err:
                    q, e, A, ok, err = q_new, e_new, A_new, ok_new, err_new
                    lam2 = max(lam2 / 4.0, (damping / 100.0) ** 2)
                else:
                    lam2 = min(lam2 * 16.0, 1e4)
            if ok:
                return q, True
            if err < best_err:
                best_q, best_err = q, err
        return best_q, False

    def workspace(self) -> Workspace:
        """Coarse catch workspace from the URDF chain and robot.yaml's margins.

        Shoulder = the A2 joint origin (on the A1 axis) at rail 0; its y range is the rail's.
        ``reach_max_m`` = |A2->A3| + |A3->A5| + |A5->head| - ``reach_margin_m``: those three
        distances are configuration-independent (A4's axis passes through the A5 origin and A6's
        through the head origin), so their sum is the head's largest distance from the shoulder
        (0.270 + 0.310 + 0.272 = 0.852 m, arm stretched); the margin keeps catches off the
        stretched-elbow singularity and leaves wrist freedom to orient the pocket.
        """
        poses = self.link_poses(np.zeros(self.n_joints))
        names = {j.name: j.child for j in self.chain}
        o2 = poses[names[self.joint_names[2]]][0]  # a2's child link frame origin = A2 point
        o3 = poses[names[self.joint_names[3]]][0]
        o5 = poses[names[self.joint_names[5]]][0]
        ph = poses[self.head_link][0]
        full = float(np.linalg.norm(o3 - o2) + np.linalg.norm(o5 - o3) + np.linalg.norm(ph - o5))
        rail = self.chain[0]
        return Workspace(
            rail_min_y=float(o2[1] + self.q_min[0] * rail.axis[1]),
            rail_max_y=float(o2[1] + self.q_max[0] * rail.axis[1]),
            shoulder_x=float(o2[0]),
            shoulder_z=float(o2[2]),
            reach_min_m=float(self._ws_cfg["reach_min_m"]),
            reach_max_m=full - float(self._ws_cfg["reach_margin_m"]),
            x_min_m=float(self._ws_cfg["x_min_m"]),
            z_min_m=float(self._ws_cfg["z_min_m"]),
        )

    def in_pocket(self, ball_pos: np.ndarray, head_pos: np.ndarray,
                  head_rot: np.ndarray, volume: tuple[np.ndarray, np.ndarray] | None = None) -> bool | np.ndarray:
        """Is the ball centre inside the pocket sensor volume (or another head-frame box)?

        ball_pos (3,) or (N, 3) m world; head_pos (3,), head_rot (3, 3) from :meth:`fk`;
        volume (min (3,), max (3,)) head-frame box, default :attr:`pocket_volume`.
        Returns bool for a single point, (N,) bool array for N points.
        """
        b = np.asarray(ball_pos, dtype=float)
        local = (b - np.asarray(head_pos, dtype=float)) @ np.asarray(head_rot, dtype=float)
        lo, hi = self.pocket_volume if volume is None else volume
        inside = np.all((local >= lo) & (local <= hi), axis=-1)
        return bool(inside) if inside.ndim == 0 else inside


@functools.lru_cache(maxsize=8)
def _load_cached(urdf_path: str, yaml_path: str) -> RobotModel:
    return RobotModel(urdf_path, yaml_path)


def load_robot(urdf_path: Path | str | None = None,
               yaml_path: Path | str | None = None) -> RobotModel:
    """The robot model, cached per (urdf, yaml) path pair (defaults: ``harness/assets``).

    Treat the returned model as immutable: it is shared by every caller in the process.
    """
    return _load_cached(str(Path(urdf_path or DEFAULT_URDF).resolve()),
                        str(Path(yaml_path or DEFAULT_YAML).resolve()))
