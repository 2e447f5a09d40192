"""Many vehicles in one process: ``quad-sitl run --count N``.

``Fleet`` is ``server.Server`` for N vehicles, each a full ``MavlinkVehicle`` with links of its
own. One world clock paces them all: world tick k starts at ``wall0 + k·dt/speedup`` (``dt``
the first vehicle's step), and at each world tick every vehicle is stepped as many of its own
ticks as its clock owes (one, unless its SIM_RATE_HZ differs), so their clocks stay together at
any speedup and each stays lockstep. Input is read between world ticks from every link, with
the same per-link bound as one vehicle (``links.MAX_DATAGRAMS_PER_POLL``), so a flood on one
vehicle's port cannot starve the others.

One vehicle's failure is that vehicle's: an exception out of its tick or its input handling
disarms it, says so on its links and on stderr, and stops it (no more ticks, no more
telemetry: its ground station sees it lost); the others fly on. A runaway (tilt or rate past
``flight.RUNAWAY_*``) is the flight controller's own failsafe and disarms that one alone.
"""

from __future__ import annotations

import math
import select
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

from quad_sitl.mavlink_io.server import MAX_CATCH_UP_TICKS, LoopStats, boot, ticks_due
from quad_sitl.mavlink_io.vehicle import MavlinkVehicle


@dataclass
class Member:
    """One vehicle of the fleet and its links."""

    vehicle: MavlinkVehicle
    links: list
    owed: float = 0.0  # s of simulated time its clock is behind the world's
    failed: str | None = None  # why it was stopped, once it was
    stats: LoopStats = field(default_factory=LoopStats)


class Fleet:
    def __init__(self, members: list[tuple[MavlinkVehicle, list]], speedup: float = 1.0) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        if not members:
            raise ValueError("a fleet needs at least one vehicle")
        self.members = [Member(v, links) for v, links in members]
        for m in self.members:
            for link in m.links:
                m.vehicle.add_link(link)
        self._owner = {link: m for m in self.members for link in m.links}
        self.links = list(self._owner)
        self.speedup = speedup
        self.dt = self.members[0].vehicle.fc.dt
        self.stats = LoopStats()
        self.running = True
        self.world_tick = 0

    @property
    def vehicles(self) -> list[MavlinkVehicle]:
        return [m.vehicle for m in self.members]

    def poll(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for input and hand each message to its vehicle."""
        if timeout > 0:
            ready, _, _ = select.select(self.links, [], [], timeout)
        else:
            ready = self.links
        for link in ready:
            m = self._owner[link]
            for addr, msg in link.receive():  # drained even for a stopped vehicle
                if m.failed is None:
                    self._guard(m, m.vehicle.handle, link, addr, msg)

    def step(self, n: int = 1) -> None:
        """``n`` world ticks: every running vehicle advances by ``n·dt`` of its own time, in
        chunks where its backend flies them (``MavlinkVehicle.advance``)."""
        self.world_tick += n
        world_dt = self.dt
        for m in self.members:
            if m.failed is not None:
                continue
            v = m.vehicle
            dt = v.fc.dt
            if dt == world_dt and not m.owed:  # the common case: its ticks are the world's
                left = n
                while left > 0 and m.failed is None:
                    left -= self._guard(m, v.advance, left) or left
                continue
            m.owed += n * world_dt
            while m.owed >= 0.5 * dt and m.failed is None:
                m.owed -= dt
                self._guard(m, v.tick)

    def run(
        self,
        duration: float | None = None,
        every_second: Callable[[Fleet, dict], None] | None = None,
    ) -> None:
        """Run until ``duration`` simulated seconds have passed or ``running`` is cleared."""
        period = self.dt / self.speedup
        paced = math.isfinite(self.speedup)
        wall0 = time.monotonic()
        tick0 = self.world_tick
        n_end = None if duration is None else round(duration / self.dt)
        stats = self.stats
        stats.reset(0.0)
        next_report = wall0 + 1.0
        stats.last_start = None
        boot(self.vehicles, lambda: self.running)
        wall0 = time.monotonic()
        while self.running and (n_end is None or self.world_tick - tick0 < n_end):
            if paced:
                deadline = wall0 + (self.world_tick - tick0) * period
                now = time.monotonic()
                if now < deadline:
                    self.poll(deadline - now)
                    continue
            self.poll(0)
            busy0 = time.monotonic()
            ran = 0
            while ran < MAX_CATCH_UP_TICKS:
                k = self.world_tick - tick0
                if n_end is not None and k >= n_end:
                    break
                start = time.monotonic()
                limit = MAX_CATCH_UP_TICKS - ran  # as Server.run: the ticks due, in chunks
                if paced:
                    deadline = wall0 + k * period
                    if start < deadline:
                        break
                    limit = min(limit, ticks_due(start, wall0, period, k))
                if n_end is not None:
                    limit = min(limit, n_end - k)
                done = max(limit, 1)
                self.step(done)
                ran += done
                stats.ran(start, done, deadline if paced else None, period)
            now = time.monotonic()
            stats.busy_s += now - busy0
            if now >= next_report:
                next_report = now + 1.0
                world_t = (self.world_tick - tick0) * self.dt
                summary = stats.summary(world_t)
                summary["clock_err_ms"] = (
                    1e3 * (world_t - (now - wall0) * self.speedup) if paced else 0.0
                )
                for m in self.members:
                    if m.failed is None:
                        m.vehicle.telemetry.load_percent = summary["load_pct"]
                        self._guard(m, m.vehicle.loop_report, summary)
                if every_second is not None:
                    every_second(self, summary)
                stats.reset(world_t)

    def _guard(self, m: Member, fn: Callable, *args):
        """``fn(*args)``, or None when it raised (and the vehicle is stopped)."""
        try:
            return fn(*args)
        except Exception as exc:  # one vehicle's bug stops that vehicle, not the fleet
            self._fail(m, exc)
            return None

    def _fail(self, m: Member, exc: Exception) -> None:
        v = m.vehicle
        m.failed = f"{type(exc).__name__}: {exc}"
        print(
            f"quad-sitl: vehicle sysid {v.system_id} stopped: {m.failed}\n"
            + "".join(traceback.format_exception(exc)),
            file=sys.stderr,
            flush=True,
        )
        try:
            v.fc.disarm(force=True)
            v.statustext(f"Vehicle stopped: {m.failed}"[:200], "critical")
        except Exception:  # it is already broken: what it can still say is a bonus
            pass
