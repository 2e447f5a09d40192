"""``quad-sitl bench``: the speed figures, measured here and now. A benchmark, not a test.

Items 1-6 are issue 16's targets, each printed with its target and a verdict:

0. headless: the nonlinear plant under the full cascade at default rates, per backend, and the
   compiled kernel (N = 1);
1. ``run --speedup max``, one vehicle flying, default telemetry to one pymavlink client;
2. ``run --speedup 100`` flying with MAVProxy and MAVSDK connected;
3. at 1x: the share of ticks on time against a bare ``select`` loop at the same rate measured
   in the same run, and the CPU of one vehicle hovering;
4. ``run --count N`` at 1x: clocks against wall time and the on-time share, the largest N
   that holds, and the speedup of ``--count 10 --speedup max``;
5. the batch stepper, N = 10 000;
6. PARAM_SET round trip against a bare write + fsync + rename of the same file on the disk;
7. first HEARTBEAT after launch; 8. a 1000-item mission; 9. the live view's cost at 1x;
10. soak: hours of simulated hover under the random disturbance at full speed.
"""

from __future__ import annotations

import math
import os
import platform
import random
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quad_sitl.autopilot.experiment import hover_state
from quad_sitl.autopilot.simulation import Simulation
from quad_sitl.mavlink_io.links import free_udp_block, free_udp_port
from quad_sitl.tools.child import cli_command
from quad_sitl.tools.selftest import ack, start_vehicle, stop

