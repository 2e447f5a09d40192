"""Whether the compiled backends can run here: numba is an optional extra.

The readable Python path flies everything: the vehicle, ``step`` and the paper's study. The
compiled plant step (``sitl/fast.py``) and the batch stepper (``autopilot/batch.py``) need
numba, which ``pip install 'quad-sitl[fast]'`` adds: 208 MB installed with llvmlite (measured
on this project's CI image, against 251 MB for numpy, scipy and pymavlink together) and half
a second to import, and it lags new CPython releases by months, so it does not hold up the
install of everything else.
"""

from __future__ import annotations

import importlib.util

from quad_sitl.sitl.errors import InputError

INSTALL_HINT = "pip install 'quad-sitl[fast]'"
# The simulation's backends (autopilot.simulation.Simulation): the plant's two, and the
# cascade and plant compiled together (autopilot/chunk.py)
SIM_BACKENDS = ("python", "numba", "compiled")
BACKEND_HELP = (
    "python: the readable reference; numba: its plant step compiled; compiled: cascade and "
    "plant compiled, several ticks a call, the same trajectory as numba's (default: python)"
)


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
