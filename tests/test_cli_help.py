"""The command-line help lists the public config groups only (not the plugins' private
``_schema/...`` groups): harness/cli_help.py + conf/hydra/help/*.yaml."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from harness.cli_help import is_public_group

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = {"backend", "ball", "controller", "experiment", "thrower", "tune", "tune/tuned"}


def _group_lines(help_text: str) -> dict[str, list[str]]:
    section = help_text.split("== Configuration groups ==", 1)[1].split("\n\n", 2)[1]
    lines = [ln for ln in section.splitlines() if re.match(r"^[\w/]+: ", ln)]
    return {ln.split(": ", 1)[0]: ln.split(": ", 1)[1].split(", ") for ln in lines}


@pytest.mark.parametrize("module", ["harness", "harness.tune", "harness.train"])
def test_help_lists_public_groups_only(module):
    res = subprocess.run([sys.executable, "-m", module, "--help"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "_schema" not in res.stdout
    groups = _group_lines(res.stdout)
    assert set(groups) == PUBLIC
    assert {"hold", "sqp", "bgs", "hybrid"} <= set(groups["controller"])
    assert {"sim", "sim_shifted", "hardware"} <= set(groups["backend"])


def test_public_group_predicate():
    assert is_public_group("controller") and is_public_group("tune/tuned")
    assert not is_public_group("_schema") and not is_public_group("_schema/controller")
    assert not is_public_group("hydra") and not is_public_group("hydra/launcher")


def test_the_group_list_is_built_only_when_the_help_is_asked_for():
    """A run's start-up never pays for the help's group list (``harness.cli_help``'s note)."""
    from omegaconf import OmegaConf

    from harness import cli_help

    assert cli_help.help_requested(["controller=sqp", "--help"]) and cli_help.help_requested(["-h"])
    assert not cli_help.help_requested(["controller=sqp", "sweep_name=-h", "--hydra-help"])
    calls = []
    real = cli_help.public_config_groups
    try:
        cli_help.public_config_groups = lambda: calls.append(1) or "controller: sqp"
        for argv, expected in ((["trials=2"], ""), (["--help"], "controller: sqp")):
            cli_help.register_help_resolver(argv)
            assert OmegaConf.create({"t": "${public_config_groups:}"}).t == expected
        assert calls == [1]
    finally:
        cli_help.public_config_groups = real
        cli_help.register_help_resolver([])