TARGET_HEADLESS = 1000.0  # x real time (time issue; the foundation issue asked for 100)
TARGET_MAX = 1000.0  # x real time: one vehicle flying at --speedup max (issue 16)


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def measure_headless(backend: str, duration: float) -> tuple[float, float]:
    """(realtime factor, first-run setup seconds) for one backend."""
    t0 = time.perf_counter()
    sim = Simulation(state=hover_state(), backend=backend)
    sim.warm_up()  # compiles, or loads from numba's cache, what the backend flies
    sim.step()
    setup = time.perf_counter() - t0
    ref = sim.reference
    ref.x, ref.y, ref.z, ref.psi = 1.0, 1.0, ref.z + 1.0, 0.5
    n = int(duration * sim.params["SIM_RATE_HZ"])
    t0 = time.perf_counter()
    if backend == "compiled":
        for _ in range(n // 20):  # as the vehicle flies it: a chunk between mode updates
            sim.advance(20)
    else:
        step = sim.step
        for _ in range(n):
            step()
    return duration / (time.perf_counter() - t0), setup


def _rss_mb() -> float:
    """This process's resident memory, MB (Linux)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def measure_soak(hours: float, backend: str = "numba") -> dict[str, float]:
    """Hover under the paper's random disturbance for ``hours`` simulated hours, as fast as
    the loop goes. Returns the tick p99 [ms] over the first and the last simulated minute,
    memory [MB] at the start and the end, and the longest tick [ms] after a disturbance
    PARAM_SET at the end (which rebuilds the disturbance)."""
    from quad_sitl.autopilot.flight import FlightController, Mode
    from quad_sitl.autopilot.params import ParameterSet

    fc = FlightController(ParameterSet({"DIST_KIND": 3}), backend=backend)
    fc.set_mode(Mode.GUIDED)
    fc.arm()
    fc.takeoff(10.0)
    minute = round(60.0 / fc.dt)

    def timed(n: int) -> list[float]:
        out = []
        for _ in range(n):
            t0 = time.perf_counter()
            fc.step()
            out.append(time.perf_counter() - t0)
        return out

    first = timed(minute)
    rss0 = _rss_mb()
    for _ in range(max(0, round(hours * 3600.0 / fc.dt) - 2 * minute)):
        fc.step()
    last = timed(minute)
    rss1 = _rss_mb()
    fc.params.set("DIST_MAG", 200.0)
    after = timed(100)
    return {
        "hours": fc.t / 3600.0,
        "p99_first_ms": 1e3 * _p99(first),
        "p99_last_ms": 1e3 * _p99(last),
        "rss_start_mb": rss0,
        "rss_end_mb": rss1,
        "param_set_tick_ms": 1e3 * max(after),
        "flying": fc.armed and abs(fc.state[2] - 10.0) < 1.0,
    }


def _batch_cases(n: int):
    from quad_sitl.autopilot.batch import Case
    from quad_sitl.autopilot.cascade import Reference
    from quad_sitl.autopilot.params import ParameterSet

    rng = random.Random(0)
    return [
        Case(
            ParameterSet(
                {
                    "SIM_MASS_SCALE": round(rng.uniform(0.8, 1.3), 3),
                    "DIST_KIND": 3,
                    "DIST_SEED": i,
                    "POS_X_KP": round(rng.uniform(8, 18), 2),
                }
            ),
            hover_state(),
            Reference(x=1.0, y=1.0, z=11.0, psi=0.5),
        )
        for i in range(n)
    ]


def measure_batch(n: int, sim_seconds: float) -> float:
    """Vehicle-steps per wall second of the compiled batch stepper (best of three)."""
    from quad_sitl.autopilot.batch import BatchSimulation

    batch = BatchSimulation(_batch_cases(n), 3 * sim_seconds + 0.1)
    batch.run(0.01)  # compile or load the cache
    best = 0.0
    for _ in range(3):
        t0 = time.perf_counter()
        batch.run(sim_seconds)
        best = max(best, n * sim_seconds * 1000 / (time.perf_counter() - t0))
    return best


def _client(port: int):
    from pymavlink import mavutil

    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)


MAVSDK_LISTENER = """
import asyncio, sys
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
async def main():
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as sdk:
        await sdk.add_any_connection(f"udpin://127.0.0.1:{sys.argv[1]}")
        system = await sdk.first_autopilot(timeout_s=10.0)
        async for _ in TelemetryAsync(system).subscribe_position():
            pass
asyncio.run(main())
"""


def _other_clients(state: str) -> tuple[list[str], list[subprocess.Popen]]:
    """MAVProxy and MAVSDK, each on a link of its own: the --out arguments and processes."""
    import shutil

    mavproxy = shutil.which("mavproxy.py") or str(Path(sys.executable).with_name("mavproxy.py"))
    ports = [free_udp_port(), free_udp_port()]
    procs = [
        subprocess.Popen(
            [sys.executable, mavproxy, f"--master=udpin:127.0.0.1:{ports[0]}", "--nowait"],
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            cwd=state,
        ),
        subprocess.Popen(
            [sys.executable, "-c", MAVSDK_LISTENER, str(ports[1])],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        ),
    ]
    outs = [a for p in ports for a in ("--out", f"udp:127.0.0.1:{p}")]
    return outs, procs


def measure_run(
    speedup: str,
    sim_seconds: float,
    state: str,
    with_clients: bool = False,
    backend: str = "python",
    fly: bool = False,
) -> float:
    """Simulated seconds per wall second seen by a pymavlink client receiving telemetry;
    ``with_clients`` also connects MAVProxy and MAVSDK on links of their own. ``fly`` arms
    and takes off first, so the cascade runs (on the ground, disarmed, it does not)."""
    port = free_udp_port()
    m = _client(port)
    extra, others = _other_clients(state) if with_clients else ([], [])
    proc = start_vehicle(Path(state), port, "--speedup", speedup, "--backend", backend, *extra)
    try:
        if with_clients:
            time.sleep(3.0)  # let MAVProxy download parameters and MAVSDK connect
        m.wait_heartbeat(timeout=10)
        m.mav.heartbeat_send(6, 8, 0, 0, 0)
        if fly:
            _fly(m)
        if speedup != "max":
            # A paced loop that fell behind while the clients connected runs faster than its
            # speedup until it has caught up with its deadlines: that is not the rate it holds.
            time.sleep(3.0)
        while m.recv_match(blocking=False) is not None:  # what queued up is not a rate
            pass
        first = m.recv_match(type="SYSTEM_TIME", blocking=True, timeout=5)
        t0_wall, t0_sim = time.monotonic(), first.time_boot_ms / 1000
        last = first
        while last.time_boot_ms / 1000 - t0_sim < sim_seconds:
            msg = m.recv_match(type="SYSTEM_TIME", blocking=True, timeout=5)
            if msg is None:
                break
            last = msg
        return (last.time_boot_ms / 1000 - t0_sim) / (time.monotonic() - t0_wall)
    finally:
        for p in [proc, *others]:
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
        m.close()


def measure_realtime(seconds: float, state: str) -> dict[str, float]:
    """The vehicle's own loop statistics at 1x, from its NAMED_VALUE_FLOAT reports."""
    from quad_sitl.mavlink_io.server import LoopStats  # noqa: F401  (the figures' definitions)

    port = free_udp_port()
    m = _client(port)
    proc = start_vehicle(Path(state), port)
    values: dict[str, list[float]] = {}
    try:
        m.wait_heartbeat(timeout=10)
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            msg = m.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=1)
            if msg is not None:
                values.setdefault(msg.name, []).append(msg.value)
    finally:
        proc.terminate()
        proc.wait(10)
        m.close()
    cpu = _cpu_of_idle_vehicle(state)
    return {
        "period_mean_ms": statistics.mean(values.get("LOOP_MEAN", [0])),
        "period_p99_ms": max(values.get("LOOP_P99", [0])),
        "period_max_ms": max(values.get("LOOP_MAX", [0])),
        "overruns": sum(values.get("OVERRUNS", [0])),
        "on_time_pct": statistics.mean(values.get("ON_TIME", [0])),
        "seconds": len(values.get("LOOP_MEAN", [])),
        "cpu_pct": cpu,
    }


