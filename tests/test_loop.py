"""The trial loop against a scripted backend and controller: latency charging, deadline misses,
the foreground-time path, errors and faults as outcomes, the time-limit extension for a ball
still waiting for its hold decision, the wall-clock path (nothing charged, nothing replayed,
misses from stamps) and the lifecycle's abort on every exception."""

import time

import numpy as np
import pytest

from harness.clock import SimulatedClock, WallClock
from harness.loop import EpisodeResult, LoopConfig, RunIdentity, run_episode, run_trial
from harness.protocols import CONTROL_PERIOD_S, NO_CONTACT_EVIDENCE, Command, ControllerStats, GroundTruth, Observation, Outcome, ThrowSpec
from harness.robot import load_robot

ROBOT = load_robot()
IDENT = RunIdentity(seed=0, controller="fake", thrower="mechanical", backend="fake", config_hash="h")
THROW = ThrowSpec(0, "mechanical", 0, (3.9, 0.0, 0.7), (-4.5, 0.0, 4.6), (0.0, 0.0, 0.0), 0.0,
                  True, 0.7, 0.9, (0.3, 0.0, 1.2), "left")


class ScriptedBackend:
    """Ball enters the pocket at ``pocket_from`` s (forever); optional fault at ``fault_at``."""

    name = "fake"
    physics_rate_hz = 600.0

    def __init__(self, pocket_from=np.inf, fault_at=np.inf):
        self.pocket_from, self.fault_at = pocket_from, fault_at
        self.calls: list[tuple[Command, float]] = []
        self.aborts: list[str] = []
        self.clock = SimulatedClock()

    def home(self):
        return ROBOT.home.copy()

    def _obs(self):
        fault = "E42" if self.t >= self.fault_at - 1e-9 else None
        return Observation(self.t, ROBOT.home.copy(), np.zeros(7), self.t, None,
                           self.t >= self.pocket_from - 1e-9, fault)

    def reset(self, throw):
        self.k = 0
        self.t = 0.0
        self.clock.start()
        return self._obs()

    def step(self, command, compute_time_s=0.0):
        self.calls.append((command, compute_time_s))
        self.k += 1
        self.t = self.k * CONTROL_PERIOD_S
        self.clock.advance_to(self.t)
        return self._obs()

    def abort(self, reason):
        self.aborts.append(reason)

    def ground_truth(self):
        p, r = ROBOT.fk(ROBOT.home)
        return GroundTruth(self.t, p.copy(), np.array([-4.0, 0, 0]), p, r, ROBOT.home, np.zeros(7),
                           self.t >= self.pocket_from - 1e-9, False)

    def diagnostics(self):
        return {"steps": len(self.calls)}

    def contact_evidence(self):
        return NO_CONTACT_EVIDENCE

    def close(self):
        pass


class ScriptedController:
    name = "fake"

    def __init__(self, sleep_s=0.0, foreground_s=None, raise_at=None, failed=False):
        self.sleep_s, self.raise_at, self.failed = sleep_s, raise_at, failed
        if foreground_s is not None:
            self.last_foreground_s = foreground_s
        self.n = 0

    def reset(self, first):
        self.n = 0

    def act(self, obs):
        self.n += 1
        if self.raise_at is not None and self.n >= self.raise_at:
            raise RuntimeError("boom")
        if self.sleep_s:
            time.sleep(self.sleep_s)
        return Command(q=obs.q, qd=np.zeros(7))

    def stats(self):
        return ControllerStats(failed=self.failed)

    def close(self):
        pass


def test_modelled_latency_is_charged_exactly():
    be = ScriptedBackend()
    run_episode(ScriptedController(sleep_s=0.002), be, THROW, ROBOT.fk,
                LoopConfig(time_limit_s=0.2, latency_mode="modelled", modelled_latency_s=0.004))
    assert {c for _, c in be.calls} == {0.004}


def test_measured_latency_charges_wall_time():
    be = ScriptedBackend()
    ep = run_episode(ScriptedController(sleep_s=0.003), be, THROW, ROBOT.fk, LoopConfig(time_limit_s=0.2))
    assert isinstance(ep, EpisodeResult)
    assert all(c >= 0.003 for _, c in be.calls)
    assert ep.deadline_misses == 0 and ep.error == "" and be.aborts == []


def test_foreground_time_is_what_is_charged():
    """A simulated-async planner's solve runs inside act; only the foreground part counts."""
    be = ScriptedBackend()
    run_episode(ScriptedController(sleep_s=0.004, foreground_s=0.0005), be, THROW, ROBOT.fk,
                LoopConfig(time_limit_s=0.2))
    assert all(c == pytest.approx(0.0005) for _, c in be.calls)


