"""The hardware backend: the real cell (ABB IRB 120T on a rail over EGM, stereo tracker, catch
sensor, thrower) behind :class:`harness.protocols.Backend`, always inside the safety supervisor.

:class:`HardwareBackend` (the Hydra ``_target_`` of ``backend=hardware``) is
:class:`hardware.safety.SafetySupervisor` around :class:`CellBackend`. With ``emulated=true``
it first starts the loopback emulators (hardware/emulate/) and connects to them: the dry run.

Trial lifecycle (``reset``): live EGM stream and gates -> (the operator's typed confirmation,
once, real cell only) -> home (a smooth move at ``home_speed_scale`` of the velocity limits,
streamed at 75 Hz) -> arm the thrower with the ledger's throw -> fire, interlocked on the arm
being ready -> await the tracker's RELEASE frame -> the clock's t = 0 is that frame's
mid-exposure -> the first observation. ``step`` sends the command at once and returns the
newest observation at the next 75 Hz tick boundary of the wall clock (``compute_time_s`` is
ignored: the wall clock already paid it). A fault anywhere (a latched link fault, a lost
tracker or sensor, a failed reset step) is reported in ``Observation.fault`` and the supervisor
stops the motion; with ``on_fault=stop`` the next ``reset`` raises :class:`CellStopped`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

import numpy as np

from harness.ball import STREAM_BALL_AERO, BallParams, draw_trial_ball
from harness.clock import WallClock
from harness.protocols import CONTROL_PERIOD_S, N_JOINTS, ContactEvidence, Observation, ThrowSpec
from harness.robot import load_robot
from harness.throws import trial_rng

from hardware.config import HardwareConfig
from hardware.egm.endpoint import EgmEndpoint
from hardware.netcheck import HardwareConfigError
from hardware.rws import RwsError, RwsSession
from hardware.safety import LinkState, SafetyLimits, SafetySupervisor, wait_until
from hardware.sensor.catch_sensor import CatchSensor
from hardware.thrower.trigger import InterlockError, ThrowerError, ThrowerTrigger
from hardware.track import TrackAtHead, track_at_head
from hardware.tracker.client import TrackerClient

CONFIRM_WORD = "MOVE"


class CellStopped(RuntimeError):
    """The cell cannot (or, by ``on_fault=stop``, must not) run another trial."""


class ResetFault(RuntimeError):
    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code


class ReleaseClock(WallClock):
    """The wall clock with t = 0 at a given CLOCK_MONOTONIC stamp (the measured release)."""

    def start_at(self, t0_ns: int) -> None:
        self._t0_ns = int(t0_ns)

    @property
    def t0_ns(self) -> int:
        return self._t0_ns


def smooth_move(q0: np.ndarray, q1: np.ndarray, qd_max: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray, bool]:
    """A cosine-profile move q0 -> q1 whose peak speed per joint is <= ``qd_max``; (q, qd, done) at ``t`` s."""
    dq = q1 - q0
    duration = max(float(np.max(np.abs(dq) * (math.pi / 2) / qd_max)), 0.2)
    if t >= duration:
        return q1.copy(), np.zeros_like(q1), True
    s = 0.5 * (1 - math.cos(math.pi * t / duration))
    sd = 0.5 * math.pi / duration * math.sin(math.pi * t / duration)
    return q0 + dq * s, dq * sd, False


class CellBackend:
    """The devices and the trial lifecycle, without the safety supervisor (use HardwareBackend)."""

    def __init__(self, cfg: HardwareConfig, ball: BallParams, robot, cell=None):
        self.cfg = cfg
        self.robot = robot
        self.ball = ball
        self.name = cfg.name
        self.physics_rate_hz = cfg.physics_rate_hz
        self.clock = ReleaseClock()
        self.cell = cell  # EmulatedCell when emulated (owned here: closed with the backend)
        self.limits = SafetyLimits.from_robot(robot, cfg.safety)
        self.endpoint = EgmEndpoint(cfg.egm, self.limits, robot.fk)
        self.tracker = TrackerClient(cfg.tracker, ball)
        self.sensor = CatchSensor(cfg.sensor)
        self.thrower = ThrowerTrigger(cfg.thrower)
        self.rws = RwsSession(cfg.rws) if cfg.rws.enabled else None
        self._confirmed = cfg.emulated or not cfg.confirm
        self._fault: str | None = None
        self._last_trial_fault: str | None = None
        self._throw: ThrowSpec | None = None
        self._diag: dict = {}
        self._egm_at_reset: dict = {}
        self._opened = False
        self._ticks: list[tuple[float, np.ndarray]] = []  # (trial time, measured q) per observation
        self._sensor_saw_ball = False
        self._track_cache: tuple[tuple, TrackAtHead | None] | None = None  # (trial state, its track)

    # -- opening ------------------------------------------------------------------------------
    def open_sockets(self) -> None:
        """Bind the EGM and tracker sockets (first, so emulators can be pointed at them)."""
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(self.cfg.egm.switch_interval_s)  # the endpoint thread waits less for the GIL
        self.endpoint.open()
        try:
            self.tracker.open()
        except HardwareConfigError:
            self.endpoint.close()
            raise

    def open_devices(self) -> None:
        """Connect the sensor and thrower, start RAPID (RWS), await the EGM stream."""
        self.sensor.open()
        self.thrower.open()
        if self.rws is not None:
            try:
                self.rws.start()
            except RwsError as exc:
                raise HardwareConfigError(f"backend.rws.url: {exc}") from None
        if not wait_until(lambda: self.endpoint.feedback() is not None, self.cfg.egm.connect_timeout_s):
            raise HardwareConfigError(
                f"backend.egm.robot_host: no EGM stream from {self.cfg.egm.robot_host} to port "
                f"{self.endpoint.port} within {self.cfg.egm.connect_timeout_s} s (is EGMRunJoint running, "
                "the UCdevice's remote address this PC, egm.port its remote port?)"
            )
        self._opened = True

    # -- Backend protocol -----------------------------------------------------------------------
    def home(self) -> np.ndarray:
        return self.robot.home.copy()

    def gates(self) -> dict[str, bool]:
        fb = self.endpoint.feedback()
        return {"motors_on": bool(fb and fb.motors_on), "egm_running": bool(fb and fb.mci_running)}

    def reset(self, throw: ThrowSpec) -> Observation:
        if self._last_trial_fault is not None and self.cfg.on_fault == "stop":
            raise CellStopped(f"backend.on_fault=stop: the previous trial ended with fault {self._last_trial_fault!r}")
        self._throw = throw
        self._fault = None
        self._ticks, self._sensor_saw_ball, self._track_cache = [], False, None
        self.endpoint.new_trial()
        self.tracker.new_trial()
        self.sensor.new_trial()
        self._egm_at_reset = self.endpoint.snapshot()
        self._diag = {"commanded_release": {"position": list(throw.release_pos), "velocity": list(throw.release_vel)}}
        try:
            self._await_stream()
            self._confirm_once()
            self._home()
            self._throw_and_await_release(throw)
        except ResetFault as exc:
            self._fault = exc.code
            self._diag["reset_error"] = str(exc)
            self.endpoint.stop()
            self.clock.start()
        return self._observe()

    def step(self, command, compute_time_s: float = 0.0) -> Observation:
        if self._fault is None:
            self.endpoint.set_command(command.q, command.qd)
        else:
            self.endpoint.stop()
        now = self.clock.now()
        boundary = (math.floor(now / CONTROL_PERIOD_S + 1e-9) + 1) * CONTROL_PERIOD_S
        self.clock.sleep_until(boundary)
        return self._observe(boundary)

    def send_hold(self) -> None:
        self.endpoint.hold()

    def stop_motion(self, reason: str) -> None:
        self.endpoint.stop()
        self._diag.setdefault("stop_reason", reason)

    def abort(self, reason: str) -> None:
        self.stop_motion(reason)
        self._fault = self._fault or "aborted"
        self._last_trial_fault = self._fault

    def ground_truth(self):
        return None

    def diagnostics(self) -> dict:
        now = time.monotonic_ns()
        t0 = self.clock.t0_ns
        egm = self.endpoint.snapshot()
        egm_delta = {k: egm[k] - self._egm_at_reset.get(k, 0) for k in egm}
        mon = self.endpoint.monitor
        track = self._track_at_head()
        d = dict(self._diag)
        rel, fit = self.tracker.release, self.tracker.release_fit
        if rel is not None:
            def finite(v: np.ndarray) -> list | None:
                return v.tolist() if np.all(np.isfinite(v)) else None
            # the throw that flew: the track flown back to the release (TrackerClient.release_fit),
            # else the RELEASE frame's own numbers; ``frame``: that frame as the tracker sent it
            frame = {"position": finite(rel.position), "velocity": finite(rel.velocity)}
            d["measured_release"] = {**(frame if fit is None else {"position": fit.position.tolist(),
                                                                   "velocity": fit.velocity.tolist()}),
                                     "source": "release_frame" if fit is None else "track",
                                     "fit_from_s": None if fit is None else fit.from_s,
                                     "frame": frame, "stamp_s": (rel.stamp_ns - t0) * 1e-9}
        d.update({
            "egm": egm_delta,
            "watchdog": {"trips": mon.trips, "anomalies": dict(mon.counts), "fault": mon.fault,
                         "events": [[(t - t0) * 1e-9, kind] for t, kind in mon.events[:200]]},
            "tracker": dict(self.tracker.counters),
            "sensor": dict(self.sensor.counters),
            "fault": self._fault,
            "thrower_ack_s": self.thrower.last_ack_s,
            "diagnostics_at_s": (now - t0) * 1e-9,
            "track": track.as_record() if track is not None else None,
        })
        if self.cell is not None and self._throw is not None:
            # the emulated world's ball of this throw (hardware.emulate.world draws the same), as
            # sim records it; a real cell's ball has no such record
            t = self._throw
            ball = draw_trial_ball(self.ball, trial_rng(t.seed, t.thrower, t.trial, STREAM_BALL_AERO))
            d["ball_aero"] = {"drag_coefficient": ball.drag_coefficient, "lift_scale": ball.lift_scale,
                              "drag_scale": 1.0}
            emu = self.cfg.emulator  # the emulated servo, keyed as sim's extra.timing.actuator
            d["emulated_pocket"] = emu.pocket_model  # what a catch means here (reports' parity section)
            d["timing"] = {"actuator": {"model": "emulator", "dead_time_s": emu.dead_time_s,
                                        "bandwidth_hz": emu.bandwidth_hz, "damping": emu.damping,
                                        "jerk_limit_scale": emu.jerk_limit_scale,
                                        "acceleration_limit_scale": emu.acceleration_limit_scale}}
        if self._fault is not None:
            self._last_trial_fault = self._fault
        else:
            self._last_trial_fault = None
        return d

    def contact_evidence(self) -> ContactEvidence:
        """A rim hit by the tracker's track (:mod:`hardware.track`): struck at its closest
        approach to the head when the ball turned back out there, the catch sensor silent."""
        track = self._track_at_head()
        if track is None or track.struck_head is not True:
            return ContactEvidence()
        return ContactEvidence(frame_struck_s=track.closest_t_s)

    def _track_at_head(self) -> TrackAtHead | None:
        """The tracker's track at the head (:mod:`hardware.track`): the rim-hit evidence, computed
        once per trial state (the record's ``diagnostics`` and the loop's ``contact_evidence`` both
        ask for it after the trial: one FK pass over its ticks, not two)."""
        if not self._ticks:
            return None
        det = self.tracker.detections
        key = (len(self._ticks), len(det), self._sensor_saw_ball)  # the cache is cleared at reset
        if self._track_cache is not None and self._track_cache[0] == key:
            return self._track_cache[1]
        poses = [self.robot.fk(q) for _, q in self._ticks]
        track = track_at_head(np.array([t for t, _ in det]), np.array([p for _, p in det]).reshape(-1, 3),
                             np.array([t for t, _ in self._ticks]), np.array([p for p, _ in poses]),
                             np.array([r[:, 1] for _, r in poses]), self._sensor_saw_ball)
        self._track_cache = (key, track)
        return track

    def close(self) -> None:
        try:
            self.endpoint.stop()
            time.sleep(3 * self.cfg.egm.period_s)  # a few hold replies before the socket goes
            if self.rws is not None:
                self.rws.stop_async().join(self.cfg.rws.timeout_s)
                self.rws.close()
        finally:
            self.endpoint.close()
            self.tracker.close()
            self.sensor.close()
            self.thrower.close()
            if self.cell is not None:
                self.cell.close()
                self.cell = None
            if hasattr(self, "_switch_interval"):
                sys.setswitchinterval(self._switch_interval)

    # -- the lifecycle steps ----------------------------------------------------------------------
    def _await_stream(self) -> None:
        def live():
            state, _ = self.endpoint.link()
            if state == LinkState.FAULT:  # e.g. a stream that stopped and restarted: start afresh
                self.endpoint.new_trial()
                return False
            fb = self.endpoint.feedback()
            return state == LinkState.OK and fb is not None and fb.mci_running and fb.motors_on
        if not wait_until(live, self.cfg.egm.connect_timeout_s):
            fb = self.endpoint.feedback()
            state, fault = self.endpoint.link()
            if fb is None or state != LinkState.OK:
                raise CellStopped(f"no live EGM stream within backend.egm.connect_timeout_s="
                                  f"{self.cfg.egm.connect_timeout_s} s (link {state.value}, fault {fault})")
            raise ResetFault("gate:motors_on" if not fb.motors_on else "gate:egm_running",
                             "the robot is not ready for EGM motion")

    def _confirm_once(self) -> None:
        if self._confirmed:
            return
        prompt = (f"\nThe robot is about to move (speed scale {self.cfg.safety.speed_scale}). "
                  f"Type {CONFIRM_WORD} to allow motion: ")
        try:
            answer = input(prompt) if sys.stdin is not None and sys.stdin.isatty() else ""
        except EOFError:
            answer = ""
        if answer.strip() != CONFIRM_WORD:
            raise CellStopped(f"backend.confirm: motion not confirmed (typed {answer.strip()!r}; "
                              "run interactively, or set backend.confirm=false only for an emulated cell)")
        self._confirmed = True

    def _home(self) -> None:
        fb = self.endpoint.feedback()
        q0 = np.clip(fb.q, self.limits.q_lo, self.limits.q_hi)
        home = np.clip(self.robot.home, self.limits.q_lo, self.limits.q_hi)
        qd_max = self.limits.qd_max * self.cfg.home_speed_scale
        t_start = time.monotonic()
        tick = t_start
        done = False
        while not done:
            q, qd, done = smooth_move(q0, home, qd_max, time.monotonic() - t_start)
            self.endpoint.set_command(q, qd)
            self._check_link("homing")
            tick += CONTROL_PERIOD_S
            time.sleep(max(0.0, tick - time.monotonic()))
        tol = self.cfg.home_tolerance

        def settled() -> bool:
            self.endpoint.set_command(home, np.zeros(N_JOINTS))
            f = self.endpoint.feedback()
            return bool(np.max(np.abs(f.q - home)) < tol and np.max(np.abs(f.qd)) < tol)
        if not wait_until(settled, self.cfg.home_timeout_s, poll_s=CONTROL_PERIOD_S):
            raise ResetFault("home_timeout", f"not within {tol} of home after {self.cfg.home_timeout_s} s")
        self._check_link("homing")

    def _check_link(self, during: str) -> None:
        state, fault = self.endpoint.link()
        if state == LinkState.FAULT:
            raise ResetFault(fault or "egm_fault", f"EGM link fault while {during}")

    def not_ready(self) -> str | None:
        """Why the thrower must not fire now, or None (the interlock)."""
        fb = self.endpoint.feedback()
        state, fault = self.endpoint.link()
        if fb is None or state != LinkState.OK:
            return f"EGM link {state.value} ({fault})"
        if not (fb.motors_on and fb.mci_running):
            return "motors off or EGM not running"
        if np.max(np.abs(fb.q - self.robot.home)) > self.cfg.home_tolerance:
            return "the arm is not at home"
        if np.max(np.abs(fb.qd)) > self.cfg.home_tolerance:
            return "the arm is moving"
        return None

    def _throw_and_await_release(self, throw: ThrowSpec) -> None:
        try:
            self.thrower.arm(throw)
            self.tracker.flush()
            self.thrower.fire(self.not_ready)
        except ThrowerError as exc:
            raise ResetFault(exc.code, str(exc)) from None
        except InterlockError as exc:
            raise ResetFault("interlock", str(exc)) from None
        self._diag["thrower_ack_s"] = self.thrower.last_ack_s

        def released() -> bool:
            self.endpoint.set_command(self.robot.home, np.zeros(N_JOINTS))
            self.tracker.poll()
            return self.tracker.release is not None
        if not wait_until(released, self.cfg.release_timeout_s, poll_s=0.001):
            raise ResetFault("release_timeout", f"the tracker saw no release within {self.cfg.release_timeout_s} s")
        t0 = self.tracker.release.stamp_ns
        self.clock.start_at(t0)
        self.tracker.start_at(t0)
        self.endpoint.hold()

    def _observe(self, boundary_s: float | None = None) -> Observation:
        # the observation's time is when it is taken (the tick boundary in step), before the
        # polls below (~1 ms): so the trace samples every 75 Hz period, as sim's do, and the
        # catch rule's hold (20 samples at the period) means the same on both backends. The
        # ball estimate holds the frames published by the boundary (``boundary_s``, trial time)
        t = self.clock.now()
        fb = self.endpoint.feedback()
        state, link_fault = self.endpoint.link()
        cut = None if boundary_s is None or self.clock.t0_ns is None else self.clock.t0_ns + int(boundary_s * 1e9)
        ball = self.tracker.poll(cut)
        proximity = self.sensor.poll()
        now = time.monotonic_ns()
        fault = self._fault or link_fault
        if fault is None and fb is not None and not (fb.motors_on and fb.mci_running):
            fault = "motors_off" if not fb.motors_on else "egm_stopped"
        fault = fault or self.tracker.check_lost(now) or self.sensor.check_lost(now)
        if fault is not None and self._fault is None:
            self._fault = fault
            self.endpoint.stop()
        t0 = self.clock.t0_ns
        q = fb.q if fb is not None else self.robot.home.copy()
        if fb is not None:
            self._ticks.append((t, q))
        self._sensor_saw_ball |= bool(proximity)
        return Observation(
            t=t, q=q, qd=fb.qd if fb is not None else np.zeros(N_JOINTS),
            joint_stamp=(fb.stamp_ns - t0) * 1e-9 if fb is not None else -math.inf,
            ball=ball, proximity=bool(proximity), fault=fault,
        )


def emulated_config(cfg: HardwareConfig) -> HardwareConfig:
    """``cfg`` pointed at loopback with ephemeral harness ports (the emulators' side is set later)."""
    return dataclasses.replace(
        cfg,
        egm=dataclasses.replace(cfg.egm, bind_host="127.0.0.1", port=_free_udp_port(), robot_host="127.0.0.1"),
        tracker=dataclasses.replace(cfg.tracker, bind_host="127.0.0.1", port=_free_udp_port(), source_host="127.0.0.1"),
        rws=dataclasses.replace(cfg.rws, url="http://127.0.0.1:1"),
        confirm=False,
    )


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def open_cell(cfg: HardwareConfig, ball: BallParams, robot) -> CellBackend:
    """Build and connect the cell (starting the emulators first when ``cfg.emulated``)."""
    cell = None
    if cfg.emulated:
        from hardware.emulate.cell import EmulatedCell

        cfg = emulated_config(cfg)
        inner = CellBackend(cfg, ball, robot)
        inner.open_sockets()
        try:
            cell = EmulatedCell(cfg.emulator, ("127.0.0.1", inner.endpoint.port), ("127.0.0.1", inner.tracker.port),
                                robot.home, ball, cfg.egm.period_s, rws=cfg.rws.enabled)
        except BaseException:
            inner.endpoint.close()
            inner.tracker.close()
            raise
        cfg = dataclasses.replace(
            cfg, sensor=dataclasses.replace(cfg.sensor, url=cell.sensor_url),
            thrower=dataclasses.replace(cfg.thrower, host="127.0.0.1", port=cell.thrower_port),
            rws=dataclasses.replace(cfg.rws, url=cell.rws_url or cfg.rws.url),
        )
        inner.cfg = cfg
        inner.sensor = CatchSensor(cfg.sensor)
        inner.thrower = ThrowerTrigger(cfg.thrower)
        inner.rws = RwsSession(cfg.rws) if cfg.rws.enabled else None
        inner.cell = cell
    else:
        inner = CellBackend(cfg, ball, robot)
        inner.open_sockets()
    try:
        inner.open_devices()
    except BaseException:
        inner.close()
        raise
    return inner


class HardwareBackend(SafetySupervisor):
    """``backend=hardware``: the cell inside the safety supervisor (implements Backend)."""

    def __init__(self, cfg: HardwareConfig | None = None, ball: BallParams | None = None, robot=None):
        cfg = cfg or HardwareConfig()
        robot = robot or load_robot()
        inner = open_cell(cfg, ball or BallParams(), robot)
        super().__init__(inner, robot, cfg.safety)