def _on_time(seconds: float, state: str, *extra: str, warmup: int = 3) -> float:
    """The vehicle's mean share of on-time ticks at 1x over ``seconds``, in %, after its
    first ``warmup`` one-second reports (start-up, and the clients connecting, are not the
    rate it holds)."""
    port = free_udp_port()
    m = _client(port)
    proc = start_vehicle(Path(state), port, *extra)
    shares = []
    try:
        m.wait_heartbeat(timeout=10)
        t_end = time.monotonic() + seconds + warmup
        while time.monotonic() < t_end:
            msg = m.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=1)
            if msg is not None and msg.name == "ON_TIME":
                shares.append(msg.value)
        shares = shares[warmup:]
    finally:
        proc.terminate()
        proc.wait(10)
        m.close()
    return statistics.mean(shares) if shares else math.nan


def measure_view_cost(seconds: float, state: str) -> tuple[list[float], list[float]] | str:
    """The vehicle's on-time share at 1x without the live view, and with ``quad-sitl view``
    receiving its telemetry and the page open in headless Chromium: three runs of each, taken
    in turn (without, with, without, ...) so that drift in the machine's speed falls on both;
    or why it cannot run."""
    import shutil

    binary, driver = shutil.which("chromium"), shutil.which("chromedriver")
    try:
        import selenium  # noqa: F401
        import websockets  # noqa: F401
    except ImportError:
        return "needs websockets and selenium (pip install '.[test]')"
    if not (binary and driver):
        return "needs chromium and chromium-driver (apt-get install chromium chromium-driver)"

    without, with_view = [], []
    for _ in range(3):
        without.append(_on_time(seconds, state))
        with_view.append(_with_view(seconds, state, binary, driver))
    return without, with_view


def _with_view(seconds: float, state: str, binary: str, driver: str) -> float:
    from quad_sitl.tools.child import cli_command
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    master = free_udp_port()
    view = subprocess.Popen(
        cli_command("view", "--master", f"udpin:127.0.0.1:{master}", "--port", "0"),
        stdout=subprocess.PIPE,
        text=True,
    )
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage"):
        options.add_argument(arg)
    browser = None
    try:
        url = view.stdout.readline().split()[2]
        browser = webdriver.Chrome(options=options, service=Service(driver))
        browser.get(url)
        # Chromium's start and the page's first layout take both cores for a few seconds
        # (measured: on-time ticks fell to 39 % in that second): that is opening a browser, not
        # the view's cost, so the measurement starts after it.
        time.sleep(5.0)
        return _on_time(seconds, state, "--out", f"udp:127.0.0.1:{master}")
    finally:
        if browser is not None:
            browser.quit()
        view.terminate()
        view.wait(10)


