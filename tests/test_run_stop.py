"""Sequential stopping wired into a run (``stop.*``, harness.run + harness.sequential): a run on
the cheap deterministic ``hold`` controller (it never catches) stops once the anytime-valid
interval is narrow enough or a paired comparison is decided, says so in ``_status.json`` and
the summary, keeps its records, and resumes in place (nothing recomputed); bad stop values fail
before any trial, naming the field."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from harness.config import ConfigError, register
from harness.records import JOURNAL_DIR, SUMMARY_MD, RunRecords, TrialRecord, read_status, read_trials
from harness.run import check_config, run_job
from harness.sequential import StopConfig, rate_sequence

ROOT = Path(__file__).resolve().parent.parent
CONF = ROOT / "conf"
HOLD = ["controller=hold", "thrower=mechanical", "backend=sim", "progress=false"]


def configured(*overrides: str):
    """The validated RunConfig of conf/config.yaml with ``overrides`` (as the CLI composes it)."""
    register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return check_config(compose(config_name="config", overrides=[*HOLD, *overrides]))


def journal_bytes(run: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in (run / JOURNAL_DIR).glob("*.jsonl")}


def first_n_for(halfwidth: float) -> int:
    """Counted trials after which 0 catches give a CS half-width <= ``halfwidth``."""
    return next(n for n in range(1, 1000) if rate_sequence(0, n).halfwidth <= halfwidth)


@pytest.fixture(scope="module")
def stopped_run(tmp_path_factory) -> Path:
    """hold, 20 throws at most, stop.halfwidth=0.2: stops early (0 of n caught)."""
    run_dir = tmp_path_factory.mktemp("stop") / "hold"
    run_job(configured("trials=20", "stop.halfwidth=0.2"), run_dir)
    return run_dir


def test_halfwidth_stop_ends_the_run_early_with_the_reason_and_the_interval(stopped_run):
    n = first_n_for(0.2)
    df = read_trials(stopped_run)
    assert df["reachable"].all()  # the mechanical thrower's first throws: every one counts
    assert df["trial"].tolist() == list(range(n)) and n < 20
    status = read_status(stopped_run)
    assert status["status"] == "stopped_early" and status["finished_trials"] == n
    stop = status["stopped_early"]
    assert stop["reason"] == "halfwidth" and (stop["trials"], stop["caught"]) == (n, 0)
    assert stop["ci_low"] == 0.0 and stop["ci_high"] == pytest.approx(rate_sequence(0, n).upper)
    assert "stopped early (halfwidth)" in (stopped_run / SUMMARY_MD).read_text()
    assert status["shards"][0]["status"] == "stopped_early"


def test_a_stopped_run_resumes_in_place_without_recomputing(stopped_run, tmp_path):
    run_dir = tmp_path / "hold"
    shutil.copytree(stopped_run, run_dir)
    n0, before = len(read_trials(run_dir)), journal_bytes(run_dir)

    run_job(configured("trials=20", "stop.halfwidth=0.2"), run_dir)  # same rule: already decided
    assert journal_bytes(run_dir) == before and read_status(run_dir)["status"] == "stopped_early"

    run_job(configured("trials=24", "stop.halfwidth=0.15"), run_dir)  # more trials, a narrower target
    n1 = first_n_for(0.15)
    after = journal_bytes(run_dir)
    assert all(after[name] == data for name, data in before.items())  # finished trials untouched
    assert read_trials(run_dir)["trial"].tolist() == list(range(n1)) and 24 > n1 > n0
    status = read_status(run_dir)
    assert status["stopped_early"]["trials"] == n1
    assert [(s["start"], s["stop"]) for s in status["shards"]] == [(0, 24)]  # the 0-20 shard is superseded

    run_job(configured("trials=24"), run_dir)  # stopping off: the cap is run out
    assert read_trials(run_dir)["trial"].tolist() == list(range(24))
    status = read_status(run_dir)
    assert status["status"] == "complete" and "stopped_early" not in status
    assert "stopped early" not in (run_dir / SUMMARY_MD).read_text()


def test_check_every_looks_only_every_k_trials(tmp_path):
    n = first_n_for(0.25)
    k = n + 2  # the first look after n trials is at trial k
    run_job(configured("trials=20", "stop.halfwidth=0.25", f"stop.check_every={k}"), tmp_path / "r")
    assert len(read_trials(tmp_path / "r")) == k
    assert read_status(tmp_path / "r")["stopped_early"]["trials"] == k


def write_reference(run_dir: Path, frame, controller: str, caught: bool) -> None:
    """A finished run of another controller on the same throws: ``frame``'s throws with every
    outcome set to ``caught`` (a stand-in for an expensive controller's records)."""
    names = [f.name for f in dataclasses.fields(TrialRecord)]
    with RunRecords(run_dir, f"reference-{controller}", trials=None) as records:
        for row in frame.to_dict("records"):
            row.update(controller=controller, caught=caught, outcome="caught" if caught else "missed")
            records.add(TrialRecord(**{k: row[k] for k in names}))


def test_paired_stop_against_a_finished_run(stopped_run, tmp_path):
    reference = tmp_path / "refs" / "oracle"
    write_reference(reference, read_trials(stopped_run), "oracle", caught=True)
    run_dir = tmp_path / "hold"
    run_job(configured("trials=20", f"stop.paired={reference}"), run_dir)
    status = read_status(run_dir)
    assert status["status"] == "stopped_early"
    stop = status["stopped_early"]
    assert stop["reason"] == "b_better"  # this run (A, hold) misses what the reference caught
    paired = stop["paired"]
    assert paired["a_only"] == 0 and paired["b_only"] == paired["pairs"] == len(read_trials(run_dir))
    assert paired["pairs"] < len(read_trials(stopped_run))  # decided before the reference's end
    assert str(reference) in stop["message"]
    assert paired["delta_low"] is None  # no rate-difference bound without stop.margin: null, not NaN
    json.loads((run_dir / "_status.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in _status.json"))

    # a directory holding several matching runs is ambiguous: named, before any trial
    write_reference(tmp_path / "refs" / "dummy", read_trials(stopped_run), "dummy", caught=False)
    with pytest.raises(ConfigError, match=r"stop\.paired must name one reference run; 2 runs"):
        configured("trials=20", f"stop.paired={tmp_path / 'refs'}")
    # another seed's throws are not this run's: no pairs to compare
    with pytest.raises(ConfigError, match=r"stop\.paired must hold a finished run .* none found"):
        configured("trials=20", "seed=1", f"stop.paired={reference}")


@pytest.mark.parametrize("override, message", [
    ("stop.halfwidth=0.7", "stop.halfwidth must be in [0, 0.5) (0 = off), got 0.7"),
    ("stop.check_every=0", "stop.check_every must be an int >= 1, got 0"),
    ("stop.min_trials=-3", "stop.min_trials must be an int >= 0, got -3"),
    ("stop.alpha=0.9", "stop.alpha must be in (0, 0.5], got 0.9"),
    ("stop.margin=0.1", "stop.margin must be 0 unless stop.paired names a reference run"),
    ("stop.paired=/nonexistent/run", "stop.paired must be the run directory (or sweep) of another controller"),
])
def test_bad_stop_values_name_the_field_and_range(override, message):
    with pytest.raises(ConfigError) as exc:
        configured(override)
    assert message in str(exc.value)


def test_bad_stop_value_on_the_command_line_fails_before_any_trial(tmp_path):
    res = subprocess.run([sys.executable, "-m", "harness", *HOLD, "stop.halfwidth=-0.1",
                          f"hydra.run.dir={tmp_path / 'run'}"], cwd=ROOT, capture_output=True, text=True,
                         timeout=300, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert res.returncode == 2, res.stderr
    assert "config error: stop.halfwidth must be in [0, 0.5) (0 = off), got -0.1" in res.stderr
    assert not (tmp_path / "run").exists()


def test_stop_keys_are_run_size_keys():
    """Not in the config hash, and every stop key is left out of the run directory's name."""
    assert configured("stop.halfwidth=0.03", "stop.check_every=5").config_hash == configured().config_hash
    excluded = OmegaConf.load(CONF / "config.yaml").hydra.job.config.override_dirname.exclude_keys
    assert {f"stop.{f.name}" for f in dataclasses.fields(StopConfig)} <= set(excluded)
    assert configured("stop.halfwidth=0.03", "stop.min_trials=50").stop == StopConfig(halfwidth=0.03, min_trials=50)
    assert json.dumps(dataclasses.asdict(configured().stop)) == json.dumps(dataclasses.asdict(StopConfig()))
