"""``quad-sitl bench``: simulated seconds per wall second of the headless loop.

A benchmark, not a test: it measures the nonlinear plant under the full cascade at default
rates (physics 1 kHz, attitude 500 Hz, position 250 Hz) flying a 1 m step in x, y and z with
yaw 0.5 rad, for each plant backend that is installed.
"""

from __future__ import annotations

import os
import platform
import time

from autopilot.experiment import hover_state
from autopilot.simulation import Simulation

TARGET = 100.0  # x real time, foundation issue


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def measure(backend: str, duration: float) -> tuple[float, float]:
    """(realtime factor, first-run setup seconds) for one backend."""
    t0 = time.perf_counter()
    sim = Simulation(state=hover_state(), backend=backend)
    sim.step()  # compiles the numba kernel on its first use
    setup = time.perf_counter() - t0
    ref = sim.reference
    ref.x, ref.y, ref.z, ref.psi = 1.0, 1.0, ref.z + 1.0, 0.5
    n = int(duration * sim.params["SIM_RATE_HZ"])
    step = sim.step
    t0 = time.perf_counter()
    for _ in range(n):
        step()
    wall = time.perf_counter() - t0
    return duration / wall, setup


def run_bench(duration: float, backend: str = "all") -> int:
    backends = ["python", "numba"] if backend == "all" else [backend]
    print(f"quad-sitl bench: {duration:g} s simulated per run; {_machine()}")
    for b in backends:
        try:
            factor, setup = measure(b, duration)
        except ImportError:
            print(f"  {b:<7} not importable here (numba is a dependency: reinstall quad-sitl)")
            continue
        flag = "meets" if factor >= TARGET else "below"
        print(
            f"  {b:<7} {factor:8.1f}x real time  ({flag} the {TARGET:g}x target; "
            f"setup {setup:.2f} s)"
        )
    return 0
