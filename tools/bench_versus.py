"""``quad-sitl bench --arducopter PATH``: quad-sitl and ArduCopter SITL side by side, in one run.

A benchmark, not a test. Each figure is measured here and now, on both vehicles in turn,
with the same ground station (the testing API's: ``quad_sitl.testing``), and each of issue
27's targets is printed with its verdict:

- ready to arm after launch, wall seconds, at ``--speedup max`` (ArduCopter: 1000, its EKF
  needs about 41 simulated seconds);
- flying at its maximum: armed in GUIDED, taken off to 5 m and hovering, streams asked at a
  ground station's rates, simulated over wall seconds across ``FLY_S``; rounds in turn, so a
  busy moment of the machine falls on each;
- CPU at 1x hovering, % of one core;
- instances held at 1x: ArduCopter processes (on the ground: it runs its loops armed or
  not), and the vehicles of one ``quad-sitl run --count N`` hovering in GUIDED, each clock
  within 1 % of wall time and the loop's ticks on time within 1 point of one vehicle's.

Without a binary it prints quad-sitl's figures alone.
"""

from __future__ import annotations

import math
import os
import selectors
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from quad_sitl.mavlink_io.links import free_udp_block, free_udp_port
from quad_sitl.tools.child import cli_command
from quad_sitl.tools.selftest import stop

FLY_S = 8.0  # wall s over which a flying rate is measured
ROUNDS = 3
HOVER_ALT = 5.0  # m
STREAM_HZ = 4  # the rate a ground station asks every stream at (MAVProxy's default SR rates)
CLOCK_TOLERANCE = 0.01  # a clock within 1 % of wall time holds 1x
ON_TIME_POINTS = 1.0  # and its ticks on time within 1 point of a single vehicle's
TARGET_DEFAULT_RATIO = 8.0  # the default install flying at max against ArduCopter
MOONSHOT = 1000.0  # x real time
TARGET_INSTANCES_RATIO = 10.0  # vehicles at 1x against ArduCopter processes at 1x
MAX_FLEET = 254  # MAVLink system ids 1..254 (255 is the ground station's)


@dataclass
class Figures:
    """One vehicle kind's figures, as measured."""

    name: str
    ready_s: list[float] = field(default_factory=list)
    rates: list[float] = field(default_factory=list)
    cpu_pct: float = math.nan
    instances: int = 0
    instances_note: str = ""

    @property
    def rate(self) -> float:
        return statistics.median(self.rates) if self.rates else math.nan

    def rate_text(self) -> str:
        if not self.rates:
            return "not measured"
        return f"{self.rate:.0f}x ({min(self.rates):.0f}-{max(self.rates):.0f})"


def _start(kind: str, binary: Path | None, speedup: str, folder: Path):
    from quad_sitl.testing import start_arducopter, start_quad_sitl

    folder.mkdir(parents=True, exist_ok=True)
    if kind == "arducopter":
        return start_arducopter(binary, folder, speedup=1000.0 if speedup == "max" else
                                float(speedup))  # fmt: skip
    extra = () if kind == "quad-sitl" else ("--backend", "python")
    return start_quad_sitl(folder, speedup=speedup, extra=extra)


def measure_ready(kind: str, binary: Path | None, folder: Path) -> float:
    """Wall s from launch to ready to arm (the testing API's ``wait_ready``), at max."""
    t0 = time.monotonic()
    v = _start(kind, binary, "max", folder)
    try:
        v.request_streams(STREAM_HZ)
        v.wait_ready(timeout=300.0)
        return time.monotonic() - t0
    finally:
        v.close()


def _take_off(v) -> None:
    """GUIDED, arm, take off to 5 m and settle, from a ground station's commands. Its waits
    are bounded in wall time only: flat out, the testing API's simulated-time bounds pass
    between two heartbeats (telemetry is capped per wall second)."""
    from quad_sitl.testing import COPTER_MODES, M

    v.request_streams(STREAM_HZ)
    v.wait_ready(timeout=1e9)
    sim, wall = 1e9, 60.0
    armed = M.MAV_MODE_FLAG_SAFETY_ARMED
    for cmd, params, done in (
        (M.MAV_CMD_DO_SET_MODE, (1, COPTER_MODES["GUIDED"]),
         lambda m: m.custom_mode == COPTER_MODES["GUIDED"]),
        (M.MAV_CMD_COMPONENT_ARM_DISARM, (1,), lambda m: m.base_mode & armed),
    ):  # fmt: skip
        v.master.mav.command_long_send(v.system, 1, cmd, 0, *params, *[0.0] * (7 - len(params)))
        v.wait_message("HEARTBEAT", done, timeout=sim, wall=wall)
    v.master.mav.command_long_send(v.system, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, math.nan,
                                   0, 0, HOVER_ALT)  # fmt: skip
    v.wait_message("GLOBAL_POSITION_INT",
                   lambda m: abs(m.relative_alt / 1000.0 - HOVER_ALT) < 0.3, sim, wall)  # fmt: skip
    v.wait(5.0)