def test_deadline_miss_holds_previous_command_for_the_overrun():
    be = ScriptedBackend()
    ctl = ScriptedController(sleep_s=2.4 * CONTROL_PERIOD_S)
    ep = run_episode(ctl, be, THROW, ROBOT.fk, LoopConfig(time_limit_s=0.2))
    trace = ep.trace
    # every call overruns by >= two whole periods: the previous command is held for each whole
    # period of the overrun, then the late command starts within the next period
    assert ep.deadline_misses == ctl.n
    overruns = [int(a // CONTROL_PERIOD_S) for a in ep.act_times_s]
    assert min(overruns) >= 2
    assert len(be.calls) == sum(o + 1 for o in overruns)
    k = 0
    for o in overruns:
        assert all(c == CONTROL_PERIOD_S for _, c in be.calls[k:k + o])
        assert 0.0 <= be.calls[k + o][1] < CONTROL_PERIOD_S
        k += o + 1
    assert len(trace.t) == len(be.calls) + 1


def test_controller_exception_is_a_recorded_solver_fail_and_aborts_the_backend():
    be = ScriptedBackend()
    rec, _ = run_trial(ScriptedController(raise_at=5), be, THROW, ROBOT, LoopConfig(time_limit_s=0.3), IDENT)
    assert rec.outcome == Outcome.SOLVER_FAIL.value and "boom" in rec.error
    assert len(be.aborts) == 1 and "boom" in be.aborts[0]


class FailingStepBackend(ScriptedBackend):
    def step(self, command, compute_time_s=0.0):
        if self.k >= 3:
            raise ConnectionError("link lost")
        return super().step(command, compute_time_s)


class InterruptingController(ScriptedController):
    def act(self, obs):
        if self.n >= 2:
            raise KeyboardInterrupt
        return super().act(obs)


def test_backend_exception_and_ctrl_c_abort_before_propagating():
    be = FailingStepBackend()
    with pytest.raises(ConnectionError):
        run_episode(ScriptedController(), be, THROW, ROBOT.fk, LoopConfig(time_limit_s=0.3))
    assert be.aborts == ["ConnectionError: link lost"]
    be = ScriptedBackend()
    with pytest.raises(KeyboardInterrupt):
        run_episode(InterruptingController(), be, THROW, ROBOT.fk, LoopConfig(time_limit_s=0.3))
    assert len(be.aborts) == 1 and be.aborts[0].startswith("KeyboardInterrupt")


class ManualWallClock:
    """A non-simulated clock the fake backend moves by hand (deterministic wall-clock tests)."""

    simulated = False

    def __init__(self):
        self.t = 0.0

    def start(self):
        self.t = 0.0

    def now(self):
        return self.t

    def sleep_until(self, t):
        self.t = max(self.t, t)


class WallBackend(ScriptedBackend):
    """``step`` returns the observation at the next tick boundary after the call; the ticks in
    ``late_calls`` are answered one or more ticks late (the controller overran in real time)."""

    def __init__(self, late_ticks: dict[int, int]):
        super().__init__()
        self.clock = ManualWallClock()
        self.late_ticks = late_ticks

    def step(self, command, compute_time_s=0.0):
        self.calls.append((command, compute_time_s))
        self.k += 1 + self.late_ticks.get(len(self.calls), 0)
        self.t = self.k * CONTROL_PERIOD_S
        self.clock.sleep_until(self.t)
        return self._obs()


def test_wall_clock_charges_nothing_replays_nothing_and_counts_misses_from_stamps():
    be = WallBackend(late_ticks={3: 1, 7: 2})  # call 3 is one tick late, call 7 two ticks late
    ctl = ScriptedController(sleep_s=0.0)
    ep = run_episode(ctl, be, THROW, ROBOT.fk, LoopConfig(time_limit_s=0.2, latency_mode="modelled",
                                                          modelled_latency_s=0.5))
    assert {c for _, c in be.calls} == {0.0}  # nothing charged, even in modelled mode
    assert len(be.calls) == ctl.n  # one step per controller call: no replayed ticks
    assert ep.deadline_misses == 2
    gaps = np.diff(ep.trace.t) / CONTROL_PERIOD_S
    assert sorted(np.round(gaps[gaps > 1.5]).tolist()) == [2.0, 3.0]


def test_wall_clock_real_time_miss_is_counted():
    """Real monotonic time: a backend that waits for the next tick boundary and a controller
    that stalls for ~2.5 periods once; that call shows as a gap between stamps."""

    class RealWallBackend(ScriptedBackend):
        def __init__(self):
            super().__init__()
            self.clock = WallClock()

        def step(self, command, compute_time_s=0.0):
            self.calls.append((command, compute_time_s))
            self.k = int(self.clock.now() / CONTROL_PERIOD_S) + 1
            self.clock.sleep_until(self.k * CONTROL_PERIOD_S)
            self.t = self.clock.now()
            return self._obs()

    class StallOnce(ScriptedController):
        def act(self, obs):
            if self.n == 4:
                time.sleep(2.5 * CONTROL_PERIOD_S)
            return super().act(obs)

    be = RealWallBackend()
    ep = run_episode(StallOnce(), be, THROW, ROBOT.fk, LoopConfig(time_limit_s=0.15))
    assert {c for _, c in be.calls} == {0.0}
    assert ep.deadline_misses >= 1
    assert np.max(np.diff(ep.trace.t)) > 1.5 * CONTROL_PERIOD_S


def test_backend_fault_outranks_controller_failure():
    rec, _ = run_trial(ScriptedController(failed=True), ScriptedBackend(fault_at=0.1), THROW, ROBOT,
                       LoopConfig(time_limit_s=0.3), IDENT)
    assert rec.outcome == Outcome.FAULT.value


def test_late_catch_is_decided_past_the_time_limit():
    """A ball entering the pocket 50 ms before the time limit still gets its 0.25 s hold."""
    rec, trace = run_trial(ScriptedController(), ScriptedBackend(pocket_from=0.55), THROW, ROBOT,
                           LoopConfig(time_limit_s=0.6), IDENT)
    assert rec.outcome == Outcome.CAUGHT.value
    assert trace.t[-1] > 0.6 + 0.2


def test_no_extension_without_a_ball_in_the_pocket():
    _, trace = run_trial(ScriptedController(), ScriptedBackend(), THROW, ROBOT, LoopConfig(time_limit_s=0.6), IDENT)
    assert trace.t[-1] == pytest.approx(0.6, abs=CONTROL_PERIOD_S)


def test_unreachable_throw_is_recorded_not_run():
    from dataclasses import replace

    be = ScriptedBackend()
    rec, trace = run_trial(ScriptedController(), be, replace(THROW, reachable=False), ROBOT, LoopConfig(), IDENT)
    assert rec.outcome == Outcome.UNREACHABLE.value and trace is None and be.calls == []


def test_solver_fault_mid_trial_is_a_recorded_outcome():
    """SQP in PyBullet with its re-plans raising after the first plan: the trial finishes with
    a recorded outcome and counted exceptions; nothing reaches the loop."""
    from hydra import compose, initialize_config_dir

    from harness.ball import Predictor
    from harness.config import register, validate
    from harness.run import build_backend, build_controller
    from harness.throws import make_ledger

    register()
    from pathlib import Path

    conf = Path(__file__).resolve().parent.parent / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        run = validate(compose(config_name="config", overrides=["controller=sqp", "loop.latency_mode=modelled"]))
    ctl = build_controller(run, ROBOT, Predictor(run.predictor_model, run.ball))
    be = build_backend(run, ROBOT)
    try:
        def broken(*args, **kwargs):
            raise RuntimeError("injected solver fault")

        ctl.planner.replan = broken  # first plans still work, every re-plan raises
        throw = make_ledger(run.thrower, 0, 1, ROBOT.workspace(), run.ball)[0]
        rec, _ = run_trial(ctl, be, throw, ROBOT, run.loop, IDENT)
    finally:
        ctl.close()
        be.close()
    import json

    counts = json.loads(rec.status_counts)
    assert rec.error == "" and rec.outcome in {o.value for o in Outcome}
    assert counts.get("exception", 0) > 0, counts


class SensorOnlyBackend(ScriptedBackend):
    """Hardware-like: no ground truth; a rim hit known only from its sensors' evidence."""

    def __init__(self, struck_s=float("nan"), **kw):
        super().__init__(**kw)
        self.struck_s = struck_s

    def ground_truth(self):
        return None

    def contact_evidence(self):
        from harness.protocols import ContactEvidence

        return ContactEvidence(frame_struck_s=self.struck_s)


def test_a_backends_rim_hit_evidence_makes_a_rim_hit_where_it_has_no_contact_truth():
    cfg = LoopConfig(time_limit_s=0.6)
    rec, trace = run_trial(ScriptedController(), SensorOnlyBackend(struck_s=0.3), THROW, ROBOT, cfg, IDENT)
    assert rec.outcome == Outcome.RIM_HIT.value
    assert np.flatnonzero(trace.touched_frame).tolist() == [int(np.argmax(trace.t >= 0.3))]  # the tick that covers it
    rec, _ = run_trial(ScriptedController(), SensorOnlyBackend(), THROW, ROBOT, cfg, IDENT)
    assert rec.outcome == Outcome.MISSED.value  # no evidence: it never touched the head
    rec, _ = run_trial(ScriptedController(), SensorOnlyBackend(struck_s=0.3, pocket_from=0.1), THROW, ROBOT,
                       LoopConfig(time_limit_s=0.6, catch_source="proximity"), IDENT)
    assert rec.outcome == Outcome.CAUGHT.value  # the catch sensor decides a catch
    rec, _ = run_trial(ScriptedController(), SensorOnlyBackend(struck_s=5.0), THROW, ROBOT, cfg, IDENT)
    assert rec.outcome == Outcome.MISSED.value  # a strike after the trial's last tick is not in it
