"""Compiled kernels recompile when a file they are built from changes (sitl/jit_cache.py)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

KERNEL = """
import numba
import dep
{guard}

@numba.njit(cache=True)
def kernel():
    return dep.value() + 0.5

{call}
print(kernel())
"""


def _run(tmp: Path, module: str) -> str:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp), *sys.path])}
    r = subprocess.run(
        [sys.executable, "-c", f"import {module}"], env=env, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def test_an_edited_dependency_reaches_the_cached_kernel(tmp_path):
    dep = tmp_path / "dep.py"
    dep.write_text("import numba\n\n@numba.njit(cache=True)\ndef value():\n    return 1.0\n")
    (tmp_path / "guarded.py").write_text(
        KERNEL.format(
            guard="from quad_sitl.sitl.jit_cache import drop_stale",
            call="drop_stale([kernel], [dep.__file__, __file__])",
        )
    )
    (tmp_path / "plain.py").write_text(KERNEL.format(guard="", call=""))
    assert _run(tmp_path, "guarded") == _run(tmp_path, "plain") == "1.5"
    assert _run(tmp_path, "guarded") == "1.5"  # loaded from the cache, still right

    dep.write_text(dep.read_text().replace("1.0", "2.0"))
    assert _run(tmp_path, "guarded") == "2.5"
    # Numba alone keys the kernel by its own file, so it loads the old machine code.
    assert _run(tmp_path, "plain") == "1.5"


def test_the_kernels_are_keyed_by_the_file_of_the_constants_they_compile_in():
    """The batch kernel and the compiled plant step compile in G from sitl/airframe.py: an
    edited G must reach them, so that file is in their cache key."""
    from quad_sitl.autopilot import batch
    from quad_sitl.sitl import airframe, dynamics, fast

    for kernel in (batch, fast):
        assert airframe.__file__ in kernel.SOURCES and dynamics.__file__ in kernel.SOURCES
    assert fast.__file__ in batch.SOURCES
