"""Contract: every registered controller runs on every simulated backend through ``run_trial``,
as the user's configs compose them (conf/), and the controllers that should catch do catch.

The hardware backend's contract (the same ``run_trial`` against the loopback emulators, SQP
catching there too) is tests/test_hardware_trials.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from harness.ball import Predictor
from harness.config import register, validate
from harness.loop import RunIdentity, run_trial
from harness.protocols import Outcome
from harness.robot import load_robot
from harness.run import build_backend, build_controller
from harness.throws import make_ledger

CONF = Path(__file__).resolve().parents[1] / "conf"
ROBOT = load_robot()
BACKENDS = ("sim", "sim_shifted")
# controllers expected to catch some of a handful of mechanical throws on the nominal simulator
CATCHERS = {"sqp", "sqp_contextual"}
# SQP's planner latency pinned to the modelled 5 ms wherever SQP plans: the default ("measured")
# makes a loaded test machine's slow solves late, a flaky outcome for a contract test
PLANNER_LATENCY = {"sqp": "controller.latency_mode=modelled",
                   "sqp_contextual": "controller.sqp.latency_mode=modelled",
                   "hybrid": "controller.intercept.latency_mode=modelled"}


def _controllers() -> list[str]:
    """Every controller a user can pick (conf/controller/*.yaml)."""
    names = sorted(p.stem for p in (CONF / "controller").glob("*.yaml"))
    assert {"hold", "sqp", "bgs", "hybrid"} <= set(names)
    return names


def _run(controller: str, backend: str, trials: int):
    register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            f"controller={controller}", f"backend={backend}", "thrower=mechanical",
            f"trials={trials}", "loop.latency_mode=modelled",
            *([PLANNER_LATENCY[controller]] if controller in PLANNER_LATENCY else [])])
    run = validate(cfg)
    ledger = [t for t in make_ledger(run.thrower, 0, 12, ROBOT.workspace(), run.ball) if t.reachable][:trials]
    return _run_ledger(run, ledger)


def _run_ledger(run, ledger):
    """Records of ``ledger``'s throws under the validated ``run`` (fresh controller and backend)."""
    predictor = Predictor(model=run.predictor_model, ball=run.ball)
    be = build_backend(run, ROBOT)
    ctl = build_controller(run, ROBOT, predictor)
    ident = RunIdentity(seed=0, controller=run.controller.name, thrower=run.thrower.name,
                        backend=run.backend.name, config_hash=run.config_hash)
    try:
        return [run_trial(ctl, be, throw, ROBOT, run.loop, ident)[0] for throw in ledger]
    finally:
        ctl.close()
        be.close()


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("controller", _controllers())
def test_every_controller_runs_on_every_simulated_backend(controller, backend):
    records = _run(controller, backend, trials=2 if controller not in CATCHERS else 4)
    valid = {o.value for o in Outcome}
    for rec in records:
        assert rec.outcome in valid
        assert rec.outcome not in (Outcome.FAULT.value, Outcome.SOLVER_FAIL.value), rec.error
        assert rec.n_ticks > 60 and rec.backend == backend and not rec.error
    if controller == "hold":
        assert not any(r.caught for r in records)  # a motionless head does not catch
    if controller in CATCHERS and backend == "sim":
        assert sum(r.caught for r in records) >= 2, [r.outcome for r in records]
