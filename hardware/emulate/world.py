"""The emulated ball world and stereo tracker (see hardware/emulate/__init__.py).

The world steps at 500 Hz: the ball from the thrower's release by :func:`harness.ball.rk4_step`'s
classical RK4 in scalar arithmetic (:func:`harness.ball.rk4_step_point` on the harness's scalar aero law
:func:`harness.ball.aero_force_point`: the same numbers, ~20x faster for one ball, so
the emulator takes less of the CPU that the real-time loop shares),
the head by :meth:`harness.robot.RobotModel.fk` of the EGM emulator's joints (extrapolated
along their velocity from the newest bus sample) at the end of each step. The head's rigid frame
is sim's (:func:`harness.pocket_geometry.load_frame_boxes`: the URDF's ``lacrosse_frame``
boxes): a ball overlapping a box at the end of a step is pushed out along the contact normal
and takes the impulse of a rigid impact (:func:`frame_impact`) relative to the frame's material
point there (the head's motion over the step): the normal part reversed times
``frame_restitution``, Coulomb friction (``frame_friction``) against the slip of the ball's
surface, spin included, turning the spin too, so a ball that strikes the rim is deflected and
one that rolls into the scoop climbs it, as sim's PyBullet frame does (a frame that left the
spin alone kept sim's rolling balls pinned at the scoop: frame_replay's 26 and 19 of 50 SQP
catches, session 6). The pocket
(``pocket_model``): ``mesh`` (default) is sim's compliant mesh, the same contact law
(:func:`harness.pocket_contact.integrate_contact`, sim's ``backend.net`` material): while the
ball centre is in the mesh's touch box, each step integrates it in the head frame at the step's
start, translating at the head's point velocity over the step (from the FK poses at the step's
two ends) with its rotation frozen, under gravity, the aerodynamic force at the step's start and
the mesh force, as sim's PocketPhysics does per physics step; so the ball is held, bounces out
or drops through as on sim, and the catch sensor sees where it is. ``kinematic`` (the first
emulated pocket): once the ball centre is in the pocket's volume (``robot.pocket_volume``, the
geometry of sim's in-pocket flag) it rides with the head, settling to the volume's centre in
~50 ms. The thrower's
``arm`` (a new throw being set up) clears the ball of the previous throw, as the operator takes
a caught ball out of the pocket. Camera frames on a ``tracker_rate_hz`` grid see the ball *at
their mid-exposure stamp* (:meth:`World.state_at`: the state between two world steps, so a frame
is never a step ahead of its stamp) and are published ``tracker_latency_s`` after it as tracker
datagrams: position + N(0, noise^2), velocity + N(0, (noise x rate)^2), a diagonal covariance
that says so, ``n_views = 2``; a dropout frame (and every frame without a ball in flight) is
published with BALL clear. The world's ball is also sent on the bus for the sensor emulator,
stamped with the time it holds for.

The ball of a throw is the simulator's: :func:`harness.ball.draw_trial_ball` from the nominal
ball's ``variation`` with the ledger row's own stream (``trial_rng(seed, thrower, trial,
STREAM_BALL_AERO)``, carried by the release message), so one throw meets the same C_D and lift
scale on ``sim`` and here; a release without a ledger row keeps the nominal ball.

``model="stereo"`` (:class:`StereoTracker`) replaces the isotropic noise above with sim's stereo
rig on sim's perception stream of the ledger row, frames ``n / rate`` after the release and the
robot's occlusion (hardware/emulate/stereo.py, occlusion.py); a frame without a detection says
OCCLUDED when the robot hid the ball, and frame 0 carries RELEASE whether or not it detects it.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass

import numpy as np

from harness.ball import GRAVITY, STREAM_BALL_AERO, AeroVariation, BallParams, aero_force_point, draw_trial_ball, rk4_step_point
from harness.pocket_contact import SOLID_SPHERE_INERTIA, NetConfig, contact_substeps, front_side, integrate_contact, touch_box
from harness.pocket_geometry import FrameBox, PocketGeometry, load_frame_boxes, load_pocket_geometry, sphere_box_contact
from harness.robot import load_robot
from harness.throws import trial_rng

from hardware.config import EmulatedMeshConfig, EmulatorConfig, StereoRigConfig
from hardware.emulate import bus
from hardware.emulate.occlusion import RobotOcclusion
from hardware.emulate.stereo import StereoRig, draw_frame, perception_stream
from hardware.tracker.datagram import FLAG_BALL, FLAG_OCCLUDED, FLAG_RELEASE, TrackerDatagram, pack

WORLD_DT_S = 0.002
FRAME_PASSES = 3  # contact passes per step: a ball in a corner touches two boxes
# approach speed below which a frame contact is resting (no rebound): sim's PyBullet
# restitutionVelocityThreshold (sim/backend.py _configure_engine)
RESTITUTION_THRESHOLD_M_S = 0.05
_DEFAULTS = EmulatorConfig()  # backend.emulator's defaults, for a world started without them


@dataclass(frozen=True, eq=False)  # arrays
class FrameImpact:
    """The ball after an impact on the frame (world frame)."""

    velocity: np.ndarray  # (3,) m/s
    spin: np.ndarray  # (3,) rad/s


def frame_impact(v: np.ndarray, spin: np.ndarray, v_point: np.ndarray, normal: np.ndarray, radius: float,
                 restitution: float, friction: float, rest_speed: float = RESTITUTION_THRESHOLD_M_S) -> FrameImpact:
    """A solid sphere (velocity ``v`` (3,) m/s, ``spin`` (3,) rad/s, ``radius`` m) striking a rigid
    surface with unit ``normal`` (3,) (toward the ball) whose material point moves at ``v_point``
    (3,): the normal impulse reverses the approach times ``restitution`` (none below
    ``rest_speed``, a resting contact, as Bullet's restitution velocity threshold); the
    tangential impulse acts at the contact point against the slip of the ball's *surface*
    there (its velocity plus spin x lever), Coulomb-bounded by ``friction`` x the normal
    impulse, at most the impulse that ends the slip (effective mass m / (1 + m r^2 / I) of a
    solid sphere), and turns the ball's spin by its moment. A ball that rolls into a wall
    therefore climbs it, and a sliding one is set spinning, as Bullet's contact does
    (PyBullet resolves sim's frame). A separating ball is returned as it is."""
    v, spin, normal = np.asarray(v, float), np.asarray(spin, float), np.asarray(normal, float)
    lever = -radius * normal  # contact point from the ball's centre
    u = v - v_point + np.cross(spin, lever)  # slip of the ball's surface at the contact
    un = float(u @ normal)
    if un >= 0.0:
        return FrameImpact(v, spin)
    jn = -(1.0 + (restitution if -un > rest_speed else 0.0)) * un  # normal impulse / mass, m/s
    slip = u - un * normal
    speed = float(np.linalg.norm(slip))
    jt = min(friction * jn, speed / (1.0 + 1.0 / SOLID_SPHERE_INERTIA)) if speed > 0.0 else 0.0
    tangential = -jt / speed * slip if speed > 0.0 else np.zeros(3)  # impulse / mass, m/s
    return FrameImpact(v + jn * normal + tangential,
                       spin + np.cross(lever, tangential) / (SOLID_SPHERE_INERTIA * radius * radius))


def rotation_rate(r0: np.ndarray, r1: np.ndarray, dt: float) -> np.ndarray:
    """The constant angular velocity (3,) rad/s, world frame, that turns rotation ``r0`` (3, 3)
    into ``r1`` in ``dt`` s: the axis-angle of r1 r0^T (angle < pi) over dt. Closed form, as
    scipy's Rotation.from_matrix costs ~0.2 ms, a tenth of the real-time world step."""
    d = r1 @ r0.T
    skew = np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]])  # 2 sin(angle) axis
    angle = math.acos(min(1.0, max(-1.0, 0.5 * (d[0, 0] + d[1, 1] + d[2, 2] - 1.0))))
    scale = 0.5 if angle < 1e-6 else 0.5 * angle / math.sin(angle)
    return skew * (scale / dt)


