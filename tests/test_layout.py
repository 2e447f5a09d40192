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


def test_vehicle_start_does_not_import_the_slow_modules():
    # The first HEARTBEAT must come within a second of launch: scipy.signal costs about a
    # second to import and numba about as much, so the vehicle's start path imports neither.
    import subprocess
    import sys

    code = ("import sys, tools.cli, tools.run, mavlink_io.vehicle, autopilot.flight; "
            "print(sorted(m for m in ('scipy.signal', 'numba', 'matplotlib') "
            "if m in sys.modules))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
