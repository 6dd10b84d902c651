"""The emulated tracker on loopback: each frame sees the ball where it is at the frame's own
mid-exposure stamp (not a world step later), the first frame of a throw is the release, and the
thrower's ``arm`` takes the previous throw's ball out of the world (a caught ball must not sit in
the next throw's pocket sensor)."""

import dataclasses
import socket
import time

import numpy as np
import pytest

from harness.ball import BallParams, rk4_step

from hardware.emulate import bus
from hardware.emulate.cell import await_ready, spawn
from hardware.tracker.datagram import unpack

RELEASE_P = [3.9, 0.0, 0.7]
RELEASE_V = [-4.4, 0.2, 4.6]
SPIN = [0.0, -20.0, 0.0]


def _flight(times_s: list[float]) -> list[np.ndarray]:
    """The nominal ball's positions (3,) at ascending ``times_s`` after the release (0.5 ms RK4)."""
    p, v, ball, t, out = np.array(RELEASE_P), np.array(RELEASE_V), BallParams(), 0.0, []
    for target in times_s:
        n = max(1, int(np.ceil((target - t) / 5e-4)))
        for _ in range(n):
            p, v = rk4_step(p, v, np.array(SPIN), (target - t) / n, ball)
        t = target
        out.append(p.copy())
    return out


def _frames(sock: socket.socket, seconds: float) -> list:
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            data, _ = sock.recvfrom(65536)
        except socket.timeout:
            continue
        out.append(unpack(data))
    return out


# a real-time loopback test on a shared 2-core machine: a stalled emulator process is the machine
@pytest.mark.realtime
@pytest.mark.flaky(reruns=2, reruns_delay=1)
def test_tracker_frames_see_the_ball_at_their_exposure_stamp():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.05)
    world = await_ready("tracker", spawn("tracker", {
        "tracker_addr": ["127.0.0.1", rx.getsockname()[1]], "rate_hz": 125.0, "latency_s": 0.006,
        "noise_m": 0.0, "dropout": 0.0, "seed": 0, "ball": dataclasses.asdict(BallParams()), "bus_addrs": []}, 30.0))
    tx = bus.udp_socket()
    addr = ("127.0.0.1", world.ports["bus"])
    try:
        t_rel = time.monotonic_ns()
        bus.send(tx, addr, {"kind": "release", "t_ns": t_rel, "p": RELEASE_P, "v": RELEASE_V, "spin": SPIN})
        frames = [f for f in _frames(rx, 0.35) if f.has_ball]
        t_clear = time.monotonic_ns()
        bus.send(tx, addr, {"kind": "clear"})
        after_clear = [f for f in _frames(rx, 0.15) if f.exposure_ns > t_clear + 20_000_000]  # 20 ms for the bus
    finally:
        world.stop()
        tx.close()
        rx.close()
    assert len(frames) > 30
    assert frames[0].is_release and not any(f.is_release for f in frames[1:])
    truth = _flight([(f.exposure_ns - t_rel) * 1e-9 for f in frames])
    errors = [np.linalg.norm(f.position - p) for f, p in zip(frames, truth)]
    assert max(errors) < 1e-4  # m; a frame a 2 ms world step late is ~13 mm off at this speed
    assert after_clear and not any(f.has_ball for f in after_clear)


def _open_client():
    """An open TrackerClient on a free loopback port and a UDP socket to send it datagrams."""
    from hardware.backend import _free_udp_port
    from hardware.config import TrackerConfig
    from hardware.tracker.client import TrackerClient

    # stale_s at its maximum: these tests stamp frames from one t_rel taken before they send, and on a
    # loaded machine the default 50 ms passes before the client reads them (CI-like run at load 6
    # dropped every frame as stale); what they pin is the order of fusing, not the staleness rule.
    client = TrackerClient(TrackerConfig(bind_host="127.0.0.1", port=_free_udp_port(), source_host="127.0.0.1",
                                         stale_s=1.0), BallParams())
    client.open()
    return client, socket.socket(socket.AF_INET, socket.SOCK_DGRAM)


def test_tracker_client_fuses_the_release_frame_at_t0():
    """The backend starts the trial clock on the RELEASE frame, after the client has read it: that
    frame still enters the track (at t = 0, as sim's first frame does), then the later ones."""
    from hardware.tracker.datagram import FLAG_BALL, FLAG_RELEASE, TrackerDatagram, pack

    client, tx = _open_client()
    t_rel = time.monotonic_ns()
    times = [0.0, 0.008, 0.016, 0.024]
    truth = _flight(times[1:])

    def send(seq: int, t_s: float, p, flags: int) -> None:
        d = TrackerDatagram(seq=seq, flags=flags, n_views=2, exposure_ns=t_rel + int(t_s * 1e9), publish_ns=t_rel,
                            position=np.asarray(p, float), velocity=np.asarray(RELEASE_V, float),
                            covariance=np.eye(6) * 0.003**2)  # the emulator's default noise
        tx.sendto(pack(d), ("127.0.0.1", client.port))
    try:
        send(1, 0.0, RELEASE_P, FLAG_BALL | FLAG_RELEASE)
        deadline = time.monotonic() + 1.0
        while client.release is None and time.monotonic() < deadline:
            client.poll()
        assert client.release is not None and client.release.stamp_ns == t_rel, client.counters
        client.start_at(client.release.stamp_ns)
        for k, (t_s, p) in enumerate(zip(times[1:], truth), start=2):
            send(k, t_s, p, FLAG_BALL)
        time.sleep(0.01)  # (read within the client's staleness of every frame's exposure)
        est = client.poll()
    finally:
        tx.close()
        client.close()
    assert client.counters["fused"] == 4  # the release frame and the three after it
    assert est.stamp == times[-1]


