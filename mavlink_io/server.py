"""The loop: physics ticks on deadlines of one simulated clock, socket input between them.

Pacing: tick k starts at ``wall0 + k·dt/speedup``, never at "previous tick + dt", so errors do
not accumulate and at 1x the simulated clock stays on the wall clock. ``speedup = inf`` runs
as fast as possible. Either way the simulation is lockstep: the same inputs at the same ticks
give the same trajectory whatever the pacing (``tests/test_lockstep.py``). Everything a peer
times (heartbeat period, failsafe timeout, telemetry rates) is simulated time.

Between ticks the loop waits in ``select`` on every link, so input is handled within a tick of
its arrival; receive work per poll is bounded (``links.MAX_DATAGRAMS_PER_POLL`` per link).
Statistics are kept per wall second: tick period (mean, p99, max), lateness against the
deadline, overruns (ticks that started more than one period late) and the speedup achieved.
They are printed in the status line and sent as NAMED_VALUE_FLOAT (LOOP_MEAN, LOOP_P99,
LOOP_MAX in ms, OVERRUNS, SPEEDUP, ON_TIME: percent of ticks that started within 1 ms of
their deadline, and CLOCK_ERR: simulated minus wall time since start, in ms, scaled by the
speedup).
"""

from __future__ import annotations

import math
import select
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from quad_sitl.mavlink_io.vehicle import STATUSTEXT_MAX, MavlinkVehicle

# Ticks run back to back before input is polled again: a multiple of the mode period (20), so
# that flat out the compiled vehicle's chunks are not cut short by the poll (50 made every
# third chunk one of 10 ticks, measured).
MAX_CATCH_UP_TICKS = 60
# Wall s a paced clock may owe. Beyond it the deadlines move on: a loop that cannot keep its
# speedup runs as fast as it can, instead of owing the lost time for ever and racing later.
MAX_LAG_S = 1.0
BEHIND_LAG_S = 0.25  # wall s late, with a window below BEHIND_RATIO, before it is said
BEHIND_RATIO = 0.9  # of the speedup asked
CAUGHT_UP_S = 0.05  # wall s late or less: keeping up again
BOOT_SAY_AFTER_S = 0.5  # wall s of compiling before the vehicle says it is compiling
# Wall s a message sent during BOOT is kept for tick 0: longer than a warm boot (about 1.5 s)
# and than MAVSDK's and QGroundControl's retries of a command (1.5 s and 3.6 s).
BOOT_INPUT_MAX_AGE_S = 5.0
BOOT_HELD_MAX = 1000  # messages kept from BOOT at most; the oldest go first
COMPILING_TEXT = "Compiling the flight code (numba): about 10 s after an install"


@dataclass
class Held:
    """A message read during BOOT, kept for tick 0."""

    at: float  # wall s it was read
    vehicle: MavlinkVehicle
    link: object
    addr: tuple[str, int]
    msg: object