def measure_flying(kind: str, binary: Path | None, folder: Path) -> float:
    """Simulated s per wall s hovering at 5 m at max, over FLY_S, from SYSTEM_TIME."""
    v = _start(kind, binary, "max", folder)
    try:
        _take_off(v)
        t0, s0 = time.monotonic(), v.sim_time
        v.wait_wall(FLY_S)
        rate = (v.sim_time - s0) / (time.monotonic() - t0)
        if not HOVER_ALT - 1.0 < v.altitude < HOVER_ALT + 1.0:
            raise RuntimeError(f"{kind}: not hovering at the end ({v.altitude:.1f} m)")
        return rate
    finally:
        v.close()


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure_cpu_hovering(kind: str, binary: Path | None, folder: Path, seconds: float = 6.0):
    """% of one core used hovering at 1x. ArduCopter takes off at 10x (its EKF's 41 s would
    otherwise pass at 1x) and is slowed to 1x by SIM_SPEEDUP; quad-sitl starts at 1x."""
    v = _start(kind, binary, "10" if kind == "arducopter" else "1", folder)
    try:
        _take_off(v)
        if kind == "arducopter":
            v.set_param("SIM_SPEEDUP", 1.0)
            v._beat_period = 1.0
        v.wait_wall(3.0)
        c0, w0 = _cpu_seconds(v.proc.pid), time.monotonic()
        v.wait_wall(seconds)
        return (_cpu_seconds(v.proc.pid) - c0) / (time.monotonic() - w0) * 100.0
    finally:
        v.close()


# --- many at 1x ------------------------------------------------------------------------------


class _Clocks:
    """Every vehicle's clock read from its SYSTEM_TIME on sockets of our own: the slope of
    its simulated time against wall time over a window, by least squares (a rate good to
    well under 1 % in 10 s at 4 Hz)."""

    def __init__(self, ports: list[int]) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        self.sel = selectors.DefaultSelector()
        self.socks = []
        for i, p in enumerate(ports):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", p))
            s.setblocking(False)
            self.sel.register(s, selectors.EVENT_READ, i)
            self.socks.append(s)
        self.parsers = [mavlink.MAVLink(None) for _ in ports]
        for parser in self.parsers:  # a datagram cut short at start-up is skipped, not fatal
            parser.robust_parsing = True
        self.gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.peers: list[dict[int, tuple]] = [{} for _ in ports]  # sysid -> address
        self.samples: dict[tuple[int, int], list[tuple[float, float]]] = {}
        self.on_time: list[float] = []
        self.altitude: dict[int, float] = {}  # m above home, by sysid (the ground station's)
        self.recording = False

    def pump(self, seconds: float, hello=None) -> None:
        end = time.monotonic() + seconds
        while (now := time.monotonic()) < end:
            for key, _ in self.sel.select(min(0.05, end - now)):
                self._read(key.data)
            if hello is not None:
                hello()

    def _read(self, i: int) -> None:
        sock = self.socks[i]
        while True:
            try:
                data, addr = sock.recvfrom(65536)
            except BlockingIOError:
                return
            for m in self.parsers[i].parse_buffer(data) or []:
                sysid = m.get_srcSystem()
                self.peers[i][sysid] = addr
                kind = m.get_type()
                if kind == "GLOBAL_POSITION_INT":
                    self.altitude[sysid] = m.relative_alt / 1000.0
                if not self.recording:
                    continue
                if kind == "SYSTEM_TIME":
                    self.samples.setdefault((i, sysid), []).append(
                        (time.monotonic(), m.time_boot_ms / 1000.0)
                    )
                elif kind == "NAMED_VALUE_FLOAT" and m.name == "ON_TIME" and sysid == 1:
                    self.on_time.append(m.value)

    def send(self, i: int, sysid: int, msg) -> None:
        addr = self.peers[i].get(sysid)
        if addr is not None:
            self.socks[i].sendto(msg.pack(self.gcs), addr)

    def rates(self) -> dict[tuple[int, int], float]:
        out = {}
        for key, xy in self.samples.items():
            if len(xy) < 4:
                out[key] = math.nan
                continue
            mx = statistics.fmean(x for x, _ in xy)
            my = statistics.fmean(y for _, y in xy)
            sxx = sum((x - mx) ** 2 for x, _ in xy)
            out[key] = sum((x - mx) * (y - my) for x, y in xy) / sxx if sxx else math.nan
        return out

    def close(self) -> None:
        for s in self.socks:
            s.close()


