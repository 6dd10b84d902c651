"""Whole trials against the loopback emulators, the fault matrix and the stop tests.

The cell here is configured as a real one would be (explicit hosts and ports), with a fault
proxy (hardware/faultproxy.py) between the emulated robot and the EGM endpoint and another in
front of the tracker client. Every loop is bounded; every process stops by itself."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from harness.ball import Predictor
from harness.loop import LoopConfig, RunIdentity, run_trial
from harness.metrics import hold_ticks
from harness.protocols import CONTROL_PERIOD_S, Command, ControllerStats
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger

from hardware.backend import CellStopped, HardwareBackend
from hardware.config import (EgmConfig, EmulatorConfig, HardwareConfig, RwsConfig, SensorConfig,
                             ThrowerLinkConfig, TrackerConfig)
from hardware.emulate.cell import EmulatedCell
from hardware.faultproxy import FaultProxy
from hardware.netcheck import HardwareConfigError

# Real-time loopback trials on a non-real-time, shared 2-core machine: a scheduling stall of the
# harness's EGM thread (an egm_late / feedback-lost fault the test did not inject) is the machine,
# not the code; such a test is re-run (at most twice) before it counts as failed.
pytestmark = [pytest.mark.realtime, pytest.mark.flaky(reruns=2, reruns_delay=1)]

ROBOT = load_robot()
LEDGER = make_ledger(ThrowerConfig(), 0, 12, ROBOT.workspace())
LOOP = LoopConfig(catch_source="proximity", time_limit_s=1.2)
IDENT = RunIdentity(0, "test", "mechanical", "hardware", "h")
PERIOD = 0.004


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def cell_config(cell: EmulatedCell, egm_port: int, tracker_port: int, **kw) -> HardwareConfig:
    return HardwareConfig(
        confirm=False, home_speed_scale=0.5,
        egm=EgmConfig(bind_host="127.0.0.1", port=egm_port, robot_host="127.0.0.1"),
        tracker=TrackerConfig(bind_host="127.0.0.1", port=tracker_port, source_host="127.0.0.1"),
        sensor=SensorConfig(url=cell.sensor_url),
        thrower=ThrowerLinkConfig(host="127.0.0.1", port=cell.thrower_port), **kw)


class Sway:
    """Moves the rail on a sine (nonzero velocity references) and calls ``trigger`` once at ``at_s``."""

    name = "sway"

    def __init__(self, at_s=None, trigger=None):
        self.at_s, self.trigger = at_s, trigger

    def reset(self, first):
        self.q0 = np.asarray(first.q, float).copy()
        self.fired = False
        self.last_obs = first

    def act(self, obs):
        self.last_obs = obs
        if self.trigger is not None and not self.fired and obs.t >= self.at_s:
            self.fired = True
            self.trigger()
        w, a = 2 * np.pi * 1.0, 0.05
        q, qd = self.q0.copy(), np.zeros(7)
        q[0] += a * np.sin(w * obs.t)
        qd[0] = a * w * np.cos(w * obs.t)
        return Command(q=q, qd=qd)

    def stats(self):
        return ControllerStats(mode="sway")

    def close(self):
        pass


@pytest.fixture(scope="module")
def rig():
    egm_port, tracker_port = _free_port(), _free_port()
    egm_proxy = FaultProxy(("127.0.0.1", egm_port), delay_s=0.03, max_s=300)
    tracker_proxy = FaultProxy(("127.0.0.1", tracker_port), max_s=300)
    cell = EmulatedCell(EmulatorConfig(), ("127.0.0.1", egm_proxy.port), ("127.0.0.1", tracker_proxy.port),
                        ROBOT.home, max_s=300)
    backend = HardwareBackend(cell_config(cell, egm_port, tracker_port), robot=ROBOT)
    yield backend, cell, egm_proxy, tracker_proxy
    backend.close()
    cell.close()
    egm_proxy.close()
    tracker_proxy.close()


def test_whole_trials_against_the_emulators(rig):
    backend, cell, *_ = rig
    rec, trace = run_trial(Sway(), backend, LEDGER[0], ROBOT, LOOP, IDENT)
    assert rec.outcome in ("missed", "dropped", "caught") and rec.n_ticks >= 80
    extra = json.loads(rec.extra)
    assert extra["fault"] is None and extra["egm"]["decode"] == 0
    meas, cmd = extra["measured_release"], extra["commanded_release"]
    assert np.linalg.norm(np.subtract(meas["position"], cmd["position"])) < 0.05  # the tracker saw this throw
    # the release a replay uses: the track flown back to it (its RELEASE frame has no velocity of its own)
    assert meas["source"] == "track" and np.linalg.norm(np.subtract(meas["velocity"], cmd["velocity"])) < 0.3
    assert extra["thrower_ack_s"] is not None and extra["thrower_ack_s"] < 0.5
    assert np.all(np.diff(trace.t) > 0) and abs(trace.t[-1] - 1.2) < 0.05  # paced on the wall clock
    # the rail followed the 75 Hz commands through EGM (measured vs commanded, emulator servo lag)
    assert np.ptp(trace.q[:, 0]) > 0.05
    time.sleep(0.1)  # no command after the trial: it goes stale (egm.command_stale_s) and the endpoint holds
    stats = cell.egm_stats()
    assert stats["history"][-1][1] == 0.0  # the robot is left with a zero velocity reference


def test_sqp_catches_against_the_emulators(rig):
    from controllers.sqp import SQPController
    from controllers.sqp.config import SQPConfig

    backend, *_ = rig
    ctl = SQPController(SQPConfig(), ROBOT, Predictor())
    try:
        runs = [run_trial(ctl, backend, LEDGER[i], ROBOT, LoopConfig(catch_source="proximity"), IDENT) for i in (1, 2)]
    finally:
        ctl.close()
    outcomes = [rec.outcome for rec, _ in runs]
    assert "caught" in outcomes and "fault" not in outcomes, [
        (rec.outcome, json.loads(rec.extra).get("fault"), json.loads(rec.extra).get("reset_error")) for rec, _ in runs]
    for rec, trace in runs:
        # observations are stamped at their tick (before the ~1 ms of polling), so the trace
        # samples every control period and the catch rule's hold (20 samples) is the loop's own:
        # a ball held until the loop stopped is scored caught, never "dropped"
        assert hold_ticks(float(np.median(np.diff(trace.t)))) == hold_ticks(CONTROL_PERIOD_S)
        held_to_the_end = bool(np.all(trace.proximity[-hold_ticks(CONTROL_PERIOD_S):]))
        assert rec.caught == held_to_the_end
        # the previous throw's ball is out of the pocket before this one is released
        assert not trace.proximity[:5].any()


# fault class -> the fault codes that name it (a latency fault is named by whichever check fires first)
EGM_FAULTS = {
    "drop": {"egm_feedback_lost"},
    "delay": {"egm_late", "egm_feedback_lost"},
    "jitter": {"egm_late", "egm_out_of_order", "egm_feedback_lost", "egm_watchdog"},
    "reorder": {"egm_out_of_order"},
    "duplicate": {"egm_duplicate"},
    "truncate": {"egm_decode"},
    "garbage": {"egm_decode"},
    "wrong_source": {"egm_wrong_source"},
    "kill": {"egm_feedback_lost"},
}


@pytest.mark.parametrize("fault", sorted(EGM_FAULTS))
def test_egm_fault_matrix_safe_stop(rig, fault):
    backend, cell, egm_proxy, _ = rig
    egm_proxy.set_fault("none")
    ctl = Sway(at_s=0.3, trigger=lambda: egm_proxy.set_fault(fault))
    try:
        rec, trace = run_trial(ctl, backend, LEDGER[3], ROBOT, LOOP, IDENT)
        events = list(backend.inner.endpoint.monitor.events)
        injected = egm_proxy.fault_since_ns
        last_ref = backend.inner.endpoint.last_reference
        time.sleep(0.05)
        stats = None if fault == "kill" else cell.egm_stats()
    finally:
        egm_proxy.set_fault("none")
        time.sleep(0.1)  # datagrams still in flight in the proxy (delay, jitter) arrive and are dropped
    extra = json.loads(rec.extra)
    assert rec.outcome == "fault" and rec.n_ticks > 20  # recorded, not lost
    assert extra["fault"] in EGM_FAULTS[fault], extra["watchdog"]
    assert not np.any(last_ref[1])  # the endpoint's last velocity reference is zero
    decided = min(t for t, kind in events if t >= injected and (kind == "hold" or kind.startswith("fault")))
    if stats is not None:
        assert stats["history"][-1][1] == 0.0  # the robot's final velocity reference is zero
        first_hold = min(t for t, speed, _ in stats["history"] if t >= decided and speed == 0.0)
        assert first_hold - decided <= (PERIOD + 0.003) * 1e9, (first_hold - decided) / 1e6


@pytest.mark.parametrize("fault, codes", [("garbage", {"tracker_decode"}), ("drop", {"tracker_lost"})])
def test_tracker_faults_are_recorded(rig, fault, codes):
    backend, cell, _, tracker_proxy = rig
    ctl = Sway(at_s=0.2, trigger=lambda: tracker_proxy.set_fault(fault))
    try:
        rec, _ = run_trial(ctl, backend, LEDGER[4], ROBOT, LOOP, IDENT)
    finally:
        tracker_proxy.set_fault("none")
    assert rec.outcome == "fault" and json.loads(rec.extra)["fault"] in codes
    time.sleep(0.05)
    assert cell.egm_stats()["history"][-1][1] == 0.0


def test_kill_emulator_mid_trial_then_recover_or_stop(rig):
    backend, cell, *_ = rig
    ctl = Sway(at_s=0.3, trigger=cell.egm.kill)
    rec, _ = run_trial(ctl, backend, LEDGER[5], ROBOT, LOOP, IDENT)
    assert rec.outcome == "fault" and json.loads(rec.extra)["fault"] == "egm_feedback_lost"
    cell.restart_egm(q0=ctl.last_obs.q)  # the controller comes back where the robot stopped
    rec2, _ = run_trial(Sway(), backend, LEDGER[6], ROBOT, LOOP, IDENT)  # on_fault=continue: goes on
    assert rec2.outcome != "fault", json.loads(rec2.extra)
    # on_fault=stop: after a faulted trial the next reset stops the job cleanly
    import dataclasses

    inner = backend.inner
    inner.cfg = dataclasses.replace(inner.cfg, on_fault="stop")
    try:
        ctl = Sway(at_s=0.3, trigger=lambda: cell.egm_control({"cmd": "motors", "on": False}))
        rec3, _ = run_trial(ctl, backend, LEDGER[7], ROBOT, LOOP, IDENT)
        assert rec3.outcome == "fault" and json.loads(rec3.extra)["fault"] in ("gate:motors_on", "motors_off")
        with pytest.raises(CellStopped):
            backend.reset(LEDGER[8])
    finally:
        inner.cfg = dataclasses.replace(inner.cfg, on_fault="continue")
        cell.egm_control({"cmd": "motors", "on": True})
        inner._last_trial_fault = None


HARNESS_CHILD = r"""
import json, sys, numpy as np
from harness.protocols import Command
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger
from hardware.backend import HardwareBackend
from hardware.config import HardwareConfig, EgmConfig, TrackerConfig, SensorConfig, ThrowerLinkConfig
c = json.loads(sys.argv[1])
robot = load_robot()
be = HardwareBackend(HardwareConfig(confirm=False, egm=EgmConfig(bind_host="127.0.0.1", port=c["egm"], robot_host="127.0.0.1"),
    tracker=TrackerConfig(bind_host="127.0.0.1", port=c["tracker"], source_host="127.0.0.1"),
    sensor=SensorConfig(url=c["sensor"]), thrower=ThrowerLinkConfig(host="127.0.0.1", port=c["thrower"])), robot=robot)
