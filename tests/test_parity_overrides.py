"""benchmarks/hw_parity.py tells the emulator sim's composed perception and joint-sensor latency:
the hardware job's composed config carries sim's rig, frame rate, latency, dropouts and outliers
(common random numbers need them equal), sim's frame material and mesh pocket, and what the emulator cannot
mirror is refused."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from harness.config import register
from tests.benchmark_module import load_benchmark

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def parity():
    module = load_benchmark("hw_parity")
    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        yield module


def test_the_emulated_tracker_gets_sims_rig(parity):
    sim = OmegaConf.to_container(compose(config_name="config", overrides=[
        "backend=sim", "backend.perception.rig_x=-1.3", "backend.perception.dropout_prob=0.05"]).backend)
    hw = compose(config_name="config", overrides=parity.job_overrides("hardware", 0.04, sim)).backend.emulator
    perception = sim["perception"]
    assert hw.tracker_model == "stereo" and hw.dead_time_s == 0.04
    assert (hw.tracker_rate_hz, hw.tracker_latency_s, hw.tracker_dropout) == (
        perception["rate_hz"], perception["latency_s"], perception["dropout_prob"]) and hw.tracker_dropout == 0.05
    for key in parity.RIG_KEYS:
        assert hw.stereo[key] == perception[key], key
    assert hw.stereo.rig_x == -1.3
    assert hw.feedback_latency_s == sim["joint_sensor"]["latency_s"] == 0.005
    assert hw.frame_contact and (hw.frame_restitution, hw.frame_friction) == (
        sim["net"]["frame_restitution"], sim["net"]["frame_friction"])
    assert hw.pocket_model == "mesh" and OmegaConf.to_container(hw.mesh) == sim["net"]
    stiff = OmegaConf.to_container(compose(config_name="config", overrides=[
        "backend=sim", "backend.net.stiffness_n_per_m=9000"]).backend)
    assert compose(config_name="config", overrides=parity.job_overrides(
        "hardware", 0.0, stiff)).backend.emulator.mesh.stiffness_n_per_m == 9000
    iso = compose(config_name="config", overrides=parity.job_overrides(
        "hardware", 0.0, sim, tracker="isotropic", feedback_latency="0")).backend.emulator
    assert iso.tracker_model == "isotropic" and iso.feedback_latency_s == 0.0


def test_what_the_emulator_cannot_mirror_is_refused(parity):
    sim = OmegaConf.to_container(compose(config_name="config", overrides=["backend=sim"]).backend)
    for key, value in (("random_phase", True), ("perfect", True), ("gate_chi2", 9.0)):
        changed = {**sim, "perception": {**sim["perception"], key: value}}
        with pytest.raises(ValueError, match="perception"):
            parity.job_overrides("hardware", 0.0, changed)
    with pytest.raises(ValueError, match="backend.net.model"):
        parity.job_overrides("hardware", 0.0, {**sim, "net": {**sim["net"], "model": "rigid"}})
