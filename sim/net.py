"""The lacrosse pocket: a compliant string mesh tied to the head's rigid frame.

Two models, picked by ``backend.net.model``:

* ``rigid`` (legacy, the world before issue 9): the URDF ``head`` link's dead
  bucket, a floor and four 72 mm walls, with the restitution drawn per trial. PyBullet does all
  of it; this module only reports which part the ball touched.
* ``mesh``: the head link's bucket is switched off for the ball; the ball meets the rigid frame
  (link ``lacrosse_frame`` of ``harness/assets/robot.urdf``: scoop, two sidewalls, throat and
  shaft stub, 12 mm boxes, PyBullet rigid contact with ``frame_restitution``) and the pocket,
  which is no collision shape but a force computed here every physics step.

Mesh model: :mod:`harness.pocket_contact` (the contact law, shared with the emulated cell; its
names are re-exported here for sim's modules).

Integration, converged in the time step
    The ball's motion relative to the head, with gravity, the aerodynamic force of the physics
    step and the mesh force, is integrated inside each physics step with explicit-midpoint
    sub-steps of ~1 / ``substep_hz`` or shorter (:func:`contact_substeps`: stable for stiffer or
    more damped materials too), the head translating at its point velocity with its rotation
    frozen over one physics step. The mesh impulse / dt (and the angular impulse / dt as a torque) is
    applied to the ball with ``applyExternalForce`` so PyBullet's velocity after the step equals
    the sub-stepped one exactly; PyBullet's semi-implicit Euler position update would then lag
    (an O(dt) energy error that made a 600 Hz drop rebound 15 % low in a prototype), so after
    the step the ball is moved by the difference between the sub-stepped position and PyBullet's
    prediction of its own update (a correction under ~1 mm, applied on top of whatever rigid
    contact did in the same step). The reaction force acts on the head link at
    the contact point (the rolling-resistance torque's reaction, < 5 mN m, is left out).

Cost
    Nothing is computed while the ball is farther than ``GATE_M`` from the head (the head pose
    is refreshed once per control period then); near the head, one ``getLinkState`` and one
    ``getContactPoints`` per physics step, plus the sub-steps while in contact (compiled with
    numba: the model's float operations in its order; ~6 us per physics step).

Contacts (for the failure taxonomy, :mod:`harness.metrics`)
    Per physics step the module records whether the ball touched the inside of the pocket
    (``net``: mesh force > 0 from the front; rigid model: a head-link contact deeper than the
    tie line with the ball's centre inside the bucket) or the rest of the head (``frame``:
    PyBullet contact points on the frame link, the mesh pushed from behind; rigid: every other
    head-link contact, e.g. the rim or the bucket's outside), accumulated until the backend
    takes them for the tick's ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pybullet as p

from harness.ball import GRAVITY
# the mesh's contact law, shared with the emulated cell (re-exported here for sim's modules)
from harness.pocket_contact import (  # noqa: F401
    NET_MODELS,
    SOLID_SPHERE_INERTIA,
    ContactStep,
    NetConfig,
    SurfacePoint,
    _law,
    _surface,
    contact_substeps,
    front_side,
    integrate_contact,
    linear_restitution,
    normal_force,
    rest_surface,
    touch_box,
)
# the head's geometry, shared with the emulated cell (re-exported here for sim's modules)
from harness.pocket_geometry import FRAME_BOXES, PocketGeometry, load_pocket_geometry  # noqa: F401

GATE_M = 0.45  # m, ball-to-head distance under which the pocket is evaluated every physics step
GRAVITY_XYZ = tuple(float(g) for g in GRAVITY)  # the world PyBullet is given (sim/backend.py)


# ------------------------------------------------------------------------------------------
# PyBullet shell: one per backend, re-attached to every new world
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PocketContacts:
    """What the ball touched since the last call of :meth:`PocketPhysics.take_contacts`."""

    frame: bool  # the head but not the pocket's inside: frame, shaft stub, back of the pocket
    net: bool  # the inside of the pocket (mesh, or the rigid bucket below the tie line)


def _mat(quat) -> tuple:
    return p.getMatrixFromQuaternion(quat)  # row-major 3x3: R[i][j] = m[3 i + j]


def _to_local(m, v):
    return (m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
            m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
            m[2] * v[0] + m[5] * v[1] + m[8] * v[2])


def _to_world(m, v):
    return (m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
            m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
            m[6] * v[0] + m[7] * v[1] + m[8] * v[2])


class PocketPhysics:
    """The pocket in one PyBullet world: mesh forces (``mesh``) and contact bookkeeping (both).

    Lifecycle: :meth:`attach` after the world is built (sets the collision filters and the
    frame's contact material); per physics step :meth:`before_step` (before ``stepSimulation``,
    with the ball state and the other external force applied this step) and :meth:`after_step`;
    per tick :meth:`take_contacts`.
    """

    def __init__(self, cfg: NetConfig, geom: PocketGeometry, mass: float, radius: float,
                 dt: float, refresh_steps: int):
        self.cfg = cfg
        self.geom = geom
        self.mass = mass
        self.radius = radius
        self.dt = dt
        self.n_sub = contact_substeps(cfg, mass, radius, dt)
        self.refresh_steps = max(1, refresh_steps)
        self.mesh = cfg.model == "mesh"
        self.touch_box = touch_box(geom, radius)
        # a ball nearer than this to the rest surface's y range cannot cross it within a step
        # without being pushed (the box is thicker than a step's travel, see _clear_of_mesh)
        self._touch_dy = geom.tie_depth_m - self.touch_box[0][1]

    def attach(self, client: int, robot_id: int, ball_id: int, head_link: int, frame_link: int) -> None:
        self.c, self.robot, self.ball = client, robot_id, ball_id
        self.head_link, self.frame_link = head_link, frame_link
        if self.mesh:  # the bucket off for the ball; the frame is the head's rigid part
            p.setCollisionFilterPair(robot_id, ball_id, head_link, -1, 0, physicsClientId=client)
            p.changeDynamics(robot_id, frame_link, restitution=self.cfg.frame_restitution,
                             lateralFriction=self.cfg.frame_friction, physicsClientId=client)
        else:  # the frame boxes lie inside the bucket's walls: leave the bucket alone
            p.setCollisionFilterPair(robot_id, ball_id, frame_link, -1, 0, physicsClientId=client)
        self.contact_link = frame_link if self.mesh else head_link
        self._head = None  # (position, rotation, linear velocity, angular velocity) of the frame
        self._since_refresh = self.refresh_steps
        self._near = False
        self._side = 1
        self._in_contact = False
        self._correction = None
        self._touched_frame = self._touched_net = False
        self.max_deflection_m = 0.0
        self.contact_steps = 0

    def _refresh_head(self) -> None:
        s = p.getLinkState(self.robot, self.frame_link, computeLinkVelocity=1,
                           computeForwardKinematics=1, physicsClientId=self.c)
        self._head = (s[0], _mat(s[1]), s[6], s[7])  # inertial origin = link frame (URDF)
        self._since_refresh = 0

    def forget_head(self) -> None:
        """The cached head pose is out of date (physics steps ran without :meth:`before_step`,
        as the backend's ``fast_flight`` does): the next gate samples it afresh."""
        self._head = None

    def _gate(self, ball_pos) -> bool:
        self._since_refresh += 1
        if self._head is None or self._since_refresh >= self.refresh_steps:
            self._refresh_head()
        hp = self._head[0]
        dx, dy, dz = ball_pos[0] - hp[0], ball_pos[1] - hp[1], ball_pos[2] - hp[2]
        near = dx * dx + dy * dy + dz * dz < GATE_M * GATE_M
        if near and self._since_refresh:
            self._refresh_head()
        return near

    def before_step(self, ball_pos, ball_vel, ball_spin, other_force) -> None:
        """Apply this step's mesh force (``mesh``); ``other_force`` (N, world): what else acts
        on the ball this step besides gravity (the aerodynamic force)."""
        self._near = self._gate(ball_pos)
        self._correction = None
        if not (self.mesh and self._near):
            return
        hp, m, hv, hw = self._head
        rel = (ball_pos[0] - hp[0], ball_pos[1] - hp[1], ball_pos[2] - hp[2])
        # velocity of the head's material point under the ball centre
        vp = (hv[0] + hw[1] * rel[2] - hw[2] * rel[1],
              hv[1] + hw[2] * rel[0] - hw[0] * rel[2],
              hv[2] + hw[0] * rel[1] - hw[1] * rel[0])
        r0 = _to_local(m, rel)
        g = GRAVITY_XYZ
        acc_w = (other_force[0] / self.mass + g[0], other_force[1] / self.mass + g[1],
                 other_force[2] / self.mass + g[2])
        if not self._in_contact:
            self._side = front_side(r0, self.geom)
            if self._clear_of_mesh(r0, (ball_vel[0] - vp[0], ball_vel[1] - vp[1], ball_vel[2] - vp[2]), acc_w):
                return  # what integrate_contact would find: no push, still not in contact
        step = integrate_contact(
            r0, _to_local(m, (ball_vel[0] - vp[0], ball_vel[1] - vp[1], ball_vel[2] - vp[2])),
            _to_local(m, ball_spin), _to_local(m, hw), _to_local(m, acc_w), self._side,
            self.dt, self.n_sub, self.geom, self.cfg, self.mass, self.radius,
        )
        self._in_contact = step.touched
        if not step.touched:
            return
        if self._side > 0:
            self._touched_net = True
        else:
            self._touched_frame = True  # the back of the pocket: the head's outside
        self.contact_steps += 1
        self.max_deflection_m = max(self.max_deflection_m, step.max_deflection_m)
        dt = self.dt
        jw = _to_world(m, step.impulse)
        force = (jw[0] / dt, jw[1] / dt, jw[2] / dt)
        lw = _to_world(m, step.angular_impulse)
        c = self.c
        p.applyExternalForce(self.ball, -1, force, ball_pos, p.WORLD_FRAME, physicsClientId=c)
        p.applyExternalTorque(self.ball, -1, (lw[0] / dt, lw[1] / dt, lw[2] / dt), p.WORLD_FRAME,
                              physicsClientId=c)
        # reaction on the head at the contact point (ball surface toward the mesh)
        s = _surface(r0[0], r0[2], _law(self.geom, self.cfg))
        n = _to_world(m, (s[2], s[3], s[4]) if s[0] else (0.0, 1.0, 0.0))
        k = self._side * self.radius
        point = (ball_pos[0] + k * n[0], ball_pos[1] + k * n[1], ball_pos[2] + k * n[2])
        p.applyExternalForce(self.robot, self.head_link, (-force[0], -force[1], -force[2]), point,
                             p.WORLD_FRAME, physicsClientId=c)
        # position correction: sub-stepped end position minus PyBullet's own update
        dr = _to_world(m, (step.position[0] - r0[0], step.position[1] - r0[1], step.position[2] - r0[2]))
        v1 = [ball_vel[i] + (acc_w[i] + force[i] / self.mass) * dt for i in range(3)]
        self._correction = tuple(vp[i] * dt + dr[i] - v1[i] * dt for i in range(3))

    def _clear_of_mesh(self, r0, rel_vel, accel) -> bool:
        """True only when the ball centre at ``r0`` (the pocket's frame), moving at ``rel_vel`` relative
        to the head's material point with ``accel`` besides the mesh (m/s, m/s^2, world or head
        frame: only their norms count), stays outside :attr:`touch_box` over the step: farther
        from it than its travel ``|v| dt + |a| dt^2``, which is shorter than the box's margin
        about the surface (so the side the step starts with holds). Then
        :func:`integrate_contact` pushes nowhere: skipping it changes no bit."""
        dt = self.dt
        travel = (math.sqrt(rel_vel[0] ** 2 + rel_vel[1] ** 2 + rel_vel[2] ** 2) * dt
                  + math.sqrt(accel[0] ** 2 + accel[1] ** 2 + accel[2] ** 2) * dt * dt)
        if not travel < 0.5 * self._touch_dy:
            return False
        (lx, ly, lz), (hx, hy, hz) = self.touch_box
        x, y, z = r0
        dx, dy, dz = max(lx - x, 0.0, x - hx), max(ly - y, 0.0, y - hy), max(lz - z, 0.0, z - hz)
        return dx * dx + dy * dy + dz * dz > (travel + 1e-9) ** 2

    def after_step(self) -> None:
        """Apply the position correction of the mesh contact; record the rigid contacts."""
        if not self._near:
            return
        c = self.c
        if self._correction is not None:
            pos, orn = p.getBasePositionAndOrientation(self.ball, physicsClientId=c)
            lin, ang = p.getBaseVelocity(self.ball, physicsClientId=c)
            d = self._correction
            p.resetBasePositionAndOrientation(self.ball, (pos[0] + d[0], pos[1] + d[1], pos[2] + d[2]),
                                              orn, physicsClientId=c)
            p.resetBaseVelocity(self.ball, lin, ang, physicsClientId=c)
        head = None
        for cp in p.getContactPoints(bodyA=self.ball, bodyB=self.robot, physicsClientId=c):
            if cp[4] != self.contact_link or cp[9] <= 0.0:
                continue
            if self.mesh:
                self._touched_frame = True
                continue
            if head is None:  # rigid bucket: see the module docstring
                s = p.getLinkState(self.robot, self.frame_link, computeForwardKinematics=1, physicsClientId=c)
                hp, m = s[0], _mat(s[1])
                ball = p.getBasePositionAndOrientation(self.ball, physicsClientId=c)[0]
                head = (hp, m, _to_local(m, (ball[0] - hp[0], ball[1] - hp[1], ball[2] - hp[2])))
            hp, m, (bx, by, bz) = head
            pt = cp[6]
            depth = _to_local(m, (pt[0] - hp[0], pt[1] - hp[1], pt[2] - hp[2]))[1]
            g = self.geom
            inside = g.x_min < bx < g.x_max and g.z_min < bz < g.z_max and by < g.depth_m
            if depth > g.tie_depth_m and inside:
                self._touched_net = True
            else:
                self._touched_frame = True

    def take_contacts(self) -> PocketContacts:
        out = PocketContacts(frame=self._touched_frame, net=self._touched_net)
        self._touched_frame = self._touched_net = False
        return out

    def diagnostics(self) -> dict:
        return {"model": self.cfg.model, "max_deflection_m": self.max_deflection_m if self.mesh else float("nan"),
                "mesh_contact_steps": self.contact_steps}
