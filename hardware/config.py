"""Configuration of the hardware backend (Hydra group ``backend=hardware``).

Frozen dataclasses with a ``validate()`` that names the key (``backend.egm.port``) and its
allowed range, like every other group. Network endpoints are checked again when the backend
opens them (:func:`hardware.netcheck.check_endpoints`): an unknown host, a port in use or a
missing serial device fails before the first motion with the key's name.

Defaults are the cell of the paper (§5) where a figure exists and marked *assumption* where not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

from harness.pocket_contact import NetConfig
from harness.validation import require_choice, require_range


class _Validated:
    """Frozen config dataclasses validate themselves on construction."""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError


def _check_range(key: str, value, lo: float, hi: float, integral: bool = False) -> None:
    require_range(f"backend.{key}", value, lo, hi, integral=integral)


def _check_port(key: str, value) -> None:
    _check_range(key, value, 1, 65535, integral=True)


def _check_host(key: str, value) -> None:
    if not isinstance(value, str) or not value or value.strip() != value:
        raise ValueError(f"backend.{key} must be a host name or IPv4 address, got {value!r}")


@dataclass(frozen=True)
class EgmConfig(_Validated):
    """The EGM UDP link (this PC is the EGM *sensor*; the IRC5 sends EgmRobot at 250 Hz)."""

    bind_host: str = "0.0.0.0"  # where the endpoint listens (the UCdevice's "Remote Address" is this PC)
    port: int = 6510  # the UCdevice's "Remote port number"
    robot_host: str = "192.168.125.1"  # datagrams from any other address are dropped and counted
    period_s: float = 0.004  # EGM cycle of the IRC5 (250 Hz)
    command_stale_s: float = 0.030  # a 75 Hz command older than this is no longer extrapolated: hold
    watchdog_periods: int = 3  # feedback older than this many EGM periods -> hold
    feedback_timeout_s: float = 0.050  # feedback older than this -> latched fault egm_feedback_lost
    anomaly_limit: int = 5  # link anomalies (late, out-of-order, duplicate, decode, wrong source)
    anomaly_window_s: float = 1.0  #   within this window -> latched fault with that anomaly's code
    connect_timeout_s: float = 5.0  # reset() waits this long for a live EGM stream
    rt_priority: int = 20  # SCHED_FIFO priority of the endpoint thread (0: normal scheduling)
    switch_interval_s: float = 0.0005  # sys.setswitchinterval while the backend runs (GIL hand-over)

    def validate(self) -> None:
        _check_host("egm.bind_host", self.bind_host)
        _check_range("egm.rt_priority", self.rt_priority, 0, 99, integral=True)
        _check_range("egm.switch_interval_s", self.switch_interval_s, 1e-5, 0.1)
        _check_port("egm.port", self.port)
        _check_host("egm.robot_host", self.robot_host)
        _check_range("egm.period_s", self.period_s, 0.001, 0.1)
        _check_range("egm.command_stale_s", self.command_stale_s, 0.005, 1.0)
        _check_range("egm.watchdog_periods", self.watchdog_periods, 1, 100, integral=True)
        _check_range("egm.feedback_timeout_s", self.feedback_timeout_s, 0.005, 5.0)
        if self.feedback_timeout_s <= self.watchdog_periods * self.period_s:
            raise ValueError(
                "backend.egm.feedback_timeout_s must exceed egm.watchdog_periods x egm.period_s "
                f"({self.watchdog_periods * self.period_s:g} s), got {self.feedback_timeout_s}"
            )
        _check_range("egm.anomaly_limit", self.anomaly_limit, 1, 10_000, integral=True)
        _check_range("egm.anomaly_window_s", self.anomaly_window_s, 0.01, 60.0)
        _check_range("egm.connect_timeout_s", self.connect_timeout_s, 0.1, 600.0)


@dataclass(frozen=True)
class TrackerConfig(_Validated):
    """The stereo tracker's UDP stream (hardware/tracker/datagram.py)."""

    bind_host: str = "0.0.0.0"
    port: int = 6520
    source_host: str = "192.168.125.50"  # the tracker PC (assumption); other senders are dropped
    stale_s: float = 0.050  # a datagram whose mid-exposure is older than this on arrival is dropped
    lost_s: float = 0.25  # no datagram at all (not even "no ball") for this long in a trial -> fault
    clock_offset_ns: int = 0  # tracker clock - this PC's CLOCK_MONOTONIC (0 on one host / PTP-synced)
    fuse: str = "filter"  # "filter": tracker positions -> harness's drag-aware EKF | "tracker": its own estimate
    decode_limit: int = 5  # decode errors in one trial -> fault tracker_decode

    def validate(self) -> None:
        _check_host("tracker.bind_host", self.bind_host)
        _check_port("tracker.port", self.port)
        _check_host("tracker.source_host", self.source_host)
        _check_range("tracker.stale_s", self.stale_s, 0.001, 1.0)
        _check_range("tracker.lost_s", self.lost_s, 0.01, 10.0)
        _check_range("tracker.clock_offset_ns", self.clock_offset_ns, -(2**62), 2**62, integral=True)
        require_choice("backend.tracker.fuse", self.fuse, ("filter", "tracker"))
        _check_range("tracker.decode_limit", self.decode_limit, 1, 10_000, integral=True)


