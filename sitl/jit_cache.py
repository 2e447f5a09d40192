"""Numba's on-disk cache, keyed by every source file a kernel is built from.

Numba keys a cached function by its own file only. A kernel that inlines or calls functions
from other files loads its old machine code after those files change: the batch stepper
(``autopilot/batch.py``) is built from ``sitl/dynamics.py``'s eq. (1), ``sitl/fast.py``'s RK4
and ``autopilot/mixer.py``, so an edited model would silently not reach sweeps and tuning
until its own file changed too. ``drop_stale`` adds the other files to the key.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path


def drop_stale(dispatchers: Iterable, sources: Iterable[str | Path]) -> None:
    """Flush the on-disk cache of each numba dispatcher (``njit(cache=True)``) in
    ``dispatchers`` whose ``sources`` (paths) changed since it was cached. Call it at import,
    before the first call compiles or loads."""
    digest = hashlib.sha256()
    for path in sources:
        digest.update(Path(path).read_bytes())
    key = digest.hexdigest()
    stale = []
    for dispatcher in dispatchers:
        cache = dispatcher._cache  # numba keeps the FunctionCache here; no public accessor
        stamp = Path(cache.cache_path) / f"{dispatcher.py_func.__qualname__}.sources.sha256"
        try:
            fresh = stamp.read_text() == key
        except OSError:
            fresh = False
        if not fresh:
            stale.append((cache, stamp))
    # Flush every stale one before writing any stamp: closures made by one factory share a
    # name, and so a stamp.
    for cache, _ in stale:
        cache.flush()
    for _, stamp in stale:
        try:
            stamp.parent.mkdir(parents=True, exist_ok=True)
            stamp.write_text(key)
        except OSError:  # a read-only cache: numba will not write there either
            pass
