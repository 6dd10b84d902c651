"""Safety layer: the limit filter, the link watchdog, and the supervisor that wraps any Backend.

Three pieces, pure core first:

* :func:`limit_filter` -- a pure function applied to every command before it goes on the wire
  (by :class:`SafetySupervisor` at 75 Hz against the previous command, and by the EGM endpoint
  at 250 Hz on each interpolated setpoint, the last step before encoding). In order:
  acceleration clamp against the previous command, velocity clamp, position step clamp
  (|q - q_prev| <= v_max dt), position clamp ``limit_margin`` (1 %) of each joint's range inside
  the URDF limits and the rail travel, braking (the speed toward a limit is at most
  sqrt(2 a_max d), so the joint can stop before it), and the workspace: the head origin by FK
  inside a box, else the previous position with zero speed. Position, velocity and workspace are
  hard limits; the acceleration clamp gives way only to braking or the workspace stop (stopping
  is always allowed). A NaN, an infinity or a wrong shape is a :class:`CommandFault`: never
  clamped into something plausible.
* :class:`LinkMonitor` -- the watchdog of a real-time link. Feedback older than
  ``watchdog_periods`` periods -> HOLD; older than ``timeout_s`` -> latched fault; link anomalies
  (late, out-of-order, duplicate, undecodable, wrong source) and watchdog trips counted in a
  sliding window, ``anomaly_limit`` of one kind -> latched fault with that kind's code.
* :class:`SafetySupervisor` -- wraps any :class:`harness.protocols.Backend`: hold-by-default,
  gates (motors on, EGM running), the 75 Hz limit filter, faults as observations, and a stop
  sequence (:meth:`SafetySupervisor.stop`) run on ``abort``, on every exception escaping a call,
  on SIGINT/SIGTERM and at interpreter exit, so the program never ends with a nonzero velocity
  reference. A SIGKILL cannot be caught: then the robot's own EGM ``CommTimeout`` stops it
  (tests/test_hardware_stop.py kills the harness to show it).
"""

from __future__ import annotations

import atexit
import enum
import signal
import threading
import time
import weakref
from collections import deque
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from harness.protocols import CONTROL_PERIOD_S, N_JOINTS, Command, ContactEvidence, Observation, ThrowSpec

from hardware.config import SafetyConfig


class CommandFault(ValueError):
    """A command that must not be sent (NaN, infinity, wrong shape). ``code`` names the fault."""

    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code


@dataclass(frozen=True)
class SafetyLimits:
    """Hard limits of the filter. Arrays (7,) in the joint order of harness.protocols."""

    q_lo: np.ndarray  # m | rad, already ``limit_margin`` inside the URDF limits and the rail travel
    q_hi: np.ndarray
    qd_max: np.ndarray  # m/s | rad/s, URDF limits x speed_scale
    qdd_max: np.ndarray  # m/s^2 | rad/s^2 (robot.yaml)
    box_lo: np.ndarray  # (3,) head-origin workspace box, world m
    box_hi: np.ndarray

    @classmethod
    def from_robot(cls, robot, cfg: SafetyConfig) -> "SafetyLimits":
        span = robot.q_max - robot.q_min
        lo = robot.q_min + cfg.limit_margin * span
        hi = robot.q_max - cfg.limit_margin * span
        lo[0] = max(lo[0], -cfg.rail_travel_m)
        hi[0] = min(hi[0], cfg.rail_travel_m)
        return cls(
            q_lo=lo, q_hi=hi,
            qd_max=np.asarray(robot.qd_max, dtype=float) * cfg.speed_scale,
            qdd_max=np.asarray(robot.qdd_max, dtype=float).copy(),
            box_lo=np.array([cfg.workspace_x_min_m, cfg.workspace_y_min_m, cfg.workspace_z_min_m]),
            box_hi=np.array([cfg.workspace_x_max_m, cfg.workspace_y_max_m, cfg.workspace_z_max_m]),
        )

    def in_workspace(self, head_pos: np.ndarray) -> bool:
        return bool(np.all(head_pos >= self.box_lo) and np.all(head_pos <= self.box_hi))


class Clamp(str, enum.Enum):
    ACCELERATION = "acceleration"
    VELOCITY = "velocity"
    STEP = "step"
    POSITION = "position"
    BRAKING = "braking"
    WORKSPACE = "workspace"