@dataclass(frozen=True)
class SensorConfig(_Validated):
    """The pocket's proximity sensor on a serial line (``serial.serial_for_url``)."""

    url: str = "/dev/ttyUSB0"  # a device path, or socket://host:port, loop://, rfc2217://...
    baudrate: int = 115200
    lost_s: float = 0.1  # no line from the sensor for this long in a trial -> fault sensor_lost
    decode_limit: int = 5  # unparsable lines in one trial -> fault sensor_decode

    def validate(self) -> None:
        if not isinstance(self.url, str) or not self.url:
            raise ValueError(f"backend.sensor.url must be a serial device or URL, got {self.url!r}")
        _check_range("sensor.baudrate", self.baudrate, 300, 10_000_000, integral=True)
        _check_range("sensor.lost_s", self.lost_s, 0.005, 10.0)
        _check_range("sensor.decode_limit", self.decode_limit, 1, 10_000, integral=True)


@dataclass(frozen=True)
class ThrowerLinkConfig(_Validated):
    """The mechanical thrower's trigger (TCP, one JSON object per line)."""

    host: str = "192.168.125.60"  # assumption: the thrower's controller
    port: int = 6530
    ack_timeout_s: float = 0.5  # connect / arm / fire must be acknowledged within this

    def validate(self) -> None:
        _check_host("thrower.host", self.host)
        _check_port("thrower.port", self.port)
        _check_range("thrower.ack_timeout_s", self.ack_timeout_s, 0.01, 10.0)


