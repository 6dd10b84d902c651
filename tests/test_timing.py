"""Timing presets: SQP's planner latency drawn like the paper (truncated normal, replayed per
trial), recorded per trial beside the backend's applied timing."""

import json

import numpy as np
import pytest
from scipy.stats import truncnorm

from controllers.sqp.config import SQPConfig
from controllers.sqp.controller import SQPController
from controllers.sqp.replanning import paper_latency
from harness.ball import LACROSSE, Predictor
from harness.loop import LoopConfig, RunIdentity, run_trial
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger
from sim.backend import PyBulletBackend, SimConfig
from sim.servo import ActuatorConfig

ROBOT = load_robot()


def test_paper_latency_is_the_truncated_normal():
    mean, std, floor = 0.043046, 0.021255, 0.010
    u = np.random.default_rng(1).random(40_000)
    x = np.array([paper_latency(v, mean, std, floor) for v in u])
    ref = truncnorm((floor - mean) / std, np.inf, loc=mean, scale=std)
    assert x.min() >= floor
    assert x.mean() == pytest.approx(ref.mean(), abs=4 * ref.std() / np.sqrt(x.size))
    assert x.std() == pytest.approx(ref.std(), rel=0.03)
    assert paper_latency(0.5, mean, 0.0, floor) == mean


def test_paper_mode_validates_its_fields():
    with pytest.raises(ValueError, match="controller.paper_solve_min_s"):
        SQPConfig(latency_mode="paper", paper_solve_min_s=0.05)
    with pytest.raises(ValueError, match="controller.replan_stop_s"):
        SQPConfig(latency_mode="paper", paper_lookahead_s=0.2)
    assert SQPConfig(latency_mode="paper").latency_budget_s == 0.085


@pytest.fixture(scope="module")
def throws():
    return [t for t in make_ledger(ThrowerConfig(), 3, 6, ROBOT.workspace(), LACROSSE) if t.reachable][:2]


def records(mode: str, throws, actuator: str = "pd"):
    ctrl = SQPController(SQPConfig(latency_mode=mode), ROBOT, Predictor("ballistic", ball=LACROSSE))
    backend = PyBulletBackend(SimConfig(actuator=ActuatorConfig(model=actuator)), robot=ROBOT)
    ident = RunIdentity(seed=3, controller="sqp", thrower="mechanical", backend="sim", config_hash="test")
    out = []
    try:
        for th in list(throws) + [throws[0]]:  # the first throw again: it must replay
            rec, _ = run_trial(ctrl, backend, th, ROBOT, LoopConfig(latency_mode="modelled"), ident)
            out.append(rec)
    finally:
        ctrl.close()
        backend.close()
    return out


def test_paper_latencies_are_drawn_per_trial_replay_and_reach_the_record(throws):
    recs = records("paper", throws)
    first, second, again = recs
    for r in recs:
        assert r.n_solves > 0
        assert r.planner_latency_ms_median >= 10.0
        assert r.planner_latency_ms_max >= r.planner_latency_ms_median
    assert (again.planner_latency_ms_median, again.planner_latency_ms_max, again.outcome) == (
        first.planner_latency_ms_median, first.planner_latency_ms_max, first.outcome)
    assert (first.planner_latency_ms_median, first.planner_latency_ms_max) != (
        second.planner_latency_ms_median, second.planner_latency_ms_max)
    modelled = records("modelled", throws[:1], actuator="servo")[0]
    assert modelled.planner_latency_ms_median == pytest.approx(5.0)
    timing = json.loads(modelled.extra)["timing"]
    assert timing["actuator"]["model"] == "servo" and timing["actuator"]["dead_time_s"] == 0.04
    assert timing["perception_latency_s"] > 0.0
