"""Fixtures that start real vehicle processes on free loopback ports and clean them up."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from quad_sitl.mavlink_io.links import free_udp_port
from quad_sitl.tools.child import cli_command

ROOT = Path(__file__).resolve().parents[1]
pytest_plugins = ["pytester"]  # tests/test_testing_api.py runs the plugin in a test session


def run_cli(*args: str, timeout: float = 300, cwd: Path | None = None, env=None):
    """``quad-sitl ARGS`` as a user runs it, from the repository unless ``cwd`` says."""
    return subprocess.run(
        cli_command(*args),
        cwd=cwd or ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


class VehicleProcess:
    """``quad-sitl run`` as a child process, sending to ``port`` on loopback."""

    def __init__(self, state_dir: Path, *extra: str, port: int | None = None) -> None:
        self.port = port or free_udp_port()
        self.state_dir = state_dir
        self.args = cli_command(
            "run", "--out", f"udp:127.0.0.1:{self.port}", "--state-dir", str(state_dir), *extra
        )
        self.log = state_dir / f"vehicle-{self.port}.log"
        self.start()

    def start(self) -> None:
        self._log = self.log.open("a")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen(
            self.args, cwd=ROOT, stdout=self._log, stderr=subprocess.STDOUT, env=env
        )
        self.started = time.monotonic()

    def stop(self, sig=signal.SIGTERM) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode

    def output(self) -> str:
        return self.log.read_text()


@pytest.fixture
def vehicle(tmp_path):
    started = []

    def start(*extra: str, port: int | None = None, state_dir: Path | None = None):
        v = VehicleProcess(state_dir or tmp_path, *extra, port=port)
        started.append(v)
        return v

    yield start
    for v in started:
        v.stop()


def connect(port: int, timeout: float = 10.0):
    """A pymavlink ground station listening on ``port``; waits for the first heartbeat."""
    from pymavlink import mavutil

    m = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega"
    )
    hb = m.wait_heartbeat(timeout=timeout)
    assert hb is not None, "no heartbeat from the vehicle"
    return m


def clock_watch(m, texts: list, errs: list):
    """``collect(seconds, until)``: read ``m`` for up to ``seconds`` (or until ``until()``),
    appending STATUSTEXT texts to ``texts`` and CLOCK_ERR values (ms) to ``errs``."""

    def collect(seconds: float, until=lambda: False) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            msg = m.recv_match(type=["STATUSTEXT", "NAMED_VALUE_FLOAT"], blocking=True,
                               timeout=0.2)  # fmt: skip
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
            elif msg.name == "CLOCK_ERR":
                errs.append(msg.value)

    return collect


def command(m, cmd: int, *params: float, timeout: float = 3.0):
    """The result of COMMAND_LONG ``cmd``; fails the test when no ack comes."""
    from quad_sitl.tools.selftest import ack

    result = ack(m, cmd, *params, timeout=timeout)
    assert result is not None, f"no COMMAND_ACK for {cmd}"
    return result


def wait_for(m, kind: str, predicate, timeout: float):
    deadline = time.monotonic() + timeout
    last = None
    while time.monotonic() < deadline:
        msg = m.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None:
            last = msg
            if predicate(msg):
                return msg
    raise AssertionError(f"timed out waiting for {kind}; last: {last}")


@pytest.fixture(scope="session", autouse=True)
def compiled_code() -> float:
    """The compiled backend's code built (or loaded from numba's cache) once, before any test,
    so that every vehicle (the compiled one is the default) finds it in the cache and boots in
    a second: a cold compile takes about 10 s here, and a vehicle boots that long. Skipped
    (nan) where numba does not import: the vehicles fly the readable path there."""
    from quad_sitl.sitl.compiled import numba_available

    if not numba_available():
        return math.nan
    from quad_sitl.autopilot.simulation import Simulation

    return Simulation(backend="compiled").warm_up()