@dataclass
class LoopStats:
    """One report window of tick timing, in wall seconds."""

    periods: list[float] = field(default_factory=list)  # start-to-start intervals
    late: list[float] = field(default_factory=list)  # start minus deadline
    overruns: int = 0
    busy_s: float = 0.0
    sim0: float = 0.0
    wall0: float = field(default_factory=time.monotonic)
    last_start: float | None = None  # wall s the last run of ticks started (kept by reset)
    last_done: int = 1  # how many ticks it ran

    def ran(self, start: float, done: int, deadline: float | None, period: float) -> None:
        """Record a run of ``done`` ticks started at wall ``start``: paced, each tick's
        lateness against its own deadline (the first's is ``deadline``, then ``period``
        apart); and the interval since the last run, shared by that run's ticks."""
        if deadline is not None:
            for j in range(done):
                late = start - (deadline + j * period)
                self.late.append(late)
                if late > period:
                    self.overruns += 1
        if self.last_start is not None:
            share = (start - self.last_start) / self.last_done
            if self.last_done == 1:
                self.periods.append(share)
            else:
                self.periods.extend([share] * self.last_done)
        self.last_start, self.last_done = start, done

    def summary(self, sim_now: float, now: float | None = None) -> dict[str, float]:
        """The window's figures, up to wall ``now`` (default: this instant)."""
        wall = max((time.monotonic() if now is None else now) - self.wall0, 1e-9)
        per = sorted(self.periods) or [0.0]
        late = sorted(self.late) or [0.0]

        def p99(v):
            return v[min(len(v) - 1, int(0.99 * len(v)))]

        return {
            "ticks": len(self.periods),
            "period_mean_ms": 1e3 * sum(per) / len(per),
            "period_p99_ms": 1e3 * p99(per),
            "period_max_ms": 1e3 * per[-1],
            "late_p99_ms": 1e3 * p99(late),
            "late_max_ms": 1e3 * late[-1],
            "within_1ms_pct": 100.0 * sum(1 for v in late if v <= 1e-3) / max(len(late), 1),
            "overruns": self.overruns,
            "load_pct": 100.0 * self.busy_s / wall,
            "speedup": (sim_now - self.sim0) / wall,
        }

    def reset(self, sim_now: float, now: float | None = None) -> None:
        """A new window from wall ``now`` (default: this instant). A report passes its own
        ``now``, so that time lost while it reports (or while the process was stopped in
        it) falls in the next window instead of in none."""
        self.periods.clear()
        self.late.clear()
        self.overruns = 0
        self.busy_s = 0.0
        self.sim0 = sim_now
        self.wall0 = time.monotonic() if now is None else now


@dataclass
class PaceWatch:
    """Whether a paced loop keeps the speedup asked: ``update`` at each report window returns
    the words to say when it starts falling behind and when it keeps up again, else None.
    The words fit one STATUSTEXT (50 characters)."""

    target: float  # the speedup asked
    name: str = "Clock"  # what falls behind: "Clock", "Fleet clock"
    behind: bool = False
    lost_s: float = 0.0  # wall s the deadlines were moved on by, in all (``lag_rebase``)

    def update(self, achieved: float, lag_s: float) -> str | None:
        if not math.isfinite(self.target):
            return None
        if not self.behind and lag_s > BEHIND_LAG_S and achieved < BEHIND_RATIO * self.target:
            self.behind = True
            return (
                f"{self.name} behind: x{_speed(achieved)} of x{self.target:g}, {lag_s:.1f} s late"
            )
        if self.behind and lag_s <= CAUGHT_UP_S:
            self.behind = False
            return f"{self.name} keeps x{self.target:g} again, {self.lost_s:.1f} s lost"
        return None


def _speed(x: float) -> str:
    return f"{x:.2f}" if x < 10 else f"{x:.0f}"


def lag_rebase(now: float, wall0: float, k: int, period: float, pace: PaceWatch) -> float:
    """``wall0`` moved on so that tick ``k`` is at most MAX_LAG_S late at ``now``."""
    lag = now - (wall0 + k * period)
    if lag <= MAX_LAG_S:
        return wall0
    pace.lost_s += lag - MAX_LAG_S
    return wall0 + lag - MAX_LAG_S


