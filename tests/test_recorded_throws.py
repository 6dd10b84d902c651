"""thrower.replay_path: a ledger that throws recorded releases (harness/recorded_throws.py)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_dir

from harness.config import ConfigError, config_hash, register, validate
from harness.records import RunRecords
from harness.robot import load_robot
from harness.throws import ThrowerConfig, make_ledger
from tests.test_records import record
from tests.test_throws import CONF

WS = load_robot().workspace()
LOB = ThrowerConfig(name="hand_lob", release_height_m=1.2, release_lateral_std_m=0.15, elevation_deg=55.0,
                    elevation_std_deg=5.0, yaw_min_deg=-5.0, yaw_max_deg=5.0, right_fraction=-1.0,
                    yaw_std_deg=2.0, spin_mean_rps=8.0, spin_std_rps=5.0, spin_axis_std_deg=30.0,
                    aim_height_m=1.2, aim_height_std_m=0.3)


def _table(throws) -> pd.DataFrame:
    return pd.DataFrame({
        "trial": [t.trial for t in throws],
        **{f"release_{a}": [t.release_pos[i] for t in throws] for i, a in enumerate("xyz")},
        **{f"release_v{a}": [t.release_vel[i] for t in throws] for i, a in enumerate("xyz")},
        **{f"spin_{a}": [t.spin[i] for t in throws] for i, a in enumerate("xyz")},
    })


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_replayed_table_throws_the_recorded_flights_whatever_the_seed(tmp_path, suffix):
    original = make_ledger(LOB, seed=3, n_trials=12, workspace=WS)
    df = _table(original).sample(frac=1.0, random_state=0)  # rows out of order: `trial` orders them
    path = tmp_path / f"lobs{suffix}"
    df.to_parquet(path) if suffix == ".parquet" else df.to_csv(path, index=False, float_format="%.17g")
    replayed = make_ledger(replace(LOB, replay_path=str(path)), seed=99, n_trials=12, workspace=WS)
    for a, b in zip(original, replayed):
        assert b.release_pos == a.release_pos and b.release_vel == a.release_vel and b.spin == a.spin
        assert b.yaw_deg == pytest.approx(a.yaw_deg, abs=1e-12)
        assert (b.reachable, b.intercept_t0, b.intercept_pos) == (a.reachable, a.intercept_t0, a.intercept_pos)


def test_without_spin_columns_the_spin_is_drawn_about_the_recorded_direction(tmp_path):
    original = make_ledger(LOB, seed=3, n_trials=40, workspace=WS)
    path = tmp_path / "lobs.csv"
    _table(original).drop(columns=["spin_x", "spin_y", "spin_z"]).to_csv(path, index=False)
    cfg = replace(LOB, replay_path=str(path), spin_axis_std_deg=0.0)  # pure backspin: axis u x z
    replayed = make_ledger(cfg, seed=5, n_trials=40, workspace=WS)
    rates = []
    for t in replayed:
        v, w = np.array(t.release_vel), np.array(t.spin)
        u = np.array([v[0], v[1], 0.0]) / math.hypot(v[0], v[1])
        axis = np.cross(u, [0.0, 0.0, 1.0])
        assert abs(abs(w @ axis) - np.linalg.norm(w)) < 1e-9  # along the backspin axis
        rates.append(w @ axis / (2 * math.pi))
    assert 8.0 - 2.5 < np.mean(rates) < 8.0 + 2.5 and 3.0 < np.std(rates) < 7.0  # N(8, 5) rev/s
    again = make_ledger(cfg, seed=5, n_trials=40, workspace=WS)
    assert [t.spin for t in again] == [t.spin for t in replayed]  # seeded


def _hardware_run(run_dir, n: int, measured: bool = True, drop: tuple[int, ...] = ()) -> list[dict]:
    """A run directory of n hardware-style records; the tracker's measured releases differ from
    the commanded ones (what actually flew); trials in ``drop`` have none."""
    rng = np.random.default_rng(0)
    out = []
    with RunRecords(run_dir, "abc") as rec:
        for i in range(n):
            m = {"position": (np.array([3.85, 0.02, 0.72]) + 0.01 * rng.standard_normal(3)).tolist(),
                 "velocity": (np.array([-4.4, 0.1, 4.5]) + 0.05 * rng.standard_normal(3)).tolist(),
                 "stamp_s": 0.01}
            keep = measured and i not in drop
            extra = {"measured_release": m} if keep else {}
            rec.add(record(i, backend="hardware", extra=json.dumps(extra)))
            out.append(m if keep else None)
    return out


def test_a_hardware_run_replays_its_measured_releases_in_trial_order(tmp_path):
    measured = _hardware_run(tmp_path / "run", 6, drop=(2,))
    cfg = ThrowerConfig(replay_path=str(tmp_path / "run"))
    rec = cfg.recorded()
    assert (rec.source, rec.count, rec.skipped) == ("measured", 5, 1)
    kept = [m for m in measured if m is not None]
    ledger = make_ledger(cfg, seed=0, n_trials=5, workspace=WS)
    assert [t.release_pos for t in ledger] == [tuple(m["position"]) for m in kept]
    assert [t.release_vel for t in ledger] == [tuple(m["velocity"]) for m in kept]
    assert all(t.spin == (0.0, 30.0, 0.0) for t in ledger)  # the records' spin


def test_a_run_without_measurements_replays_its_commanded_releases(tmp_path):
    _hardware_run(tmp_path / "run", 3, measured=False)
    rec = ThrowerConfig(replay_path=str(tmp_path / "run")).recorded()
    assert (rec.source, rec.count) == ("commanded", 3)
    assert rec.positions[0].tolist() == [3.9, 0.0, 0.7] and rec.velocities[0].tolist() == [-4.5, 0.1, 4.6]


def test_bad_recordings_fail_naming_the_field(tmp_path):
    with pytest.raises(ValueError, match=r"thrower\.replay_path: no such file"):
        ThrowerConfig(replay_path=str(tmp_path / "nowhere.csv"))
    (tmp_path / "short.csv").write_text("release_x,release_y\n1,2\n")
    with pytest.raises(ValueError, match=r"thrower\.replay_path: .* lacks column\(s\) release_z"):
        ThrowerConfig(replay_path=str(tmp_path / "short.csv"))
    df = _table(make_ledger(LOB, seed=3, n_trials=2, workspace=WS))
    df.loc[1, "release_vz"] = float("nan")
    df.to_csv(tmp_path / "nan.csv", index=False)
    with pytest.raises(ValueError, match=r"thrower\.replay_path: .* non-finite"):
        ThrowerConfig(replay_path=str(tmp_path / "nan.csv"))
    with pytest.raises(ValueError, match=r"thrower\.replay_path must be a path string"):
        ThrowerConfig(replay_path=3)


def _compose(overrides):
    register()
    with initialize_config_dir(config_dir=str(CONF.parent), version_base=None):
        return compose(config_name="config", overrides=overrides)


def test_more_trials_than_the_recording_holds_fail_before_any_trial(tmp_path):
    path = tmp_path / "lobs.csv"
    _table(make_ledger(LOB, seed=3, n_trials=4, workspace=WS)).to_csv(path, index=False)
    ok = validate(_compose(["controller=hold", f"thrower.replay_path={path}", "trials=4"]))
    assert ok.thrower.recorded().count == 4
    with pytest.raises(ConfigError, match=r"thrower\.replay_path holds 4 releases: start_trial \+ trials must be <= 4"):
        validate(_compose(["controller=hold", f"thrower.replay_path={path}", "trials=3", "start_trial=2"]))


def test_the_config_hash_follows_the_recordings_content(tmp_path):
    path = tmp_path / "lobs.csv"
    df = _table(make_ledger(LOB, seed=3, n_trials=3, workspace=WS))
    df.to_csv(path, index=False, float_format="%.17g")
    overrides = ["controller=hold", f"thrower.replay_path={path}"]
    first = config_hash(_compose(overrides))
    assert config_hash(_compose(overrides)) == first
    df.loc[0, "release_vx"] -= 0.1
    df.to_csv(path, index=False, float_format="%.17g")
    assert config_hash(_compose(overrides)) != first  # same path, other throws: another configuration


def test_replaying_a_ledgers_releases_reproduces_its_trials(tmp_path):
    """The replayed throw is the thrown ball, and every other per-trial stream (perception noise,
    the world's ball, ...) is keyed by (seed, thrower, trial) as before: SQP's records repeat."""
    from tests.test_contract import _run_ledger

    register()
    with initialize_config_dir(config_dir=str(CONF.parent), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[
            "controller=sqp", "backend=sim", "thrower=mechanical", "loop.latency_mode=modelled",
            "controller.latency_mode=modelled"])
    run = validate(cfg)
    drawn = make_ledger(run.thrower, 0, 6, WS, run.ball)
    path = tmp_path / "drawn.csv"
    _table(drawn).to_csv(path, index=False, float_format="%.17g")
    replayed = make_ledger(replace(run.thrower, replay_path=str(path)), 0, 6, WS, run.ball)
    picks = [i for i, t in enumerate(drawn) if t.reachable][:2]
    a, b = _run_ledger(run, [drawn[i] for i in picks]), _run_ledger(run, [replayed[i] for i in picks])
    assert any(r.caught for r in a)
    for ra, rb in zip(a, b):
        assert (ra.outcome, ra.closest_distance_m, ra.catch_time_s) == (rb.outcome, rb.closest_distance_m, rb.catch_time_s)
