"""The pytest plugin of ``quad_sitl.testing``, loaded by pytest wherever quad-sitl is installed.

Fixtures:

- ``sitl_start``: a function ``start(target="quad-sitl", params=None, speedup=10)`` that starts
  a vehicle in the test's temporary folder and returns its ``Sitl``; ``target="arducopter"``
  starts ArduCopter's SITL instead (skipped, saying why, when no binary is given). Every
  vehicle it started is stopped after the test.
- ``sitl``: one ``quad-sitl run`` vehicle, connected, streams requested.

Option: ``--arducopter BINARY`` (or the environment variable QUAD_SITL_ARDUCOPTER), the path
of ``build/sitl/bin/arducopter`` in an ArduPilot tree that was built with ``./waf copter``.
"""

from __future__ import annotations

import pytest


def pytest_addoption(parser) -> None:
    group = parser.getgroup("quad-sitl")
    group.addoption(
        "--arducopter",
        metavar="BINARY",
        default=None,
        help="ArduCopter SITL binary for tests that also fly against ArduCopter "
        "(default: $QUAD_SITL_ARDUCOPTER)",
    )


@pytest.fixture
def arducopter_binary(request):
    """The ArduCopter binary given to this run; the test is skipped without one."""
    from quad_sitl.testing import ARDUCOPTER_ENV, arducopter_binary

    exe = arducopter_binary(request.config.getoption("--arducopter"))
    if exe is None:
        pytest.skip(f"ArduCopter SITL not given (--arducopter BINARY or {ARDUCOPTER_ENV})")
    if not exe.exists():
        pytest.fail(f"ArduCopter binary {exe} does not exist")
    return exe


@pytest.fixture
def sitl_start(request, tmp_path):
    from quad_sitl.testing import arducopter_binary, start_arducopter, start_quad_sitl

    started = []

    def start(target: str = "quad-sitl", params=None, speedup: float = 10):
        folder = tmp_path / f"{target}-{len(started)}"
        if target == "arducopter":
            exe = arducopter_binary(request.config.getoption("--arducopter"))
            if exe is None:
                pytest.skip("ArduCopter SITL not given (--arducopter BINARY)")
            v = start_arducopter(exe, folder, params, speedup)
        elif target == "quad-sitl":
            v = start_quad_sitl(folder, params, speedup)
        else:
            raise ValueError(f"target {target!r}: 'quad-sitl' or 'arducopter'")
        started.append(v)
        return v

    yield start
    for v in started:
        v.close()


@pytest.fixture
def sitl(sitl_start):
    return sitl_start("quad-sitl")
