"""The pytest plugin of ``quad_sitl.testing``, loaded by pytest wherever quad-sitl is installed.

Fixtures:

- ``sitl_start``: a function ``start(target="quad-sitl", params=None, speedup=10)`` that starts
  a vehicle in the test's temporary folder and returns its ``Sitl``; ``target="arducopter"``
  starts ArduCopter's SITL instead, ``"px4"`` PX4's (each skipped, saying why, when no binary
  is given), ``"quad-sitl-px4"`` ``quad-sitl run --autopilot px4``. Every vehicle it started
  is stopped after the test.
- ``sitl``: one ``quad-sitl run`` vehicle, connected, streams requested.

Options: ``--arducopter BINARY`` (or the environment variable QUAD_SITL_ARDUCOPTER), the path
of ``build/sitl/bin/arducopter`` in an ArduPilot tree that was built with ``./waf copter``;
``--px4 BINARY`` (or QUAD_SITL_PX4), ``build/px4_sitl_default/bin/px4`` of a PX4 tree built
with ``make px4_sitl_default`` (docs/px4.md says how).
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
    group.addoption(
        "--px4",
        metavar="BINARY",
        default=None,
        help="PX4 SITL binary (build/px4_sitl_default/bin/px4) for tests that also fly "
        "against PX4's SIH quadrotor (default: $QUAD_SITL_PX4)",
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
def px4_binary(request):
    """The PX4 SITL binary given to this run; the test is skipped without one."""
    from quad_sitl.testing import PX4_ENV, px4_binary

    exe = px4_binary(request.config.getoption("--px4"))
    if exe is None:
        pytest.skip(f"PX4 SITL not given (--px4 BINARY or {PX4_ENV})")
    if not exe.exists():
        pytest.fail(f"PX4 binary {exe} does not exist")
    return exe


@pytest.fixture
def sitl_start(request, tmp_path):
    from quad_sitl.testing import (
        arducopter_binary,
        px4_binary,
        start_arducopter,
        start_px4,
        start_quad_sitl,
    )

    started = []

    def start(target: str = "quad-sitl", params=None, speedup: float = 10):
        folder = tmp_path / f"{target}-{len(started)}"
        if target == "arducopter":
            exe = arducopter_binary(request.config.getoption("--arducopter"))
            if exe is None:
                pytest.skip("ArduCopter SITL not given (--arducopter BINARY)")
            v = start_arducopter(exe, folder, params, speedup)
        elif target == "px4":
            exe = px4_binary(request.config.getoption("--px4"))
            if exe is None:
                pytest.skip("PX4 SITL not given (--px4 BINARY)")
            v = start_px4(exe, folder, params, speedup)
        elif target == "quad-sitl":
            v = start_quad_sitl(folder, params, speedup)
        elif target == "quad-sitl-px4":
            v = start_quad_sitl(folder, params, speedup, autopilot="px4")
        else:
            raise ValueError(
                f"target {target!r}: 'quad-sitl', 'quad-sitl-px4', 'arducopter' or 'px4'"
            )
        started.append(v)
        return v

    yield start
    for v in started:
        v.close()


@pytest.fixture
def sitl(sitl_start):
    return sitl_start("quad-sitl")