class Server:
    def __init__(self, vehicle: MavlinkVehicle, links: list, speedup: float = 1.0) -> None:
        if not speedup > 0:
            raise ValueError(f"speedup must be positive, got {speedup}")
        self.vehicle = vehicle
        self.links = links
        for link in links:
            vehicle.add_link(link)
        self.speedup = speedup
        self.stats = LoopStats(sim0=vehicle.fc.t)
        self.pace = PaceWatch(speedup)
        self.running = True
        self.scheduled: dict[int, list[Callable[[MavlinkVehicle], None]]] = {}

    def at_tick(self, tick: int, action: Callable[[MavlinkVehicle], None]) -> None:
        """Run ``action(vehicle)`` just before physics tick ``tick`` (scripted, lockstep input)."""
        self.scheduled.setdefault(tick, []).append(action)

    def poll(self, timeout: float) -> None:
        """Wait up to ``timeout`` s for input and handle all of it."""
        if timeout > 0:
            ready, _, _ = select.select(self.links, [], [], timeout)
        else:
            ready = self.links
        for link in ready:
            for addr, msg in link.receive():
                self.vehicle.handle(link, addr, msg)

    def boot(self) -> None:
        """Make the compiled code ready before the clock starts (``boot``), then handle at
        tick 0 what came meanwhile and is still fresh."""
        for h in boot([self.vehicle], lambda: self.running):
            self.vehicle.handle(h.link, h.addr, h.msg)

    def run(
        self,
        duration: float | None = None,
        every_second: Callable[[MavlinkVehicle, dict], None] | None = None,
    ) -> None:
        """Run until ``duration`` simulated seconds have passed or ``running`` is cleared."""
        self.boot()
        vehicle = self.vehicle
        fc = vehicle.fc
        boots, dt = fc.boots, fc.dt
        period = dt / self.speedup  # 0 at speedup inf
        paced = math.isfinite(self.speedup)
        wall0 = time.monotonic()
        tick0 = fc.tick
        n_end = None if duration is None else round(duration / dt)
        stats = self.stats
        stats.reset(fc.t)
        next_report = wall0 + 1.0
        stats.last_start = None
        last_t = fc.t
        while self.running and (n_end is None or fc.tick - tick0 < n_end):
            if fc.boots != boots:  # rebooted: the clock restarts at 0, maybe with a new step
                done_s = (round(last_t / dt) - tick0) * dt  # simulated s run before it
                stats.sim0 -= last_t  # the window keeps counting simulated time across it
                boots, dt = fc.boots, fc.dt
                period = dt / self.speedup
                tick0 = fc.tick - round(done_s / dt)
                wall0 = time.monotonic() - done_s / self.speedup
                n_end = None if duration is None else round(duration / dt)
                stats.last_start = None
            if paced:
                deadline = wall0 + (fc.tick - tick0) * period
                now = time.monotonic()
                if now < deadline:
                    self.poll(deadline - now)
                    continue
            self.poll(0)
            busy0 = time.monotonic()
            ran = 0
            while ran < MAX_CATCH_UP_TICKS:
                if fc.boots != boots:  # a reboot during the poll: re-base first
                    break
                k = fc.tick - tick0
                if n_end is not None and k >= n_end:
                    break
                start = time.monotonic()
                # How many ticks may run now: those due (paced), short of the end, of the
                # next scripted input and of the catch-up bound, in as few calls as nothing
                # due between them allows (MavlinkVehicle.advance).
                limit = MAX_CATCH_UP_TICKS - ran
                if paced:
                    deadline = wall0 + k * period
                    if start < deadline:
                        break
                    limit = min(limit, ticks_due(start, wall0, period, k))
                if n_end is not None:
                    limit = min(limit, n_end - k)
                actions = self.scheduled.pop(fc.tick, None)
                if actions:
                    for action in actions:
                        action(vehicle)
                if self.scheduled:
                    later = [t for t in self.scheduled if t > fc.tick]
                    if later:
                        limit = min(limit, min(later) - fc.tick)
                done = vehicle.advance(max(limit, 1))
                ran += done
                stats.ran(start, done, deadline if paced else None, period)
                last_t = fc.t
            now = time.monotonic()
            stats.busy_s += now - busy0
            if paced:
                wall0 = lag_rebase(now, wall0, fc.tick - tick0, period, self.pace)
            if now >= next_report:
                next_report = now + 1.0
                summary = stats.summary(vehicle.fc.t, now)
                # simulated minus wall time since start, ms: never more than a tick ahead
                summary["clock_err_ms"] = (
                    1e3 * ((fc.tick - tick0) * dt - (now - wall0) * self.speedup) if paced else 0.0
                )
                vehicle.telemetry.load_percent = summary["load_pct"]
                vehicle.loop_report(summary)
                if paced:
                    lag = now - (wall0 + (fc.tick - tick0) * period)
                    said = self.pace.update(summary["speedup"], lag)
                    if said is not None:
                        say_pace([vehicle], said, self.pace.behind)
                if every_second is not None:
                    every_second(vehicle, summary)
                stats.reset(vehicle.fc.t, now)


