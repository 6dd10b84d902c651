"""python -m harness.tune end to end: a SIGKILLed run resumes bit-identically, and CMA-ES and BGS
on the same task at equal episode budgets write logs of the same format."""

from __future__ import annotations

import dataclasses

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from harness.training_log import read_training_log
from harness.tune.checkpoint import STATE_FILE, load_state

ROOT = Path(__file__).resolve().parents[1]
ITERATIONS = 3
TINY = ["tune.cma.popsize=3", "tune.throws_per_candidate=1", "tune.eval_every=3", "tune.eval_trials=1",
        "tune.checkpoint_every=1", "tune.n_workers=0", f"tune.iterations={ITERATIONS}"]


def cli(run_dir: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "harness.tune", "tune=sqp_cma", *TINY, *extra, f"hydra.run.dir={run_dir}"]


def log_rows(run_dir: Path) -> list[dict]:
    rows = list(csv.DictReader(open(run_dir / "train_log.csv")))
    for r in rows:
        r.pop("wall_s")
    return rows


def final_point(run_dir: Path):
    from harness.tune.strategies import CMAConfig, CMAStrategy

    ck = load_state(run_dir)
    s = CMAStrategy(CMAConfig())
    state = s.from_arrays(ck.arrays)
    return s.iteration(state), s.estimate(state), s.ask(state).candidates, ck.extra["episodes"]


def test_resume_after_sigkill_is_bit_identical(tmp_path):
    """A straight run and a run SIGKILLed after its iteration-1 checkpoint, then re-run, end in
    the same state with the same log (the killed one runs as a subprocess of the real CLI)."""
    from harness.config import ConfigError
    from harness.tune.__main__ import tune

    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    straight, killed = tmp_path / "straight", tmp_path / "killed"
    proc = subprocess.Popen(cli(killed), cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:  # kill once iteration 1 is checkpointed, mid-run
            if (killed / STATE_FILE).exists() and load_state(killed).log_text.count("\n") >= 3:
                break
            if proc.poll() is not None:
                pytest.fail(f"the run ended (rc {proc.returncode}) before it could be killed")
            time.sleep(0.02)
        else:
            pytest.fail("the run never wrote its iteration-1 checkpoint")
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    assert final_point(killed)[0] < ITERATIONS  # it was stopped before the end
    tune(composed("tune=sqp_cma", *TINY), straight, log=lambda m: None)
    tune(composed("tune=sqp_cma", *TINY), killed, log=lambda m: None)  # resumes
    a, b = final_point(straight), final_point(killed)
    assert a[0] == b[0] == ITERATIONS and a[3] == b[3]
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2])  # same mean, same next population
    assert log_rows(straight) == log_rows(killed)  # same rows (wall time aside), none duplicated
    assert (straight / "best.yaml").read_text() == (killed / "best.yaml").read_text()
    with pytest.raises(ConfigError, match="different config"):  # another configuration is refused
        tune(composed("tune=sqp_cma", *TINY, "tune.cma.sigma0=0.3"), killed, log=lambda m: None)


def composed(*overrides: str):
    from harness.tune.config import register_tune

    register_tune()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name="tune", overrides=list(overrides))


def test_cma_and_bgs_at_equal_episode_budgets_write_comparable_logs(tmp_path):
    from harness.tune.__main__ import tune

    budget = ["tune.throws_per_candidate=1", "tune.eval_every=0", "tune.iterations=100", "tune.max_episodes=8",
              "tune.n_workers=0"]
    cma = tune(composed("tune=sqp_cma", "tune.cma.popsize=4", *budget), tmp_path / "cma", log=lambda m: None)
    bgs = tune(composed("tune=sqp_bgs", "tune.bgs.num_directions=2", "tune.bgs.top_k=2", *budget),
               tmp_path / "bgs", log=lambda m: None)
    assert cma.episodes == bgs.episodes == 8 and cma.iteration == bgs.iteration == 2
    logs = {name: read_training_log(tmp_path / name / "train_log.csv").frame for name in ("cma", "bgs")}
    assert list(logs["cma"].columns) == list(logs["bgs"].columns)
    for name, df in logs.items():
        assert list(df["episodes"]) == [4, 8] and np.isfinite(df["mean_reward"]).all(), name
    raw = {name: list(csv.DictReader(open(tmp_path / name / "train_log.csv"))) for name in logs}
    assert {r["strategy"] for r in raw["cma"]} == {"cma"} and {r["strategy"] for r in raw["bgs"]} == {"bgs"}
    for name in logs:  # the exported parameters are a controller config for the harness
        text = (tmp_path / name / "current.yaml").read_text()
        assert text.startswith("# @package controller") and "name: sqp_tuned" in text and "w_p:" in text


def test_bad_tune_values_fail_before_any_rollout():
    from harness.config import ConfigError
    from harness.tune.config import tune_config

    for override, field in (("tune.strategy=nelder", "tune.strategy"), ("tune.iterations=-1", "tune.iterations"),
                            ("tune.workers=dask", "tune.workers"), ("tune.objective.kind=win", "tune.objective.kind"),
                            ("tune.cma.popsize=1", "tune.cma.popsize")):
        with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
            tune_config(composed("tune=sqp_cma", override).tune)


def test_committed_tuned_files_apply_to_harness_runs():
    """conf/tune/tuned/*.yaml are `# @package controller` options: `+tune/tuned=<name>` sets the
    tuned fields (and a distinct controller name) on a harness run."""
    import yaml

    from harness.config import register, validate

    register()
    for name, controller in (("sqp_cma", "sqp"), ("sqp_bgs", "sqp"), ("hybrid_switch", "hybrid")):
        values = yaml.safe_load((ROOT / "conf" / "tune" / "tuned" / f"{name}.yaml").read_text())
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            cfg = compose(config_name="config", overrides=[f"controller={controller}", f"+tune/tuned={name}"])
        run = validate(cfg)
        assert run.controller.name == values.pop("name") and run.controller.name.endswith("_tuned")
        for key, value in values.items():
            assert getattr(run.controller, key) == value, (name, key)


def test_tuned_controller_options_equal_the_tuned_files_and_are_paper_rows():
    """controller=sqp_tuned / hybrid_tuned are controller=sqp|hybrid +tune/tuned=sqp_cma|hybrid_switch
    as one option, and +experiment=paper lists both beside the plain controllers."""
    from harness.config import register, validate

    register()
    for option, base, tuned in (("sqp_tuned", "sqp", "sqp_cma"), ("hybrid_tuned", "hybrid", "hybrid_switch")):
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            a = validate(compose(config_name="config", overrides=[f"controller={option}"])).controller
            b = validate(compose(config_name="config", overrides=[f"controller={base}", f"+tune/tuned={tuned}"])).controller
        assert dataclasses.replace(a, name=b.name) == b and a.name == option  # the option names itself
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        paper = compose(config_name="config", overrides=["+experiment=paper"], return_hydra_config=True)
    rows = str(paper.hydra.sweeper.params.controller).split(",")
    assert {"sqp", "sqp_tuned", "bgs", "hybrid", "hybrid_tuned"} <= set(rows)
