"""harness.throws: seeded ledgers, thrower distributions, validation, reachability."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import zlib
from dataclasses import asdict, fields, replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from harness.ball import LACROSSE, TENNIS, integrate
from harness.protocols import ThrowSpec
from harness.robot import Workspace
from harness.throws import (
    MIN_WINDOW_S,
    PREDICTION_DT_S,
    ThrowerConfig,
    intercept_windows,
    make_ledger,
    make_throw,
    sample_release,
    stable_hash,
    throw_rng,
    trial_rng,
    with_fixed_yaw,
)

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf" / "thrower"
NAMES = ("mechanical", "slow", "fast", "yaw", "hand_lob")

WS = Workspace(
    rail_min_y=-0.9,
    rail_max_y=0.9,
    shoulder_x=0.0,
    shoulder_z=1.04,
    reach_min_m=0.30,
    reach_max_m=0.80,
    x_min_m=-0.2,
    z_min_m=0.3,
)


def load(name: str) -> ThrowerConfig:
    return ThrowerConfig.from_mapping(yaml.safe_load((CONF / f"{name}.yaml").read_text()))


def same(a: ThrowSpec, b: ThrowSpec) -> bool:
    """Field-by-field equality with nan == nan."""
    for f in fields(ThrowSpec):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, float) and math.isnan(x):
            if not (isinstance(y, float) and math.isnan(y)):
                return False
        elif x != y:
            return False
    return True


def in_workspace(p, ws=WS, tol=0.0) -> bool:
    y = min(max(p[1], ws.rail_min_y), ws.rail_max_y)
    d = math.dist(p, (ws.shoulder_x, y, ws.shoulder_z))
    return (
        ws.reach_min_m - tol <= d <= ws.reach_max_m + tol
        and p[0] >= ws.x_min_m - tol
        and p[2] >= ws.z_min_m - tol
    )


@pytest.fixture(scope="module")
def mech1000() -> list[ThrowSpec]:
    return make_ledger(load("mechanical"), 11, 1000, WS, LACROSSE)


# --------------------------------------------------------------------------- determinism


def test_throw_depends_only_on_seed_thrower_and_trial():
    cfg = load("mechanical")
    full = make_ledger(cfg, 5, 40, WS)
    part = make_ledger(cfg, 5, 10, WS, start=25)
    backwards = [make_throw(cfg, 5, t, WS) for t in reversed(range(40))][::-1]
    assert [t.trial for t in full] == list(range(40))
    assert [t.trial for t in part] == list(range(25, 35))
    for i in range(10):
        assert same(part[i], full[25 + i])
    for a, b in zip(full, backwards):
        assert same(a, b)
    assert all(t.seed == 5 and t.thrower == "mechanical" for t in full)


def test_big_ledger_rows_are_bit_identical_to_single_throws(mech1000):
    cfg = load("mechanical")
    for i in (0, 1, 517, 999):
        assert same(make_throw(cfg, 11, i, WS), mech1000[i])


def test_seeds_names_and_trials_change_the_draws():
    cfg = load("mechanical")
    a = make_throw(cfg, 0, 3, WS)
    assert a.release_vel != make_throw(cfg, 1, 3, WS).release_vel
    assert a.release_vel != make_throw(cfg, 0, 4, WS).release_vel
    assert a.release_vel != make_throw(replace(cfg, name="mechanical_b"), 0, 3, WS).release_vel
    rows = make_ledger(cfg, 0, 50, WS)
    assert len({t.release_vel for t in rows}) == 50


def test_stable_hash_is_crc32_and_pins_the_stream():
    assert stable_hash("mechanical") == zlib.crc32(b"mechanical")
    assert stable_hash("hand_lob") == zlib.crc32(b"hand_lob")
    # golden draw: changing the draw order or the hash would silently change every ledger
    u = throw_rng(0, "mechanical", 0).random()
    ss = np.random.SeedSequence([0, zlib.crc32(b"mechanical"), 0])
    assert u == np.random.default_rng(ss).random()


def test_ledger_is_identical_in_a_fresh_process_with_another_hash_seed():
    code = (
        "import yaml;from harness.throws import *;from harness.robot import Workspace;"
        "ws=Workspace(-0.9,0.9,0.0,1.04,0.30,0.80,-0.2,0.3);"
        "cfg=ThrowerConfig.from_mapping(yaml.safe_load(open('conf/thrower/hand_lob.yaml')));"
        "t=make_throw(cfg,3,12,ws);print(repr((t.release_pos,t.release_vel,t.spin,t.intercept_t0)))"
    )
    env = dict(os.environ, PYTHONHASHSEED="12345", PYTHONPATH=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, check=True
    ).stdout.strip()
    t = make_throw(load("hand_lob"), 3, 12, WS)
    assert out == repr((t.release_pos, t.release_vel, t.spin, t.intercept_t0))


def test_trial_rng_streams():
    a = trial_rng(7, "mechanical", 3, 0).random(4)
    np.testing.assert_array_equal(a, trial_rng(7, "mechanical", 3, 0).random(4))
    others = [
        trial_rng(7, "mechanical", 3, 1).random(4),
        trial_rng(7, "mechanical", 4, 0).random(4),
        trial_rng(8, "mechanical", 3, 0).random(4),
        trial_rng(7, "slow", 3, 0).random(4),
        throw_rng(7, "mechanical", 3).random(4),  # stream 0 is not the throw's own stream
    ]
    for o in others:
        assert not np.array_equal(a, o)
    with pytest.raises(ValueError, match="stream"):
        trial_rng(7, "mechanical", 3, -1)
    with pytest.raises(ValueError, match="seed"):
        make_throw(load("mechanical"), -1, 0, WS)
    with pytest.raises(ValueError, match="trial"):
        make_throw(load("mechanical"), 0, 2**32, WS)


# --------------------------------------------------------------------------- distributions


def _horizontal_speed(rows):
    v = np.array([t.release_vel for t in rows])
    return np.hypot(v[:, 0], v[:, 1]), v


def test_mechanical_statistics(mech1000):
    rows = mech1000
    yaw = np.array([t.yaw_deg for t in rows])
    right_by_yaw = np.mean(yaw < 0)
    right_by_side = np.mean([t.throw_side == "right" for t in rows])
    assert abs(right_by_yaw - 0.6) < 0.06
    assert abs(right_by_side - 0.6) < 0.06
    sigma = 0.3
    assert yaw.min() >= -6.0 - 5 * sigma and yaw.max() <= 6.3 + 5 * sigma
    assert yaw.min() < -5.0 and yaw.max() > 5.3  # the whole range is used
    vh, v = _horizontal_speed(rows)
    assert vh.mean() == pytest.approx(4.5, abs=0.01)
    assert vh.std() == pytest.approx(0.05, rel=0.15)
    elev = np.degrees(np.arctan2(v[:, 2], vh))
    assert elev.mean() == pytest.approx(46.0, abs=0.05)
    p = np.array([t.release_pos for t in rows])
    np.testing.assert_allclose(p.mean(axis=0), [3.9, 0.0, 0.7], atol=0.003)
    # backspin: axis ~ u x z, so the Magnus force lifts; ~5 rev/s
    w = np.array([t.spin for t in rows])
    rate = np.linalg.norm(w, axis=1) / (2 * np.pi)
    assert rate.mean() == pytest.approx(5.0, abs=0.1)
    u = np.stack([-np.cos(np.radians(yaw)), np.sin(np.radians(yaw)), np.zeros_like(yaw)], 1)
    lift = np.cross(w, u)[:, 2]
    assert np.all(lift[rate > 1.0] > 0)
    # the yaw recorded is the direction of the release velocity
    np.testing.assert_allclose(np.degrees(np.arctan2(v[:, 1], -v[:, 0])), yaw, atol=1e-9)


def test_yaw_without_noise_stays_in_range_and_plain_uniform():
    cfg = replace(load("mechanical"), yaw_std_deg=0.0)
    yaw = np.array([t.yaw_deg for t in make_ledger(cfg, 2, 600, WS)])
    assert yaw.min() >= -6.0 - 1e-9 and yaw.max() <= 6.3 + 1e-9
    uni = replace(cfg, right_fraction=-1.0)
    yaw = np.array([t.yaw_deg for t in make_ledger(uni, 2, 1000, WS)])
    assert abs(np.mean(yaw < 0) - 6.0 / 12.3) < 0.05
    assert abs(yaw.mean() - 0.15) < 0.4  # uniform mean (lo + hi) / 2, sd 3.55 / sqrt(1000)


def test_catch_geometry_matches_the_paper():
    """4.5 m/s horizontal, ~5.5 m/s at the catch, near shoulder height, ~0.87 s to the robot."""
    rows = make_ledger(load("mechanical"), 4, 6, WS)
    t = np.arange(0.0, 1.0, 5e-3)
    for row in rows:
        flight = integrate(row.release_pos, row.release_vel, row.spin, t, LACROSSE)
        p, v = flight.position, flight.velocity
        i = int(np.argmax(p[:, 0] < 0.3))
        assert np.linalg.norm(v[i]) == pytest.approx(5.5, abs=0.2)
        assert 1.0 <= p[i, 2] <= 1.4
        assert 0.84 <= t[int(np.argmax(p[:, 0] < 0.0))] <= 0.93
        assert row.reachable and 0.65 < row.intercept_t0 < row.intercept_t1 < 1.0


def test_speed_shifts_change_only_the_speed():
    base = load("mechanical")
    for name, speed in (("slow", 4.1), ("fast", 4.7)):
        cfg = load(name)
        assert cfg.speed_mps == speed
        same_nans = replace(base, yaw_deg=cfg.yaw_deg, aim_height_m=cfg.aim_height_m)
        assert replace(cfg, name="mechanical", speed_mps=4.5) == same_nans
        vh, _ = _horizontal_speed(make_ledger(cfg, 0, 200, WS))
        assert vh.mean() == pytest.approx(speed, abs=0.015)


def test_hand_lob_is_a_higher_slower_more_varied_throw():
    mech = make_ledger(load("mechanical"), 0, 400, WS)
    lob = make_ledger(load("hand_lob"), 0, 400, WS)

    def stats(rows):
        vh, v = _horizontal_speed(rows)
        p = np.array([t.release_pos for t in rows])
        apex = p[:, 2] + v[:, 2] ** 2 / (2 * 9.81)
        spin = np.linalg.norm([t.spin for t in rows], axis=1)
        return vh, apex, p, spin

    vm, am, pm, sm = stats(mech)
    vl, al, pl, sl = stats(lob)
    assert vl.mean() < vm.mean() - 0.5 and vl.std() > 3 * vm.std()
    assert al.mean() > am.mean() + 0.4
    assert np.all(pl.std(axis=0) > 5 * pm.std(axis=0))
    assert sl.mean() > sm.mean() and sl.std() > sm.std()
    yl = np.array([t.yaw_deg for t in lob])
    assert 2.5 < yl.std() < 4.5  # uniform +-5 deg (sd 2.9) plus 2 deg of scatter: sd ~3.5
    assert abs(np.mean(yl < 0) - 0.5) < 0.08  # unbiased


# --------------------------------------------------------------------------- reachability


@pytest.mark.parametrize("name", NAMES)
def test_every_named_thrower_is_reachable(name):
    rows = make_ledger(load(name), 0, 500, WS, LACROSSE)
    assert np.mean([t.reachable for t in rows]) >= 0.98


@pytest.mark.parametrize("yaw", [-9.5, -6.0, 0.0, 6.3, 8.0])
def test_yaw_sweep_is_reachable(yaw):
    cfg = with_fixed_yaw(load("yaw"), yaw)
    assert cfg.name == "yaw" and cfg.yaw_deg == yaw
    rows = make_ledger(cfg, 0, 100, WS)
    assert np.mean([t.reachable for t in rows]) >= 0.98
    y = np.array([t.yaw_deg for t in rows])
    assert np.all(np.abs(y - yaw) < 5 * cfg.yaw_std_deg)
    if abs(yaw) > 2:
        side = "left" if yaw > 0 else "right"
        assert all(t.throw_side == side for t in rows)


def test_fixed_yaw_without_noise_is_exact():
    cfg = replace(load("yaw"), yaw_deg=-9.5, yaw_std_deg=0.0)
    assert cfg.yaw_range_deg == (-9.5, -9.5)
    assert all(t.yaw_deg == pytest.approx(-9.5, abs=1e-12) for t in make_ledger(cfg, 1, 20, WS))


def test_intercept_window_is_consistent_with_an_independent_integration():
    rows = make_ledger(load("hand_lob"), 9, 4, WS) + make_ledger(load("slow"), 9, 3, WS)
    dt = PREDICTION_DT_S
    for row in rows:
        assert row.reachable
        assert row.intercept_t1 - row.intercept_t0 >= MIN_WINDOW_S - 1e-9
        t0, t1 = row.intercept_t0, row.intercept_t1
        times = np.array([t0 - dt, t0, t1, t1 + dt])
        p = integrate(row.release_pos, row.release_vel, row.spin, times, LACROSSE).position
        assert in_workspace(p[1], tol=1e-6) and in_workspace(p[2], tol=1e-6)
        assert not in_workspace(p[0], tol=-1e-6)  # first in-reach sample
        assert not in_workspace(p[3], tol=-1e-6)  # last in-reach sample
        assert in_workspace(row.intercept_pos)
        assert row.throw_side == ("left" if row.intercept_pos[1] > 0 else "right")


def test_unreachable_throws_have_nan_times_and_a_closest_approach():
    short = replace(load("mechanical"), speed_mps=1.5, speed_std_mps=0.0)  # lands in front
    rows = make_ledger(short, 0, 5, WS)
    for row in rows:
        assert not row.reachable
        assert math.isnan(row.intercept_t0) and math.isnan(row.intercept_t1)
        assert row.intercept_pos[0] > 0.8
        assert row.intercept_pos[2] == pytest.approx(WS.z_min_m, abs=0.05)
        assert row.throw_side == ("left" if row.intercept_pos[1] > 0 else "right")
    # aimed wide to the left: the closest approach is on the left
    wide = replace(load("mechanical"), yaw_deg=40.0, yaw_std_deg=0.0)
    row = make_throw(wide, 0, 0, WS)
    assert not row.reachable and row.throw_side == "left" and row.intercept_pos[1] > WS.rail_max_y
    # a minimum window longer than any crossing makes a crossing throw unreachable
    strict = replace(load("mechanical"), min_window_s=0.9)
    assert not make_throw(strict, 0, 0, WS).reachable


def test_intercept_windows_batched_equals_single_and_depends_on_the_ball():
    cfg = load("mechanical")
    rows = make_ledger(cfg, 3, 6, WS)
    p0 = np.array([r.release_pos for r in rows])
    v0 = np.array([r.release_vel for r in rows])
    w = np.array([r.spin for r in rows])
    batch = intercept_windows(p0, v0, w, WS, LACROSSE)
    for i in range(6):
        one = intercept_windows(p0[i], v0[i], w[i], WS, LACROSSE)
        assert one.t0[0] == batch.t0[i] and one.t1[0] == batch.t1[i]
        np.testing.assert_array_equal(one.pos[0], batch.pos[i])
    tennis = intercept_windows(p0, v0, w, WS, TENNIS)
    assert np.all(tennis.pos[:, 0] != batch.pos[:, 0])


# --------------------------------------------------------------------------- configs


@pytest.mark.parametrize("name", NAMES)
def test_yaml_files_match_the_schema(name):
    data = yaml.safe_load((CONF / f"{name}.yaml").read_text())
    data.pop("defaults", None)  # Hydra's defaults list (the schema), added by the composition
    assert set(data) == {f.name for f in fields(ThrowerConfig)}
    assert data["name"] == name
    assert all(isinstance(v, (int, float, str, bool)) for v in data.values())
    cfg = ThrowerConfig.from_mapping(data)
    assert cfg.name == name


def test_omegaconf_schema_merge_and_yaw_override():
    from omegaconf import OmegaConf

    def group(name):  # the file without Hydra's defaults list
        data = yaml.safe_load((CONF / f"{name}.yaml").read_text())
        data.pop("defaults", None)
        return OmegaConf.create(data)

    schema = OmegaConf.structured(ThrowerConfig)
    merged = OmegaConf.merge(schema, group("yaw"), OmegaConf.from_dotlist(["yaw_deg=-9.5"]))
    cfg = OmegaConf.to_object(merged)
    assert isinstance(cfg, ThrowerConfig) and cfg.yaw_deg == -9.5 and cfg.fixed_yaw
    assert math.isnan(OmegaConf.to_object(OmegaConf.merge(schema, group("yaw"))).yaw_deg)
    bad = OmegaConf.merge(schema, group("mechanical"), OmegaConf.from_dotlist(["speed_std_mps=-1"]))
    with pytest.raises(ValueError, match=r"thrower\.speed_std_mps"):
        OmegaConf.to_object(bad)


def test_defaults_are_the_mechanical_yaml():
    assert asdict(ThrowerConfig()).keys() == asdict(load("mechanical")).keys()
    a, b = asdict(ThrowerConfig()), asdict(load("mechanical"))
    for k in a:
        assert a[k] == b[k] or (math.isnan(a[k]) and math.isnan(b[k])), k


@pytest.mark.parametrize(
    "overrides, field, fragment",
    [
        ({"speed_mps": -4.5}, "speed_mps", "(0, 20]"),
        ({"speed_std_mps": -0.1}, "speed_std_mps", "[0, 5]"),
        ({"release_height_std_m": -0.01}, "release_height_std_m", "[0, 1]"),
        ({"release_distance_m": 0.0}, "release_distance_m", "(0, 20]"),
        ({"elevation_deg": 85.0}, "elevation_deg", "[-45, 80]"),
        ({"yaw_min_deg": 7.0}, "yaw_min_deg", "reversed yaw range"),
        ({"right_fraction": 1.5}, "right_fraction", "[0, 1]"),
        ({"right_fraction": -0.5}, "right_fraction", "-1"),
        ({"yaw_min_deg": 1.0, "yaw_max_deg": 5.0}, "right_fraction", "yaw_min_deg <= 0"),
        ({"yaw_deg": 60.0}, "yaw_deg", "[-45, 45]"),
        ({"yaw_deg": math.inf}, "yaw_deg", "nan"),
        ({"spin_std_rps": -1.0}, "spin_std_rps", "[0, 50]"),
        ({"min_window_s": -0.01}, "min_window_s", "[0, 1]"),
        ({"aim_height_m": 5.0}, "aim_height_m", "[0, 3]"),
        (
            {"aim_height_m": 1.2, "aim_x_m": 3.0, "release_distance_m": 3.3},
            "aim_x_m",
            "release_distance_m",
        ),
        ({"elevation_std_deg": math.nan}, "elevation_std_deg", "finite"),
        ({"speed_mps": "fast"}, "speed_mps", "number"),
        ({"name": ""}, "name", "non-empty"),
    ],
)
def test_validation_names_the_field_and_the_range(overrides, field, fragment):
    with pytest.raises(ValueError) as err:
        ThrowerConfig(**overrides)
    msg = str(err.value)
    assert f"thrower.{field}" in msg
    assert fragment in msg


def test_valid_edge_cases_and_none_means_unused():
    ThrowerConfig(right_fraction=-1.0, yaw_min_deg=2.0, yaw_max_deg=5.0)  # plain uniform: any range
    ThrowerConfig(yaw_deg=10.0, yaw_min_deg=2.0, yaw_max_deg=5.0)  # fixed yaw: right_fraction moot
    ThrowerConfig(right_fraction=0.0)
    ThrowerConfig(right_fraction=1.0)
    assert math.isnan(ThrowerConfig(yaw_deg=None).yaw_deg)
    assert not ThrowerConfig(aim_height_m=None).aimed
    with pytest.raises(ValueError, match=r"thrower\.bogus"):
        ThrowerConfig.from_mapping({"bogus": 1.0})
    with pytest.raises(ValueError, match="n_trials"):
        make_ledger(ThrowerConfig(), 0, -1, WS)
    assert make_ledger(ThrowerConfig(), 0, 0, WS) == []


# independent statement of the allowed ranges: (low, high, low-open)
ORACLE = {
    "release_distance_m": (0.0, 20.0, True),
    "release_distance_std_m": (0.0, 2.0, False),
    "release_lateral_m": (-3.0, 3.0, False),
    "release_lateral_std_m": (0.0, 1.0, False),
    "release_height_m": (0.0, 3.0, False),
    "release_height_std_m": (0.0, 1.0, False),
    "speed_mps": (0.0, 20.0, True),
    "speed_std_mps": (0.0, 5.0, False),
    "elevation_deg": (-45.0, 80.0, False),
    "elevation_std_deg": (0.0, 20.0, False),
    "yaw_std_deg": (0.0, 10.0, False),
    "spin_mean_rps": (-50.0, 50.0, False),
    "spin_std_rps": (0.0, 50.0, False),
    "spin_axis_std_deg": (0.0, 90.0, False),
    "aim_height_std_m": (0.0, 1.0, False),
    "aim_x_m": (-1.0, 3.0, False),
    "min_window_s": (0.0, 1.0, False),
}


@settings(max_examples=300, deadline=None)
@given(
    field=st.sampled_from(sorted(ORACLE)),
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.floats(min_value=-60, max_value=100),
        st.sampled_from([0.0, -0.0, 1.0, 2.0, 3.0, 5.0, 20.0, 50.0, 80.0, 90.0, -1.0, -45.0]),
    ),
)
def test_validation_property_single_field(field, value):
    lo, hi, lo_open = ORACLE[field]
    ok = math.isfinite(value) and (lo < value if lo_open else lo <= value) and value <= hi
    if ok:
        assert getattr(ThrowerConfig(**{field: value}), field) == value
    else:
        with pytest.raises(ValueError, match=rf"thrower\.{field}\b"):
            ThrowerConfig(**{field: value})


@settings(max_examples=200, deadline=None)
@given(
    lo=st.floats(-50, 50),
    hi=st.floats(-50, 50),
    frac=st.one_of(st.just(-1.0), st.floats(-2, 2)),
    fixed=st.one_of(st.just(math.nan), st.floats(-50, 50)),
)
def test_validation_property_yaw(lo, hi, frac, fixed):
    cfg = dict(yaw_min_deg=lo, yaw_max_deg=hi, right_fraction=frac, yaw_deg=fixed)
    in_lim = lambda v: -45 <= v <= 45  # noqa: E731
    ok = (
        in_lim(lo)
        and in_lim(hi)
        and lo <= hi
        and (math.isnan(fixed) or in_lim(fixed))
        and (frac == -1.0 or 0 <= frac <= 1)
        and (frac == -1.0 or not math.isnan(fixed) or lo <= 0 <= hi)
    )
    if ok:
        c = replace(ThrowerConfig(**cfg), yaw_std_deg=0.0)
        a, b = c.yaw_range_deg
        for trial in range(3):
            *_, yaw = sample_release(c, throw_rng(0, c.name, trial))
            assert a - 1e-9 <= yaw <= b + 1e-9
    else:
        fields_re = r"thrower\.(yaw_min_deg|yaw_max_deg|yaw_deg|right_fraction)"
        with pytest.raises(ValueError, match=fields_re):
            ThrowerConfig(**cfg)


@pytest.mark.parametrize("thrower", ["mechanical", "slow", "fast", "hand_lob", "yaw_m9.5", "yaw_8"])
def test_reachable_means_the_robot_can_reach_it(thrower):
    """The coarse workspace that flags reachability is checked against the real kinematics:
    for reachable throws the head can be put (IK) on the ball at mid-window with the net normal
    along the ball's velocity (the catch pose), in at least 95 % of cases."""
    from hydra import compose, initialize_config_dir

    from harness.config import register, validate
    from harness.robot import load_robot

    register()
    conf = Path(__file__).resolve().parent.parent / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = validate(compose(config_name="config", overrides=[f"thrower={thrower}"])).thrower
    robot = load_robot()
    throws = [t for t in make_ledger(cfg, 3, 40, robot.workspace(), LACROSSE) if t.reachable]
    solved = 0
    for t in throws:
        t_mid = 0.5 * (t.intercept_t0 + t.intercept_t1)
        flight = integrate(t.release_pos, t.release_vel, t.spin, [t_mid], LACROSSE)
        p, v = flight.position, flight.velocity
        _, ok = robot.ik(p[0], v[0] / np.linalg.norm(v[0]))
        solved += ok
    assert len(throws) >= 38 and solved >= 0.95 * len(throws), f"{solved}/{len(throws)}"
