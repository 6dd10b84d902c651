"""The installable tool: the wheel carries conf/ and the assets, the console scripts run from
any directory with their own help, tab completion answers, and start-up output is quiet.

(The full check, a non-editable install into a fresh venv running ``agile-catch
controller=hold trials=2`` from /tmp, is slow and network-bound; it was run once by hand:
README "Install as a tool".)"""

import logging
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
BANNER = "pybullet build time"


def script(name: str) -> str:
    path = BIN / name
    if not path.exists():
        pytest.fail(f"console script {name} is not installed next to {sys.executable}: run pip install -e .")
    return str(path)


def run(args: list[str], cwd: Path, **env: str) -> subprocess.CompletedProcess:
    full_env = dict(os.environ, PYTHONUNBUFFERED="1", **env)
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=300, env=full_env)


def test_wheel_contains_conf_and_assets(tmp_path):
    """``pip wheel`` of the project (a copy of its sources): every conf/**/*.yaml, the robot
    assets, the shipped checkpoint and the console scripts are in the wheel."""
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(
        ".git", ".venv*", "outputs", "multirun", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
        ".hypothesis", "docs", "tests", "benchmarks", ".gl", ".whl"))
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", str(src), "-w", str(tmp_path / "dist")],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout + res.stderr
    (wheel,) = (tmp_path / "dist").glob("agile_catching-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    conf = {p.relative_to(ROOT).as_posix() for p in (ROOT / "conf").rglob("*.yaml")}
    assert conf and conf <= names, f"missing from the wheel: {sorted(conf - names)}"
    assert {"conf/__init__.py", "conf/hydra/help/agile_catch.yaml", "conf/hydra/launcher/slurm.yaml"} <= names
    assets = {p.relative_to(ROOT).as_posix() for p in (ROOT / "harness" / "assets").rglob("*") if p.is_file()}
    assert assets and assets <= names, f"missing from the wheel: {sorted(assets - names)}"
    assert "controllers/bgs/checkpoints/bgs_sim.npz" in names
    (entry_points,) = [n for n in names if n.endswith(".dist-info/entry_points.txt")]
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    for line in ("agile-catch = harness.__main__:main", "agile-catch-plan = harness.plan:main"):
        assert line in text


def test_console_script_runs_from_another_directory(tmp_path):
    res = run([script("agile-catch"), "controller=hold", "trials=2", "progress=false"], cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "| all | 2 |" in res.stdout
    run_dirs = [p.parent for p in (tmp_path / "outputs").rglob("*.parquet")]
    assert run_dirs and all(tmp_path in d.parents for d in run_dirs)  # records under the caller's cwd
    assert BANNER not in res.stdout + res.stderr


def test_help_is_the_apps_own(tmp_path):
    res = run([script("agile-catch"), "--help"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert out.startswith("agile-catch: run catching trials")
    assert "== Configuration groups ==" in out and "controller:" in out and "hold" in out
    assert 'eval "$(agile-catch -sc install=bash)"' in out  # a literal $ survived the template
    assert "powered by Hydra" not in out
    assert BANNER not in res.stdout + res.stderr


def test_tab_completion_answers_options_and_keys(tmp_path):
    line = "agile-catch controller="
    res = run([script("agile-catch"), "-sc", "query=bash"], cwd=tmp_path, COMP_LINE=line, COMP_POINT=str(len(line)))
    assert res.returncode == 0, res.stderr
    assert {"controller=hold", "controller=sqp", "controller=bgs"} <= set(res.stdout.split())
    line = "agile-catch tri"
    keys = run([script("agile-catch"), "-sc", "query=bash"], cwd=tmp_path, COMP_LINE=line, COMP_POINT=str(len(line)))
    assert "trials=" in keys.stdout.split()
    install = run([script("agile-catch"), "-sc", "install=bash"], cwd=tmp_path)
    assert "complete -o nospace -o default -F hydra_bash_completion agile-catch" in install.stdout


def test_plan_console_script(tmp_path):
    res = run([script("agile-catch-plan"), "--simulations", "0"], cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "265 throws" in res.stdout and "269 paired throws" in res.stdout


def test_start_up_is_quiet():
    """Without the helper PyBullet prints its banner (so the check can fail); with it, nothing,
    and JAX's loggers are held at WARNING."""
    loud = run([sys.executable, "-c", "import pybullet"], cwd=ROOT)
    assert BANNER in loud.stdout + loud.stderr
    quiet = run([sys.executable, "-c", "from harness.quiet import silence_third_party_output as s; s(); "
                 "import pybullet, sys; print('imported', 'pybullet' in sys.modules)"], cwd=ROOT)
    assert quiet.returncode == 0 and quiet.stdout.strip() == "imported True" and BANNER not in quiet.stderr

    from harness.quiet import silence_third_party_output

    silence_third_party_output()
    assert logging.getLogger("jax._src.xla_bridge").getEffectiveLevel() >= logging.WARNING