class MeshPocket:
    """Sim's compliant mesh on the emulated head (module docstring): the contact law of
    :mod:`harness.pocket_contact` stepped at the world's rate, with the side latched while in contact."""

    def __init__(self, cfg: NetConfig, geom: PocketGeometry, mass: float, radius: float, dt: float):
        self.cfg, self.geom, self.mass, self.radius, self.dt = cfg, geom, mass, radius, dt
        self.n_sub = contact_substeps(cfg, mass, radius, dt)
        lo, hi = touch_box(geom, radius)
        self.box_lo, self.box_hi = np.asarray(lo), np.asarray(hi)
        self.side = 1
        self.in_contact = False
        self.contact_steps = 0  # steps of this throw in which the mesh pushed
        # compile (or load numba's cache) now, not at the first contact of a real-time throw
        integrate_contact((0.0, geom.depth_m, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                          (0.0, 0.0, 0.0), 1, dt, self.n_sub, geom, cfg, mass, radius)

    def new_throw(self) -> None:
        self.side, self.in_contact, self.contact_steps = 1, False, 0

    def step(self, p: np.ndarray, v: np.ndarray, spin: np.ndarray, aero_n: np.ndarray,
             head_before: tuple[np.ndarray, np.ndarray], head_after: tuple[np.ndarray, np.ndarray], dt: float):
        """The ball's (p, v, spin) (3,) world after ``dt`` against the mesh of the head that moves
        from ``head_before`` to ``head_after`` (position (3,) m, rotation (3, 3)); None when the ball
        stays clear of the mesh over the step (then it flies: the caller's free step).
        ``aero_n``: the aerodynamic force (3,) N at the step's start."""
        (h0, r0), (h1, r1) = head_before, head_after
        rel = p - h0
        local = r0.T @ rel
        omega = rotation_rate(r0, r1, dt)
        v_point = (h1 - h0) / dt + np.array([omega[1] * rel[2] - omega[2] * rel[1], omega[2] * rel[0] - omega[0] * rel[2],
                                             omega[0] * rel[1] - omega[1] * rel[0]])  # the head's point at the ball
        v_rel = v - v_point
        accel = GRAVITY + aero_n / self.mass
        if not self.in_contact:
            self.side = front_side(tuple(local), self.geom)
            travel = float(np.linalg.norm(v_rel)) * dt + float(np.linalg.norm(accel)) * dt * dt
            gap = np.maximum(np.maximum(self.box_lo - local, 0.0), local - self.box_hi)
            if float(np.linalg.norm(gap)) > travel + 1e-9:
                return None
        s = integrate_contact(tuple(local), tuple(r0.T @ v_rel), tuple(r0.T @ spin), tuple(r0.T @ omega),
                              tuple(r0.T @ accel), self.side, dt, self.n_sub, self.geom, self.cfg, self.mass,
                              self.radius)
        self.in_contact = s.touched
        if not s.touched:
            return None
        self.contact_steps += 1
        return (p + v_point * dt + r0 @ (np.asarray(s.position) - local), v_point + r0 @ np.asarray(s.velocity),
                r0 @ np.asarray(s.spin))


class World:
    """Ball state in world coordinates at time ``t`` (pure stepping; times in s on CLOCK_MONOTONIC).

    ``frame_contact``: the head's rigid frame deflects the ball (module docstring) with
    ``frame_restitution`` / ``frame_friction``; off, the frameless pocket of earlier sessions.
    ``pocket_model``: "mesh" (sim's mesh law with the material ``mesh``) | "kinematic"."""

    def __init__(self, ball: BallParams, t: float = 0.0, frame_contact: bool = _DEFAULTS.frame_contact,
                 frame_restitution: float = _DEFAULTS.frame_restitution,
                 frame_friction: float = _DEFAULTS.frame_friction,
                 pocket_model: str = _DEFAULTS.pocket_model, mesh: NetConfig = _DEFAULTS.mesh):
        self.robot = load_robot()
        self.mesh = MeshPocket(mesh, load_pocket_geometry(self.robot.urdf_path, self.robot.yaml_path), ball.mass_kg,
                               ball.radius_m, WORLD_DT_S) if pocket_model == "mesh" else None
        self.frame: tuple[FrameBox, ...] = (load_frame_boxes(self.robot.urdf_path, self.robot.yaml_path)
                                            if frame_contact else ())
        self.frame_restitution, self.frame_friction = float(frame_restitution), float(frame_friction)
        self.frame_hits = 0  # steps of this throw that ended with the ball on the frame
        self._head_before: tuple[np.ndarray, np.ndarray] | None = None  # the head at the last step's end
        self.t = t
        self.nominal_ball = ball
        self.ball = ball  # this throw's ball (see release)
        self.flying = False
        self.p = np.full(3, np.nan)
        self.v = np.zeros(3)
        self.spin = np.zeros(3)
        self.caught_local: np.ndarray | None = None
        self.release_t: float | None = None
        lo, hi = self.robot.pocket_volume
        self.pocket_centre = 0.5 * (np.asarray(lo) + np.asarray(hi))
        # the farthest a ball centre that touches the frame or the mesh can be from the head
        # origin (m): beyond it (plus a step's travel) neither is tested, the ball just flies
        corners = [float(np.linalg.norm(b.centre)) + float(np.linalg.norm(b.half_extents)) for b in self.frame]
        if self.mesh is not None:
            corners.append(float(np.linalg.norm(np.maximum(np.abs(self.mesh.box_lo), np.abs(self.mesh.box_hi)))))
        self._reach_m = max(corners, default=0.0) + ball.radius_m

    def release(self, t: float, p, v, spin, ledger_row: tuple[int, str, int] | None = None) -> None:
        """Release the ball at ``t`` (s) from ``p`` (3,) m with ``v`` (3,) m/s and ``spin`` (3,)
        rad/s; ``ledger_row`` = (seed, thrower, trial) draws the trial's ball (module docstring)."""
        self.ball = self.nominal_ball if ledger_row is None else draw_trial_ball(
            self.nominal_ball, trial_rng(*ledger_row, STREAM_BALL_AERO))
        self.p, self.v, self.spin = np.asarray(p, float), np.asarray(v, float), np.asarray(spin, float)
        self.flying, self.caught_local, self.release_t, self.t = True, None, t, t
        self.frame_hits = 0
        if self.mesh is not None:
            self.mesh.new_throw()

    def clear(self) -> None:
        """No ball (a caught one taken out of the pocket before the next throw)."""
        self.flying, self.caught_local = False, None
        self.p, self.v = np.full(3, np.nan), np.zeros(3)

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The ball's (p, v) (3,) at ``t`` in [self.t, self.t + one step] without stepping: the
        flight's RK4 over the part step, a caught ball along its velocity, a ball at rest where it is."""
        h = max(t - self.t, 0.0)
        if not self.flying or h == 0.0:
            return self.p.copy(), self.v.copy()
        if self.caught_local is not None:
            return self.p + self.v * h, self.v.copy()
        return rk4_step_point(self.p, self.v, self.spin, h, self.ball)

    def step(self, dt: float, head_pos: np.ndarray | None, head_rot: np.ndarray | None) -> None:
        """Advance from ``t`` to ``t + dt``; ``head_pos`` (3,), ``head_rot`` (3, 3): the head at ``t + dt``."""
        self.t += dt
        head_before = self._head_before
        self._head_before = None if head_pos is None else (np.asarray(head_pos, float), np.asarray(head_rot, float))
        if not self.flying:
            return
        if self.caught_local is not None and head_pos is not None:
            # a caught ball settles toward the middle of the pocket (within ~50 ms): the sensor,
            # which computes its own FK, then sees it well inside its volume, not on an edge
            self.caught_local += (self.pocket_centre - self.caught_local) * min(1.0, dt / 0.05)
            new_p = head_pos + head_rot @ self.caught_local
            self.v = (new_p - self.p) / dt
            self.p = new_p
            return
        held = None
        near = head_pos is not None and (head_before is None or self._within_reach(head_pos, head_rot, head_before, dt))
        if self.mesh is not None and near and head_before is not None:
            held = self.mesh.step(self.p, self.v, self.spin, np.asarray(aero_force_point(self.v, self.spin, self.ball)),
                                  head_before, self._head_before, dt)
        if held is None:
            self.p, self.v = rk4_step_point(self.p, self.v, self.spin, dt, self.ball)
        else:
            self.p, self.v, self.spin = held
        if self.p[2] <= self.ball.radius_m:
            self.p[2] = self.ball.radius_m
            self.v = np.zeros(3)
            self.flying = False  # lies on the floor
            return
        if near and self.frame:
            self._strike_frame(head_pos, head_rot, head_before, dt)
        if self.mesh is None and head_pos is not None and self.robot.in_pocket(self.p, head_pos, head_rot):
            self.caught_local = head_rot.T @ (self.p - head_pos)

    def _within_reach(self, head_pos: np.ndarray, head_rot: np.ndarray, head_before: tuple[np.ndarray, np.ndarray],
                      dt: float) -> bool:
        """Whether the ball, over this step, can come within the frame's or the mesh's reach of
        the head: its distance from the head's origin against the reach plus the ball's travel
        (its speed x ``dt`` and an acceleration of up to 100 g) and the head's (its
        origin's travel and its rotation's arc at the reach). False only when neither can touch it."""
        h0, r0 = head_before
        cos_angle = min(1.0, max(-1.0, 0.5 * (float(np.sum(head_rot * r0)) - 1.0)))  # trace(R1 R0^T)
        travel = (float(np.linalg.norm(self.v)) * dt + 500.0 * dt * dt + float(np.linalg.norm(head_pos - h0))
                  + math.acos(cos_angle) * self._reach_m)
        return float(np.linalg.norm(self.p - head_pos)) <= self._reach_m + travel + 0.01

    def _strike_frame(self, head_pos: np.ndarray, head_rot: np.ndarray,
                      head_before: tuple[np.ndarray, np.ndarray] | None, dt: float) -> None:
        """Resolve the ball's overlap with the frame boxes at the end of a step (class docstring):
        the velocity of the frame's point of contact is its motion since the previous step's
        head pose (zero without one)."""
        local = head_rot.T @ (self.p - head_pos)
        hit = False
        for _ in range(FRAME_PASSES):
            contacts = [c for c in (sphere_box_contact(local, self.ball.radius_m, b) for b in self.frame) if c is not None]
            if not contacts:
                break
            hit = True
            for c in contacts:
                if head_before is None:
                    v_point = np.zeros(3)
                else:
                    v_point = (head_pos + head_rot @ c.point - head_before[0] - head_before[1] @ c.point) / dt
                impact = frame_impact(self.v, self.spin, v_point, head_rot @ c.normal, self.ball.radius_m,
                                      self.frame_restitution, self.frame_friction)
                self.v, self.spin = impact.velocity, impact.spin
                local = local + c.penetration_m * c.normal
        if hit:
            self.frame_hits += 1
            self.p = head_pos + head_rot @ local


def ball_from_json(fields: dict) -> BallParams:
    """The :class:`BallParams` that ``dataclasses.asdict`` gave (its variation a nested dict)."""
    fields = dict(fields)
    if isinstance(fields.get("variation"), dict):
        fields["variation"] = AeroVariation(**fields["variation"])
    return BallParams(**fields)


def joints_at(joints: dict | None, now_ns: int) -> np.ndarray | None:
    """The emulated joints (7,) at ``now_ns``: the newest bus sample along its velocity (<= 20 ms)."""
    if joints is None:
        return None
    dt = (now_ns - joints["t_ns"]) * 1e-9
    return np.asarray(joints["q"]) + np.asarray(joints["qd"]) * min(max(dt, 0.0), 0.02)


def head_pose(robot, joints: dict | None, now_ns: int):
    q = joints_at(joints, now_ns)
    return (None, None) if q is None else robot.fk(q)


def camera_frame(world: World, t: float, seq: int, rng, noise: float, dropout: float, rate: float,
                 latency: float, release: bool) -> TrackerDatagram:
    """The tracker datagram of the frame with mid-exposure ``t`` (s), published ``latency`` s
    later: the ball as it is at ``t`` (:meth:`World.state_at`) with the tracker's noise, or no
    ball (a dropout, none in flight); ``release`` flags it as the throw's first detection."""
    stamps = {"seq": seq, "exposure_ns": int(t * 1e9), "publish_ns": int((t + latency) * 1e9)}
    if not (world.flying and rng.random() >= dropout):
        return TrackerDatagram(flags=0, n_views=0, position=np.full(3, np.nan), velocity=np.full(3, np.nan),
                               covariance=np.full((6, 6), np.nan), **stamps)
    p, v = world.state_at(t)
    pos = p + noise * rng.standard_normal(3)
    vel = v + noise * rate * rng.standard_normal(3) * 0.5
    cov = np.diag([noise**2] * 3 + [(0.5 * noise * rate) ** 2] * 3)
    return TrackerDatagram(flags=FLAG_BALL | (FLAG_RELEASE if release else 0), n_views=2, position=pos,
                           velocity=vel, covariance=cov, **stamps)


class StereoTracker:
    """``tracker_model=stereo``: sim's rig (hardware/emulate/stereo.py) on sim's noise stream of
    the throw, frames ``n / rate`` after the release, occlusion by the robot at its emulated joints."""

    def __init__(self, robot, cfg: dict):
        self.rig = StereoRig(StereoRigConfig(**cfg["stereo"]), cfg["dropout"], cfg["latency_s"])
        self.occlusion = RobotOcclusion(robot, self.rig.camera_positions()) if self.rig.cfg.occlusion else None
        self.rng: np.random.Generator | None = None
        self.counts = {"frames": 0, "occluded": 0, "out_of_view": 0, "dropped": 0, "measured": 0}
        self._last: tuple[float, np.ndarray] | None = None  # (exposure, position) of the last detection

    def new_throw(self, ledger_row: tuple[int, str, int] | None, fallback_seed: int) -> None:
        self.rng = perception_stream(*ledger_row) if ledger_row is not None else np.random.default_rng(fallback_seed)
        self._last = None

    def frame(self, world: World, t: float, seq: int, q: np.ndarray | None, release: bool) -> tuple[TrackerDatagram, float]:
        """The datagram of the frame with mid-exposure ``t`` and its publish delay (s)."""
        stamps = {"seq": seq, "exposure_ns": int(t * 1e9)}
        nothing = dict(n_views=0, position=np.full(3, np.nan), velocity=np.full(3, np.nan),
                       covariance=np.full((6, 6), np.nan))
        latency = self.rig.latency_s
        if self.rng is None or not world.flying:  # no throw in flight: no draws
            return TrackerDatagram(flags=0, publish_ns=int((t + latency) * 1e9), **stamps, **nothing), latency
        draws = draw_frame(self.rng)
        p_true, _ = world.state_at(t)
        occluded = self.occlusion is not None and q is not None and self.occlusion.occluded(q, p_true)
        m = self.rig.measure(draws, p_true, occluded)
        self.counts["frames"] += 1
        self.counts[m.status] += 1
        flags = FLAG_RELEASE if release else 0
        if m.status != "measured":
            flags |= FLAG_OCCLUDED if occluded else 0
            return TrackerDatagram(flags=flags, publish_ns=int((t + latency) * 1e9), **stamps, **nothing), latency
        vel, cov = np.full(3, np.nan), np.full((6, 6), np.nan)
        if self._last is not None and t > self._last[0]:  # the tracker's own velocity: a finite difference
            dt = t - self._last[0]
            vel = (m.position - self._last[1]) / dt
            cov[3:, 3:] = 2.0 * m.covariance / dt**2
        self._last = (t, m.position)
        cov[:3, :3] = m.covariance
        return TrackerDatagram(flags=flags | FLAG_BALL, n_views=2, position=m.position, velocity=vel, covariance=cov,
                               publish_ns=int((t + m.delay_s) * 1e9), **stamps), m.delay_s


def main(cfg: dict) -> None:
    life = bus.Lifetime(cfg.get("max_s", 600.0), cfg.get("parent_pid"))
    frame = {k: cfg[k] for k in ("frame_contact", "frame_restitution", "frame_friction", "pocket_model") if k in cfg}
    if "mesh" in cfg:
        frame["mesh"] = EmulatedMeshConfig(**cfg["mesh"])
    world = World(ball_from_json(cfg.get("ball", {})), t=time.monotonic(), **frame)
    rng = np.random.default_rng(cfg.get("seed", 0))
    stereo = StereoTracker(world.robot, cfg) if cfg.get("model", "isotropic") == "stereo" else None
    rate, latency = float(cfg["rate_hz"]), float(cfg["latency_s"])
    noise, dropout = float(cfg["noise_m"]), float(cfg["dropout"])
    tracker_addr = tuple(cfg["tracker_addr"])
    bus_in = bus.udp_socket()
    out = bus.udp_socket()
    sensor_addrs = [tuple(a) for a in cfg.get("bus_addrs", [])]
    bus.announce(bus=bus_in.getsockname()[1])
    joints = None
    seq = 0
    pending: list[tuple[float, int, bytes]] = []  # heap of (publish at, seq, datagram)
    frame_period = 1.0 / rate
    next_frame = time.monotonic() + frame_period
    first_frame_of_throw = False
    while life.alive():
        now = time.monotonic()
        wake = min(world.t + WORLD_DT_S, next_frame, pending[0][0] if pending else next_frame)
        if now < wake:
            bus.wait_readable([bus_in], wake - now)
        for msg, _ in bus.drain_json(bus_in):
            if msg.get("kind") == "joints":
                joints = msg
            elif msg.get("kind") == "clear":
                world.clear()
            elif msg.get("kind") == "release":
                row = (msg["seed"], msg["thrower"], msg["trial"]) if msg.get("seed") is not None else None
                world.release(msg["t_ns"] * 1e-9, msg["p"], msg["v"], msg["spin"], row)
                if stereo is None:
                    next_frame = msg["t_ns"] * 1e-9 + float(cfg.get("phase_s", 0.0)) + 1e-4  # frames from the release on
                else:  # sim's grid: frame n at n / rate after the release (frame 0 the release itself)
                    next_frame = msg["t_ns"] * 1e-9
                    stereo.new_throw(row, cfg.get("seed", 0))
                first_frame_of_throw = True
        now = time.monotonic()
        # events in time order: a frame is taken before the world steps past its exposure
        while True:
            step_end = world.t + WORLD_DT_S
            if next_frame <= now and next_frame <= step_end:
                seq += 1
                if stereo is None:
                    d = camera_frame(world, next_frame, seq, rng, noise, dropout, rate, latency, first_frame_of_throw)
                    first_frame_of_throw = first_frame_of_throw and not d.has_ball
                    delay = latency
                else:  # the release flag on frame 0 whether or not it detects the ball (sim's t = 0)
                    q = joints_at(joints, int(next_frame * 1e9))
                    d, delay = stereo.frame(world, next_frame, seq, q, first_frame_of_throw)
                    first_frame_of_throw = False
                heapq.heappush(pending, (next_frame + delay, seq, pack(d)))
                next_frame += frame_period
            elif step_end <= now:
                hp, hr = head_pose(world.robot, joints, int(step_end * 1e9))
                world.step(WORLD_DT_S, hp, hr)
                truth = {"kind": "ball", "t_ns": int(world.t * 1e9), "p": world.p.tolist(), "flying": world.flying}
                for a in sensor_addrs:
                    bus.send(out, a, truth)
            else:
                break
        while pending and pending[0][0] <= now:
            _, _, data = heapq.heappop(pending)
            try:
                out.sendto(data, tracker_addr)
            except OSError:
                pass
