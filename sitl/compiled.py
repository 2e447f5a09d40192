"""Whether the compiled backends can run here, and which one a vehicle flies by default.

The readable Python path flies everything: the vehicle, ``step`` and the paper's study. The
compiled plant step (``sitl/fast.py``), the compiled vehicle (``autopilot/chunk.py``) and the
batch stepper (``autopilot/batch.py``) need numba. ``pip install quad-sitl`` installs it
wherever numba ships wheels for the Python in use (``pyproject.toml``'s environment marker:
CPython up to 3.15, numba 0.68's range), so the default install is the fast one; elsewhere
the install still succeeds, without numba, and the vehicle flies the readable path. Numba is
large (208 MB with llvmlite) and half a second to import, so nothing imports it before it is
about to be used.
"""

from __future__ import annotations

import importlib.util

from quad_sitl.sitl.errors import InputError

INSTALL_HINT = "pip install numba (on a Python that numba supports)"
# The simulation's backends (autopilot.simulation.Simulation): the plant's two, and the
# cascade and plant compiled together (autopilot/chunk.py)
SIM_BACKENDS = ("python", "numba", "compiled")
BACKEND_HELP = (
    "python: the readable reference; numba: its plant step compiled; compiled: cascade and "
    "plant compiled, several ticks a call, the same trajectory as numba's (default: compiled "
    "where numba is installed, else python)"
)


def default_backend() -> str:
    """The fastest backend present: ``compiled`` where numba is installed (not imported:
    a vehicle checks this before its first heartbeat), else the readable ``python``."""
    return "compiled" if numba_installed() else "python"


def numba_available() -> bool:
    """Whether numba imports here (it costs half a second the first time: ask only where the
    compiled path is about to be used)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def numba_installed() -> bool:
    """Whether numba is installed here, without importing it (a vehicle checks this before
    its first heartbeat, and imports numba after it)."""
    return importlib.util.find_spec("numba") is not None


def require_numba(what: str) -> None:
    """Raise ``InputError`` saying that ``what`` needs numba, and how to get it."""
    if not numba_available():
        raise needs_numba(what)


def require_numba_installed(what: str) -> None:
    """``require_numba`` without importing numba, for a vehicle that imports it after its
    first heartbeat: where the import then fails, ``needs_numba`` says so."""
    if not numba_installed():
        raise needs_numba(what)


def needs_numba(what: str, why: ImportError | None = None) -> InputError:
    """The error that ``what`` needs numba (which did not import: ``why``)."""
    detail = f" ({why})" if why is not None else ""
    return InputError(f"{what} needs the compiled backend (numba){detail}: {INSTALL_HINT}")
