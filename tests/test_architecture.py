"""The dependency direction of docs/architecture.md, read from the import statements of every file.

* The framework (``harness/``) and the reports (``reports/``) never import a plugin
  (``controllers``, ``sim``, ``hardware``), statically or through ``importlib`` / a string
  target; only the composition root may (``COMPOSITION_ROOT``, as small as it can be).
* Plugins never import each other: ``controllers.sqp`` <-> ``controllers.bgs``,
  ``controllers.hold``, and ``controllers`` <-> ``sim`` <-> ``hardware``.
* Reports read records only: no Hydra, no PyBullet, no JAX or CasADi, also not transitively
  through a harness module they import.
* Every plugin is found through an ``agile_catching.plugins`` entry point and registers what it
  provides; a schema is not a choosable option of its config group.
"""

from __future__ import annotations

import ast
import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PLUGINS = ("controllers", "sim", "hardware")
# Files that build plugins from config (they name none, but run what the registry holds) or
# that a later task rewrites: harness/train.py (BGS training) until the generic tuner replaces it.
COMPOSITION_ROOT = {"harness/train.py"}


def imports_of(path: Path) -> set[str]:
    """Dotted module names imported by ``path`` (absolute imports, relative ones resolved), plus
    string arguments of ``importlib.import_module`` / ``__import__`` calls."""
    tree = ast.parse(path.read_text())
    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            fn = node.func
            name = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", "")
            if name in ("import_module", "__import__") and isinstance(node.args[0].value, str):
                out.add(node.args[0].value)
    return out


def top(module: str) -> str:
    return module.split(".")[0]


def plugin_of(module: str) -> str:
    """The plugin a module belongs to: ``controllers.<name>`` or ``sim`` / ``hardware``."""
    parts = module.split(".")
    if parts[0] == "controllers":
        return ".".join(parts[:2]) if len(parts) > 1 else "controllers"
    return parts[0]


def files(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def string_targets(path: Path) -> set[str]:
    """String constants that look like a plugin's dotted target ("sim.backend.X")."""
    tree = ast.parse(path.read_text())
    return {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and n.value.split(".")[0] in PLUGINS and "." in n.value and " " not in n.value}


@pytest.mark.parametrize("package", ["harness", "reports"])
def test_framework_and_reports_never_import_a_plugin(package):
    bad = []
    for path in files(package):
        rel = str(path.relative_to(ROOT))
        if rel in COMPOSITION_ROOT:
            continue
        plugin_imports = sorted(m for m in imports_of(path) if top(m) in PLUGINS)
        if plugin_imports:
            bad.append(f"{rel} imports {plugin_imports}")
        if string_targets(path):
            bad.append(f"{rel} names plugin targets {sorted(string_targets(path))}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("package", PLUGINS)
def test_plugins_never_import_each_other(package):
    bad = []
    for path in files(package):
        rel = path.relative_to(ROOT)
        own = plugin_of(".".join(rel.with_suffix("").parts))
        for mod in sorted(imports_of(path)):
            if top(mod) in PLUGINS and plugin_of(mod) not in (own, "controllers"):
                bad.append(f"{rel} ({own}) imports {mod}")
            elif top(mod) in ("reports",):
                bad.append(f"{rel} ({own}) imports {mod}")
    assert not bad, "\n".join(bad)


def test_the_checker_catches_what_it_forbids(tmp_path):
    """The rules above are not vacuous: a forbidden import of each kind is detected."""
    probe = ROOT / "harness" / "_architecture_probe.py"
    probe.write_text("import importlib\nfrom sim.backend import SimConfig\nimportlib.import_module('controllers.sqp')\n")
    try:
        assert {"sim.backend", "controllers.sqp"} <= {m for m in imports_of(probe)}
    finally:
        probe.unlink()
    rel = ROOT / "controllers" / "bgs" / "_architecture_probe.py"
    rel.write_text("from ..sqp import config\n")
    try:
        mods = imports_of(rel)
        assert "controllers.sqp" in mods and plugin_of("controllers.sqp") != plugin_of("controllers.bgs.x")
    finally:
        rel.unlink()


def test_reports_import_no_hydra_pybullet_jax_or_casadi():
    """Importing the whole reports package (and what it pulls from harness) loads none of them."""
    code = (
        "import sys, reports.__main__, reports.build, reports.load, reports.tables, reports.figures, reports.trajectories\n"
        "bad = sorted(m for m in ('hydra', 'pybullet', 'jax', 'casadi', 'controllers', 'sim', 'hardware') if m in sys.modules)\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "", f"reports imported {out.stdout.strip()}"


def test_discovering_the_plugins_and_building_the_config_store_imports_no_jax():
    """Every ``python -m harness`` start (a config error, ``controller=sqp``) discovers every plugin;
    only a run that builds the BGS controller pays JAX's import."""
    code = (
        "import sys\nfrom harness.config import register\nregister()\n"
        "import controllers.bgs as b\nassert b.BGSControllerConfig().arch().n_hist > 0\n"
        "print('jax' in sys.modules)\n"
        "b.BGSController\nprint('jax' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["False", "True"]


def test_every_plugin_is_an_entry_point_that_registers():
    from harness import plugins

    registry = plugins.discover()
    by_plugin = {e.plugin for e in registry.entries()}
    assert {"hold", "sqp", "bgs", "sim"} <= by_plugin
    for entry in registry.entries():
        assert entry.load() is not None  # the target exists
        if entry.kind in plugins.CONFIGURABLE:
            assert dataclasses.is_dataclass(entry.schema), entry  # a frozen config dataclass
            assert entry.schema.__dataclass_params__.frozen, entry
    names = {e.name for e in registry.entries(plugins.CONTROLLER)}
    assert {"hold", "sqp", "bgs"} <= names
    assert "sim" in {e.name for e in registry.entries(plugins.BACKEND)}


def test_schemas_are_not_choosable_options():
    """``controller=<schema>`` is refused at composition (the schemas live in ``_schema/``)."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import MissingConfigException

    from harness.config import register

    register()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        for override in ("controller=base_sqp", "controller=_schema/controller/sqp", "backend=base_sim"):
            with pytest.raises(MissingConfigException):
                compose(config_name="config", overrides=[override])
        with pytest.raises(Exception, match="_schema"):
            compose(config_name="config", overrides=["+_schema/controller=sqp"])


def test_registry_refuses_inconsistent_registrations():
    from harness.plugins import BACKEND, CONTROLLER, PluginError, Registry

    r = Registry()
    r.add(CONTROLLER, "x", target="pkg.mod.X", schema=dict)
    with pytest.raises(PluginError, match="registered twice"):
        r.add(CONTROLLER, "x", target="pkg.mod.Y", schema=dict)
    with pytest.raises(PluginError, match="needs a config schema"):
        r.add(BACKEND, "y", target="pkg.mod.Y")
    with pytest.raises(PluginError, match="unknown kind"):
        r.add("tuner_of_things", "z", target="pkg.mod.Z")
    with pytest.raises(PluginError, match="no controller 'nope'"):
        r.get(CONTROLLER, "nope")
    with pytest.raises(PluginError, match="cannot load"):
        r.get(CONTROLLER, "x").load()