def _ask_system_time(clocks: _Clocks, i: int, sysid: int, hz: float) -> None:
    g = clocks.gcs
    clocks.send(i, sysid, g.heartbeat_encode(6, 8, 0, 0, 0))
    clocks.send(i, sysid, g.command_long_encode(sysid, 1, 511, 0, 2, 1e6 / hz, 0, 0, 0, 0, 0))


def arducopter_at_1x(binary: Path, k: int, settle_s: float = 10.0, window_s: float = 10.0):
    """(slowest, fastest clock) of ``k`` ArduCopter SITL processes at 1x, on the ground."""
    tree = binary.parents[3]
    defaults = tree / "Tools/autotest/default_params/copter.parm"
    from quad_sitl.testing import HOME

    home = ",".join(f"{v:g}" for v in HOME)
    base = free_udp_block(k)
    root = Path(tempfile.mkdtemp(prefix="bench-ac-"))
    procs = []
    clocks = _Clocks([base + i for i in range(k)])
    try:
        for i in range(k):
            folder = root / f"i{i}"
            folder.mkdir()
            (folder / "bench.parm").write_text("LOG_BACKEND_TYPE 0\n")
            procs.append(subprocess.Popen(
                [str(binary), "--model", "+", "--speedup", "1", "--home", home, "--defaults",
                 f"{defaults},{folder / 'bench.parm'}", "-I", str(i), "-w",
                 "--serial0", f"udpclient:127.0.0.1:{base + i}"],
                cwd=folder, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            ))  # fmt: skip
        asked = [0.0]

        def hello():
            if time.monotonic() - asked[0] > 2.0:
                asked[0] = time.monotonic()
                for i in range(k):
                    for sysid in clocks.peers[i]:
                        _ask_system_time(clocks, i, sysid, 4.0)

        clocks.pump(settle_s, hello)
        clocks.recording = True
        clocks.pump(window_s, hello)
        rates = list(clocks.rates().values())
        if len(rates) < k:
            return math.nan, math.nan
        return min(rates), max(rates)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
        clocks.close()
        shutil.rmtree(root, ignore_errors=True)


def arducopter_instances(binary: Path, sizes=(16, 32, 64, 96, 128, 160)) -> tuple[int, str]:
    """The most ArduCopter processes of ``sizes`` that all keep 1x within 1 %, and how each
    size went."""
    held, notes = 0, []
    for k in sizes:
        lo, hi = arducopter_at_1x(binary, k)
        ok = abs(lo - 1.0) <= CLOCK_TOLERANCE and abs(hi - 1.0) <= CLOCK_TOLERANCE
        notes.append(f"{k}: {lo:.4f}-{hi:.4f}x")
        if not ok:
            break
        held = k
    return held, "; ".join(notes)