def test_tracker_client_fuses_only_frames_published_by_the_tick():
    """``poll(published_by_ns)``: a frame the tracker published after the tick's boundary waits
    for the next poll (a late poll does not see the future, as sim's estimate(t) does not), and
    a RELEASE frame without a detection still marks the release."""
    from hardware.tracker.datagram import FLAG_BALL, FLAG_RELEASE, TrackerDatagram, pack

    client, tx = _open_client()
    t_rel = time.monotonic_ns()
    times = [0.008, 0.016, 0.024, 0.032]

    def send(seq: int, t_s: float, p, flags: int) -> None:
        d = TrackerDatagram(seq=seq, flags=flags, n_views=2 if flags & FLAG_BALL else 0,
                            exposure_ns=t_rel + int(t_s * 1e9), publish_ns=t_rel + int((t_s + 0.006) * 1e9),
                            position=np.asarray(p, float), velocity=np.full(3, np.nan),
                            covariance=np.eye(6) * 0.003**2)
        tx.sendto(pack(d), ("127.0.0.1", client.port))
    try:
        send(1, 0.0, [np.nan] * 3, FLAG_RELEASE)  # the release frame detected nothing
        deadline = time.monotonic() + 1.0
        while client.release is None and time.monotonic() < deadline:
            client.poll()
        assert client.release is not None and client.release.stamp_ns == t_rel
        client.start_at(t_rel)
        for k, (t_s, p) in enumerate(zip(times, _flight(times)), start=2):
            send(k, t_s, p, FLAG_BALL)
        time.sleep(0.01)
        cut = t_rel + int(0.0305 * 1e9)  # frames 2 and 3 (published at 14 and 22 ms), not 30 / 38 ms
        first = client.poll(cut)
        fused_first = client.counters["fused"]
        est = client.poll(t_rel + int(0.040 * 1e9))
    finally:
        tx.close()
        client.close()
    assert fused_first == 3 and first.stamp == times[2]  # 3 frames published by 30.5 ms: the track starts
    assert client.counters["fused"] == 4 and est.stamp == times[-1]


def test_tracker_client_drops_a_frame_older_than_stale_s_on_arrival():
    """A frame whose exposure is older than ``tracker.stale_s`` when it arrives is counted and not
    used, even a RELEASE frame (stamps 0.5 s in the past: stale on any machine)."""
    from hardware.backend import _free_udp_port
    from hardware.config import TrackerConfig
    from hardware.tracker.client import TrackerClient
    from hardware.tracker.datagram import FLAG_BALL, FLAG_RELEASE, TrackerDatagram, pack

    client = TrackerClient(TrackerConfig(bind_host="127.0.0.1", port=_free_udp_port(), source_host="127.0.0.1",
                                         stale_s=0.05), BallParams())
    client.open()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    old = time.monotonic_ns() - 500_000_000
    try:
        d = TrackerDatagram(seq=1, flags=FLAG_BALL | FLAG_RELEASE, n_views=2, exposure_ns=old, publish_ns=old,
                            position=np.asarray(RELEASE_P, float), velocity=np.asarray(RELEASE_V, float),
                            covariance=np.eye(6) * 0.003**2)
        tx.sendto(pack(d), ("127.0.0.1", client.port))
        deadline = time.monotonic() + 2.0
        while client.counters["stale"] == 0 and time.monotonic() < deadline:
            client.poll()
    finally:
        tx.close()
        client.close()
    assert client.counters["stale"] == 1 and client.release is None


def test_the_measured_release_is_the_track_flown_back():
    """The stereo tracker's RELEASE frame carries no velocity (and may detect nothing): the client's
    ``release_fit`` is the track's estimate 0.1 s after the release flown back to it by the ball
    model, so a recorded throw replays with the velocity that flew (tracker noise 1 mm per frame)."""
    from hardware.config import TrackerConfig
    from hardware.tracker.client import RELEASE_FIT_S, TrackerClient
    from hardware.tracker.datagram import FLAG_BALL, FLAG_RELEASE, TrackerDatagram, pack

    from hardware.backend import _free_udp_port

    client = TrackerClient(TrackerConfig(bind_host="127.0.0.1", port=_free_udp_port(), source_host="127.0.0.1",
                                         stale_s=1.0), BallParams())  # frames sent at once, stamped up to 0.14 s
    client.open()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = np.random.default_rng(3)
    times = [k * 0.008 for k in range(18)]
    t_rel = time.monotonic_ns() - int(times[-1] * 1e9)
    try:
        for k, (t_s, p) in enumerate(zip(times, _flight(times)), start=1):
            noisy = p + rng.normal(0.0, 0.001, 3)
            d = TrackerDatagram(seq=k, flags=FLAG_BALL | (FLAG_RELEASE if k == 1 else 0), n_views=2,
                                exposure_ns=t_rel + int(t_s * 1e9), publish_ns=t_rel + int(t_s * 1e9),
                                position=noisy, velocity=np.full(3, np.nan), covariance=np.eye(6) * 0.001**2)
            tx.sendto(pack(d), ("127.0.0.1", client.port))
            if k == 1:
                deadline = time.monotonic() + 1.0
                while client.release is None and time.monotonic() < deadline:
                    client.poll()
                client.start_at(client.release.stamp_ns)
        time.sleep(0.01)
        client.poll()
    finally:
        tx.close()
        client.close()
    assert np.all(np.isnan(client.release.velocity))  # what the RELEASE frame said
    fit = client.release_fit
    assert fit is not None and RELEASE_FIT_S <= fit.from_s < RELEASE_FIT_S + 0.008
    # the flight had spin (Magnus) the fit does not know: a few cm/s
    assert np.linalg.norm(fit.velocity - RELEASE_V) < 0.08 and np.linalg.norm(fit.position - RELEASE_P) < 0.005