BARE_LOOP = """
import select, socket, sys, time
rate, seconds, warmup = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
period, wall0, k, late = 1.0 / rate, time.monotonic(), 0, []
while k * period < seconds + warmup:
    deadline = wall0 + k * period
    now = time.monotonic()
    if now < deadline:
        select.select([s], [], [], deadline - now)
        continue
    if k * period >= warmup:
        late.append(now - deadline)
    k += 1
print(100.0 * sum(1 for v in late if v <= 1e-3) / len(late))
"""


def measure_bare_loop(seconds: float, rate_hz: float = 1000.0, warmup: float = 3.0) -> float:
    """The share of ticks, in %, that a bare ``select`` loop paced like the vehicle's (tick k
    at wall0 + k/rate, waiting in select on one socket) starts within 1 ms of its deadline:
    what this machine allows any Python process, the floor of the vehicle's figure."""
    out = subprocess.run(
        [sys.executable, "-c", BARE_LOOP, str(rate_hz), str(seconds), str(warmup)],
        capture_output=True,
        text=True,
        timeout=seconds + warmup + 30,
        check=True,
    )
    return float(out.stdout)


def _fly(m) -> None:
    """GUIDED, arm and take off to 5 m: the cascade runs only when armed. What queued while
    clients started fills the socket buffer, and an ack arriving then would be dropped, so it
    is drained first; the acks may wait for a first compile (numba's cache is keyed by the
    source files, so an edited plant compiles again, for seconds)."""
    while m.recv_match(blocking=False) is not None:
        pass
    for cmd, params in ((176, (1, 4)), (400, (1,)), (22, (0, 0, 0, 0, 0, 0, 5.0))):
        result = ack(m, cmd, *params, timeout=20.0)
        if result != 0:
            raise RuntimeError(f"the vehicle answered command {cmd} with {result}")


def measure_tick_cpu(state: str, seconds: float = 5.0) -> float:
    """CPU of one vehicle at 1x hovering at 5 m (cascade running), % of one core."""
    port = free_udp_port()
    m = _client(port)
    proc = start_vehicle(Path(state), port)
    try:
        m.wait_heartbeat(timeout=10)
        m.mav.heartbeat_send(6, 8, 0, 0, 0)
        _fly(m)
        time.sleep(3.0)
        t0, w0 = _proc_cpu(proc.pid), time.monotonic()
        time.sleep(seconds)
        return (_proc_cpu(proc.pid) - t0) / (time.monotonic() - w0) * 100
    finally:
        proc.terminate()
        proc.wait(10)
        m.close()


def measure_fleet(
    n: int, seconds: float, state: str, speedup: str = "1", backend: str = "python"
) -> dict[str, float]:
    """``run --count n`` with default telemetry, vehicles 1 and n watched by pymavlink on their
    SDK ports: their clock rates (simulated over wall seconds, from SYSTEM_TIME) and vehicle
    1's mean on-time share (its ON_TIME reports, the fleet's loop), after a warm-up."""
    from pymavlink import mavutil

    base = free_udp_block(n)
    watched = {1: None, n: None}
    links = {
        i: mavutil.mavlink_connection(f"udpin:127.0.0.1:{base + i - 1}", source_system=255)
        for i in watched
    }
    cmd = cli_command(
        "run",
        "--count",
        str(n),
        "--gcs-port",
        str(free_udp_port()),
        "--sdk-port",
        str(base),
        "--state-dir",
        state,
        "--quiet",
        "--speedup",
        speedup,
        "--backend",
        backend,
    )
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for m in links.values():
            if m.recv_match(type="HEARTBEAT", condition="HEARTBEAT.system_status != 0",
                            blocking=True, timeout=120) is None:  # fmt: skip
                raise RuntimeError(f"--count {n}: no heartbeat past BOOT")
        time.sleep(3.0)
        for m in links.values():
            while m.recv_match(blocking=False) is not None:
                pass
        first = {
            i: (m.recv_match(type="SYSTEM_TIME", blocking=True, timeout=5), time.monotonic())
            for i, m in links.items()
        }
        shares: list[float] = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            msg = links[1].recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=1)
            if msg is not None and msg.name == "ON_TIME":
                shares.append(msg.value)
        out = {"n": n, "on_time_pct": statistics.mean(shares) if shares else math.nan}
        for i, m in links.items():
            while m.recv_match(blocking=False) is not None:
                pass
            last = m.recv_match(type="SYSTEM_TIME", blocking=True, timeout=5)
            (f, w0) = first[i]
            out[f"rate_{i}"] = (last.time_boot_ms - f.time_boot_ms) / 1000 / (time.monotonic() - w0)
        return out
    finally:
        stop(proc)
        for m in links.values():
            m.close()


