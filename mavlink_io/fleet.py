"""Many vehicles in one process: ``quad-sitl run --count N``.

``Fleet`` is ``server.Server`` for N vehicles, each a full ``MavlinkVehicle`` with links of its
own. One world clock paces them all: world tick k is due at ``wall0 + k·dt/speedup`` (``dt`` the
first vehicle's step), and every vehicle is stepped as many of its own ticks as its clock
owes (one a world tick, unless its SIM_RATE_HZ differs), so their clocks stay together at any
speedup and each stays lockstep. Paced, the fleet flies a mode period (``PACE_TICKS``, 20 ms
at the default rates) at a time, as soon as its first tick is due: every compiled vehicle's
stretch of it is one row of one call of the kernel (``chunk.ChunkBatch``), and the mode logic
and telemetry then run vehicle by vehicle. So the fleet's clock leads the wall by less than a
mode period, input takes effect at the next period, and telemetry leaves in bursts 50 times a
second; a single vehicle (``server.Server``) keeps ticking one tick at a time.

Input is read between world ticks from the links that are ready (one ``epoll`` over all of
them, so a poll costs the same at N = 200 as at N = 1), and bounded by time, not by count: in
one poll a vehicle handles messages for at most ``INPUT_SLICE_S`` (the message that crosses it
finishes), and after spending ``s`` seconds it is not served again for ``s·(1/INPUT_SHARE - 1)``
(its links leave the poll meanwhile). A flood of valid, expensive messages on one vehicle's
links (PARAM_SETs, each saved to disk before it is acknowledged; mission uploads) takes at most
``INPUT_SHARE`` of the loop and delays only that vehicle's input: what it has not handled waits
in its socket, and what the kernel drops there was never acknowledged.

When the fleet cannot keep its speedup it says so once, on every vehicle's STATUSTEXT and on
stderr, with by how much, and again when it keeps up again (``server.PaceWatch``). The world
clock then runs as fast as it can rather than owing the lost time for ever
(``server.MAX_LAG_S``).

One vehicle's failure is that vehicle's: an exception out of its tick or its input handling
disarms it, says so on its links and on stderr, and stops it (no more ticks, no more
telemetry: its ground station sees it lost); the others fly on. A runaway (tilt or rate past
``flight.RUNAWAY_*``) is the flight controller's own failsafe and disarms that one alone.
"""

from __future__ import annotations

import heapq
import math
import selectors
import sys
import time
import traceback
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from quad_sitl.autopilot.flight import MODE_PERIOD_TICKS
from quad_sitl.mavlink_io.server import (
    MAX_CATCH_UP_TICKS,
    LoopStats,
    PaceWatch,
    boot,
    lag_rebase,
    say_pace,
    ticks_due,
)
from quad_sitl.mavlink_io.vehicle import MavlinkVehicle

INPUT_SLICE_S = 1e-3  # wall s of input work for one vehicle in one poll
INPUT_SHARE = 0.25  # the most of the loop's wall time one vehicle's input may take
READ_BATCH = 8  # datagrams read and parsed at a time, between two looks at the clock
MIN_PAUSE_S = 2e-4  # shorter pauses are saved up: parking costs a system call per link
PACE_TICKS = MODE_PERIOD_TICKS  # world ticks a paced fleet flies at once, once the first is due
STREAM_PHASES = 50  # the mode periods of a second (at the default rates) streams spread over


@dataclass(eq=False)  # hashed by identity: the poll keys on it
class Member:
    """One vehicle of the fleet and its links."""

    vehicle: MavlinkVehicle
    links: list
    owed: float = 0.0  # s of simulated time its clock is behind the world's
    failed: str | None = None  # why it was stopped, once it was
    stats: LoopStats = field(default_factory=LoopStats)
    pending: deque = field(default_factory=deque)  # (link, addr, msg) read, not yet handled
    debt: float = 0.0  # wall s of input work not yet paid for by a pause
    parked: bool = False  # its links are out of the poll for its pause