@dataclass(frozen=True)
class FilteredCommand:
    q: np.ndarray  # (7,)
    qd: np.ndarray  # (7,)
    clamps: frozenset[Clamp]  # which stages changed the command (empty: passed unchanged)


def check_command(q, qd) -> tuple[np.ndarray, np.ndarray]:
    """Shape and finiteness; raises :class:`CommandFault` (``command_shape`` / ``command_nan``)."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    if q.shape != (N_JOINTS,) or qd.shape != (N_JOINTS,):
        raise CommandFault("command_shape", f"q and qd must have shape ({N_JOINTS},), got {q.shape} and {qd.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
        raise CommandFault("command_nan", f"non-finite command q={q.tolist()} qd={qd.tolist()}")
    return q, qd


def limit_filter(q, qd, prev_q: np.ndarray, prev_qd: np.ndarray, dt: float, limits: SafetyLimits,
                 fk: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
                 accel_dt: float | None = None) -> FilteredCommand:
    """The command (q, qd) made safe against the previous one (prev_q, prev_qd), ``dt`` s earlier.

    ``accel_dt`` (default ``dt``): the time (s) over which the velocity changed from ``prev_qd``
    to ``qd`` for the acceleration clamp -- at 250 Hz, a new 75 Hz command's velocity step was
    made over the command interval, not over the last EGM cycle. ``prev_q`` must itself satisfy
    the limits (it is what was sent before). See the module docstring for the stages; raises
    :class:`CommandFault` for non-finite or mis-shaped input."""
    q, qd = check_command(q, qd)
    clamps: set[Clamp] = set()
    dv = limits.qdd_max * (dt if accel_dt is None else accel_dt)
    out_qd = np.clip(qd, prev_qd - dv, prev_qd + dv)
    if np.any(out_qd != qd):
        clamps.add(Clamp.ACCELERATION)
    v = np.clip(out_qd, -limits.qd_max, limits.qd_max)
    if np.any(v != out_qd):
        clamps.add(Clamp.VELOCITY)
    step = limits.qd_max * dt
    out_q = np.clip(q, prev_q - step, prev_q + step)
    if np.any(out_q != q):
        clamps.add(Clamp.STEP)
    pq = np.clip(out_q, limits.q_lo, limits.q_hi)
    if np.any(pq != out_q):
        clamps.add(Clamp.POSITION)
    room = np.where(v > 0, limits.q_hi - pq, pq - limits.q_lo)
    v_stop = np.sqrt(2.0 * limits.qdd_max * np.maximum(room, 0.0))
    braked = np.sign(v) * np.minimum(np.abs(v), v_stop)
    if np.any(braked != v):
        clamps.add(Clamp.BRAKING)
    head, _ = fk(pq)
    if not limits.in_workspace(head):
        clamps.add(Clamp.WORKSPACE)
        pq, braked = np.array(prev_q, dtype=float), np.zeros(N_JOINTS)
    return FilteredCommand(q=pq, qd=braked, clamps=frozenset(clamps))


# --------------------------------------------------------------------------------------------
# watchdog


class LinkState(str, enum.Enum):
    OK = "ok"
    HOLD = "hold"  # feedback too old to extrapolate a command against: hold
    FAULT = "fault"  # latched; only a new trial's reset clears it


class LinkMonitor:
    """Watchdog of one real-time link; times are monotonic ns. Not thread-safe on its own: the
    owner calls it from one thread (the EGM endpoint's) or under its lock."""

    def __init__(self, name: str, period_s: float, watchdog_periods: int, timeout_s: float,
                 anomaly_limit: int, anomaly_window_s: float):
        self.name = name
        self.hold_after_ns = int(round(watchdog_periods * period_s * 1e9))
        self.timeout_ns = int(round(timeout_s * 1e9))
        self.anomaly_limit = int(anomaly_limit)
        self.window_ns = int(round(anomaly_window_s * 1e9))
        self.reset()

    def reset(self) -> None:
        self.last_feedback_ns: int | None = None
        self.fault: str | None = None
        self.fault_ns: int | None = None
        self.state = LinkState.OK
        self.trips = 0
        self.counts: dict[str, int] = {}
        self._recent: dict[str, deque[int]] = {}
        self.events: list[tuple[int, str]] = []  # (ns, "hold" | "resume" | "fault:<code>" | anomaly)

    def latch(self, code: str, now_ns: int) -> None:
        if self.fault is None:
            self.fault, self.fault_ns = code, now_ns
            self.state = LinkState.FAULT
            self.events.append((now_ns, f"fault:{code}"))

    def anomaly(self, kind: str, now_ns: int) -> None:
        """Count one anomaly; ``anomaly_limit`` of one kind within the window latches ``<name>_<kind>``."""
        self.counts[kind] = self.counts.get(kind, 0) + 1
        recent = self._recent.setdefault(kind, deque())
        recent.append(now_ns)
        while recent and now_ns - recent[0] > self.window_ns:
            recent.popleft()
        if len(self.events) < 1000:
            self.events.append((now_ns, kind))
        if len(recent) >= self.anomaly_limit:
            self.latch(f"{self.name}_{kind}", now_ns)

    def feedback(self, now_ns: int) -> None:
        self.last_feedback_ns = now_ns

    def check(self, now_ns: int) -> LinkState:
        if self.fault is not None:
            return LinkState.FAULT
        if self.last_feedback_ns is None:
            return LinkState.HOLD
        age = now_ns - self.last_feedback_ns
        if age > self.timeout_ns:
            self.latch(f"{self.name}_feedback_lost", now_ns)
            return LinkState.FAULT
        new = LinkState.HOLD if age > self.hold_after_ns else LinkState.OK
        if new != self.state:
            self.events.append((now_ns, new.value if new == LinkState.HOLD else "resume"))
            if new == LinkState.HOLD:
                self.trips += 1
                self.anomaly("watchdog", now_ns)
            self.state = new if self.fault is None else LinkState.FAULT
        return self.state


# --------------------------------------------------------------------------------------------
# the supervisor


_LIVE: "weakref.WeakSet[SafetySupervisor]" = weakref.WeakSet()
_HANDLERS_INSTALLED = False
_PREVIOUS_HANDLERS: dict[int, object] = {}


def _stop_all(reason: str) -> None:
    for sup in list(_LIVE):
        try:
            sup.stop(reason)
        except Exception:  # a stop must never prevent the next one
            pass


def _on_signal(signum, frame) -> None:
    _stop_all(f"signal {signal.Signals(signum).name}")
    prev = _PREVIOUS_HANDLERS.get(signum)
    if callable(prev):
        prev(signum, frame)
    elif signum == signal.SIGINT:
        raise KeyboardInterrupt
    else:
        raise SystemExit(128 + signum)


def _install_handlers() -> None:
    """SIGINT/SIGTERM run every live supervisor's stop sequence first (main thread only)."""
    global _HANDLERS_INSTALLED
    if _HANDLERS_INSTALLED or threading.current_thread() is not threading.main_thread():
        return
    for sig in (signal.SIGINT, signal.SIGTERM):
        _PREVIOUS_HANDLERS[sig] = signal.getsignal(sig)
        signal.signal(sig, _on_signal)
    atexit.register(_stop_all, "interpreter exit")
    _HANDLERS_INSTALLED = True


class SafetySupervisor:
    """Wraps any Backend (implements the Backend protocol itself).

    The inner backend may offer, beyond the protocol: ``gates() -> dict[str, bool]`` (every
    value must be True to move: e.g. motors_on, egm_running), ``send_hold()`` (hold at the
    measured position now) and ``stop_motion(reason)`` (the device-level stop: hold, then
    stop streaming). What is missing is skipped, so a simulator can be wrapped too.
    """

    def __init__(self, inner, robot, cfg: SafetyConfig | None = None):
        self.inner = inner
        self.robot = robot
        self.cfg = cfg or SafetyConfig()
        self.limits = SafetyLimits.from_robot(robot, self.cfg)
        self.name = inner.name
        self.physics_rate_hz = inner.physics_rate_hz
        self.clock = getattr(inner, "clock", None)
        self._prev: Command | None = None
        self._fault: str | None = None
        self._stopped = False
        self.clamp_counts: dict[str, int] = {}
        self.stops: list[str] = []
        _LIVE.add(self)
        _install_handlers()

    # -- Backend protocol -------------------------------------------------------------------
    def home(self) -> np.ndarray:
        return self.inner.home()

    def reset(self, throw: ThrowSpec) -> Observation:
        self._fault = None
        self._stopped = False
        self.clamp_counts = {}
        obs = self._guard(lambda: self.inner.reset(throw))
        # hold by default: the first command is the measured position at rest
        self._prev = Command(q=self.limits_clip(obs.q), qd=np.zeros(N_JOINTS))
        return self._checked(obs)

    def step(self, command: Command, compute_time_s: float = 0.0) -> Observation:
        if self._fault is not None or self._stopped:
            obs = self._guard(lambda: self.inner.step(self._hold_command(), compute_time_s))
            return obs if obs.fault is not None else replace(obs, fault=self._fault or "stopped")
        closed = self._closed_gates()
        if closed:
            return self._fault_now(f"gate_{closed[0]}", compute_time_s)
        try:
            f = limit_filter(command.q, command.qd, self._prev.q, self._prev.qd, CONTROL_PERIOD_S,
                             self.limits, self.robot.fk)
        except CommandFault as exc:
            return self._fault_now(exc.code, compute_time_s)
        for c in f.clamps:
            self.clamp_counts[c.value] = self.clamp_counts.get(c.value, 0) + 1
        safe = Command(q=f.q, qd=f.qd)
        obs = self._guard(lambda: self.inner.step(safe, compute_time_s))
        self._prev = safe
        return self._checked(obs)

    def abort(self, reason: str) -> None:
        self.stop(f"abort: {reason}")
        inner_abort = getattr(self.inner, "abort", None)
        if inner_abort is not None:
            inner_abort(reason)

    def ground_truth(self):
        return self.inner.ground_truth()

    def contact_evidence(self) -> ContactEvidence:
        return self.inner.contact_evidence()

    def diagnostics(self) -> dict:
        d = dict(self.inner.diagnostics())
        d["safety"] = {"clamps": dict(sorted(self.clamp_counts.items())), "fault": self._fault,
                       "stops": list(self.stops)}
        return d

    def close(self) -> None:
        try:
            self.stop("close")
        finally:
            _LIVE.discard(self)
            self.inner.close()

    # -- stop sequence ----------------------------------------------------------------------
    def stop(self, reason: str) -> None:
        """Hold at the measured position with zero velocity, then let the device stop streaming.
        Idempotent per trial; never raises for a device that is already gone."""
        if self._stopped:
            return
        self._stopped = True
        self.stops.append(reason)
        device_stop = getattr(self.inner, "stop_motion", None)
        if device_stop is not None:
            device_stop(reason)
        else:
            hold = getattr(self.inner, "send_hold", None)
            if hold is not None:
                hold()

    # -- internals --------------------------------------------------------------------------
    def limits_clip(self, q) -> np.ndarray:
        return np.clip(np.asarray(q, dtype=float), self.limits.q_lo, self.limits.q_hi)

    def _hold_command(self) -> Command:
        q = self._prev.q if self._prev is not None else self.limits_clip(self.inner.home())
        return Command(q=q, qd=np.zeros(N_JOINTS))

    def _closed_gates(self) -> list[str]:
        gates = getattr(self.inner, "gates", None)
        if gates is None:
            return []
        return [k for k, ok in gates().items() if not ok]

    def _fault_now(self, code: str, compute_time_s: float) -> Observation:
        self._fault = code
        self.stop(f"fault: {code}")
        obs = self._guard(lambda: self.inner.step(self._hold_command(), compute_time_s))
        return replace(obs, fault=obs.fault or code)

    def _checked(self, obs: Observation) -> Observation:
        if obs.fault is not None:
            if self._fault is None:
                self._fault = obs.fault
            self.stop(f"fault: {obs.fault}")
        return obs

    def _guard(self, call):
        try:
            return call()
        except BaseException as exc:
            self.stop(f"exception: {type(exc).__name__}: {exc}")
            raise


def wait_until(predicate: Callable[[], bool], timeout_s: float, poll_s: float = 0.002) -> bool:
    """Poll ``predicate`` until True or ``timeout_s`` passes (monotonic); returns the last value."""
    deadline = time.monotonic() + timeout_s
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll_s)