def say_pace(vehicles: list[MavlinkVehicle], text: str, behind: bool, note: str = "") -> None:
    """``PaceWatch``'s words on stderr (with ``note``) and to every ground station of
    ``vehicles``."""
    print(f"quad-sitl: {text}{note}", file=sys.stderr, flush=True)
    for v in vehicles:
        v.statustext(text, "warning" if behind else "info")


def ticks_due(now: float, wall0: float, period: float, k: int) -> int:
    """How many ticks from tick ``k`` have their deadline (``wall0 + i·period``) by ``now``."""
    return int((now - wall0) / period) - k + 1


def boot(vehicles: list[MavlinkVehicle], running: Callable[[], bool]) -> list[Held]:
    """Make the compiled code of ``vehicles`` ready before their clocks start: heartbeat BOOT
    once a second (the first at once) while it compiles, or loads from numba's cache, in a
    thread, and say so in STATUSTEXT.

    Meanwhile their links are read, so that every client that writes is heard and gets the
    BOOT heartbeats, and nothing is handled: the clock has not started, so lockstep holds.
    Returns what was read, to be handled at tick 0, less what is older than
    BOOT_INPUT_MAX_AGE_S by then. ArduPilot answers nothing until it is up and its clients
    retry; a client that asked 40 s ago, while a cold cache compiled, gave up long since, and
    its ARM or TAKEOFF must not run now. What was dropped is said, on stderr and to each
    vehicle's ground stations."""
    cold = [v for v in vehicles if not v.fc.sim.warm]
    if not cold:
        return []
    result: dict[str, object] = {}

    def work() -> None:
        try:  # the first compiles or loads; the others find it in this process
            result["seconds"] = sum(v.fc.sim.warm_up() for v in cold)
        except BaseException as exc:  # re-raised in the caller's thread
            result["error"] = exc

    worker = threading.Thread(target=work, name="quad-sitl warm-up", daemon=True)
    worker.start()
    owner = {link: v for v in vehicles for link in v.links}
    held: deque[Held] = deque()
    overflow = 0
    t0 = time.monotonic()
    next_beat, said = t0, False
    while worker.is_alive() and running():
        now = time.monotonic()
        if now >= next_beat:
            next_beat = now + 1.0
            for v in vehicles:
                v.broadcast(v.telemetry.heartbeat(booting=True))
        if not said and now - t0 > BOOT_SAY_AFTER_S:
            said = True
            for v in vehicles:
                v.statustext(COMPILING_TEXT, "notice")
        wait = max(0.0, min(0.05, next_beat - time.monotonic()))
        ready = select.select(list(owner), [], [], wait)[0] if owner else time.sleep(wait)
        now = time.monotonic()
        for link in ready or ():
            for addr, msg in link.receive():
                if len(held) >= BOOT_HELD_MAX:
                    held.popleft()
                    overflow += 1
                held.append(Held(now, owner[link], link, addr, msg))
    if worker.is_alive():  # stopped while it compiled: nothing will be handled
        return []
    if "error" in result:
        raise result["error"]  # type: ignore[misc]
    fell_back = {v.fc.sim.fell_back for v in cold} - {None}
    for why in fell_back:
        text = f"{why}: flying the readable Python path"
        print(f"quad-sitl: {text}", file=sys.stderr, flush=True)
        for v in vehicles:
            v.statustext(text[:STATUSTEXT_MAX], "warning")
    if "seconds" in result and not fell_back:
        for v in vehicles:
            v.statustext(f"Flight code ready in {result['seconds']:.1f} s (compiled)", "info")
    now = time.monotonic()
    fresh = [h for h in held if now - h.at <= BOOT_INPUT_MAX_AGE_S]
    dropped = len(held) - len(fresh) + overflow
    if dropped:
        text = f"{dropped} messages sent while booting dropped (stale)"
        print(
            f"quad-sitl: {dropped} messages sent while the flight code compiled were older "
            f"than {BOOT_INPUT_MAX_AGE_S:g} s when it was ready: dropped (their clients will "
            "have retried or given up)",
            file=sys.stderr,
            flush=True,
        )
        for v in vehicles:
            v.statustext(text, "notice")
    return fresh
