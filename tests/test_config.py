"""Config composition and validation: every combination composes; bad input fails early with
the field's name and its allowed range."""

import itertools
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException, MissingConfigException

from harness.config import ConfigError, register, validate

CONF = Path(__file__).resolve().parent.parent / "conf"
register()


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def composed(*overrides: str):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


@pytest.mark.parametrize(
    "controller,thrower,backend",
    list(itertools.product(options("controller"), options("thrower"), options("backend"))),
)
def test_every_combination_composes_and_validates(controller, thrower, backend):
    for ball in options("ball"):
        cfg = composed(f"controller={controller}", f"thrower={thrower}", f"backend={backend}", f"ball={ball}")
        run = validate(cfg)
        assert run.controller.name == controller
        # yaw_<angle> files are the yaw thrower at a fixed angle (same name: paired draws)
        assert run.thrower.name == thrower.split("_")[0] if thrower.startswith("yaw_") else thrower
        assert run.backend.name == backend
        assert run.ball.name == ball


def test_defaults():
    run = validate(composed())
    assert run.thrower.name == "mechanical" and run.backend.name == "sim"
    assert run.trials >= 1 and run.seed == 0


def test_experiment_presets_compose():
    """Each preset composes, and every value its sweep lists is an option that validates."""
    for exp in options("experiment"):
        validate(composed(f"+experiment={exp}"))
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            hcfg = compose(config_name="config", overrides=[f"+experiment={exp}"], return_hydra_config=True)
        params = hcfg.hydra.sweeper.params or {}
        assert params, f"experiment {exp} sweeps nothing"
        for group, values in params.items():
            for value in str(values).split(","):
                assert value in options(group), f"{exp}: {group}={value} is not an option"
                validate(composed(f"+experiment={exp}", f"{group}={value}"))


@pytest.mark.parametrize(
    "override,field,allowed",
    [
        ("trials=-1", "trials", "[1, 1000000]"),
        ("trials=0", "trials", "[1, 1000000]"),
        ("seed=-3", "seed", "[0, 2**32)"),
        ("thrower.speed_mps=-4.5", "thrower.speed_mps", "(0, 20]"),
        ("thrower.yaw_min_deg=8", "yaw_min_deg", "reversed yaw range"),
        ("backend.physics_rate_hz=1000", "backend.physics_rate_hz", "whole multiple"),
        ("backend.physics_rate_hz=240", "backend.physics_rate_hz", "whole multiple"),
        ("backend.pd_delay_s=-0.01", "backend.pd_delay_s", "[0, 0.2]"),
        ("backend.perception.rate_hz=-5", "perception.rate_hz", "(0, 10000]"),
        ("loop.latency_mode=fast", "loop.latency_mode", "['measured', 'modelled']"),
        ("predictor.model=magic", "predictor.model", "['ballistic', 'drag']"),
        ("ball.mass_kg=0", "ball.mass_kg", "[0.001, 10]"),
    ],
)
def test_out_of_range_values_name_field_and_range(override, field, allowed):
    cfg = composed(override)
    with pytest.raises(ConfigError) as err:
        validate(cfg)
    assert field in str(err.value) and allowed in str(err.value)


def test_unknown_option_lists_available():
    with pytest.raises(MissingConfigException) as err:
        composed("controller=nonexistent")
    msg = str(err.value)
    assert "Available options" in msg and "hold" in msg


def test_unknown_key_and_wrong_type_are_rejected_at_composition():
    with pytest.raises(ConfigCompositionException):
        composed("thrower.no_such_field=1")
    with pytest.raises(ConfigCompositionException):
        composed("trials=many")


def test_yaw_thrower_fixed_angle():
    run = validate(composed("thrower=yaw", "thrower.yaw_deg=-9.5"))
    assert run.thrower.yaw_range_deg == (-9.5, -9.5)


def test_config_hash_ignores_trial_count_only():
    a = validate(composed("trials=3")).config_hash
    b = validate(composed("trials=30")).config_hash
    c = validate(composed("seed=1")).config_hash
    assert a == b and a != c


def test_config_hash_follows_checkpoint_contents(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    a.write_bytes(b"policy one")
    b.write_bytes(b"policy one")
    ha = validate(composed("controller=bgs", f"controller.checkpoint={a}")).config_hash
    hb = validate(composed("controller=bgs", f"controller.checkpoint={b}")).config_hash
    b.write_bytes(b"policy two")
    hb2 = validate(composed("controller=bgs", f"controller.checkpoint={b}")).config_hash
    assert ha != hb  # the path is part of the config
    assert hb != hb2  # and so are the file's contents
