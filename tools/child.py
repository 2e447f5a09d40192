"""``quad-sitl`` as a child process: started so that no folder can shadow the package, with
its error output kept and shown when it dies.

``python -m NAME`` puts the working directory first on ``sys.path``, so a user's folder with
its own ``tools/`` (or any folder named like one of ours) would be imported instead of the
installed package. ``-P`` (Python 3.11) leaves it out, and the package's own name,
``quad_sitl``, is unique to this project.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

TAIL_LINES = 20  # of a dead child's error output, in the error that reports it


def cli_command(*args: str) -> list[str]:
    """The command line of ``quad-sitl ARGS`` run by this interpreter."""
    return [sys.executable, "-P", "-m", "quad_sitl.tools.cli", *args]


class ChildDiedError(RuntimeError):
    """A child process ended before it was asked to; the message has its last error lines."""


class FlightError(RuntimeError):
    """A scripted flight against a child vehicle could not go on (no heartbeat, a refused
    command, a timeout): said in one line, with what the vehicle said if it died."""


class Child:
    """``quad-sitl ARGS`` running in the background; its stdout is dropped unless ``stdout``
    names a file, its stderr kept in a temporary file for ``error_tail``."""

    def __init__(self, *args: str, stdout: Path | None = None, env: dict | None = None):
        # Kept open for the child's life and read back by error_tail; closed by stop().
        self._err = tempfile.TemporaryFile(mode="w+", prefix="quad-sitl-child-")  # noqa: SIM115
        out = stdout.open("a") if stdout is not None else subprocess.DEVNULL
        self.proc = subprocess.Popen(cli_command(*args), stdout=out, stderr=self._err, env=env)
        if stdout is not None:
            out.close()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def error_tail(self, lines: int = TAIL_LINES) -> str:
        self._err.flush()
        self._err.seek(0)
        return "".join(self._err.readlines()[-lines:]).rstrip()

    def check_alive(self, what: str = "quad-sitl run") -> None:
        """Raise ``ChildDiedError`` with the child's error output if it has ended."""
        rc = self.proc.poll()
        if rc is not None:
            tail = self.error_tail()
            raise ChildDiedError(f"{what} exited with status {rc}" + (f":\n{tail}" if tail else ""))

    def stop(self, timeout: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._err.close()
        return self.proc.returncode