def fleet_hovering(n: int, state: str, settle_s: float = 6.0, window_s: float = 10.0) -> dict:
    """``run --count n`` at 1x, every vehicle armed in GUIDED and hovering at 5 m, default
    telemetry to the ground-station port, read here with every vehicle's SYSTEM_TIME:
    the slowest and fastest clock, how many vehicles hover, and vehicle 1's mean on-time
    share (the fleet's loop)."""
    gcs = free_udp_port()
    clocks = _Clocks([gcs])
    cmd = cli_command("run", "--count", str(n), "--gcs-port", str(gcs),
                      "--sdk-port", str(free_udp_block(n)), "--state-dir", state, "--quiet",
                      "--set", "ARMING_CHECK=0")  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120.0
        while len(clocks.peers[0]) < n:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"--count {n}: {len(clocks.peers[0])} vehicles heard")
            clocks.pump(0.5)
        g = clocks.gcs
        for sysid in range(1, n + 1):  # GUIDED, arm, take off: as a ground station would
            clocks.send(0, sysid, g.heartbeat_encode(6, 8, 0, 0, 0))
            for c, p in ((176, (1, 4)), (400, (1,)), (22, (0, 0, 0, 0, 0, 0, HOVER_ALT))):
                args = [*p] + [0.0] * (7 - len(p))
                clocks.send(0, sysid, g.command_long_encode(sysid, 1, c, 0, *args))
                clocks.pump(0.002)
        beat = [0.0]

        def hello():
            if time.monotonic() - beat[0] > 1.0:
                beat[0] = time.monotonic()
                for sysid in range(1, n + 1):
                    clocks.send(0, sysid, g.heartbeat_encode(6, 8, 0, 0, 0))

        clocks.pump(settle_s, hello)
        clocks.recording = True
        clocks.pump(window_s, hello)
        rates = list(clocks.rates().values())
        hovering = sum(1 for a in clocks.altitude.values() if abs(a - HOVER_ALT) < 1.0)
        return {
            "n": n,
            "heard": len(rates),
            "hovering": hovering,
            "slowest": min(rates) if rates else math.nan,
            "fastest": max(rates) if rates else math.nan,
            "on_time_pct": statistics.fmean(clocks.on_time[2:])
            if len(clocks.on_time) > 2
            else math.nan,
        }
    finally:
        stop(proc)
        clocks.close()


# --- the section ------------------------------------------------------------------------------


def _verdict(ok: bool) -> str:
    return "meets" if ok else "MISSES"


def compile_times() -> tuple[float, float]:
    """(cold, warm) wall s to make the compiled vehicle's code ready in a fresh process: a
    numba cache of its own, empty and then filled, so neither the install's cache nor this
    process's is used."""
    code = ("import time; t = time.perf_counter(); "
            "from quad_sitl.autopilot.simulation import Simulation; "
            "Simulation(backend='compiled').warm_up(); print(time.perf_counter() - t)")  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="bench-numba-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = []
        for _ in range(2):
            r = subprocess.run([sys.executable, "-P", "-c", code], env=env, capture_output=True,
                               text=True, timeout=600, check=True)  # fmt: skip
            out.append(float(r.stdout.split()[-1]))
    return out[0], out[1]


def _arducopter_version(binary: Path) -> str:
    """The source tree's commit, where git can tell it."""
    try:
        r = subprocess.run(["git", "-C", str(binary.parents[3]), "rev-parse", "HEAD"],
                           capture_output=True, text=True, timeout=10)  # fmt: skip
    except (OSError, subprocess.TimeoutExpired):
        return "commit unknown"
    return f"commit {r.stdout.strip()[:12]}" if r.returncode == 0 else "commit unknown"


