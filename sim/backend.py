"""PyBullet backend: the robot of ``harness/assets/robot.urdf``, a ball, a floor, stereo perception.

Physics runs at ``physics_rate_hz`` (a whole multiple of the 75 Hz control rate). Joint commands
(q, qd) go through a configurable transport delay to a PD position/velocity motor with the
URDF's effort (torque) limits; between ticks the position target is extrapolated along the
commanded velocity (first-order hold), as a (q, qd) command means. The ball feels gravity
(PyBullet; released with the half-step velocity that makes PyBullet's step a leapfrog, so its
flight converges in the time step), and drag + Magnus from :func:`harness.ball.aero_force` applied every physics step
with ``applyExternalForce`` (PyBullet's own damping is off), for the world's ball of the trial:
C_D and lift scale drawn by :func:`harness.ball.draw_trial_ball` from the ball's ``variation``
with the trial's own random stream (every controller meets the same ball), times
``drag_scale``; perception's filter and the predictor know only the nominal ball. The pocket is ``net.model``
(:mod:`sim.net`): ``rigid``, a rigid bucket whose restitution is sampled per trial from
``[pocket_restitution_min, pocket_restitution_max]`` with the trial's own random stream, so
every controller faces the same world; or ``mesh``, a compliant mesh (forces computed by
:class:`sim.net.PocketPhysics` around each ``stepSimulation``) on the head's rigid frame. Either
way the ground truth says per tick whether the ball touched the frame or the pocket.

PyBullet has no joint armature, so a URDF arm lacks the reflected rotor inertia that makes a
geared robot (gear ratios ~100:1) nearly rigid against an impact: with the URDF's torque limits
alone the 0.8 N s impulse of a caught ball deflects the wrist by ~0.04 rad and its PD
spring-back throws the ball out of a rigid pocket (measured: 0/12 static catches; 12/12 with
the limits x3). ``torque_scale`` (default 3) stands in for that stiffness; sweep it.

Restitution in Bullet multiplies the two bodies' coefficients, so the ball's own coefficient is
1 and the floor / pocket / arm carry the pair's value.

Speed paths (servo actuator, no GUI; ``backend.fast_flight=false backend.reuse_world=false`` is
the full path): ``fast_flight`` computes a control tick without the main world whenever bounds
on the ball's and the arm's motion prove the ball cannot reach the robot or the pocket mesh within
it: a ball clear of the floor too in one compiled call (:func:`sim.compiled.fly_ball`, PyBullet's
update to float round-off), else in a second PyBullet world holding only the floor and the ball
(bit for bit as the main world would); the arm lives in the servo, and the main world is stepped
only at a camera frame whose sight lines may touch the arm. The ball's state therefore differs by
float round-off from the first free tick on (~1e-13 m). ``reuse_world`` resets the loaded world between trials instead of reloading it (bit-
identical). Checks: tests/test_sim_fast_flight.py, benchmarks/sim_equivalence.py.
"""

from __future__ import annotations

import dataclasses
import math
import time
from operator import mul
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from harness.ball import GRAVITY, STREAM_BALL_AERO, BallParams, draw_trial_ball
from harness.clock import SimulatedClock
from harness.protocols import (
    CONTROL_PERIOD_S,
    CONTROL_RATE_HZ,
    BallEstimate,
    NO_CONTACT_EVIDENCE,
    Command,
    ContactEvidence,
    GroundTruth,
    Observation,
    ThrowSpec,
)
from harness.robot import load_robot
from harness.stereo_model import STREAM_PERCEPTION
from harness.throws import trial_rng
from harness.validation import require_range
from sim.compiled import aero_force_kernel, arm_boxes_clear, ball_reach_and_gate, fly_ball, sight_lines_miss_boxes
from sim.stereo import PerceptionConfig, StereoPerception, pocket_blocks_ray
from sim.sensors import JointSensor, JointSensorConfig, ProximityConfig, ProximitySensor
from sim.net import NetConfig, PocketPhysics, load_pocket_geometry
from sim.servo import ActuatorConfig, Servo, ServoLimits

STREAM_WORLD = 101  # trial_rng stream ids of the simulator's own randomness
STREAM_JOINT_SENSOR = 103
STREAM_PROXIMITY = 104
# STREAM_BALL_AERO (the world ball's C_D / lift draw) is harness.ball's: the emulated cell draws the same ball;
# STREAM_PERCEPTION (the stereo frames' variates) is harness.stereo_model's: its tracker draws the same frames
GATE_BOX_MARGIN_M = 1e-3  # m, the free-ball gate box's margin on top of the motion bounds (FK vs PyBullet: 1e-6)
OCCLUSION_GATE_M = 0.5  # m, ball-to-head distance under which the pocket mesh is ray-tested
FREE_MARGIN_M = 0.05  # m, clearance the free-ball gate keeps on top of every motion bound
FLOOR_ENTRY_M = 0.05  # m, a ball enters the ball-only world only this far above touching the floor
SIGHT_PROBE_M = 10.0  # m, length of the thin capsule that tests a camera's sight line for the arm
# with the mesh pocket the head link's bucket is alone in this collision group; every other body's
# mask admits it (no collision pair changes) and the occlusion rays' mask leaves it out
RAY_HIDDEN_GROUP = 0x40
OCCLUSION_RAY_MASK = ~RAY_HIDDEN_GROUP


@dataclass(frozen=True)
class SimConfig:
    """Hydra schema ``backend=sim`` (and ``sim_shifted``): the one source of every default (with
    the nested dataclasses); the source or assumption behind each is in ``conf/backend/sim.yaml``."""

    name: str = "sim"
    physics_rate_hz: float = 600.0  # Hz; must be a whole multiple of 75 Hz
    gui: bool = False  # open the PyBullet window (real-time pacing)
    pd_delay_s: float = 0.0  # s, command transport delay before the PD loop sees a command
    position_gain: float = 0.25  # PyBullet POSITION_CONTROL positionGain (Kp, per step)
    velocity_gain: float = 1.0  # PyBullet POSITION_CONTROL velocityGain (Kd)
    torque_scale: float = 3.0  # multiplies the URDF effort limits (see the module docstring)
    pocket_restitution_min: float = 0.0
    pocket_restitution_max: float = 0.1
    pocket_friction: float = 0.8
    rolling_friction: float = 0.002
    arm_restitution: float = 0.3
    solver_iterations: int = 30  # Bullet's constraint solver iterations per step
    drag_scale: float = 1.0  # multiplies the aerodynamic force (sim_shifted changes it)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    # actuator.model="servo" replaces the PD motors (and with them pd_delay_s, position_gain,
    # velocity_gain, torque_scale, which then have no effect) by sim.servo's model
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    joint_sensor: JointSensorConfig = field(default_factory=JointSensorConfig)  # sim.sensors
    proximity: ProximityConfig = field(default_factory=ProximityConfig)  # sim.sensors
    # net.model="mesh": the compliant pocket on the rigid frame (sim.net), in place of the rigid
    # bucket (and pocket_restitution_min/max, pocket_friction, which then have no effect)
    net: NetConfig = field(default_factory=NetConfig)
    # speed paths, servo actuator only (with actuator.model=pd, or gui=true, they have no effect):
    # fast_flight: while the ball surely cannot reach the robot or the pocket mesh within a control
    # tick, step it without the main world (one compiled call per tick, or a ball + floor PyBullet
    # world near the floor) and pose the arm in the main world only where something reads it
    # (occlusion ray casts at camera frames).
    # reuse_world: reset the loaded world between trials instead of reloading it.
    # fast_flight is on: 1.6-1.9x the full step across runs (sim_speed.json); the ball's state differs
    # from the full path's by float round-off (~1e-13 m), every outcome the same (900 paired study
    # trials, sim and sim_shifted, 0 flips; sim_equivalence.py); the committed study's records were
    # made with fast_flight=false. reuse_world is bit-identical: on.
    fast_flight: bool = True
    reuse_world: bool = True

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        if not math.isfinite(self.physics_rate_hz):
            raise ValueError(f"backend.physics_rate_hz must be a finite whole multiple of 75 Hz, got {self.physics_rate_hz}")
        ratio = self.physics_rate_hz / CONTROL_RATE_HZ
        if self.physics_rate_hz <= 0 or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"backend.physics_rate_hz must be a positive whole multiple of the "
                f"{CONTROL_RATE_HZ:g} Hz control rate (e.g. 600, 900), got {self.physics_rate_hz}"
            )
        require_range("backend.physics_rate_hz", self.physics_rate_hz, hi=10_000)
        require_range("backend.pd_delay_s", self.pd_delay_s, 0.0, 0.2)
        for key in ("position_gain", "velocity_gain", "torque_scale"):
            require_range(f"backend.{key}", getattr(self, key), 0.0, 10.0, lo_open=True)
        require_range("backend.pocket_restitution_min", self.pocket_restitution_min, 0.0, 1.0)
        require_range("backend.pocket_restitution_max", self.pocket_restitution_max, self.pocket_restitution_min, 1.0)
        for key in ("pocket_friction", "rolling_friction", "arm_restitution"):
            require_range(f"backend.{key}", getattr(self, key), 0.0, 2.0)
        require_range("backend.solver_iterations", self.solver_iterations, 1, 500)
        require_range("backend.drag_scale", self.drag_scale, 0.0, 5.0)
        for key in ("gui", "fast_flight", "reuse_world"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"backend.{key} must be true or false, got {getattr(self, key)!r}")


