"""The real-time loop: physics ticks on deadlines, socket input between them.

Deadline-based pacing: tick k starts at ``wall0 + k·dt``, never at "previous tick + dt", so
errors do not accumulate and the simulated clock stays on the wall clock. Between ticks the
loop waits in ``select`` on every link, so input is handled within a tick of its arrival, and
the receive work per iteration is bounded (``links.MAX_DATAGRAMS_PER_POLL`` per link).
"""

from __future__ import annotations

import select
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from mavlink_io.vehicle import MavlinkVehicle

MAX_CATCH_UP_TICKS = 200  # ticks run back to back before input is polled again


@dataclass
class LoopStats:
    """Tick start lateness against the deadline, in seconds, over the last report window."""

    late: list[float] = field(default_factory=list)
    overruns: int = 0  # ticks that started more than one period late
    busy_s: float = 0.0
    window_start: float = field(default_factory=time.monotonic)

    def summary(self) -> dict[str, float]:
        lat = sorted(self.late) or [0.0]
        n = len(lat)
        wall = max(time.monotonic() - self.window_start, 1e-9)
        return {
            "ticks": n,
            "late_mean_ms": 1e3 * sum(lat) / n,
            "late_p99_ms": 1e3 * lat[min(n - 1, int(0.99 * n))],
            "late_max_ms": 1e3 * lat[-1],
            "overruns": self.overruns,
            "load_pct": 100.0 * self.busy_s / wall,
        }

    def reset(self) -> None:
        self.late.clear()
        self.overruns = 0
        self.busy_s = 0.0
        self.window_start = time.monotonic()


class Server:
    def __init__(self, vehicle: MavlinkVehicle, links: list, speedup: float = 1.0) -> None:
        self.vehicle = vehicle
        self.links = links
        for link in links:
            vehicle.add_link(link)
        self.speedup = speedup
        self.stats = LoopStats()
        self.running = True

    def poll(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for input and handle all of it."""
        if timeout > 0:
            ready, _, _ = select.select(self.links, [], [], timeout)
        else:
            ready = self.links
        for link in ready:
            for addr, msg in link.receive():
                self.vehicle.handle(link, addr, msg)

    def run(
        self,
        duration: float | None = None,
        every_second: Callable[[MavlinkVehicle, dict], None] | None = None,
    ) -> None:
        """Run until ``duration`` simulated seconds have passed or ``running`` is cleared."""
        vehicle = self.vehicle
        dt = vehicle.fc.sim.plant.dt
        period = dt / self.speedup
        wall0 = time.monotonic()
        tick0 = vehicle.fc.sim.tick
        t_end = None if duration is None else vehicle.fc.t + duration
        next_report = vehicle.fc.t + 1.0
        stats = self.stats
        while self.running and (t_end is None or vehicle.fc.t < t_end):
            k = vehicle.fc.sim.tick - tick0
            deadline = wall0 + k * period
            now = time.monotonic()
            if now < deadline:
                self.poll(deadline - now)
                now = time.monotonic()
                if now < deadline:
                    continue
            else:
                self.poll(0)
            busy0 = time.monotonic()
            for _ in range(MAX_CATCH_UP_TICKS):
                k = vehicle.fc.sim.tick - tick0
                deadline = wall0 + k * period
                start = time.monotonic()
                if start < deadline:
                    break
                late = start - deadline
                stats.late.append(late)
                if late > period:
                    stats.overruns += 1
                vehicle.tick()
                if vehicle.fc.t >= next_report:
                    next_report += 1.0
                    summary = stats.summary()
                    vehicle.telemetry.load_percent = summary["load_pct"]
                    if every_second is not None:
                        every_second(vehicle, summary)
                    stats.reset()
            stats.busy_s += time.monotonic() - busy0