@dataclass(frozen=True)
class RwsConfig(_Validated):
    """Optional Robot Web Services session: start/stop the RAPID program around a run."""

    enabled: bool = False
    url: str = "http://192.168.125.1"
    username: str = "Default User"
    password: str = "robotics"  # ABB's factory default; set your own on a real cell
    timeout_s: float = 1.0  # every RWS request; the stop path never waits longer than this

    def validate(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ValueError(f"backend.rws.enabled must be a bool, got {self.enabled!r}")
        if not isinstance(self.url, str) or not self.url.startswith(("http://", "https://")):
            raise ValueError(f"backend.rws.url must be an http(s):// URL, got {self.url!r}")
        _check_range("rws.timeout_s", self.timeout_s, 0.01, 30.0)


@dataclass(frozen=True)
class SafetyConfig(_Validated):
    """Limits applied last before sending (hardware/safety.py). Joint limits come from the URDF."""

    limit_margin: float = 0.01  # positions are kept this fraction of each joint's range inside it
    speed_scale: float = 1.0  # multiplies the URDF velocity limits (operator's speed scale)
    workspace_x_min_m: float = -0.30  # head origin box (world, m), checked by FK
    workspace_x_max_m: float = 1.00
    workspace_y_min_m: float = -1.60
    workspace_y_max_m: float = 1.60
    workspace_z_min_m: float = 0.30
    workspace_z_max_m: float = 2.00
    rail_travel_m: float = 0.90  # |rail| allowed, <= the URDF's stroke (parameters.md: +-0.9 m)

    def validate(self) -> None:
        _check_range("safety.limit_margin", self.limit_margin, 0.0, 0.2)
        require_range("backend.safety.speed_scale", self.speed_scale, 0.0, 1.0, lo_open=True)
        for axis in "xyz":
            lo = getattr(self, f"workspace_{axis}_min_m")
            hi = getattr(self, f"workspace_{axis}_max_m")
            _check_range(f"safety.workspace_{axis}_min_m", lo, -10.0, 10.0)
            _check_range(f"safety.workspace_{axis}_max_m", hi, -10.0, 10.0)
            if lo >= hi:
                raise ValueError(f"backend.safety.workspace_{axis}_min_m must be < workspace_{axis}_max_m, got {lo} >= {hi}")
        _check_range("safety.rail_travel_m", self.rail_travel_m, 0.0, 10.0)


@dataclass(frozen=True)
class StereoRigConfig(_Validated):
    """The emulated tracker as sim's stereo rig (``emulator.tracker_model=stereo``,
    hardware/emulate/stereo.py): defaults are sim's (``backend.perception``, parameters.md's
    Perception section); benchmarks/hw_parity.py passes sim's composed values."""

    focal_px: float = 1250.0
    baseline_m: float = 1.0
    image_width_px: float = 1280.0  # 0: no field-of-view limit
    image_height_px: float = 1024.0
    disparity_sigma_px: float = 0.5  # the world's rig (also the centroid noise)
    noise_scale: float = 1.0  # x the world's noise (0: exact positions; the reported R is unchanged)
    rig_x: float = -1.2  # m, rig centre (world), behind the robot and above it, looking along +x
    rig_y: float = 0.0
    rig_z: float = 1.9
    rig_pitch_deg: float = 12.0  # optical axis tilted down from +x
    outlier_prob: float = 0.01  # per frame, the detector locks onto something else
    outlier_sigma_m: float = 0.2
    latency_jitter_s: float = 0.0  # extra uniform [0, jitter] publish delay per frame
    occlusion: bool = True  # the robot's links hide the ball (ray casts against the URDF)
    # the covariance each datagram reports: the estimator's nominal model (sim's filter is told
    # the same, harness.estimation.StereoNoiseModel), not the rig's true noise
    filter_depth_sigma_m: float = 0.0064
    filter_lateral_sigma_m: float = 0.0016
    filter_reference_depth_m: float = 4.0

    def validate(self) -> None:
        for key, lo, hi in (("focal_px", 1e-3, 1e6), ("baseline_m", 1e-3, 10.0), ("image_width_px", 0.0, 1e5),
                            ("image_height_px", 0.0, 1e5), ("disparity_sigma_px", 0.0, 100.0),
                            ("noise_scale", 0.0, 1000.0), ("rig_x", -100.0, 100.0), ("rig_y", -100.0, 100.0),
                            ("rig_z", -100.0, 100.0), ("rig_pitch_deg", -89.0, 89.0), ("outlier_prob", 0.0, 1.0),
                            ("outlier_sigma_m", 0.0, 100.0), ("latency_jitter_s", 0.0, 1.0),
                            ("filter_depth_sigma_m", 1e-6, 100.0), ("filter_lateral_sigma_m", 1e-6, 100.0),
                            ("filter_reference_depth_m", 1e-3, 100.0)):
            _check_range(f"emulator.stereo.{key}", getattr(self, key), lo, hi)
        if not isinstance(self.occlusion, bool):
            raise ValueError(f"backend.emulator.stereo.occlusion must be a bool, got {self.occlusion!r}")


TRACKER_MODELS = ("isotropic", "stereo")
POCKET_MODELS = ("mesh", "kinematic")


@dataclass(frozen=True)
class EmulatedMeshConfig(NetConfig):
    """``backend.emulator.mesh``: sim's ``backend.net`` material for the emulated pocket
    (:mod:`harness.pocket_contact`; hw_parity.py copies sim's values in). Its ``model`` and
    ``frame_*`` keys are unused here: the frame is ``emulator.frame_restitution`` / ``frame_friction``."""

    KEY: ClassVar[str] = "backend.emulator.mesh"


@dataclass(frozen=True)
class EmulatorConfig(_Validated):
    """The loopback emulators started with ``emulated=true`` (hardware/emulate/)."""

    dead_time_s: float = 0.0  # EGM servo dead time (EGM users measure 40-80 ms end to end; swept)
    bandwidth_hz: float = 12.0  # second-order servo natural frequency (assumption)
    damping: float = 1.0  # servo damping ratio (critically damped)
    # > 0: the joint follows the servo loop as a model within robot.yaml's jerk limits x this
    # (sim's drive model, hardware/emulate/servo.py; needs damping 1); 0: the clamped loop itself
    jerk_limit_scale: float = 0.0
    acceleration_limit_scale: float = 1.0  # x robot.yaml acceleration limits
    comm_timeout_s: float = 0.1  # EGMSetupUC \CommTimeout of the emulated controller
    max_speed_deviation_dps: float = 1000.0  # EGMActJoint \MaxSpeedDeviation, deg/s per EGM cycle
    tracker_rate_hz: float = 125.0
    tracker_latency_s: float = 0.006
    tracker_noise_m: float = 0.003  # std of each position coordinate (assumption ~ stereo at 3-4 m)
    tracker_dropout: float = 0.02  # per frame, no detection (the datagram says "no ball")
    # "isotropic": tracker_noise_m on each axis from the emulator's own stream (seed); "stereo":
    # sim's stereo rig (``stereo``), drawing sim's noise stream of the throw frame by frame
    # (common random numbers: the same throw sees the same noise on both backends), with
    # occlusion by the robot; tracker_noise_m is then unused
    tracker_model: str = "isotropic"
    stereo: StereoRigConfig = field(default_factory=StereoRigConfig)
    # EGM feedback reports the joints as they were this long ago (sim's encoder model: 5 ms; 0:
    # the newest servo state, 0-4 ms old at the harness)
    feedback_latency_s: float = 0.0
    release_jitter_m_s: float = 0.0  # std of the emulated thrower's scatter on each velocity axis
    seed: int = 0  # emulator randomness (noise, dropouts, scatter), folded with the trial
    # the head's rigid frame (the URDF's lacrosse_frame boxes, sim's frame): a ball that strikes
    # it is deflected (hardware.emulate.world.frame_impact: restitution, Coulomb friction with spin); false:
    # the frameless pocket of sessions 3-5
    frame_contact: bool = True
    frame_restitution: float = 0.7  # as sim's backend.net.frame_restitution
    frame_friction: float = 0.5  # as sim's backend.net.frame_friction
    # the pocket: "mesh", sim's compliant mesh (harness.pocket_contact with ``mesh``'s material):
    # the ball is held, bounces out or drops as on sim; "kinematic": a ball whose centre enters
    # robot.pocket_volume rides with the head (the first emulated pocket, sessions 3-6)
    pocket_model: str = "mesh"
    mesh: EmulatedMeshConfig = field(default_factory=EmulatedMeshConfig)

    def validate(self) -> None:
        _check_range("emulator.dead_time_s", self.dead_time_s, 0.0, 0.5)
        _check_range("emulator.bandwidth_hz", self.bandwidth_hz, 0.1, 200.0)
        _check_range("emulator.damping", self.damping, 0.1, 5.0)
        _check_range("emulator.jerk_limit_scale", self.jerk_limit_scale, 0.0, 1000.0)
        _check_range("emulator.acceleration_limit_scale", self.acceleration_limit_scale, 0.01, 100.0)
        if self.jerk_limit_scale > 0 and self.damping != 1.0:
            raise ValueError(f"backend.emulator.damping must be 1 (the critically damped drive model) when "
                             f"backend.emulator.jerk_limit_scale > 0, got {self.damping}")
        _check_range("emulator.comm_timeout_s", self.comm_timeout_s, 0.008, 60.0)
        _check_range("emulator.max_speed_deviation_dps", self.max_speed_deviation_dps, 0.0, 1e6)
        _check_range("emulator.tracker_rate_hz", self.tracker_rate_hz, 1.0, 2000.0)
        _check_range("emulator.tracker_latency_s", self.tracker_latency_s, 0.0, 0.5)
        _check_range("emulator.tracker_noise_m", self.tracker_noise_m, 0.0, 1.0)
        _check_range("emulator.tracker_dropout", self.tracker_dropout, 0.0, 1.0)
        require_choice("backend.emulator.tracker_model", self.tracker_model, TRACKER_MODELS)
        _check_range("emulator.feedback_latency_s", self.feedback_latency_s, 0.0, 0.1)
        _check_range("emulator.release_jitter_m_s", self.release_jitter_m_s, 0.0, 5.0)
        _check_range("emulator.seed", self.seed, 0, 2**32 - 1, integral=True)
        if not isinstance(self.frame_contact, bool):
            raise ValueError(f"backend.emulator.frame_contact must be a bool, got {self.frame_contact!r}")
        _check_range("emulator.frame_restitution", self.frame_restitution, 0.0, 1.0)
        _check_range("emulator.frame_friction", self.frame_friction, 0.0, 2.0)
        require_choice("backend.emulator.pocket_model", self.pocket_model, POCKET_MODELS)


@dataclass(frozen=True)
class HardwareConfig(_Validated):
    """Hydra schema ``backend=hardware``."""

    name: str = "hardware"
    physics_rate_hz: float = 250.0  # the EGM rate (what the Backend protocol calls its inner rate)
    emulated: bool = False  # start the loopback emulators and connect to them (the dry run)
    confirm: bool = True  # typed confirmation before the first motion (never asked when emulated)
    on_fault: str = "continue"  # after a faulted trial: "continue" (recover, next trial) | "stop"
    home_speed_scale: float = 0.15  # homing moves at this fraction of the (scaled) velocity limits
    home_tolerance: float = 0.01  # rad | m: at home when every joint is this close and at rest
    home_timeout_s: float = 20.0
    release_timeout_s: float = 3.0  # fire -> the tracker's release flag
    egm: EgmConfig = field(default_factory=EgmConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    thrower: ThrowerLinkConfig = field(default_factory=ThrowerLinkConfig)
    rws: RwsConfig = field(default_factory=RwsConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    emulator: EmulatorConfig = field(default_factory=EmulatorConfig)

    def validate(self) -> None:
        if not math.isclose(self.physics_rate_hz, 1.0 / self.egm.period_s, rel_tol=1e-9):
            raise ValueError(
                f"backend.physics_rate_hz must equal 1 / backend.egm.period_s "
                f"({1.0 / self.egm.period_s:g} Hz), got {self.physics_rate_hz}"
            )
        for key in ("emulated", "confirm"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"backend.{key} must be a bool, got {getattr(self, key)!r}")
        require_choice("backend.on_fault", self.on_fault, ("continue", "stop"))
        _check_range("home_speed_scale", self.home_speed_scale, 0.01, 1.0)
        _check_range("home_tolerance", self.home_tolerance, 1e-4, 0.2)
        _check_range("home_timeout_s", self.home_timeout_s, 0.5, 600.0)
        _check_range("release_timeout_s", self.release_timeout_s, 0.05, 60.0)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"backend.name must be a non-empty string, got {self.name!r}")