def chain_levers(robot, upto: int | None = None, radius: float = 0.0) -> list[float]:
    """Per movable joint of ``robot.chain``, the coefficient ``c`` with which ``c @ |qd|`` bounds
    the speed (m/s) of a point within ``radius`` (m) of the chain frame after joint ``upto``
    (default: the last, the head): 1 for a prismatic joint, for a revolute one the chain's length
    from it to that frame (the sum of the joint origin offsets: the triangle inequality) +
    ``radius``; 0 for a joint after ``upto``."""
    k = len(robot.chain) - 1 if upto is None else upto
    lengths = [math.sqrt(sum(x * x for x in j.xyz)) for j in robot.chain]
    return [0.0 if m > k else 1.0 if j.kind == "prismatic" else sum(lengths[m + 1:k + 1]) + radius
            for m, j in enumerate(robot.chain) if j.kind != "fixed"]


def head_speed_bound(robot) -> float:
    """Upper bound (m/s) on the head origin's speed within the URDF velocity limits
    (:func:`chain_levers` times the joints' speed limits)."""
    bound = 0.0
    for lever, v in zip(chain_levers(robot), robot.qd_max):
        bound += float(v) * lever
    return bound


def link_levers(robot, client: int, body: int) -> dict[int, np.ndarray]:
    """Per PyBullet link of ``body`` (-1: the fixed base), coefficients ``c`` (7,) with which
    ``c @ |qd|`` bounds the speed (m/s) of any point of the link's collision geometry at joint
    speeds ``qd`` (7,), by :func:`chain_levers` (as the head origin's speed is bounded): per movable joint
    before the link, the chain's length from that joint to the link's chain frame + the
    geometry's radius about that frame (1 for a prismatic joint). The radius is measured from the
    link's AABB at the current pose (its corners bound the geometry at any pose). A link off the
    chain (a fixed child of the head) counts from its nearest chain ancestor."""
    chain_index = {j.child: i for i, j in enumerate(robot.chain)}
    levers = {-1: np.zeros(len(chain_levers(robot)))}
    for link in range(p.getNumJoints(body, physicsClientId=client)):
        anchor = link
        while p.getJointInfo(body, anchor, physicsClientId=client)[12].decode() not in chain_index:
            anchor = p.getJointInfo(body, anchor, physicsClientId=client)[16]  # parent link
        k = chain_index[p.getJointInfo(body, anchor, physicsClientId=client)[12].decode()]
        origin = np.asarray(p.getLinkState(body, anchor, computeForwardKinematics=1, physicsClientId=client)[4])
        lo, hi = (np.asarray(x) for x in p.getAABB(body, link, physicsClientId=client))
        radius = float(np.linalg.norm(np.maximum(np.abs(lo - origin), np.abs(hi - origin))))
        levers[link] = np.array(chain_levers(robot, k, radius))
    return levers


def _configure_engine(client: int, dt: float, solver_iterations: int) -> None:
    """Gravity and the engine parameters of every world of the backend (main and ball-only)."""
    p.setGravity(*GRAVITY, physicsClientId=client)
    p.setPhysicsEngineParameter(
        fixedTimeStep=dt,
        numSubSteps=0,
        numSolverIterations=solver_iterations,
        restitutionVelocityThreshold=0.05,
        # Baumgarte penetration correction adds velocity on impact (a 1 m floor drop
        # rebounded with e = 0.85 instead of 0.80 at 600 Hz); restitution alone is exact.
        contactERP=0.0,
        deterministicOverlappingPairs=1,
        physicsClientId=client,
    )


def _add_floor(client: int, ball: BallParams) -> int:
    shape = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    floor = p.createMultiBody(0, shape, physicsClientId=client)
    p.changeDynamics(floor, -1, restitution=ball.restitution, lateralFriction=0.6, physicsClientId=client)
    return floor


def _add_ball(client: int, ball: BallParams, rolling_friction: float) -> int:
    """The ball body (restitution 1: Bullet multiplies the pair's coefficients), parked below the floor."""
    shape = p.createCollisionShape(p.GEOM_SPHERE, radius=ball.radius_m, physicsClientId=client)
    visual = p.createVisualShape(p.GEOM_SPHERE, radius=ball.radius_m, rgbaColor=[1, 0.5, 0, 1],
                                 physicsClientId=client)
    body = p.createMultiBody(ball.mass_kg, shape, visual, basePosition=[0, 0, -10], physicsClientId=client)
    p.changeDynamics(
        body, -1, restitution=1.0, linearDamping=0.0, angularDamping=0.0,
        lateralFriction=0.8, rollingFriction=rolling_friction,
        spinningFriction=rolling_friction, physicsClientId=client,
    )
    return body


def _free_gate_box(touch: tuple, frame_in_head: tuple, *volumes) -> tuple[np.ndarray, np.ndarray]:
    """Head-frame box (lo (3,), hi (3,)) that a ball centre must stay out of while it flies
    alone (``fast_flight``): the mesh's touch box (:func:`sim.net.touch_box`, in the frame
    link's frame, placed by ``frame_in_head``: (position (3,), rotation (3, 3)) of that frame in
    the head's; the box of its corners), joined with ``volumes`` (head-frame boxes: the
    proximity sensor's, the pocket's)."""
    (t_lo, t_hi), (offset, rot) = touch, frame_in_head
    corners = np.array([[a, b, c] for a in (t_lo[0], t_hi[0]) for b in (t_lo[1], t_hi[1]) for c in (t_lo[2], t_hi[2])])
    placed = corners @ np.asarray(rot).T + np.asarray(offset)
    lo, hi = placed.min(axis=0), placed.max(axis=0)
    for v_lo, v_hi in volumes:
        lo, hi = np.minimum(lo, v_lo), np.maximum(hi, v_hi)
    return lo, hi


