"""A small progress bar on stderr (no dependency); silent when stderr is not a terminal."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, label: str, stream=None, force: bool = False) -> None:
        self.total, self.label, self.done = max(total, 1), label, 0
        self.stream = stream or sys.stderr
        self.enabled = force or self.stream.isatty()
        self._t0 = time.monotonic()

    def advance(self, note: str = "") -> None:
        self.done += 1
        if not self.enabled:
            return
        frac = self.done / self.total
        bar = "#" * int(30 * frac)
        elapsed = time.monotonic() - self._t0
        self.stream.write(
            f"\r{self.label} [{bar:<30}] {self.done}/{self.total} {elapsed:5.1f}s {note:<24}"
        )
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()
