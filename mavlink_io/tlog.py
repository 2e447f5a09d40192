"""Telemetry logs in the .tlog format that pymavlink's mavlogdump.py reads.

Each record is an 8-byte big-endian timestamp in microseconds since the Unix epoch followed by
one packed MAVLink message, in both directions. The timestamp is the session's start plus
simulated time, so a log of a lockstep run plots against simulated time.
"""

from __future__ import annotations

import struct
import time
from pathlib import Path


class TlogWriter:
    def __init__(self, directory: Path, system_id: int, clock) -> None:
        directory.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.path = directory / f"quad-sitl-sys{system_id}-{stamp}.tlog"
        self._f = self.path.open("ab", buffering=64 * 1024)
        self._clock = clock  # () -> simulated seconds
        self._start_us = int(time.time() * 1e6)

    def __call__(self, data: bytes) -> None:
        t_us = self._start_us + int(self._clock() * 1e6)
        self._f.write(struct.pack(">Q", t_us) + data)

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()