def run_versus(
    binary: Path | None,
    state: str,
    fleet_sizes: tuple[int, ...] = (50, 100, 150, 200, MAX_FLEET),
    single_on_time: float | None = None,
    speedup_100: float | None = None,
    rounds: int = ROUNDS,
) -> None:
    """Print section V: every target of issue 27 with its verdict, beside ArduCopter's figures
    where ``binary`` is given. ``single_on_time`` [%] and ``speedup_100`` [x] come from the
    bench's items 3 and 2 when it ran them; they are measured here otherwise."""
    from quad_sitl.sitl.compiled import default_backend, numba_installed
    from quad_sitl.tools import bench

    root = Path(state)
    ac = binary is not None
    where = f"{binary}, {_arducopter_version(binary)}" if ac else "no --arducopter: quad-sitl alone"
    print(f"V. against ArduCopter SITL ({where}), in one run:")
    backend = default_backend()
    cold, warm = compile_times() if numba_installed() else (math.nan, math.nan)
    print(f"   the default install: run flies {backend!r} ({_verdict(backend == 'compiled')} "
          f"the compiled vehicle); its code ready in {cold:.1f} s on a cold cache (the first "
          f"run after an install, heartbeating BOOT), {warm:.2f} s warm")  # fmt: skip
    kinds = (["arducopter"] if ac else []) + ["quad-sitl", "python"]
    figures = {k: Figures(k) for k in kinds}
    for r in range(rounds):
        for k in kinds:
            figures[k].ready_s.append(measure_ready(k, binary, root / f"ready-{k}-{r}"))
            figures[k].rates.append(measure_flying(k, binary, root / f"fly-{k}-{r}"))
    for k in kinds:
        figures[k].cpu_pct = measure_cpu_hovering(k, binary, root / f"cpu-{k}")
    names = {"arducopter": "ArduCopter SITL", "quad-sitl": "quad-sitl, default install",
             "python": "quad-sitl --backend python"}  # fmt: skip
    print("   ready to arm after launch (wall, at max) and flying at its maximum (GUIDED, "
          f"5 m, streams at {STREAM_HZ} Hz; {rounds} rounds in turn, median (range)):")  # fmt: skip
    for k in kinds:
        f = figures[k]
        print(
            f"     {names[k]:<28} ready {statistics.median(f.ready_s):5.2f} s   flying "
            f"{f.rate_text():<16} CPU at 1x hovering {f.cpu_pct:5.1f} % of a core"
        )
    quad, py = figures["quad-sitl"], figures["python"]
    if ac:
        a = figures["arducopter"].rate
        print(
            f"     default install {quad.rate / a:.1f}x ArduCopter's rate "
            f"({_verdict(quad.rate >= TARGET_DEFAULT_RATIO * a)} {TARGET_DEFAULT_RATIO:g}x); "
            f"the readable path {py.rate / a:.2f}x ({_verdict(py.rate >= a)} 1x)"
        )
    print(
        f"     moonshot: {quad.rate:.0f}x real time ({_verdict(quad.rate >= MOONSHOT)} "
        f"{MOONSHOT:g}x)"
    )
    if speedup_100 is None:
        speedup_100 = bench.measure_run("100", 500.0, state, with_clients=True,
                                        backend=backend, fly=True)  # fmt: skip
    print(
        f"   --speedup 100, flying, MAVProxy and MAVSDK connected, default install: "
        f"{speedup_100:.1f}x ({_verdict(abs(speedup_100 - 100) <= 5)} 100x ± 5 %)"
    )
    if single_on_time is None:
        single_on_time = bench._on_time(10.0, state)
    print(
        f"   at 1x, run --count N hovering in GUIDED, default telemetry to a ground station "
        f"(one vehicle alone: {single_on_time:.2f} % of ticks on time):"
    )
    largest, at_100 = 0, None
    for n in fleet_sizes:
        f = fleet_hovering(n, state)
        holds = (
            f["heard"] == n
            and f["hovering"] == n
            and abs(f["slowest"] - 1) <= CLOCK_TOLERANCE
            and abs(f["fastest"] - 1) <= CLOCK_TOLERANCE
            and single_on_time - f["on_time_pct"] <= ON_TIME_POINTS
        )
        largest = n if holds else largest
        if n == 100:
            at_100 = holds
        print(
            f"     N = {n:<4} clocks {f['slowest']:.4f}-{f['fastest']:.4f}x wall, "
            f"{f['hovering']}/{n} hovering, on time {f['on_time_pct']:.2f} % "
            f"({_verdict(holds)} every clock within 1 % and 1 point)"
        )
        if not holds:
            break
    if at_100 is not None:
        print(f"     N = 100: {_verdict(at_100)} the target")
    print(
        f"     largest N holding 1x: {largest or 'none'} of {', '.join(map(str, fleet_sizes))}"
        f" (--count allows {MAX_FLEET}: system ids 1..254)"
    )
    if ac:
        held, notes = arducopter_instances(binary)
        ratio = largest / held if held else math.inf
        print(f"     ArduCopter SITL processes holding 1x (on the ground, each clock within "
              f"1 %): {held} ({notes}); quad-sitl {ratio:.1f}x as many "
              f"({_verdict(ratio >= TARGET_INSTANCES_RATIO)} {TARGET_INSTANCES_RATIO:g}x"
              + (f": {TARGET_INSTANCES_RATIO * held:.0f} vehicles, past the {MAX_FLEET} system"
                 " ids one ground station tells apart)" if TARGET_INSTANCES_RATIO * held >
                 MAX_FLEET else ")"))  # fmt: skip
