"""The two seams of the project: ``Controller`` and ``Backend``, and the values that cross them.

Conventions (used everywhere in the project):

* World frame: z up, the robot's rail runs along world y, the thrower stands at +x and throws
  toward -x. The robot faces the thrower (+x), so the robot's own **left is +y** and its
  **right is -y**.
* Joint order: ``q[0]`` is the rail (prismatic, m), ``q[1:7]`` are IRB 120T axes A1..A6 (rad).
* Times are seconds on the backend's clock (simulated in sim, monotonic on hardware); the throw's
  release happens at ``t = 0``.
* Arrays: positions (3,) in m, velocities (3,) in m/s, joint vectors (7,).

A backend reports what a real robot reports (:class:`Observation`); simulation can additionally
expose :class:`GroundTruth`, which only the loop's metrics and rewards may read, never a
controller.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from harness.clock import Clock

CONTROL_RATE_HZ = 75.0
CONTROL_PERIOD_S = 1.0 / CONTROL_RATE_HZ
N_JOINTS = 7


class Outcome(str, enum.Enum):
    """How a trial ended. ``str`` values are what the records store."""

    CAUGHT = "caught"  # ball stayed in the pocket's sensor volume > 0.25 s
    MISSED = "missed"  # ball never touched the head (frame or pocket)
    RIM_HIT = "rim_hit"  # first touched the frame (scoop, sidewall, throat) and was not caught
    BOUNCE_OUT = "bounce_out"  # first touched the pocket and left it without being held
    DROPPED = "dropped"  # held in the pocket, then lost while cradling
    UNREACHABLE = "unreachable"  # the throw never enters the robot's reach (from the ledger)
    SOLVER_FAIL = "solver_fail"  # the controller never produced a valid plan
    FAULT = "fault"  # the backend reported a fault (hardware limits, e-stop, crash)


@dataclass(frozen=True)
class ThrowSpec:
    """One row of a throw ledger: everything needed to replay a throw.

    Depends only on (seed, thrower, trial). Release happens at t = 0.
    """

    seed: int
    thrower: str
    trial: int
    release_pos: tuple[float, float, float]  # m, world
    release_vel: tuple[float, float, float]  # m/s, world
    spin: tuple[float, float, float]  # rad/s, world
    yaw_deg: float  # horizontal direction, + toward the robot's left (+y)
    reachable: bool  # the predicted path enters the robot's reach
    intercept_t0: float  # s, first time the predicted ball is inside the reach (nan if never)
    intercept_t1: float  # s, last such time (nan if never)
    intercept_pos: tuple[float, float, float]  # m, predicted ball position mid-window
    throw_side: str  # "left" / "right": sign of intercept_pos[1] (robot's own left is +y)


@dataclass(frozen=True)
class BallEstimate:
    """The perception system's ball estimate theta_o at ``stamp``.

    position (3,) m, velocity (3,) m/s, covariance (6, 6) of (p, v).
    """

    stamp: float
    position: np.ndarray
    velocity: np.ndarray
    covariance: np.ndarray
    n_measurements: int


@dataclass(frozen=True)
class Observation:
    """What a controller sees at one control tick (what a real robot reports)."""

    t: float  # s, backend clock at which the observation was taken
    q: np.ndarray  # (7,) measured joint positions
    qd: np.ndarray  # (7,) measured joint velocities
    joint_stamp: float  # s, when q/qd were measured
    ball: BallEstimate | None  # None until perception has a track
    proximity: bool  # proximity sensor in the pocket: ball present
    fault: str | None = None  # backend fault code (hardware), None when healthy


@dataclass(frozen=True)
class Command:
    """Desired joint state for the lower-level PD loop: q (7,) rad|m, qd (7,) rad/s|m/s."""

    q: np.ndarray
    qd: np.ndarray


@dataclass(frozen=True)
class GroundTruth:
    """Simulation-only truth at the current tick, for metrics and rewards (never controllers)."""

    t: float
    ball_pos: np.ndarray  # (3,)
    ball_vel: np.ndarray  # (3,)
    head_pos: np.ndarray  # (3,) head frame origin
    head_rot: np.ndarray  # (3, 3) head frame rotation (columns: head x, y, z in world)
    q: np.ndarray  # (7,) true joint positions
    qd: np.ndarray  # (7,)
    ball_in_pocket: bool  # ball centre inside the pocket's sensor volume
    ball_on_floor: bool
    # since the last tick the ball touched: the head but not the pocket's inside (the rigid
    # frame, the back of the pocket) / the inside of the pocket
    touched_frame: bool = False
    touched_net: bool = False


@dataclass(frozen=True)
class ContactEvidence:
    """How the ball met the head by a backend's own sensors, where it has no per-tick contact
    truth (hardware: the tracker's track turning back out at the head, the catch sensor silent).

    ``frame_struck_s``: trial time (s) the ball struck the rigid frame; nan when it did not or
    the sensors cannot tell."""

    frame_struck_s: float = float("nan")


NO_CONTACT_EVIDENCE = ContactEvidence()


@dataclass(frozen=True)
class EpisodeTrace:
    """Per-tick (75 Hz) record of one trial, what metrics and rewards are computed from.

    Arrays have leading dimension T (ticks). Ground-truth fields are NaN on hardware.
    """

    t: np.ndarray  # (T,) s
    q_cmd: np.ndarray  # (T, 7) commanded joint positions
    qd_cmd: np.ndarray  # (T, 7) commanded joint velocities
    q: np.ndarray  # (T, 7) measured joint positions
    qd: np.ndarray  # (T, 7) measured joint velocities
    head_pos: np.ndarray  # (T, 3) true head position (sim) / FK of measured q (hardware)
    head_rot: np.ndarray  # (T, 3, 3) head rotation, same source as head_pos
    ball_pos: np.ndarray  # (T, 3) true ball position (NaN on hardware)
    ball_vel: np.ndarray  # (T, 3) true ball velocity (NaN on hardware)
    in_pocket: np.ndarray  # (T,) bool, ball centre in the pocket sensor volume (truth)
    proximity: np.ndarray  # (T,) bool, the proximity sensor's reading
    fault: np.ndarray  # (T,) bool, backend fault flag
    # (T,) bool, truth: the ball touched the head's frame / the pocket during the tick ending at
    # t[i]; False where the backend cannot tell (hardware), None in traces saved before them
    touched_frame: np.ndarray | None = None
    touched_net: np.ndarray | None = None


@dataclass
class ControllerStats:
    """Per-trial controller statistics, merged into the trial record."""

    solve_times_s: list[float] = field(default_factory=list)
    status_counts: dict[str, int] = field(default_factory=dict)
    mode: str = ""  # e.g. the SQP catch mode chosen ("left"/"right"), the policy phase
    failed: bool = False  # True: the controller never produced a usable plan
    switch_time_s: float = float("nan")  # s, a phased controller's hand-over time (nan: none)
    # s, the planner latency applied to each solve (measured wall time, the modelled budget or a
    # drawn one): when its plan became usable after the observation it was planned from
    latencies_s: list[float] = field(default_factory=list)

    def count(self, status: str) -> None:
        self.status_counts[status] = self.status_counts.get(status, 0) + 1


@runtime_checkable
class Controller(Protocol):
    """A catching controller. Implementations import ``harness`` only.

    Optional: a controller with random draws of its own (e.g. SQP's paper-like planner
    latencies) defines ``seed_trial(rng: numpy.random.Generator)``; the loop calls it before
    ``reset`` with the trial's own stream (``harness.throws.trial_rng``, stream
    ``harness.loop.STREAM_CONTROLLER``), so the draws replay per (seed, thrower, trial).
    """

    name: str

    def reset(self, first: Observation) -> None:
        """Start a new trial from the first observation (robot at rest, ball not yet seen)."""

    def act(self, obs: Observation) -> Command:
        """One 75 Hz step: observation -> joint command. Must not raise for solver trouble.

        A controller that, in simulation, runs work inside ``act`` that would run on another
        thread on the robot (an asynchronous planner) sets ``last_foreground_s`` to the
        synchronous part of the call; the loop charges only that to the clock. The planner
        itself then publishes its result only at (observation time + its own solve time).
        """

    def stats(self) -> ControllerStats:
        """Statistics of the trial since ``reset``."""

    def close(self) -> None:
        """Release threads/resources."""


@runtime_checkable
class Backend(Protocol):
    """A robot + ball world: PyBullet in ``sim/``, the real robot in ``hardware/``.

    Time (``clock``, :mod:`harness.clock`): the backend owns the trial's clock and the loop asks
    it, never assumes. With a simulated clock (``clock.simulated``) time advances only in
    ``step``, and ``step(command, compute_time_s)`` models one control period of length
    ``CONTROL_PERIOD_S``: the previous command keeps running for ``compute_time_s`` (the
    controller was thinking), then ``command`` takes over until the end of the period. With a
    wall clock, time passes on its own: the loop passes ``compute_time_s = 0`` and ``step``
    sends ``command`` at once and returns the observation at the next 75 Hz tick boundary
    (a late call shows as a gap between observation stamps: a deadline miss).

    Trial lifecycle: ``reset(throw)`` = home -> arm the thrower -> await the release (instant in
    simulation), starting ``clock`` at the release and returning the t = 0 observation; then
    ``step`` until the loop decides the outcome; ``abort(reason)`` (safe stop: hold, stop
    sequence; a no-op in simulation) whenever anything raised during the trial -- the loop
    always calls it, also on Ctrl-C. Backends don't judge success; metrics are functions of what
    they report.
    """

    name: str
    physics_rate_hz: float
    clock: Clock

    def reset(self, throw: ThrowSpec) -> Observation:
        """Home -> arm -> await release (``clock.start()`` at the release); the t = 0 observation."""

    def step(self, command: Command, compute_time_s: float = 0.0) -> Observation:
        """Advance one control period; return the observation at its end (see the class doc)."""

    def abort(self, reason: str) -> None:
        """Bring the robot to a safe stop after a failure (``reason``: what raised); must not raise."""

    def ground_truth(self) -> GroundTruth | None:
        """Simulation truth at the current time; None on hardware."""

    def home(self) -> np.ndarray:
        """(7,) home joint configuration the trial starts from."""

    def diagnostics(self) -> dict:
        """JSON-serialisable per-trial facts (e.g. perception counters) for the record."""

    def contact_evidence(self) -> ContactEvidence:
        """After a trial: what the backend's sensors say about how the ball met the head, for a
        world without per-tick contact truth (``NO_CONTACT_EVIDENCE`` where ``ground_truth``
        has it, as in simulation)."""

    def close(self) -> None:
        """Disconnect."""
