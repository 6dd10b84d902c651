"""The dependency direction of ARCHITECTURE.md: controllers, sim and reports import only
harness (and themselves); harness imports controllers/sim only in its composition root."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("harness", "controllers", "sim", "hardware", "reports")
COMPOSITION_ROOT = {"harness/__main__.py", "harness/run.py", "harness/config.py", "harness/train.py"}


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out & set(PACKAGES)


@pytest.mark.parametrize("package", PACKAGES)
def test_dependency_direction(package):
    allowed = {package, "harness"}
    bad = []
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = str(path.relative_to(ROOT))
        extra = imported_packages(path) - allowed
        if package == "harness" and rel in COMPOSITION_ROOT:
            extra -= {"controllers", "sim", "hardware"}
        if extra:
            bad.append(f"{rel} imports {sorted(extra)}")
    assert not bad, "\n".join(bad)
