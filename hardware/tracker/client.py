"""Tracker client: datagrams -> the harness's ball estimate (:class:`harness.protocols.BallEstimate`).

Polled by the backend (each 75 Hz tick and while awaiting the release): it drains the socket,
drops and counts datagrams from another sender (``wrong_source``), undecodable or of another
version (``decode`` / ``version``), out of order or repeated (``out_of_order``: seq not newer),
and stale ones (``stale``: mid-exposure older than ``tracker.stale_s`` on arrival). Stamps are
converted to trial time with the release's CLOCK_MONOTONIC origin. The RELEASE frame and any
frame after it that arrives before the backend starts the trial clock (:meth:`TrackerClient.start_at`)
are kept and fused then, so the track starts with the release frame at t = 0, as sim's does. A
RELEASE frame without a detection (BALL clear: occluded or a dropout) still marks the release.

``tracker.fuse="filter"`` feeds each detection's position with the position block of its
covariance as the measurement noise into the harness's drag-aware EKF (the estimator the
simulator uses); ``"tracker"`` passes the tracker's own (p, v, covariance) through.

The throw that actually flew (:attr:`TrackerClient.release_fit`): the track's first estimate at
least ``RELEASE_FIT_S`` after the release, flown back to the release stamp by the harness's ball
model (:func:`harness.ball.integrate` backwards, the nominal ball, no spin), so a recorded throw has a
release velocity even when the tracker's RELEASE frame carries none (the stereo tracker's first
frame: its velocity is a difference of two frames), and one less noisy than a single frame's.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from harness.ball import BallParams, integrate
from harness.estimation import BallKalmanFilter, Measurement
from harness.protocols import BallEstimate

from hardware.config import TrackerConfig
from hardware.netcheck import bind_udp, resolve_host
from hardware.tracker.datagram import FLAG_OCCLUDED, TrackerDatagram, TrackerDecodeError, unpack

_SEQ_MOD = 2**32
RELEASE_FIT_S = 0.1  # s after the release: the estimate flown back to it (module docstring)


@dataclass(frozen=True)
class Release:
    """The throw as the tracker saw it leave the thrower."""

    stamp_ns: int  # mid-exposure of the RELEASE frame, CLOCK_MONOTONIC of this PC
    position: np.ndarray  # (3,) m (NaN: no detection in that frame)
    velocity: np.ndarray  # (3,) m/s (NaN: none)


@dataclass(frozen=True)
class ReleaseFit:
    """The release as the track tells it (module docstring): the ball at the release stamp."""

    position: np.ndarray  # (3,) m, world
    velocity: np.ndarray  # (3,) m/s
    from_s: float  # trial time of the estimate it was flown back from


class TrackerClient:
    def __init__(self, cfg: TrackerConfig, ball: BallParams, frame_rate_hz: float = 125.0):
        self.cfg = cfg
        self.source_ip = resolve_host("tracker.source_host", cfg.source_host)
        self._ball = ball
        self._filter = BallKalmanFilter(ball, frame_period_s=1.0 / frame_rate_hz)
        self._sock = None
        self.counters: dict[str, int] = {}
        self.new_trial()
        self._last_seq: int | None = None

    def open(self) -> None:
        self._sock = bind_udp("tracker", self.cfg.bind_host, self.cfg.port)

    @property
    def port(self) -> int:
        return self._sock.getsockname()[1]

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def new_trial(self) -> None:
        self.counters = {k: 0 for k in ("received", "detections", "no_ball", "wrong_source", "decode",
                                        "version", "out_of_order", "stale", "fused", "occluded")}
        self.release: Release | None = None
        self._fit_from: BallEstimate | None = None  # the estimate release_fit flies back
        self._release_fit: ReleaseFit | None = None
        self._t0_ns: int | None = None
        self._filter.reset()
        self._estimate: BallEstimate | None = None
        self._n_detections = 0
        self.detections: list[tuple[float, np.ndarray]] = []  # (trial time s, position (3,) m) fused
        self._held: list[tuple[TrackerDatagram, int]] = []  # (datagram, exposure ns) before start_at
        self._arrived: list[tuple[TrackerDatagram, int]] = []  # received, published after the last poll's cut
        self.last_datagram_ns: int | None = None
        self.fault: str | None = None

    def flush(self) -> None:
        """Discard everything queued (datagrams of a previous throw)."""
        while self._recv() is not None:
            pass
        self._arrived = []

    def start_at(self, t0_ns: int) -> None:
        """Trial time 0 = ``t0_ns`` (the release); fuses the frames held since the release."""
        self._t0_ns = t0_ns
        held, self._held = self._held, []
        for d, exposure_ns in held:
            self._fuse(d, exposure_ns)

    def _recv(self):
        try:
            return self._sock.recvfrom(65536)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:
            return None

    def poll(self, published_by_ns: int | None = None) -> BallEstimate | None:
        """Read everything queued; returns the newest estimate (None before a track).
        ``published_by_ns`` (CLOCK_MONOTONIC): use only the frames the tracker published by then
        (its publish stamp), keeping later ones for the next poll: the estimate of a control tick
        is what was known at the tick's boundary, as sim's ``estimate(t)`` is, however late in
        the tick the poll runs."""
        self._receive()
        ready, later = [], []
        for item in self._arrived:
            due = published_by_ns is None or item[0].publish_ns - self.cfg.clock_offset_ns <= published_by_ns
            (ready if due else later).append(item)
        self._arrived = later
        for d, exposure in ready:
            self._use(d, exposure)
        return self._estimate

    def _receive(self) -> None:
        """Drain the socket: checked datagrams join ``_arrived`` in arrival order."""
        c = self.counters
        while True:
            item = self._recv()
            if item is None:
                break
            data, addr = item
            now = time.monotonic_ns()
            c["received"] += 1
            if addr[0] != self.source_ip:
                c["wrong_source"] += 1
                continue
            try:
                d = unpack(data)
            except TrackerDecodeError as exc:
                c[exc.kind] += 1
                if exc.kind == "version":
                    self.fault = "tracker_version"
                elif c["decode"] >= self.cfg.decode_limit:
                    self.fault = self.fault or "tracker_decode"
                continue
            if self._last_seq is not None:
                ahead = (d.seq - self._last_seq) % _SEQ_MOD
                if ahead == 0 or ahead > _SEQ_MOD // 2:
                    c["out_of_order"] += 1
                    continue
            self._last_seq = d.seq
            exposure = d.exposure_ns - self.cfg.clock_offset_ns
            self.last_datagram_ns = now
            if now - exposure > self.cfg.stale_s * 1e9:
                c["stale"] += 1
                continue
            self._arrived.append((d, exposure))

    def _use(self, d: TrackerDatagram, exposure_ns: int) -> None:
        c = self.counters
        if d.is_release and self.release is None:  # the release, with or without a detection in its frame
            self.release = Release(exposure_ns, d.position.copy(), d.velocity.copy())
        if not d.has_ball:
            c["no_ball"] += 1
            c["occluded"] += bool(d.flags & FLAG_OCCLUDED)
            return
        c["detections"] += 1
        if self._t0_ns is None:
            if self.release is not None:  # the release frame and later: fused once the clock starts
                self._held.append((d, exposure_ns))
            return  # before the release nothing is fused (a ball at rest would seed a wrong track)
        self._fuse(d, exposure_ns)

    def _fuse(self, d: TrackerDatagram, exposure_ns: int) -> None:
        c = self.counters
        stamp = (exposure_ns - self._t0_ns) * 1e-9
        self._n_detections += 1
        self.detections.append((stamp, d.position.copy()))
        if self.cfg.fuse == "filter":
            self._filter.update(Measurement(stamp=stamp, z=d.position, R=d.covariance[:3, :3]))
            c["fused"] = self._filter.n_fused_total
            self._estimate = self._filter.estimate()
        else:
            self._estimate = BallEstimate(stamp=stamp, position=d.position, velocity=d.velocity,
                                          covariance=d.covariance, n_measurements=self._n_detections)
        e = self._estimate
        if (self._fit_from is None and e is not None and e.stamp >= RELEASE_FIT_S
                and np.all(np.isfinite(e.position)) and np.all(np.isfinite(e.velocity))):
            self._fit_from = e  # flown back when asked (release_fit), after the trial: ~30 ms, not in a tick

    @property
    def release_fit(self) -> ReleaseFit | None:
        """The release as the track tells it (module docstring); None before the track reaches
        ``RELEASE_FIT_S``. Computed on first use (the backend asks after the trial)."""
        e = self._fit_from
        if e is not None and self._release_fit is None:
            back = integrate(e.position, e.velocity, np.zeros(3), [-e.stamp], self._ball)
            self._release_fit = ReleaseFit(back.position[0], back.velocity[0], float(e.stamp))
        return self._release_fit

    def check_lost(self, now_ns: int) -> str | None:
        """``tracker_lost`` once no datagram arrived for ``tracker.lost_s``; else the latched fault."""
        if self.fault is None and self.last_datagram_ns is not None and now_ns - self.last_datagram_ns > self.cfg.lost_s * 1e9:
            self.fault = "tracker_lost"
        return self.fault