def _corner_radius(box: tuple[np.ndarray, np.ndarray]) -> float:
    """Largest distance (m) of a head-frame box (min (3,), max (3,)) from the head origin."""
    lo, hi = box
    return float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi))))


class PyBulletBackend:
    """One PyBullet client (DIRECT by default). Implements ``harness.protocols.Backend``."""

    def __init__(self, cfg: SimConfig | None = None, ball: BallParams | None = None, robot=None):
        cfg = cfg or SimConfig()
        self.cfg = cfg
        self.name = cfg.name
        self.ball_params = ball or BallParams()  # nominal: what perception and the predictor know
        self.world_ball = self.ball_params  # this trial's drawn aerodynamics (reset draws it)
        self._aero_args = self._aero_constants(self.world_ball)
        self.robot = robot or load_robot()
        self.physics_rate_hz = cfg.physics_rate_hz
        self.dt = 1.0 / cfg.physics_rate_hz
        self.substeps = int(round(cfg.physics_rate_hz / CONTROL_RATE_HZ))
        self.client = p.connect(p.GUI if cfg.gui else p.DIRECT)
        self.perception = StereoPerception(cfg.perception, self.ball_params)
        self.clock = SimulatedClock()  # advanced by every physics step
        self._force_list = [float(f) for f in self.robot.effort_max * cfg.torque_scale]
        self._q_lo = [float(x) for x in self.robot.q_min]
        self._q_hi = [float(x) for x in self.robot.q_max]
        self._kp = [cfg.position_gain] * 7
        self._kd = [cfg.velocity_gain] * 7
        act = cfg.actuator
        self.servo: Servo | None = None
        if act.model == "servo":
            self.servo = Servo(act, ServoLimits.from_robot(self.robot, act.acceleration_limit_scale, act.jerk_limit_scale))
        self.joint_sensor = JointSensor(cfg.joint_sensor) if cfg.joint_sensor.model == "encoder" else None
        self.proximity_sensor = ProximitySensor(cfg.proximity) if cfg.proximity.model == "sensor" else None
        self.pocket = PocketPhysics(
            cfg.net, load_pocket_geometry(self.robot.urdf_path, self.robot.yaml_path),
            self.ball_params.mass_kg, self.ball_params.radius_m, self.dt, self.substeps,
        )
        self._head_speed_bound = head_speed_bound(self.robot)
        self._proximity_radius = _corner_radius(self.robot.proximity_volume)
        self._pocket_radius_sq = (_corner_radius(self.robot.pocket_volume) + 1e-6) ** 2
        self._head_seen: tuple[float, float, float, float] | None = None  # (t, head position)
        self._head_rot_seen: np.ndarray | None = None  # the head's rotation (3, 3) then
        self._throw: ThrowSpec | None = None
        self._ball_id = -1
        self._robot_id = -1
        kinematic = self.servo is not None and not cfg.gui
        self._fast = cfg.fast_flight and kinematic  # see SimConfig
        self._reuse = cfg.reuse_world and kinematic
        self._free_client: int | None = None
        self._free_tick = False  # this tick steps the ball in the ball-only world
        self._ball_ref = (self.client, -1)  # (client, body) holding the ball's current state
        self._arm_posed_t = 0.0  # servo time of the arm pose last written into the main world
        self._arm_boxes: tuple | None = None  # world AABBs of the posed arm and of the base (see _boxes)
        self.free_ticks = 0  # ticks of this trial stepped in the ball-only world (diagnostics)
        self._sensors_due = 0.0  # s, the earliest next sample of the modelled sensors
        self._joint_due = math.inf  # s, the next joint feedback sample
        self._proximity_due = math.inf  # s, the next proximity sample
        if self._fast:
            self._build_ball_world()
            self._flight_state = np.zeros(13)  # the compiled free flight's ball (see _compiled_flight)
            self._flight_out = np.zeros((self.substeps, 13))
            self._aero_q = 0.5 * self.ball_params.air_density * self.ball_params.area_m2  # as aero_force_point

    # -- world construction ------------------------------------------------------------------
    def _build_world(self, pocket_restitution: float) -> None:
        c = self.client
        p.resetSimulation(physicsClientId=c)
        _configure_engine(c, self.dt, self.cfg.solver_iterations)
        self._floor_id = _add_floor(c, self.ball_params)
        self._robot_id = p.loadURDF(
            str(self.robot.urdf_path), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=c,
        )
        names = {p.getJointInfo(self._robot_id, j, physicsClientId=c)[1].decode(): j
                 for j in range(p.getNumJoints(self._robot_id, physicsClientId=c))}
        link_names = {p.getJointInfo(self._robot_id, j, physicsClientId=c)[12].decode(): j
                      for j in range(p.getNumJoints(self._robot_id, physicsClientId=c))}
        self._joints = [names[n] for n in self.robot.joint_names]
        self._head = link_names[self.robot.head_link]
        for j in range(-1, p.getNumJoints(self._robot_id, physicsClientId=c)):
            p.changeDynamics(
                self._robot_id, j, linearDamping=0.0, angularDamping=0.0,
                restitution=self.cfg.arm_restitution, physicsClientId=c,
            )
            p.setCollisionFilterPair(self._robot_id, self._floor_id, j, -1, 0, physicsClientId=c)
        self._ball_id = _add_ball(c, self.ball_params, self.cfg.rolling_friction)
        self._frame_link = link_names[self.pocket.geom.frame_link]
        if self.pocket.mesh:
            p.setCollisionFilterGroupMask(self._robot_id, self._head, RAY_HIDDEN_GROUP, -1, physicsClientId=c)
        if self.servo is not None:
            self._prepare_kinematic_arm()
        if self._fast:
            levers = link_levers(self.robot, c, self._robot_id)
            self._levers = {link: lever.tolist() for link, lever in levers.items()}
            self._lever_max = np.max(list(levers.values()), axis=0)  # per joint, over the links
            # the links the ball can touch: with the mesh pocket the head link's bucket is no
            # surface for the ball (and no occluder for the rays), the gate box stands for the mesh
            self._skip_link = self._head if self.pocket.mesh else None
            self._moving_links = [link for link in self._levers if link >= 0 and link != self._skip_link]
            self._base_box = tuple(np.array(x) for x in p.getAABB(self._robot_id, -1, physicsClientId=c))  # fixed
            limits = self.servo.limits
            self._qdd_max = np.array(limits.qdd_max, dtype=float)
            self._qd_max = np.array(limits.qd_max, dtype=float)
            self._tick_speeds = np.zeros(len(self._qd_max))  # joint speed bounds of this tick (gate, sight lines)
            self._ball_probe = p.createCollisionShape(p.GEOM_SPHERE, radius=self.ball_params.radius_m,
                                                      physicsClientId=c)
            self._sight_probe = p.createCollisionShape(p.GEOM_CAPSULE, radius=1e-4, height=SIGHT_PROBE_M,
                                                       physicsClientId=c)
            head = p.getLinkState(self._robot_id, self._head, computeForwardKinematics=1, physicsClientId=c)
            frame = p.getLinkState(self._robot_id, self._frame_link, computeForwardKinematics=1, physicsClientId=c)
            head_rot = np.reshape(p.getMatrixFromQuaternion(head[5]), (3, 3))
            frame_rot = np.reshape(p.getMatrixFromQuaternion(frame[5]), (3, 3))
            frame_in_head = (head_rot.T @ np.subtract(frame[4], head[4]), head_rot.T @ frame_rot)
            self._gate_box = _free_gate_box(self.pocket.touch_box, frame_in_head,
                                            self.robot.proximity_volume, self.robot.pocket_volume)
            # a point of the box moves no faster than the head's lever + its distance from the head origin
            self._gate_box_lever = np.array(chain_levers(self.robot, radius=_corner_radius(self._gate_box)))
        self._set_trial_materials(pocket_restitution)

    def _set_trial_materials(self, pocket_restitution: float) -> None:
        """The trial's pocket restitution on the head, and the pocket wired to the world (its
        per-trial state cleared): all a trial changes in a loaded world."""
        c = self.client
        p.changeDynamics(
            self._robot_id, self._head, restitution=pocket_restitution,
            lateralFriction=self.cfg.pocket_friction, rollingFriction=self.cfg.rolling_friction,
            spinningFriction=self.cfg.rolling_friction, physicsClientId=c,
        )
        self.pocket.attach(c, self._robot_id, self._ball_id, self._head, self._frame_link)

    def _build_ball_world(self) -> None:
        """The ball-only world of ``fast_flight``: the same engine settings, floor and ball."""
        self._free_client = p.connect(p.DIRECT)
        _configure_engine(self._free_client, self.dt, self.cfg.solver_iterations)
        _add_floor(self._free_client, self.ball_params)
        self._free_ball = _add_ball(self._free_client, self.ball_params, self.cfg.rolling_friction)

    # -- Backend protocol ----------------------------------------------------------------------
    def home(self) -> np.ndarray:
        return self.robot.home.copy()

    def contact_evidence(self) -> ContactEvidence:
        return NO_CONTACT_EVIDENCE  # the contact truth is in every tick's GroundTruth

    def reset(self, throw: ThrowSpec, q0: np.ndarray | None = None) -> Observation:
        """Start a trial from ``q0`` (default: the robot's home pose), robot at rest: the
        lifecycle's home -> arm -> release is instant here (the ball is released at t = 0)."""
        world_rng = trial_rng(throw.seed, throw.thrower, throw.trial, STREAM_WORLD)
        lo, hi = self.cfg.pocket_restitution_min, self.cfg.pocket_restitution_max
        self.pocket_restitution = float(world_rng.uniform(lo, hi))
        if self._reuse and self._robot_id >= 0:
            self._set_trial_materials(self.pocket_restitution)
        else:
            self._build_world(self.pocket_restitution)
        self._ball_ref = (self.client, self._ball_id)
        self._free_tick = False
        self.free_ticks = 0
        self.world_ball = draw_trial_ball(
            self.ball_params, trial_rng(throw.seed, throw.thrower, throw.trial, STREAM_BALL_AERO))
        self._aero_args = self._aero_constants(self.world_ball)
        if self._fast:  # the free-ball gate's constants (see sim.compiled.ball_reach_and_gate)
            wb = self.world_ball
            # fly_ball's constants (Python floats: numba types them fastest)
            self._fly_args = (float(GRAVITY[2]), wb.mass_kg, self._aero_q, wb.drag_coefficient, wb.lift_scale,
                              wb.radius_m, self.cfg.drag_scale)
            self._gate_consts = np.array([
                CONTROL_PERIOD_S, CONTROL_PERIOD_S + self.pocket.refresh_steps * self.dt, wb.mass_kg,
                0.5 * wb.air_density * wb.area_m2, wb.drag_coefficient, wb.lift_scale, wb.radius_m,
                self.cfg.drag_scale, GATE_BOX_MARGIN_M, FREE_MARGIN_M, abs(float(GRAVITY[2]))])
        c = self.client
        q0 = self.robot.home if q0 is None else np.asarray(q0, dtype=float)
        for j, qj in zip(self._joints, q0):
            p.resetJointState(self._robot_id, j, float(qj), 0.0, physicsClientId=c)
        self._arm_boxes = None  # the previous trial's last pose is no bound on this one's
        p.resetBasePositionAndOrientation(self._ball_id, throw.release_pos, [0, 0, 0, 1], physicsClientId=c)
        p.resetBaseVelocity(self._ball_id, self._staggered_release_velocity(throw), throw.spin, physicsClientId=c)
        if self._fast:  # the same calls, so the same internal state (a copy would round the orientation)
            fc, fb = self._free_client, self._free_ball
            p.resetBasePositionAndOrientation(fb, throw.release_pos, [0, 0, 0, 1], physicsClientId=fc)
            p.resetBaseVelocity(fb, self._staggered_release_velocity(throw), throw.spin, physicsClientId=fc)
        self._throw = throw
        self._placed: np.ndarray | None = None  # the ball's state (13,) the compiled flight last wrote
        self._head_seen = None
        self._step_index = 0
        self.t = 0.0
        self.clock.start()
        self._set_command(q0, np.zeros(7), 0.0)
        self._pending: list[tuple[float, Command]] = []
        self._active_command: Command | None = None
        self.perception.reset(trial_rng(throw.seed, throw.thrower, throw.trial, STREAM_PERCEPTION))
        self._cams = self.perception.camera_positions()
        self._cam_list = self._cams.tolist()
        if self.servo is None:
            self._apply_motor_targets()
        else:
            self.servo.reset(q0, 0.0)
            self._arm_posed_t = 0.0
        if self.joint_sensor is not None:
            self.joint_sensor.reset(trial_rng(throw.seed, throw.thrower, throw.trial, STREAM_JOINT_SENSOR), q0, 0.0)
            self._joint_due = self.joint_sensor.next_due
        if self.proximity_sensor is not None:
            self.proximity_sensor.reset(trial_rng(throw.seed, throw.thrower, throw.trial, STREAM_PROXIMITY))
            self._proximity_due = self.proximity_sensor.next_due
        self._frames = [0.0] if self.perception.frame_list(-1e-9, 0.0) else []
        self._capture_due()
        self._sample_sensors()
        self._truth = None
        return self._observe()

    def step(self, command: Command, compute_time_s: float = 0.0) -> Observation:
        """One control period. ``command`` takes effect ``compute_time_s`` (rounded *up* to the
        physics step) after the period starts, plus ``pd_delay_s``; passing the command that is
        already active (the same object) keeps it running unchanged. With the servo actuator the
        command is issued at exactly ``compute_time_s`` into the period (not rounded to the
        physics step) and takes effect after the servo's dead time, on the servo's own tick."""
        compute = min(max(compute_time_s, 0.0), CONTROL_PERIOD_S)
        switch = int(math.ceil(compute / self.dt - 1e-9))
        if command is self._active_command:
            switch = self.substeps + 1  # nothing new to queue
        elif self.servo is not None:
            self.servo.issue(self.t + compute, command.q, command.qd)
            switch = self.substeps + 1  # the servo has it: nothing for the PD queue
        self._frames = self.perception.frame_list(self.t, self.t + CONTROL_PERIOD_S + 1e-12)
        free = self._fast and self._ball_surely_free()
        self._placed = None  # (read by the gate; the compiled flight sets it again)
        if free:
            self._free_period()
        else:
            self._free_tick = False
            for i in range(self.substeps):
                if i == switch:
                    self._pending.append((self.t + self.cfg.pd_delay_s, command))
                self._physics_step()
        if switch == self.substeps:
            self._pending.append((self.t + self.cfg.pd_delay_s, command))
        self.clock.advance_to(self.t)  # nothing reads it within a tick
        self._active_command = command
        self._truth = None
        if self.cfg.gui:
            time.sleep(CONTROL_PERIOD_S)
        return self._observe()

    def ground_truth(self) -> GroundTruth:
        if self._truth is None:
            self._truth = self._compute_truth()
        return self._truth

    def diagnostics(self) -> dict:
        """Per-trial facts for the record's ``extra`` column: perception counters, pocket
        restitution and the ball's aerodynamics (``ball_aero``: C_D and lift scale drawn for
        this trial, the backend's drag_scale on top) drawn for this trial, and the timing applied (``timing``: actuator, joint
        feedback, proximity sensor, perception latency)."""
        rigid = not self.pocket.mesh  # the drawn bucket restitution means nothing to the mesh
        aero = {"drag_coefficient": self.world_ball.drag_coefficient, "lift_scale": self.world_ball.lift_scale,
                "drag_scale": self.cfg.drag_scale}
        return {"pocket_restitution": self.pocket_restitution if rigid else None, "ball_aero": aero,
                "perception": dataclasses.asdict(self.perception.stats()),
                "timing": self._timing_facts(), "net": self.pocket.diagnostics()}

    def _timing_facts(self) -> dict:
        cfg = self.cfg
        act = cfg.actuator
        if self.servo is not None:
            actuator = {"model": "servo", "dead_time_s": act.dead_time_s, "bandwidth_hz": act.bandwidth_hz,
                        "tick_hz": act.tick_hz, **dataclasses.asdict(self.servo.counts())}
        else:
            actuator = {"model": "pd", "dead_time_s": cfg.pd_delay_s}
        joints = {"model": cfg.joint_sensor.model}
        if self.joint_sensor is not None:
            joints.update(latency_s=cfg.joint_sensor.latency_s, period_s=cfg.joint_sensor.period_s,
                          phase_s=self.joint_sensor.phase_s, samples=self.joint_sensor.counts().samples)
        proximity = {"model": cfg.proximity.model}
        if self.proximity_sensor is not None:
            proximity.update(latency_s=cfg.proximity.latency_s, rate_hz=cfg.proximity.rate_hz,
                             **dataclasses.asdict(self.proximity_sensor.counts()))
        perception_latency = 0.0 if cfg.perception.perfect else cfg.perception.latency_s
        return {"actuator": actuator, "joint_sensor": joints, "proximity": proximity,
                "perception_latency_s": perception_latency, "physics_rate_hz": self.physics_rate_hz}

    def abort(self, reason: str) -> None:
        """Safe stop after a failure (the loop calls it): nothing to stop in a simulation; the
        next ``reset`` rebuilds the world."""

    def close(self) -> None:
        for client in (self.client, self._free_client):
            if client is not None and p.isConnected(client):
                p.disconnect(client)
        self.client = self._free_client = None

    # -- internals ---------------------------------------------------------------------------------
    def _apply_motor_targets(self) -> None:
        """PD targets for this physics step: q_cmd + qd_cmd (t - t_cmd), within the limits.

        Plain-float arithmetic: this runs every physics step, where numpy's per-call overhead
        on 7-vectors would dominate."""
        dt_cmd = self.t - self._cmd_t
        target = [
            min(max(q + qd * dt_cmd, lo), hi)
            for q, qd, lo, hi in zip(self._cmd_q_list, self._cmd_qd_list, self._q_lo, self._q_hi)
        ]
        p.setJointMotorControlArray(
            self._robot_id, self._joints, p.POSITION_CONTROL,
            targetPositions=target, targetVelocities=self._cmd_qd_list,
            forces=self._force_list, positionGains=self._kp, velocityGains=self._kd,
            physicsClientId=self.client,
        )

    def _set_command(self, q, qd, t_effective: float) -> None:
        self._cmd_q_list = [float(x) for x in q]
        self._cmd_qd_list = [float(x) for x in qd]
        self._cmd_t = t_effective

    def _aero_constants(self, ball: BallParams) -> tuple[float, float, float, float, float]:
        """:func:`sim.compiled.aero_force_kernel`'s constants for ``ball``: 1/2 rho A (computed as
        :func:`harness.ball.aero_force_point` does), C_D, lift scale, radius, ``drag_scale``."""
        q = 0.5 * ball.air_density * ball.area_m2
        return q, ball.drag_coefficient, ball.lift_scale, ball.radius_m, self.cfg.drag_scale

    def _aero_force(self, v, w) -> tuple[float, float, float]:
        """Drag + Magnus on the trial's world ball at velocity ``v`` and spin ``w``, times
        ``drag_scale`` (N, world)."""
        q, drag, lift, radius, scale = self._aero_args  # (aero_force_point's bits, compiled)
        return aero_force_kernel(v[0], v[1], v[2], w[0], w[1], w[2], q, drag, lift, radius, scale)

    def _staggered_release_velocity(self, throw: ThrowSpec) -> tuple[float, float, float]:
        """The ball's velocity half a step before release, v0 - a(v0) dt / 2 (m/s, world).

        PyBullet's semi-implicit Euler step (v += a dt; x += v dt) started from v0 leaves a
        flying ball g t dt / 2 low (6.5 mm at 0.8 s at 600 Hz), so the flight, and every outcome
        after it, changed with physics_rate_hz. Started from the half-step velocity the same
        step is the leapfrog scheme: exact under gravity alone, second order with drag, so
        the flight converges in the time step (its velocity reads are then the mid-step ones)."""
        v0 = np.asarray(throw.release_vel, dtype=float)
        a0 = GRAVITY + np.asarray(self._aero_force(v0, throw.spin)) / self.world_ball.mass_kg
        return tuple(float(x) for x in v0 - 0.5 * self.dt * a0)

    def _physics_step(self) -> None:
        c = self.client
        if self.servo is None:
            while self._pending and self._pending[0][0] <= self.t + 1e-12:
                eff, cmd = self._pending.pop(0)
                self._set_command(cmd.q, cmd.qd, eff)
            self._apply_motor_targets()
        else:
            self._drive_joints()
        ball = self._ball_id
        v, w = p.getBaseVelocity(ball, c)
        force = self._aero_force(v, w)
        pos, _ = p.getBasePositionAndOrientation(ball, c)
        p.applyExternalForce(ball, -1, force, pos, p.WORLD_FRAME, physicsClientId=c)
        self.pocket.before_step(pos, v, w, force)
        p.stepSimulation(c)
        self.pocket.after_step()
        self._step_index += 1
        t = self.t = self._step_index * self.dt  # (the clock is advanced once per tick, in step)
        if self._frames and self._frames[0] <= t + 1e-12:
            self._capture_due()
        if self._sensors_due <= t + 1e-12:  # what _sample_sensors would test, without the call
            self._sample_sensors()

    # -- servo actuator and modelled sensors (sim.servo, sim.sensors) -----------------------------
    def _prepare_kinematic_arm(self) -> None:
        """Servo mode: the joints are written each physics step (:meth:`_drive_joints`), so the
        default velocity motors are switched off (VELOCITY_CONTROL, force 0; left on, they would
        brake the written velocity within each step). The link masses are scaled by
        ``actuator.contact_mass_scale`` so that an impact meets the near-rigid arm a geared
        robot is (reflected rotor inertia), not the bare URDF links: the scale only changes how
        contacts share an impulse, since the joint state is overwritten every step."""
        c, body = self.client, self._robot_id
        p.setJointMotorControlArray(body, self._joints, p.VELOCITY_CONTROL, forces=[0.0] * len(self._joints),
                                    physicsClientId=c)
        scale = self.cfg.actuator.contact_mass_scale
        if scale != 1.0:
            for j in range(-1, p.getNumJoints(body, physicsClientId=c)):
                info = p.getDynamicsInfo(body, j, physicsClientId=c)
                mass, inertia = info[0], info[2]
                if mass > 0.0:
                    p.changeDynamics(body, j, mass=mass * scale, localInertiaDiagonal=[x * scale for x in inertia],
                                     physicsClientId=c)

    def _drive_joints(self, t: float | None = None) -> None:
        """Servo mode: the servo's joint state at this physics step (or at ``t``), written into PyBullet."""
        t = self.t if t is None else t
        q, qd = self.servo.sample_columns(t)
        p.resetJointStatesMultiDof(self._robot_id, self._joints, q, qd, physicsClientId=self.client)
        self._arm_posed_t = t
        self._arm_boxes = None

    def _boxes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World AABBs of the main world's robot as posed now, as arrays (3,): the union over
        the moving links (lo, hi), then the fixed base's (lo, hi) (cached until the arm is posed
        again)."""
        if self._arm_boxes is None:
            body, c = self._robot_id, self.client
            lows, highs = zip(*[p.getAABB(body, link, c) for link in self._moving_links])
            # per axis the first smallest / largest over the links, as a running min / max gives
            self._arm_boxes = (np.array(list(map(min, zip(*lows)))), np.array(list(map(max, zip(*highs)))),
                               *self._base_box)
        return self._arm_boxes

    def _sight_surely_clear(self, ball_pos) -> bool:
        """True only when no camera's sight line to ``ball_pos`` can touch the robot, wherever the
        arm is now within the tick's joint speed bounds: a thin capsule from each camera along
        the line (``SIGHT_PROBE_M`` long, past the ball) keeps every link farther than its motion
        since the main world's pose (``getClosestPoints``). Then no ray cast can hit the robot."""
        span = self.t - self._arm_posed_t + self.dt
        speeds = self._tick_speeds
        margin = 1e-3 + 1e-4  # the integrated pose's offset, the capsule's radius
        clear, widest = sight_lines_miss_boxes(self._cams, ball_pos, self._lever_max, speeds, span, margin,
                                               *self._boxes())
        if clear:
            return True  # clear of the robot's bounding boxes: no finer test needed
        speeds = speeds.tolist()
        bx, by, bz = ball_pos.tolist()
        for cx, cy, cz in self._cam_list:
            dx, dy, dz = bx - cx, by - cy, bz - cz
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            if not 0.0 < length < SIGHT_PROBE_M:
                return False
            ux, uy, uz = dx / length, dy / length, dz / length
            h = 0.5 * SIGHT_PROBE_M
            if uz < -1.0 + 1e-9:
                orn = (1.0, 0.0, 0.0, 0.0)
            else:  # the rotation of the capsule's z axis onto u
                n = math.sqrt(uy * uy + ux * ux + (1.0 + uz) ** 2)
                orn = (-uy / n, ux / n, 0.0, (1.0 + uz) / n)
            for cp in p.getClosestPoints(-1, self._robot_id, widest, collisionShapeA=self._sight_probe,
                                         collisionShapePositionA=(cx + h * ux, cy + h * uy, cz + h * uz),
                                         collisionShapeOrientationA=orn, physicsClientId=self.client):
                if cp[4] != self._skip_link and cp[8] <= margin + sum(map(mul, self._levers[cp[4]], speeds)) * span:
                    return False
        return True

    # -- fast_flight: the ball alone while it surely cannot reach the robot -------------------------
    def _ball_surely_free(self) -> bool:
        """True only when nothing but gravity, the air and the floor can act on the ball during
        the coming control tick. Bounds: the ball moves at most ``reach`` (its speed and a
        generous acceleration bound over the tick, + ``FREE_MARGIN_M``); a joint's speed stays
        within ``|qd(t)| + qdd_max |s|`` of the servo's state now (the servo's acceleration
        limit, both ways in time) and within ``qd_max``; a robot point then moves no faster than
        :func:`link_levers` times those speeds. The ball (the main world holds its state
        between ticks) must be farther than that from every collision shape of the robot it can
        touch as posed in the main world (``getClosestPoints``, the pose ``_arm_posed_t`` old plus
        the step PyBullet integrated it; with the mesh pocket not the head link's bucket, which
        the ball passes through), and its centre outside the gate box (:func:`_free_gate_box`:
        where the mesh can push it, and the sensor volumes) over the tick and the pocket's
        refresh interval. Within :data:`sim.net.GATE_M` of the head but outside that box the
        pocket evaluates a mesh that cannot touch the ball: no force, no contact, the same
        outcome (until session 6 the gate was that sphere). A ball enters from the main world
        only clear of the floor (``FLOOR_ENTRY_M``): a floor contact in progress stays where it
        started."""
        c, placed = self.client, self._placed
        pos, orn = p.getBasePositionAndOrientation(self._ball_id, physicsClientId=c)
        if placed is None:
            vel, spin = p.getBaseVelocity(self._ball_id, physicsClientId=c)
        else:  # the compiled flight's last tick wrote them (PyBullet reports these bits); arrays, not
            vel, spin = placed[7:10], placed[10:13]  # lists: numba types a list argument slowly (reflected)
        if not self._free_tick and pos[2] - self.ball_params.radius_m <= FLOOR_ENTRY_M:
            return False
        period, dt = CONTROL_PERIOD_S, self.dt
        q, qd = self.servo.sample_arrays(self.t)
        seen = self._head_seen
        if seen is not None and seen[0] == self.t:
            head, head_rot = seen[1:], self._head_rot_seen
        else:
            head, head_rot = self.robot.fk(q)
        speeds = self._tick_speeds
        # reach, and the gate box: the head's within [t - refresh, t + period] (compiled)
        reach, outside_gate = ball_reach_and_gate(pos, vel, spin, head, head_rot, qd, self._qdd_max, self._qd_max,
                                                  self._gate_box_lever, *self._gate_box, self._gate_consts, speeds)
        self._flight_entry = (pos, orn, vel, spin, reach)  # for _free_period
        if not outside_gate:
            return False
        # the collision shapes: posed at _arm_posed_t, integrated one step, moving until t + period
        if self.t - self._arm_posed_t > period:  # a stale pose widens every bound: pose the arm now
            qd = qd.copy()  # (sample_arrays' view is rewritten by the next sample)
            self._drive_joints()  # (a full tick's first step writes the same state again)
        horizon = max(self.t - self._arm_posed_t + dt, period)
        span = self.t + period - self._arm_posed_t + dt
        reach += 1e-3  # PyBullet's integrated pose vs the servo's over one step
        # (speeds: the joint speed bounds over the horizon, also for this tick's sight lines)
        clear, widest = arm_boxes_clear(pos, qd, self._qdd_max, self._qd_max, horizon, span, reach, self._lever_max,
                                        *self._boxes(), speeds)
        if clear:
            return True  # clear of the robot's bounding boxes: no finer test needed
        speeds = speeds.tolist()
        for cp in p.getClosestPoints(-1, self._robot_id, widest, collisionShapeA=self._ball_probe,
                                     collisionShapePositionA=pos, physicsClientId=c):
            if cp[4] != self._skip_link and cp[8] <= reach + sum(map(mul, self._levers[cp[4]], speeds)) * span:
                return False
        return True

    def _free_period(self) -> None:
        """One control tick in the ball-only world (:meth:`_ball_surely_free` said so): the
        ball's state handed over (unless that world holds it already) and back at the end; per
        physics step the same aerodynamic force and ``stepSimulation`` as the main
        world (bit-identical flight: tests/test_sim_fast_flight.py). The arm lives in the servo
        meanwhile. At a camera frame whose sight lines surely miss the arm
        (:meth:`_sight_surely_clear`) no ray is cast (only the mesh could occlude); otherwise the main world is stepped
        once from the servo's state, as every step of the full path does, so that the occlusion
        rays meet the arm where they would have, and the ball is placed there for them. The
        proximity sensor's volume lies inside the gate box, so the ball is outside it.

        Where the floor is out of the ball's reach too the ball-only world is not stepped:
        :meth:`_compiled_flight` computes the tick."""
        pos, orn, vel, spin, reach = self._flight_entry
        if pos[2] - self.ball_params.radius_m - reach > FLOOR_ENTRY_M:
            self._compiled_flight(pos, orn, vel, spin)
            return
        c, ball = self.client, self._ball_id
        fc, fb = self._free_client, self._free_ball
        here = p.getBasePositionAndOrientation(ball, physicsClientId=c)[0], p.getBaseVelocity(ball, physicsClientId=c)
        there = p.getBasePositionAndOrientation(fb, physicsClientId=fc)[0], p.getBaseVelocity(fb, physicsClientId=fc)
        if here != there:  # the ball-only world does not hold this state already (as it does after
            self._hand_ball(c, ball, fc, fb)  # its own last tick or the trial's reset): hand it over
        self._ball_ref = (fc, fb)
        self._free_tick = True
        self.free_ticks += 1
        dt, frames = self.dt, self._frames
        get_velocity, get_pose, push, step = (p.getBaseVelocity, p.getBasePositionAndOrientation,
                                              p.applyExternalForce, p.stepSimulation)
        aero, world_frame = self._aero_force, p.WORLD_FRAME
        for _ in range(self.substeps):
            v, w = get_velocity(fb, fc)
            force = aero(v, w)
            push(fb, -1, force, get_pose(fb, fc)[0], world_frame, physicsClientId=fc)
            step(fc)
            t_step = self.t
            self._step_index += 1
            t = self.t = self._step_index * dt
            if frames and frames[0] <= t + 1e-12:
                due = self._due_frames()
                if all(self._sight_surely_clear(pf) for _, pf, _ in due):
                    self._capture_due(due, rays_clear=True)
                else:  # the arm as the full path's step leaves it, for the ray casts
                    self._drive_joints(t_step)
                    p.stepSimulation(physicsClientId=c)
                    self._hand_ball(fc, fb, c, ball)
                    self._capture_due(due)
            if self._joint_due <= t + 1e-12:
                self._take_joint_samples(t + 1e-12)
        self._sample_sensors()  # the tick's proximity samples at once: the ball is outside the volume
        self._hand_ball(fc, fb, c, ball)
        self._ball_ref = (c, ball)
        self.pocket.forget_head()

    def _compiled_flight(self, pos, orn, vel, spin) -> None:
        """A free tick (:meth:`_free_period`) of a ball that can touch nothing, not even the
        floor: its ``substeps`` physics steps in one compiled call (:func:`sim.compiled.fly_ball`,
        PyBullet's update to float round-off) from the main world's state (``pos`` (3,),
        orientation ``orn`` (4,), ``vel`` (3,), ``spin`` (3,)), written back to the main world
        once at the end. Camera frames, the main-world step a frame's occlusion rays may need,
        and the sensors' samples happen at the same physics steps as in the ball-only world."""
        c, ball = self.client, self._ball_id
        self._free_tick = True
        self.free_ticks += 1
        state, out = self._flight_state, self._flight_out
        state[0:3], state[3:7], state[7:10], state[10:13] = pos, orn, vel, spin
        fly_ball(state, self.substeps, self.dt, *self._fly_args, out)
        dt, frames = self.dt, self._frames
        for i in range(self.substeps):
            t_step = self.t
            self._step_index += 1
            t = self.t = self._step_index * dt
            if frames and frames[0] <= t + 1e-12:
                row = out[i]
                pos_t, vel_t = row[0:3], row[7:10]
                due = [(tf, pos_t - vel_t * (t - tf), vel_t) for tf in frames if tf <= t + 1e-12]
                if all(self._sight_surely_clear(pf) for _, pf, _ in due):
                    self._capture_due(due, rays_clear=True)
                else:  # the arm as the full path's step leaves it, and the ball, for the ray casts
                    self._drive_joints(t_step)
                    p.stepSimulation(physicsClientId=c)
                    self._place_ball(row)
                    self._capture_due(due)
            if self._joint_due <= t + 1e-12:
                self._take_joint_samples(t + 1e-12)
        self._sample_sensors()  # the tick's proximity samples at once: the ball is outside the volume
        self._place_ball(state)
        self._placed = state  # what PyBullet now reports of the ball, but its (rounded) orientation
        self.pocket.forget_head()

    def _place_ball(self, state: np.ndarray) -> None:
        """The main world's ball set to ``state`` (13,: position, orientation, velocity, spin)."""
        c, ball, x = self.client, self._ball_id, state.tolist()
        p.resetBasePositionAndOrientation(ball, x[0:3], x[3:7], physicsClientId=c)
        p.resetBaseVelocity(ball, x[7:10], x[10:13], physicsClientId=c)

    @staticmethod
    def _hand_ball(src_client: int, src: int, dst_client: int, dst: int) -> None:
        """Copy the ball's state between worlds: position, velocity and spin exactly; the
        orientation as PyBullet reports it (rounded through a rotation matrix, a few 1e-17), which
        a sphere's contacts ignore but the engine's body-frame velocity update sees (1-ulp
        velocity differences later: tests/test_sim_fast_flight.py bounds them)."""
        pos, orn = p.getBasePositionAndOrientation(src, physicsClientId=src_client)
        vel, spin = p.getBaseVelocity(src, physicsClientId=src_client)
        p.resetBasePositionAndOrientation(dst, pos, orn, physicsClientId=dst_client)
        p.resetBaseVelocity(dst, vel, spin, physicsClientId=dst_client)

    def _sample_sensors(self) -> None:
        """Joint feedback and proximity samples due by now (true state at their sample time:
        exact for the servo, the current physics step's otherwise)."""
        now = self.t + 1e-12
        if self._joint_due <= now:
            self._take_joint_samples(now)
        ps, ps_due = self.proximity_sensor, self._proximity_due
        if ps is not None:
            if ps_due <= now:
                if self._free_tick:  # the ball is outside the volume (the gate box holds it)
                    ps.sample_absent_until(now)
                else:
                    client, ball = self._ball_ref
                    pos, _ = p.getBasePositionAndOrientation(ball, physicsClientId=client)
                    if self._head_surely_beyond(pos, self._proximity_radius):
                        inside = False
                    else:
                        head_pos, head_rot = self._head_pose()
                        inside = bool(self.robot.in_pocket(np.asarray(pos), head_pos, head_rot,
                                                           self.robot.proximity_volume))
                    while ps_due <= now:
                        ps.sample(inside)
                        ps_due = ps.next_due
                ps_due = self._proximity_due = ps.next_due
        self._sensors_due = min(self._joint_due, ps_due)

    def _take_joint_samples(self, now: float) -> None:
        """Joint feedback samples due by ``now`` (s). With the servo a sample is deferred (its
        value computed from the servo's exact trajectory only if a reading returns it: the same
        bits) except at a servo tick boundary (:meth:`sim.servo.Servo.near_tick`), where it is
        evaluated now, as it always was."""
        js = self.joint_sensor
        if js is None:
            return
        due, servo = js.next_due, self.servo
        while due <= now:
            if servo is None:
                q, qd = self._joint_state()
                js.sample(q, qd)
            elif servo.near_tick(due):
                js.sample(*servo.sample_arrays(max(due, 0.0)))  # (views: the sensor adds its noise at once)
            else:
                js.defer(self._servo_state_at)
            due = js.next_due
        self._joint_due = due

    def _servo_state_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The servo's joint state (q, qd) (7,) at ``t`` (s; the trial's start for t < 0): views
        valid until the servo's next sample (the joint sensor adds its noise at once)."""
        return self.servo.sample_arrays(max(t, 0.0))

    def _head_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """The head pose now (FK of the true joint state); remembered for
        :meth:`_head_surely_beyond`."""
        head_pos, head_rot = self.robot.fk(self._joint_state()[0])
        self._head_seen = (self.t, *head_pos.tolist())
        self._head_rot_seen = head_rot
        return head_pos, head_rot

    def _head_surely_beyond(self, point, radius: float) -> bool:
        """True only when ``point`` (3,) is certainly farther than ``radius`` (m) from the head
        origin now: farther from the last computed head position than ``radius`` plus the
        farthest the head can have moved since (``_head_speed_bound`` x the elapsed time). A
        cheap exact gate in front of forward kinematics (servo mode, whose joint speeds never
        exceed the URDF limits; with PD motors it never gates)."""
        seen = self._head_seen
        if seen is None or self.servo is None:
            return False
        t, hx, hy, hz = seen
        reach = radius + self._head_speed_bound * (self.t - t) + 1e-6
        dx, dy, dz = point[0] - hx, point[1] - hy, point[2] - hz
        return dx * dx + dy * dy + dz * dz > reach * reach

    def _due_frames(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """Per camera frame due by now: (frame time s, the ball's position (3,) and velocity (3,)
        then), the ball's state now extrapolated back to the frame time."""
        client, ball = self._ball_ref
        pos, _ = p.getBasePositionAndOrientation(ball, physicsClientId=client)
        vel, _ = p.getBaseVelocity(ball, physicsClientId=client)
        pos, vel = np.asarray(pos), np.asarray(vel)
        return [(tf, pos - vel * (self.t - tf), vel) for tf in map(float, self._frames) if tf <= self.t + 1e-12]

    def _capture_due(self, due: list | None = None, rays_clear: bool = False) -> None:
        """Capture the camera frames due by now (``due``: :meth:`_due_frames`, taken already);
        ``rays_clear``: no ray cast can hit the robot (:meth:`_sight_surely_clear`), so only
        the mesh can occlude."""
        for tf, pf, vel in self._due_frames() if due is None else due:
            self._frames.pop(0)
            self.perception.capture(tf, pf, vel, self._mesh_occludes(pf) if rays_clear else self._occluded(pf))

    def _occluded(self, ball_pos: np.ndarray) -> bool:
        """True when a ray from either camera to the ball is blocked by the robot: PyBullet ray
        casts against its collision shapes (arm, the lacrosse frame, and with ``net.model=rigid``
        the bucket) and, with the mesh pocket, which is no collision shape, the mesh itself
        (:func:`sim.stereo.pocket_blocks_ray`, only with the ball within ``OCCLUSION_GATE_M``
        of the head). With the mesh the head link's bucket is no physical surface and no
        occluder: the rays' collision mask leaves it out (``RAY_HIDDEN_GROUP``), so a ray's hit is
        the nearest other shape whatever order the broadphase visits them in. (Until session 5 a
        ray that hit the bucket was continued from just past the hit, inside the bucket box,
        where PyBullet reports a hit at fraction 0: most such rays gave up and counted as not
        occluded, and a fraction-0 tie with the frame named a shape by the engine's history.
        The mask adds 0.3-1.1 occluded frames a trial on average and changed no outcome of 800
        paired SQP / BGS trials.)"""
        c, robot, end = self.client, self._robot_id, ball_pos.tolist()
        starts = self._cam_list
        if self.pocket.mesh:
            hits = p.rayTestBatch(starts, [end] * len(starts), collisionFilterMask=OCCLUSION_RAY_MASK,
                                  physicsClientId=c)
        else:
            hits = p.rayTestBatch(starts, [end] * len(starts), physicsClientId=c)
        if any(hit[0] == robot for hit in hits):
            return True
        return self._mesh_occludes(ball_pos)

    def _mesh_occludes(self, ball_pos: np.ndarray) -> bool:
        """The mesh part of :meth:`_occluded`: a camera's sight line crosses the pocket mesh."""
        if not self.pocket.mesh or self._head_surely_beyond(ball_pos, OCCLUSION_GATE_M):
            return False
        head_pos, head_rot = self._head_pose()
        rel = ball_pos - head_pos
        if float(rel @ rel) > OCCLUSION_GATE_M**2:
            return False
        ball_local = rel @ head_rot  # head_rot's columns are the head axes
        return any(pocket_blocks_ray((cam - head_pos) @ head_rot, ball_local, self.pocket.geom, self.cfg.net)
                   for cam in self._cams)

    def _joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """True joint state now: the servo's (the arm follows it exactly), else PyBullet's."""
        if self.servo is not None:
            q, qd = self.servo.sample_arrays(self.t)
            return q.copy(), qd.copy()
        states = p.getJointStates(self._robot_id, self._joints, physicsClientId=self.client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def _observe(self) -> Observation:
        truth = self.ground_truth()
        est: BallEstimate | None = self.perception.estimate(self.t)
        q, qd, joint_stamp = truth.q, truth.qd, self.t
        if self.joint_sensor is not None:
            reading = self.joint_sensor.reading(self.t)
            q, qd, joint_stamp = reading.q, reading.qd, reading.stamp
        proximity = truth.ball_in_pocket if self.proximity_sensor is None else self.proximity_sensor.reading(self.t)
        return Observation(
            t=self.t, q=q, qd=qd, joint_stamp=joint_stamp, ball=est,
            proximity=proximity, fault=None,
        )

    def _compute_truth(self) -> GroundTruth:
        """Ground truth of this tick. The head pose is harness.robot's FK of PyBullet's joint
        state (equal to PyBullet's link state to 1e-6, tests/test_robot.py) at a quarter of the
        cost of getLinkState with forward kinematics."""
        c, placed = self.client, self._placed
        if placed is None:
            pos, _ = p.getBasePositionAndOrientation(self._ball_id, physicsClientId=c)
            v, _ = p.getBaseVelocity(self._ball_id, physicsClientId=c)
        else:  # the compiled flight's last tick wrote them (PyBullet reports these bits)
            pos, v = placed[0:3].tolist(), placed[7:10].copy()
        q, qd = self._joint_state()
        head_pos, head_rot = self.robot.fk(q)
        self._head_seen = (self.t, *head_pos.tolist())
        self._head_rot_seen = head_rot
        ball_pos = np.asarray(pos)
        hx, hy, hz = self._head_seen[1:]
        dx, dy, dz = pos[0] - hx, pos[1] - hy, pos[2] - hz
        # the box test only where the ball centre can be in the box (|rel| <= its corner radius)
        in_pocket = (dx * dx + dy * dy + dz * dz <= self._pocket_radius_sq
                     and bool(self.robot.in_pocket(ball_pos, head_pos, head_rot)))
        touched = self.pocket.take_contacts()
        return GroundTruth(
            t=self.t, ball_pos=ball_pos, ball_vel=np.asarray(v), head_pos=head_pos,
            head_rot=head_rot, q=q, qd=qd, ball_in_pocket=in_pocket,
            ball_on_floor=bool(ball_pos[2] <= self.ball_params.radius_m + 0.01),
            touched_frame=touched.frame, touched_net=touched.net,
        )
