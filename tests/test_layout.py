"""Dependencies point one way: sitl <- autopilot <- mavlink_io <- testing <- tools (all under
quad_sitl). The testing API drives vehicles as processes; the command line's bench uses it."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {
    "sitl": {"autopilot", "mavlink_io", "tools", "testing"},
    "autopilot": {"mavlink_io", "tools", "testing"},
    "mavlink_io": {"tools", "testing"},
    "testing": {"tools"},
}


def imported_packages(path: Path) -> set[str]:
    """The project's subpackages (sitl, autopilot, ...) that ``path`` imports."""
    tree = ast.parse(path.read_text())
    modules = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            modules |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            modules.add(node.module)
    return {m.split(".")[1] for m in modules if m.startswith("quad_sitl.") and "." in m}


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_upward_imports(package):
    bad = {}
    for f in (ROOT / package).rglob("*.py"):
        hit = imported_packages(f) & FORBIDDEN[package]
        if hit:
            bad[str(f.relative_to(ROOT))] = sorted(hit)
    assert not bad


CLOCK_MODULES = {"time", "datetime"}


def clock_reads(path: Path) -> list[str]:
    """Every use of a clock module in ``path``: ``import time`` and its attributes,
    ``from time import ...``, ``datetime``, whatever the names they are bound to."""
    tree = ast.parse(path.read_text())
    aliases, found = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in CLOCK_MODULES:
                    aliases.add(a.asname or a.name.split(".")[0])
        elif (isinstance(node, ast.ImportFrom) and node.module
              and node.module.split(".")[0] in CLOCK_MODULES):  # fmt: skip
            found += [f"from {node.module} import {a.name}" for a in node.names]
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in aliases):  # fmt: skip
            found.append(f"{node.value.id}.{node.attr} (line {node.lineno})")
    return found


# The one clock read allowed: Simulation.run reports how long its flight took in wall time,
# and Simulation.warm_up how long the compile took.
ALLOWED = {"autopilot/simulation.py": {"time.perf_counter"}}


def test_no_wall_clock_in_model_or_controllers():
    for package in ("sitl", "autopilot"):
        for f in (ROOT / package).rglob("*.py"):
            allowed = ALLOWED.get(str(f.relative_to(ROOT)), set())
            bad = [r for r in clock_reads(f) if r.split(" ")[0] not in allowed]
            assert not bad, (f, bad)


def test_the_clock_check_sees_every_spelling(tmp_path):
    f = tmp_path / "m.py"
    f.write_text(
        "import time as t\nimport datetime\nfrom time import monotonic\n"
        "a = t.monotonic()\nb = datetime.datetime.now()\nc = monotonic()\n"
    )
    reads = clock_reads(f)
    assert "from time import monotonic" in reads
    assert any(r.startswith("t.monotonic") for r in reads)
    assert any(r.startswith("datetime.datetime") for r in reads)


def test_vehicle_start_does_not_import_the_slow_modules():
    # The first HEARTBEAT must come within a second of launch: scipy.signal costs about a
    # second to import and numba about as much, so the vehicle's start path imports neither.
    import subprocess
    import sys

    code = ("import sys, quad_sitl.tools.cli, quad_sitl.tools.run, quad_sitl.mavlink_io.vehicle, "
            "quad_sitl.autopilot.flight; "
            "print(sorted(m for m in ('scipy.signal', 'numba', 'matplotlib') "
            "if m in sys.modules))")  # fmt: skip
    r = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
