"""Dependencies point one way: sitl <- autopilot <- mavlink_io <- tools."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "sitl": {"autopilot", "mavlink_io", "tools"},
    "autopilot": {"mavlink_io", "tools"},
    "mavlink_io": {"tools"},
}


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_upward_imports(package):
    bad = {}
    for f in (ROOT / package).rglob("*.py"):
        hit = imported_packages(f) & FORBIDDEN[package]
        if hit:
            bad[str(f.relative_to(ROOT))] = sorted(hit)
    assert not bad


def test_no_wall_clock_in_model_or_controllers():
    for package in ("sitl", "autopilot"):
        for f in (ROOT / package).rglob("*.py"):
            if f.name == "simulation.py":  # measures its own wall time for reports only
                continue
            text = f.read_text()
            assert "time.time(" not in text and "perf_counter" not in text, f
