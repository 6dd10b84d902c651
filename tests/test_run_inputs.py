"""Damaged or unusable inputs outside the records: policy checkpoints (under the key that named
them), the tuner/training state, the SQP solver cache; the run layout's path encoding."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from harness.records import DamagedFile
from harness.sweep import overrides_of, overrides_path, parse_overrides


def test_missing_and_damaged_checkpoints_are_named_under_their_key(tmp_path):
    from controllers.bgs.controller import load_checkpoint, resolve_checkpoint

    key = "train.init_checkpoint"
    with pytest.raises(FileNotFoundError, match=r"^train\.init_checkpoint: '.*nope\.npz' does not exist"):
        resolve_checkpoint(str(tmp_path / "nope.npz"), key=key)
    for content in (b"", b"garbage"):
        bad = tmp_path / "bad.npz"
        bad.write_bytes(content)
        with pytest.raises(DamagedFile) as exc:
            load_checkpoint(bad, key=key)
        msg = str(exc.value)
        assert msg.startswith(f"{bad}: not a readable policy checkpoint (train.init_checkpoint)")
        assert "point train.init_checkpoint at a checkpoint" in msg and "pickle" not in msg
    np.savez(tmp_path / "other.npz", a=np.zeros(3))  # a valid archive, not a checkpoint
    with pytest.raises(DamagedFile, match=r"other\.npz: damaged policy checkpoint .*missing member: format"):
        load_checkpoint(tmp_path / "other.npz")


def test_corrupt_training_state_is_one_line_naming_the_file(tmp_path):
    from harness.tune.checkpoint import STATE_FILE, CheckpointError, load_state, save_state

    save_state(tmp_path, {"theta": np.arange(2000.0)}, {"iteration": 3}, "log")
    data = (tmp_path / STATE_FILE).read_bytes()
    (tmp_path / STATE_FILE).write_bytes(data[: len(data) // 2])  # a copy cut short
    with pytest.raises(CheckpointError) as exc:
        load_state(tmp_path)
    assert str(tmp_path / STATE_FILE) in str(exc.value) and "delete it to start this run over" in str(exc.value)


def test_unwritable_sqp_cache_warns_and_falls_back(tmp_path, monkeypatch):
    from controllers.sqp.codegen import cache_dir

    (tmp_path / "file").write_text("x")
    monkeypatch.setenv("AGILE_CACHE", str(tmp_path / "file" / "cache"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        d = cache_dir()
    assert d != tmp_path / "file" / "cache" and d.is_dir()
    (d / ".probe").write_text("ok")  # writable
    assert any("is not writable; compiling into" in str(w.message) for w in caught)


def test_override_path_segments_round_trip():
    ovs = ["thrower.yaw_deg=-9.5", "controller.checkpoint=/tmp/a b/c,d.npz", "trials=5", "+ball=tennis"]
    exclude = ["trials", "controller", "thrower"]
    path = overrides_path(ovs, exclude)
    assert path == "ball=tennis/controller.checkpoint=%2Ftmp%2Fa%20b%2Fc%2Cd.npz/thrower.yaw_deg=-9.5/run"
    assert parse_overrides(Path("sqp/yaw/sim/seed0") / path) == overrides_of(ovs, exclude) == {
        "ball": "tennis", "controller.checkpoint": "/tmp/a b/c,d.npz", "thrower.yaw_deg": "-9.5"}
    assert overrides_path(["trials=3"], exclude) == "run"
    long = overrides_path([f"controller.checkpoint={'x' * 300}"], exclude)
    assert long.startswith("controller.checkpoint=sha-") and len(long.split("/")[0]) < 60