obs = be.reset(make_ledger(ThrowerConfig(), 0, 1, robot.workspace())[0])
print("TRIAL", flush=True)
q0 = obs.q.copy()
for k in range(400):
    q = q0.copy(); qd = np.zeros(7); q[0] += 0.3 * obs.t; qd[0] = 0.3
    obs = be.step(Command(q=q, qd=qd))
"""


def test_killing_the_harness_mid_trial_stops_the_robot_within_comm_timeout():
    egm_port, tracker_port = _free_port(), _free_port()
    emu = EmulatorConfig(comm_timeout_s=0.1)
    cell = EmulatedCell(emu, ("127.0.0.1", egm_port), ("127.0.0.1", tracker_port), ROBOT.home, max_s=120)
    try:
        args = json.dumps({"egm": egm_port, "tracker": tracker_port, "sensor": cell.sensor_url, "thrower": cell.thrower_port})
        child = subprocess.Popen([sys.executable, "-c", HARNESS_CHILD, args], stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout.readline().strip() == "TRIAL"
            time.sleep(0.4)  # mid-trial, the rail moving at 0.3 m/s
            before = cell.egm_stats()
            assert abs(before["qd"][0]) > 0.1
            os.kill(child.pid, signal.SIGKILL)  # no handler, no stop sequence: the stream just ends
        finally:
            child.wait(timeout=10)
        time.sleep(0.5)
        after = cell.egm_stats()
        assert after["comm_timeouts"] >= 1 and not after["mci_running"]
        event = after["timeout_events"][-1]
        last_rx = max(t for t, _, _ in after["history"])
        assert (event["t_ns"] - last_rx) * 1e-9 <= emu.comm_timeout_s + 2 * PERIOD + 0.01
        assert max(abs(v) for v in after["qd"]) < 1e-3  # stopped
    finally:
        cell.close()


def test_hung_rws_fails_before_motion_and_never_blocks_the_stop_path():
    from hardware.rws import RwsSession

    egm_port, tracker_port = _free_port(), _free_port()
    cell = EmulatedCell(EmulatorConfig(), ("127.0.0.1", egm_port), ("127.0.0.1", tracker_port), ROBOT.home,
                        rws=True, rws_hang=True, max_s=60)
    try:
        rws = RwsConfig(enabled=True, url=cell.rws_url, timeout_s=0.3)
        t0 = time.monotonic()
        with pytest.raises(HardwareConfigError, match=r"backend\.rws\.url.*rws_timeout"):
            HardwareBackend(cell_config(cell, egm_port, tracker_port, rws=rws), robot=ROBOT)
        assert time.monotonic() - t0 < 3.0
        session = RwsSession(rws)
        t0 = time.monotonic()
        thread = session.stop_async()
        assert time.monotonic() - t0 < 0.05 and thread.is_alive()  # the stop path did not wait
        thread.join(1.0)
        assert not thread.is_alive()  # and the request itself timed out
    finally:
        cell.close()