def measure_bare_write(state: str, writes: int = 200) -> list[float]:
    """Seconds for a bare write + fsync + rename of a parameter file of the vehicle's size,
    in the same folder (the same disk): what durability costs before anything of ours."""
    from quad_sitl.autopilot.params import format_param_file

    text = format_param_file({"POS_Z_KP": 13.0, "SYSID_MYGCS": 255}, "bench")
    path = Path(state) / "bench-bare.parm"
    times = []
    for _ in range(writes):
        t0 = time.monotonic()
        tmp = path.with_suffix(".tmp")
        with open(tmp, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        times.append(time.monotonic() - t0)
    path.unlink()
    return times


def _cpu_of_idle_vehicle(state: str, seconds: float = 5.0) -> float:
    port = free_udp_port()
    proc = start_vehicle(Path(state), port)
    time.sleep(1.0)
    t0 = _proc_cpu(proc.pid)
    w0 = time.monotonic()
    time.sleep(seconds)
    cpu = (_proc_cpu(proc.pid) - t0) / (time.monotonic() - w0) * 100
    proc.terminate()
    proc.wait(10)
    return cpu


def _proc_cpu(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure_first_heartbeat(state: str, runs: int = 5, backend: str = "python") -> list[float]:
    return [t for t, _ in measure_start(state, runs, backend, arm=False)]


def measure_start(
    state: str, runs: int, backend: str, arm: bool = True
) -> list[tuple[float, float]]:
    """Per launch: (s to the first HEARTBEAT, s to an ARM accepted, sent at once and again
    every 0.2 s until it is; nan if ``arm`` is False)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    out = []
    own = Path(state) / f"start-{backend}"  # ARMING_CHECK=0 is saved there, not in ``state``
    own.mkdir(exist_ok=True)
    for _ in range(runs):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(30)
        parser = mavlink.MAVLink(None)
        gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        t0 = time.monotonic()
        proc = start_vehicle(own, sock.getsockname()[1], "--backend", backend,
                             "--set", "ARMING_CHECK=0")  # fmt: skip
        first = armed = math.nan
        try:
            peer, sent = None, 0.0
            while math.isnan(armed):
                data, peer = sock.recvfrom(4096)
                for m in parser.parse_buffer(data) or []:
                    if m.get_type() == "HEARTBEAT" and math.isnan(first):
                        first = time.monotonic() - t0
                        if not arm:
                            armed = math.inf
                    if m.get_type() == "COMMAND_ACK" and m.command == 400 and m.result == 0:
                        armed = time.monotonic() - t0
                if arm and time.monotonic() - sent > 0.2:
                    sent = time.monotonic()
                    sock.sendto(gcs.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
                                .pack(gcs), peer)  # fmt: skip
            out.append((first, armed if arm else math.nan))
        finally:
            proc.terminate()
            proc.wait(10)
            sock.close()
    return out


def measure_params(state: str, sets: int = 200) -> tuple[float, list[float]]:
    """(seconds to receive every PARAM_VALUE, PARAM_SET round trips in seconds)."""
    from quad_sitl.autopilot.params import PARAMS

    port = free_udp_port()
    m = _client(port)
    proc = start_vehicle(Path(state), port)
    try:
        m.wait_heartbeat(timeout=10)
        time.sleep(0.5)
        while m.recv_match(blocking=False) is not None:
            pass
        t0 = time.monotonic()
        m.mav.param_request_list_send(m.target_system, 1)
        got = set()
        while len(got) < len(PARAMS):
            msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
            if msg is None:
                break
            got.add(msg.param_index)
        list_time = time.monotonic() - t0
        rtts = []
        for i in range(sets):
            value = 10.0 + (i % 7)
            t0 = time.monotonic()
            m.mav.param_set_send(m.target_system, 1, b"POS_Z_KP", value, 9)
            while True:
                msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
                if msg is None or (msg.param_id == "POS_Z_KP" and msg.param_value == value):
                    break
            rtts.append(time.monotonic() - t0)
        return list_time, rtts
    finally:
        proc.terminate()
        proc.wait(10)
        m.close()


def measure_mission(state: str, n_items: int = 1000, window: int = 5) -> dict[str, float]:
    """Wall seconds, at 1x from pymavlink, to upload an ``n_items`` mission (home besides) and
    to download it: one request at a time, and ``window`` requests in flight (as MAVProxy)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    port = free_udp_port()
    m = _client(port)
    proc = start_vehicle(Path(state), port)
    lat0, lon0 = -353632620, 1491652370
    try:
        m.wait_heartbeat(timeout=10)
        t0 = time.monotonic()
        m.mav.mission_count_send(m.target_system, 1, n_items + 1, 0)
        while True:
            msg = m.recv_match(type=["MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=5)
            if msg is None:
                raise RuntimeError("mission upload stalled")
            if msg.get_type() == "MISSION_ACK":
                if msg.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise RuntimeError(f"mission upload refused: {msg.type}")
                break
            seq = msg.seq
            cmd, frame = (16, 0) if seq == 0 else (16, 3)
            m.mav.mission_item_int_send(
                m.target_system,
                1,
                seq,
                frame,
                cmd,
                0,
                1,
                0,
                0,
                0,
                0,
                lat0 + 100 * seq,
                lon0,
                10.0,
                0,
            )
        upload = time.monotonic() - t0

        def download(in_flight: int) -> float:
            t0 = time.monotonic()
            m.mav.mission_request_list_send(m.target_system, 1, 0)
            count = m.recv_match(type="MISSION_COUNT", blocking=True, timeout=2).count
            got: set[int] = set()
            asked = 0
            while len(got) < count:
                while asked < count and asked - len(got) < in_flight:
                    m.mav.mission_request_int_send(m.target_system, 1, asked, 0)
                    asked += 1
                msg = m.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=2)
                if msg is None:
                    raise RuntimeError("mission download stalled")
                got.add(msg.seq)
            m.mav.mission_ack_send(m.target_system, 1, 0, 0)
            return time.monotonic() - t0

        return {
            "upload_s": upload,
            "download_1_s": download(1),
            "download_window_s": download(window),
            "items": n_items,
        }
    finally:
        proc.terminate()
        proc.wait(10)
        m.close()


def _p99(values: list[float]) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, int(0.99 * len(v)))]


def _verdict(ok: bool) -> str:
    return "meets" if ok else "MISSES"


def run_bench(
    duration: float,
    backend: str = "all",
    realtime_s: float = 10.0,
    soak_hours: float = 0.25,
    fleet_sizes: tuple[int, ...] = (10, 25, 50, 100),
    arducopter: Path | None = None,
    only: str | None = None,
    rounds: int = 3,
    versus_sizes: tuple[int, ...] = (50, 100, 150, 200, 254),
) -> int:
    """Every figure of issue 16's targets (items 1-6) and the rest (7-10), each with its
    target and a verdict; then section V, issue 27's targets beside ArduCopter SITL's
    figures where ``arducopter`` (its binary) is given (``tools/bench_versus.py``).
    ``only``: "items" (0-10) or "versus" (V) alone; ``rounds`` and ``versus_sizes`` are
    section V's (``bench_versus.run_versus``)."""
    from quad_sitl.tools.bench_versus import run_versus

    print(f"quad-sitl bench, {time.strftime('%Y-%m-%d %H:%M')}; {_machine()}")
    if only == "versus":
        with tempfile.TemporaryDirectory(prefix="quad-sitl-bench-") as state:
            run_versus(arducopter, state, versus_sizes, rounds=rounds)
        return 0
    versus: dict[str, float] = {}
    backends = ["python", "numba", "compiled"] if backend == "all" else [backend]
    if "compiled" in backends:  # compile now, once, so no vehicle below waits on it
        warm = Simulation(backend="compiled").warm_up()
        print(f"   (the compiled backend's code ready in {warm:.1f} s: compiled or loaded)")
    print(f"0. headless, nonlinear plant, full cascade, default rates ({duration:g} s simulated):")
    notes = {
        "python": "the readable reference",
        "numba": "plant compiled, cascade in Python",
        "compiled": "plant and cascade compiled, 20 ticks a call, as the vehicle flies them",
    }
    for b in backends:
        try:
            factor, setup = measure_headless(b, duration)
        except ImportError:
            print(f"   {b:<8} not importable here")
            continue
        print(
            f"   {b:<8} {factor:8.1f}x real time  ({_verdict(factor >= TARGET_HEADLESS)} "
            f"{TARGET_HEADLESS:g}x; setup {setup:.2f} s; {notes[b]})"
        )
    kernel = measure_batch(1, duration) / 1000.0
    print(
        f"   kernel   {kernel:8.1f}x real time  ({_verdict(kernel >= TARGET_HEADLESS)} "
        f"{TARGET_HEADLESS:g}x; plant and cascade compiled: autopilot/batch.py, N = 1)"
    )
    with tempfile.TemporaryDirectory(prefix="quad-sitl-bench-") as state:
        print("1. run --speedup max, default telemetry, one pymavlink client:")
        for b in backends:
            ground = measure_run("max", 30.0, state, backend=b)
            hover = measure_run("max", 30.0, state, backend=b, fly=True)
            print(
                f"   {b:<8} flying {hover:6.1f}x ({_verdict(hover >= TARGET_MAX)} "
                f"{TARGET_MAX:g}x); on the ground {ground:6.1f}x"
            )
        try:
            import MAVProxy  # noqa: F401
            import mavsdk  # noqa: F401
        except ImportError:
            print(
                "2. run --speedup 100 with MAVProxy and MAVSDK: not installed here "
                "(pip install '.[test]')"
            )
        else:
            for b in dict.fromkeys((backends[0], backends[-1])):
                f_100 = measure_run("100", 500.0, state, with_clients=True, backend=b, fly=True)
                if b == "compiled":
                    versus["speedup_100"] = f_100
                print(
                    f"2. run --speedup 100, flying, MAVProxy and MAVSDK connected ({b}): "
                    f"{f_100:.1f}x ({_verdict(abs(f_100 - 100) <= 5)} 100x ± 5 %)"
                )
        bare = measure_bare_loop(realtime_s)
        rt = measure_realtime(realtime_s, state)
        cpu = measure_tick_cpu(state)
        print(
            f"3. at 1x over {rt['seconds']:.0f} s: {rt['on_time_pct']:.2f} % of ticks start "
            f"within 1 ms of their deadline, a bare select loop at the same rate "
            f"{bare:.2f} % ({_verdict(bare - rt['on_time_pct'] <= 0.5)} within 0.5 points); "
            f"tick period mean {rt['period_mean_ms']:.3f} ms, worst per-second p99 "
            f"{rt['period_p99_ms']:.2f} ms, max {rt['period_max_ms']:.1f} ms, "
            f"{rt['overruns']:.0f} overruns; CPU hovering {cpu:.1f} % of one core "
            f"({_verdict(cpu <= 10)} 10 %), idle on the ground {rt['cpu_pct']:.1f} %"
        )
        single = rt["on_time_pct"]
        versus["single_on_time"] = single
        print(
            f"4. run --count N at 1x, default telemetry, {realtime_s:g} s each (vehicles 1 and "
            f"N watched; single vehicle {single:.2f} % on time):"
        )
        for b in dict.fromkeys((backends[0], backends[-1])):
            largest = 0
            for n in fleet_sizes:
                f = measure_fleet(n, realtime_s, state, backend=b)
                rates = [f[f"rate_{i}"] for i in (1, n)]
                holds = all(abs(r - 1) <= 0.01 for r in rates) and single - f["on_time_pct"] <= 1
                largest = n if holds else largest
                print(
                    f"   {b:<8} N = {n:<4} clocks {rates[0]:.4f}x, {rates[-1]:.4f}x wall; on "
                    f"time {f['on_time_pct']:.2f} % ({_verdict(holds)} within 1 % and 1 point)"
                )
            n_fast = min(10, max(fleet_sizes))
            fast = measure_fleet(n_fast, realtime_s, state, speedup="max", backend=b)
            print(
                f"   {b:<8} largest N holding 1x: {largest or 'none measured'} (target 100); "
                f"--count {fast['n']} --speedup max: {fast['rate_1']:.1f}x"
            )
        list_s, rtts = measure_params(state)
        bare_w = measure_bare_write(state)
        p99, p99_bare = _p99(rtts), _p99(bare_w)
        print(
            f"6. PARAM_SET round trip over {len(rtts)}: median {statistics.median(rtts) * 1e3:.2f}"
            f" ms, p99 {p99 * 1e3:.2f} ms; a bare write + fsync + rename of the file on the "
            f"same disk p99 {p99_bare * 1e3:.2f} ms ({_verdict(p99 - p99_bare <= 0.002)} "
            f"within 2 ms); PARAM_REQUEST_LIST complete in {list_s * 1e3:.0f} ms "
            f"({_verdict(list_s <= 0.1)} 100 ms)"
        )
        hb = measure_first_heartbeat(state)
        print(
            f"7. first HEARTBEAT after launch: {', '.join(f'{t:.2f}' for t in hb)} s "
            f"({_verdict(max(hb) <= 1.0)} 1.0 s)"
        )
        if "compiled" in backends:
            starts = measure_start(state, 3, "compiled")
            first, armed = max(t for t, _ in starts), max(a for _, a in starts)
            print(
                f"   compiled, numba's cache warm: first HEARTBEAT (BOOT while it loads) "
                f"{', '.join(f'{t:.2f}' for t, _ in starts)} s ({_verdict(first <= 1.0)} 1.0 s); "
                f"ARM accepted {', '.join(f'{a:.2f}' for _, a in starts)} s after launch "
                f"({_verdict(armed <= 2.0)} 2 s)"
            )
        mission = measure_mission(state)
        print(
            f"8. a {mission['items']}-item mission from pymavlink at 1x: upload "
            f"{mission['upload_s']:.2f} s ({_verdict(mission['upload_s'] <= 2.0)} 2 s); download "
            f"{mission['download_window_s']:.2f} s with 5 requests in flight as MAVProxy "
            f"({_verdict(mission['download_window_s'] <= 1.0)} 1 s), "
            f"{mission['download_1_s']:.2f} s one at a time"
        )
        cost = measure_view_cost(realtime_s, state)
        if isinstance(cost, str):
            print(f"9. the live view's cost at 1x: not measured, {cost}")
        else:
            bare_v, viewed = (statistics.mean(c) for c in cost)
            runs = "; ".join(f"{a:.1f} / {b:.1f}" for a, b in zip(*cost, strict=True))
            print(
                f"9. at 1x, on-time ticks {bare_v:.2f} % without the live view, {viewed:.2f} % "
                f"with quad-sitl view receiving and its page open in headless Chromium "
                f"({_verdict(bare_v - viewed <= 0.5)} within 0.5 points; runs without / with: "
                f"{runs})"
            )
    steps = measure_batch(10_000, 0.5)
    print(
        f"5. batch stepper, N = 10 000: {steps / 1e6:.2f} million vehicle-steps per second "
        f"({_verdict(steps >= 1e7)} 10 million; best of three)"
    )
    if soak_hours > 0:
        k = measure_soak(soak_hours)
        grew = k["rss_end_mb"] - k["rss_start_mb"]
        print(
            f"10. soak, {k['hours']:.2f} h simulated under the random disturbance: tick p99 "
            f"{k['p99_first_ms']:.3f} ms in the first minute, {k['p99_last_ms']:.3f} ms in the "
            f"last ({_verdict(k['p99_last_ms'] <= 1.2 * k['p99_first_ms'] + 0.01)} no growth); "
            f"memory {k['rss_start_mb']:.0f} -> {k['rss_end_mb']:.0f} MB "
            f"({_verdict(grew < 5)} +5 MB); a disturbance PARAM_SET then costs one tick of "
            f"{k['param_set_tick_ms']:.2f} ms ({_verdict(k['param_set_tick_ms'] < 10)} 10 ms); "
            f"still flying: {'yes' if k['flying'] else 'NO'}"
        )
    if only != "items":
        with tempfile.TemporaryDirectory(prefix="quad-sitl-bench-") as state:
            run_versus(arducopter, state, versus_sizes, versus.get("single_on_time"),
                       versus.get("speedup_100"), rounds)  # fmt: skip
    return 0