class Fleet:
    def __init__(self, members: list[tuple[MavlinkVehicle, list]], speedup: float = 1.0) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        if not members:
            raise ValueError("a fleet needs at least one vehicle")
        self.members = [Member(v, links) for v, links in members]
        for i, m in enumerate(self.members):
            for link in m.links:
                m.vehicle.add_link(link)
            # Streams spread over the second's mode periods: sent all in one, a hundred
            # vehicles' telemetry made that period's run of ticks late (measured).
            v = m.vehicle
            v.set_stream_phase((i % STREAM_PHASES) * PACE_TICKS * v.fc.dt)
        self._owner = {link: m for m in self.members for link in m.links}
        self._member_of = {id(m.vehicle): m for m in self.members}
        self.links = list(self._owner)
        self._poller = selectors.DefaultSelector()  # epoll on Linux
        for link in self.links:
            self._poller.register(link, selectors.EVENT_READ, self._owner[link])
        self._parked: list[tuple[float, int, Member]] = []  # heap by resume_at
        self._backlog: set[Member] = set()  # members with messages read and not handled
        self.speedup = speedup
        self.dt = self.members[0].vehicle.fc.dt
        self.stats = LoopStats()
        self.pace = PaceWatch(speedup, "Fleet clock")
        self.running = True
        self.world_tick = 0
        self.batch = None  # chunk.ChunkBatch: the compiled vehicles' chunks, flown together
        self._reporting: tuple[dict, deque] | None = None  # a report, and who is still to hear it

    @property
    def vehicles(self) -> list[MavlinkVehicle]:
        return [m.vehicle for m in self.members]

    def poll(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for input and hand it to its vehicles, each within its
        time bound (the module's docstring)."""
        now = time.monotonic()
        while self._parked and self._parked[0][0] <= now:
            self._unpark(heapq.heappop(self._parked)[2])
        if self._backlog:
            timeout = 0.0
        elif self._parked:
            timeout = min(timeout, self._parked[0][0] - now)
        ready: dict[Member, list] = {}
        # epoll waits whole milliseconds, rounded up: a wait for a deadline 0.3 ms away woke
        # 1-2 ms late, and the run of ticks after it started late (measured). Whole ms are
        # waited on the links; under one, a sleep (its clock is finer) and then a look.
        wait = max(timeout, 0.0)
        whole = math.floor(wait * 1e3) * 1e-3
        events = self._poller.select(whole)
        if not events and 0.0 < wait < 1e-3:
            time.sleep(wait)
            events = self._poller.select(0)
        for key, _ in events:
            ready.setdefault(key.data, []).append(key.fileobj)
        for m in self._backlog - ready.keys():
            ready[m] = []
        for m, links in ready.items():
            self._serve(m, links)

    def _serve(self, m: Member, links: list) -> None:
        """``m``'s input in one poll: what it read before and has not handled, then its ready
        links, READ_BATCH datagrams at a time, until INPUT_SLICE_S is spent or nothing is
        left; then, once its input has cost enough, its links leave the poll for its pause."""
        start = now = time.monotonic()
        queue = m.pending
        if m.failed is not None:  # drained, unparsed, for a stopped vehicle
            for link in links:
                link.discard()
            queue.clear()
            self._backlog.discard(m)
            return
        unread = list(links)  # links not yet read empty
        end = start + INPUT_SLICE_S
        while now < end and m.failed is None:
            if not queue:
                if not unread:
                    break
                for link in list(unread):
                    queue.extend((link, addr, msg) for addr, msg in link.receive(READ_BATCH))
                    if link.drained:
                        unread.remove(link)
                now = time.monotonic()  # reading garbage that yields nothing costs time too
                continue
            link, addr, msg = queue.popleft()
            self._guard(m, m.vehicle.handle, link, addr, msg)
            now = time.monotonic()
        m.debt += now - start
        if m.failed is not None:
            queue.clear()
        if queue:
            self._backlog.add(m)
        else:
            self._backlog.discard(m)
        pause = m.debt * (1.0 / INPUT_SHARE - 1.0)
        if pause >= MIN_PAUSE_S:
            m.debt = 0.0
            m.parked = True
            self._backlog.discard(m)  # what it has read waits with its links
            for link in m.links:
                self._poller.unregister(link)
            heapq.heappush(self._parked, (now + pause, id(m), m))

    def _unpark(self, m: Member) -> None:
        m.parked = False
        for link in m.links:
            self._poller.register(link, selectors.EVENT_READ, m)
        if m.pending:
            self._backlog.add(m)

    def step(self, n: int = 1) -> None:
        """``n`` world ticks: every running vehicle advances by ``n·dt`` of its own time. The
        compiled vehicles' stretches (``MavlinkVehicle.stretch``: up to where anything is
        due) are flown in rounds, one call of the kernel for all of them in each round
        (``chunk.ChunkBatch``); their mode logic and telemetry then run vehicle by vehicle.
        A vehicle whose next stretch is not a chunk flies it alone, as it would anyway."""
        self.world_tick += n
        world_dt = self.dt
        left: dict[Member, int] = {}
        for m in self.members:
            if m.failed is not None:
                continue
            v = m.vehicle
            dt = v.fc.dt
            if dt == world_dt and not m.owed:  # the common case: its ticks are the world's
                left[m] = n
                continue
            m.owed += n * world_dt
            while m.owed >= 0.5 * dt and m.failed is None:
                m.owed -= dt
                self._guard(m, v.tick)
        guard = self._guard
        while left:
            flights: list[tuple[Member, int]] = []
            for m in list(left):
                v = m.vehicle
                k = guard(m, v.stretch, left[m])
                if k is not None and k > 1 and guard(m, v.fc.sim.chunkable, k):
                    flights.append((m, k))
                    continue
                if k is not None:
                    k = guard(m, v.advance, k)
                self._flown(left, m, k)
            if flights:
                self._fly_batch(flights, left)

    def _fly_batch(self, flights: list[tuple[Member, int]], left: dict[Member, int]) -> None:
        if self.batch is None:  # imported here: numba is loaded once a vehicle flies compiled
            from quad_sitl.autopilot.chunk import ChunkBatch

            self.batch = ChunkBatch()
        flown = self.batch.fly(
            [(m.vehicle.fc.sim, k) for m, k in flights],
            lambda j, exc: self._fail(flights[j][0], exc),
        )
        for (m, k), ok in zip(flights, flown, strict=True):
            if ok:
                self._guard(m, m.vehicle.after_chunk)
            self._flown(left, m, k if ok else None)

    @staticmethod
    def _flown(left: dict[Member, int], m: Member, k: int | None) -> None:
        """``m`` has flown ``k`` more of its ticks (None: it failed on the way)."""
        if k is None or m.failed is not None or left[m] <= k:
            del left[m]
        else:
            left[m] -= k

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
        for h in boot(self.vehicles, lambda: self.running):  # handled in the first poll
            m = self._member_of[id(h.vehicle)]
            m.pending.append((h.link, h.addr, h.msg))
            self._backlog.add(m)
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
                    # Those due, and on to the end of the mode period they fall in: flown
                    # tick by tick, a fleet of hundreds would spend a vehicle's cost per tick
                    # N times a millisecond; a period at a time, each vehicle's stretch is one
                    # row of one kernel call (the module's docstring).
                    due = k + ticks_due(start, wall0, period, k)
                    limit = min(limit, -(-due // PACE_TICKS) * PACE_TICKS - k)
                if n_end is not None:
                    limit = min(limit, n_end - k)
                done = max(limit, 1)
                self.step(done)
                ran += done
                stats.ran(start, done, deadline if paced else None, period)
            if self._reporting is not None:
                self._report_some()
            now = time.monotonic()
            stats.busy_s += now - busy0
            if paced:
                wall0 = lag_rebase(now, wall0, self.world_tick - tick0, period, self.pace)
            if now >= next_report:
                next_report = now + 1.0
                world_t = (self.world_tick - tick0) * self.dt
                summary = stats.summary(world_t, now)
                summary["clock_err_ms"] = (
                    1e3 * (world_t - (now - wall0) * self.speedup) if paced else 0.0
                )
                # Told to the vehicles a share at a time over the next runs of ticks: all at
                # once, 254 vehicles' reports (eight values on two links each) took a run's
                # worth of time and made the next one late (measured).
                self._reporting = (summary, deque(m for m in self.members if m.failed is None))
                if paced:
                    lag = now - (wall0 + (self.world_tick - tick0) * period)
                    said = self.pace.update(summary["speedup"], lag)
                    if said is not None:
                        running = [m.vehicle for m in self.members if m.failed is None]
                        note = f" ({len(running)} vehicles running)"
                        say_pace(running, said, self.pace.behind, note)
                if every_second is not None:
                    every_second(self, summary)
                stats.reset(world_t, now)

    def _report_some(self) -> None:
        """The last second's loop figures to the next share of the vehicles (all of them
        within STREAM_PHASES runs of ticks, a second at 1x)."""
        summary, waiting = self._reporting
        for _ in range(min(len(waiting), -(-len(self.members) // STREAM_PHASES))):
            m = waiting.popleft()
            if m.failed is None:
                m.vehicle.telemetry.load_percent = summary["load_pct"]
                self._guard(m, m.vehicle.loop_report, summary)
        if not waiting:
            self._reporting = None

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
