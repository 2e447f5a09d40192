"""``quad-sitl run --count N``: many vehicles in one process (mavlink_io/fleet.py)."""

from __future__ import annotations

import math
import random
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from quad_sitl.mavlink_io.links import free_udp_block, free_udp_port
from quad_sitl.sitl.errors import InputError
from quad_sitl.tools.child import cli_command
from quad_sitl.tools.cli import build_parser
from quad_sitl.tools.run import build_fleet

from tests.conftest import ROOT


def _fleet(tmp_path, n: int, *extra: str):
    args = build_parser().parse_args(
        [
            "run",
            "--count",
            str(n),
            "--gcs-port",
            str(free_udp_port()),
            "--sdk-port",
            str(free_udp_block(n)),
            "--state-dir",
            str(tmp_path),
            *extra,
        ]
    )
    return build_fleet(args)


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--count", "0"], "--count must be in 1..254"),
        (["--count", "2", "--out", "udp:127.0.0.1:14999"], "--out is for one vehicle"),
        (["--count", "2", "--sysid", "7"], "--sysid is for one vehicle"),
        (["--count", "2", "--each", "2:POS_X_KP=1"], "index 2 is not in 0..1"),
        (["--count", "2", "--each", "POS_X_KP=1"], "expected I:NAME=VALUE"),
        (["--count", "2", "--each", "1:NO_SUCH=1"], "NO_SUCH"),
        (["--count", "2", "--spacing", "-1"], "--spacing"),
    ],
)
def test_a_fleet_refuses_what_it_cannot_do(tmp_path, extra, words):
    args = build_parser().parse_args(["run", "--state-dir", str(tmp_path), *extra])
    with pytest.raises(InputError, match=words):
        build_fleet(args)


def test_each_vehicle_has_its_id_ports_home_parameters_and_files(tmp_path):
    fleet, shown = _fleet(
        tmp_path,
        4,
        "--spacing",
        "10",
        "--grid",
        "--each",
        "2:SIM_MASS_SCALE=1.2",
        "--set",
        "POS_X_KP=12",
    )
    try:
        vs = fleet.vehicles
        assert [v.system_id for v in vs] == [1, 2, 3, 4]
        sdk = [outs[1].port for _, outs, _ in shown]
        assert sdk == list(range(sdk[0], sdk[0] + 4))
        assert len({outs[0].port for _, outs, _ in shown}) == 1  # one ground-station port
        # 2 x 2 grid, 10 m apart: columns east, rows south
        ned = [vs[0].home.ned(v.home.lat, v.home.lon, v.home.alt) for v in vs]
        for (n, e, _), want in zip(ned, [(0, 0), (0, 10), (-10, 0), (-10, 10)], strict=True):
            assert (n, e) == pytest.approx(want, abs=1e-6)
        assert [v.fc.params["SIM_MASS_SCALE"] for v in vs] == pytest.approx([1.0, 1.0, 1.2, 1.0])
        assert all(v.fc.params["POS_X_KP"] == 12 for v in vs)
        files = sorted(p.name for p in tmp_path.glob("*.parm"))
        assert files == [f"quad-sitl-sys{i}.parm" for i in (1, 2, 3, 4)]
        assert "SIM_MASS_SCALE" in (tmp_path / "quad-sitl-sys3.parm").read_text()
        assert "SIM_MASS_SCALE" not in (tmp_path / "quad-sitl-sys1.parm").read_text()
    finally:
        for link in fleet.links:
            link.close()


def test_a_vehicle_whose_tick_raises_is_stopped_and_disarmed_and_the_others_go_on(tmp_path, capfd):
    fleet, _ = _fleet(tmp_path, 3)
    try:
        broken = fleet.members[1]
        for m in fleet.members:
            assert m.vehicle.fc.arm(force=True)[0]  # armed on the ground, idling
        calls = []

        def boom():
            calls.append(1)
            raise ZeroDivisionError("a bug in one vehicle")

        broken.vehicle._after_ticks = boom  # after every tick or chunk, on either backend
        for _ in range(25):
            fleet.step(20)
        assert broken.failed == "ZeroDivisionError: a bug in one vehicle"
        assert len(calls) == 1  # stopped at once, never ticked again
        assert not broken.vehicle.fc.armed
        assert fleet.members[0].vehicle.fc.armed and fleet.members[2].vehicle.fc.armed
        ticks = [m.vehicle.fc.tick for m in fleet.members]
        assert ticks[0] == ticks[2] >= 500
        assert "vehicle sysid 2 stopped: ZeroDivisionError" in capfd.readouterr().err
    finally:
        for link in fleet.links:
            link.close()


def test_vehicles_at_another_rate_keep_the_worlds_time(tmp_path):
    fleet, _ = _fleet(tmp_path, 2, "--each", "1:SIM_RATE_HZ=500")
    try:
        for _ in range(1000):
            fleet.step()
        a, b = (m.vehicle.fc for m in fleet.members)
        assert (a.dt, b.dt) == (0.001, 0.002)
        assert a.t == pytest.approx(1.0) and b.t == pytest.approx(1.0)
        assert (a.tick, b.tick) == (1000, 500)
    finally:
        for link in fleet.links:
            link.close()


class FleetProcess:
    def __init__(self, tmp_path, n: int, *extra: str) -> None:
        self.n = n
        self.sdk = free_udp_block(n)
        self.log = (tmp_path / "fleet.log").open("w")
        self.proc = subprocess.Popen(
            cli_command(
                "run",
                "--count",
                str(n),
                "--gcs-port",
                str(free_udp_port()),
                "--sdk-port",
                str(self.sdk),
                "--state-dir",
                str(tmp_path),
                "--quiet",
                *extra,
            ),
            cwd=ROOT,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )

    def connect_all(self) -> list:
        """A pymavlink ground station on each vehicle's SDK port, each past its first
        heartbeat."""
        from pymavlink import mavutil

        links = []
        for i in range(self.n):
            m = mavutil.mavlink_connection(
                f"udpin:127.0.0.1:{self.sdk + i}", source_system=255, dialect="ardupilotmega"
            )
            assert m.wait_heartbeat(timeout=15) is not None
            links.append(m)
        return links

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.log.close()


@pytest.fixture
def fleet_process(tmp_path):
    started = []

    def start(n: int, *extra: str) -> FleetProcess:
        f = FleetProcess(tmp_path, n, *extra)
        started.append(f)
        return f

    yield start
    for f in started:
        f.stop()


@pytest.mark.slow
@pytest.mark.xdist_group("cores")
def test_the_swarm_client_flies_ten_vehicles_of_one_process(fleet_process, compiled_code):
    # The compiled vehicle (autopilot/chunk.py), which the many vehicles need; the
    # readable one flies the fleet's other tests.
    f = fleet_process(10, "--spacing", "4", "--backend", "compiled")
    out = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "clients" / "swarm.py"), "10", str(f.sdk), "4"],
        capture_output=True,
        text=True,
        timeout=240,
    )
    checks = [line for line in out.stdout.splitlines() if line.startswith("CHECK ")]
    failed = [line for line in checks if " FAIL" in line]
    assert out.returncode == 0 and not failed, out.stdout + out.stderr
    assert len([c for c in checks if c.startswith("CHECK step_2m_")]) == 10
    assert f.proc.poll() is None


@pytest.mark.slow
def test_one_vehicle_crashing_and_flooded_leaves_the_others_flying(fleet_process):
    from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: N812

    from tests.conftest import command, wait_for

    f = fleet_process(3)
    links = f.connect_all()
    for m in links:
        assert command(m, M.MAV_CMD_DO_SET_MODE, 1, 4) == 0
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert command(m, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 3) == 0
    # Vehicle 2 crashes by a real fault in flight: its roll gain at the top of its range and a
    # 1 m step east make its attitude loop diverge; the runaway check stops its motors.
    for m in links:
        wait_for(m, "LOCAL_POSITION_NED", lambda p: p.z < -2.9, 15)
    bad = links[1]
    bad.mav.param_set_send(2, 1, b"ATT_ROLL_KP", 1000.0, M.MAV_PARAM_TYPE_REAL32)
    wait_for(bad, "PARAM_VALUE", lambda v: v.param_id == "ATT_ROLL_KP" and v.param_value == 1000, 5)
    east = wait_for(bad, "LOCAL_POSITION_NED", lambda p: True, 5).y + 1.0
    bad.mav.set_position_target_local_ned_send(
        0, 2, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, east, -3, 0, 0, 0, 0, 0, 0, 0, 0
    )
    fault = wait_for(bad, "STATUSTEXT", lambda t: t.text.startswith("Fault:"), 10)
    assert fault.text.startswith("Fault: runaway attitude"), fault.text
    wait_for(bad, "LOCAL_POSITION_NED", lambda p: p.z > -0.01, 10)  # down
    # Flood the failed vehicle's socket with garbage while the others fly.
    flood = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target = next(iter(links[1].clients))  # where vehicle 2 sends from
    end = time.monotonic() + 3.0
    sent = 0
    while time.monotonic() < end:
        flood.sendto(b"\xfd" + bytes(random.getrandbits(8) for _ in range(40)), target)
        sent += 1
    flood.close()
    assert sent > 1000
    for i in (0, 2):
        m = links[i]
        while m.recv_match(blocking=False) is not None:  # what queued here while unread
            pass
        first = wait_for(m, "SYSTEM_TIME", lambda s: True, 5)
        w0 = time.monotonic()
        wait_for(m, "LOCAL_POSITION_NED", lambda p: abs(p.z + 3.0) < 0.2, 15)
        time.sleep(2.0)
        while m.recv_match(blocking=False) is not None:
            pass
        last = wait_for(m, "SYSTEM_TIME", lambda s: True, 5)
        rate = (last.time_boot_ms - first.time_boot_ms) / 1000 / (time.monotonic() - w0)
        assert 0.8 < rate < 1.2, rate
        hb = wait_for(m, "HEARTBEAT", lambda h, i=i: h.get_srcSystem() == i + 1, 5)
        assert hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    hb = wait_for(links[1], "HEARTBEAT", lambda h: True, 5)
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert f.proc.poll() is None


def _flood(conn, target: tuple[int, int], frames, seconds: float) -> int:
    """Send ``frames()`` (a list of MAVLink messages) over and over for ``seconds``, about a
    thousand a second, from ``conn``'s socket to the vehicle it heard; returns how many."""
    sent, end = 0, time.monotonic() + seconds
    while time.monotonic() < end:
        for msg in frames():
            conn.mav.send(msg)
            sent += 1
        time.sleep(0.001)
    return sent


@pytest.mark.slow
@pytest.mark.xdist_group("cores")
def test_a_storm_of_valid_expensive_messages_delays_only_its_own_vehicle(fleet_process):
    """Issue 26, item 4: input was bounded by count (200 datagrams a link and poll), so 200
    valid PARAM_SETs, each saved and fsynced before its echo, stopped every vehicle for their
    whole cost. Vehicle 2 gets a PARAM_SET storm and vehicle 3 a storm of whole mission
    uploads, for 4 s, while vehicle 1 is asked for parameter changes and its loop is watched."""
    import threading

    from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: N812

    from tests.conftest import wait_for

    f = fleet_process(3)
    links = f.connect_all()
    ours, params, missions = links
    wait_for(ours, "NAMED_VALUE_FLOAT", lambda v: v.name == "LOOP_MAX", 5)
    mk = ours.mav  # an encoder for the floods' messages (each sent with the flood's own)
    values = iter(range(10**6))

    def param_sets():
        return [mk.param_set_encode(2, 1, b"POS_X_KP", 10.0 + next(values) % 2,
                                    M.MAV_PARAM_TYPE_REAL32)]  # fmt: skip

    def upload():
        items = [
            mk.mission_item_int_encode(3, 1, seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 0, 1,
                                       0, 0, 0, 0, int(-35.36e7) + seq, int(149.16e7), 10)
            for seq in range(10)
        ]  # fmt: skip
        return [mk.mission_count_encode(3, 1, 10, 0), *items]

    counts = {}
    floods = [
        threading.Thread(target=lambda: counts.update(p=_flood(params, (2, 1), param_sets, 4))),
        threading.Thread(target=lambda: counts.update(m=_flood(missions, (3, 1), upload, 4))),
    ]
    for t in floods:
        t.start()
    latencies, loop_max = [], []
    end = time.monotonic() + 4.0
    value = 5.0
    while time.monotonic() < end:
        value = 11.0 - value
        t0 = time.monotonic()
        ours.mav.param_set_send(1, 1, b"POS_Y_KP", value, M.MAV_PARAM_TYPE_REAL32)
        while time.monotonic() - t0 < 3.0:
            msg = ours.recv_match(type=["PARAM_VALUE", "NAMED_VALUE_FLOAT"], blocking=True,
                                  timeout=0.1)  # fmt: skip
            if msg is None:
                continue
            if msg.get_type() == "NAMED_VALUE_FLOAT":
                if msg.name == "LOOP_MAX":
                    loop_max.append(msg.value)
            elif msg.param_id == "POS_Y_KP" and msg.param_value == value:
                latencies.append(time.monotonic() - t0)
                break
        time.sleep(0.05)
    for t in floods:
        t.join()
    echoes = sum(1 for _ in iter(lambda: params.recv_match(type="PARAM_VALUE"), None))
    accepted = sum(
        1 for a in iter(lambda: missions.recv_match(type="MISSION_ACK"), None)
        if a.type == M.MAV_MISSION_ACCEPTED
    )  # fmt: skip
    assert counts["p"] > 2000 and counts["m"] > 2000, counts
    # Vehicle 1 answers at once and its loop never stops for its neighbours' input ...
    # (Quantiles, not the worst: one fsync of its own can wait on a disk that another test
    # keeps busy. Before, every poll of the storm stopped the loop for 0.6 s.)
    latencies.sort()
    assert len(latencies) > 20 and latencies[int(0.9 * len(latencies))] < 0.1, latencies
    loop_max.sort()  # ms, the worst tick period of each second
    assert loop_max and loop_max[len(loop_max) // 2] < 50.0, loop_max
    # ... and the flooded vehicles are slowed, not stopped: each got through part of its storm.
    assert echoes > 20, echoes
    assert accepted >= 3, accepted
    assert f.proc.poll() is None


def test_a_poll_reads_only_the_links_that_have_input(tmp_path):
    """Issue 26, item 5: ``poll(0)`` called recvfrom on every link (0.57 ms a poll over 200
    links, inside a 1 ms tick). One datagram to one of 100 vehicles' links: only that link is
    read, and the message is handled."""
    from pymavlink import mavutil

    fleet, _ = _fleet(tmp_path, 100)
    try:
        reads = {}
        for link in fleet.links:

            def counted(*args, link=link, real=link.receive):
                reads[link] = reads.get(link, 0) + 1
                return real(*args)

            link.receive = counted
        fleet.poll(0)
        assert reads == {}  # nothing waiting: no link read
        target = fleet.members[37]
        link = target.links[-1]
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{link.sock.getsockname()[1]}",
                                         source_system=255)  # fmt: skip
        gcs.mav.param_set_send(38, 1, b"POS_X_KP", 9.0, 9)
        deadline = time.monotonic() + 2
        while target.vehicle.fc.params["POS_X_KP"] != 9.0 and time.monotonic() < deadline:
            fleet.poll(0.05)
        assert target.vehicle.fc.params["POS_X_KP"] == 9.0
        assert set(reads) == {link}, len(reads)
        gcs.close()
    finally:
        for link in fleet.links:
            link.close()


@pytest.mark.slow
def test_a_fleet_that_falls_behind_says_so_and_says_when_it_keeps_up_again(fleet_process):
    """Issue 26, item 6: at N = 100 the fleet ran at 0.5x and said nothing, and its clock
    error grew without limit. Here the whole process is stopped for 2.5 s (as a loaded
    machine might), then goes on: it says it fell behind, catches up, and says so."""
    import signal

    from pymavlink import mavutil

    from tests.conftest import clock_watch

    f = fleet_process(2)
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{f.sdk}", source_system=255)
    assert m.wait_heartbeat(timeout=15) is not None
    texts, errs = [], []
    collect = clock_watch(m, texts, errs)
    collect(10, lambda: len(errs) >= 2)  # the clock runs, on time
    before = list(texts)
    f.proc.send_signal(signal.SIGSTOP)
    time.sleep(2.5)
    f.proc.send_signal(signal.SIGCONT)
    n = len(errs)
    collect(10, lambda: any("again" in t for t in texts) and len(errs) > n + 1)
    log = Path(f.log.name).read_text()
    said = [t for t in texts if "Fleet clock" in t]
    assert not [t for t in before if "Fleet clock" in t], (before, log)
    assert len(said) == 2, (texts, errs, log)
    assert said[0].startswith("Fleet clock behind: x0.") and said[0].endswith("s late"), said
    assert said[1].startswith("Fleet clock keeps x1 again, 1."), said  # 2.5 s, 1 s of it owed
    assert abs(errs[-1]) < 50.0, errs  # ms: caught up on the moved deadlines
    f.stop()
    log = Path(f.log.name).read_text()
    assert "quad-sitl: Fleet clock behind: x0." in log and "(2 vehicles running)" in log
    assert "quad-sitl: Fleet clock keeps x1 again" in log


@pytest.mark.slow
def test_a_fleet_that_cannot_keep_its_speedup_owes_a_bounded_time(fleet_process):
    """The other half of item 6: asked for more than it can do, the fleet says so once, and its
    clock error stops growing (its deadlines move on; it runs as fast as it can)."""
    from pymavlink import mavutil
    from quad_sitl.mavlink_io.server import BEHIND_LAG_S, MAX_LAG_S

    from tests.conftest import wait_for

    f = fleet_process(3, "--speedup", "5000")
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{f.sdk}", source_system=255)
    assert m.wait_heartbeat(timeout=15) is not None
    behind = wait_for(m, "STATUSTEXT", lambda t: "behind" in t.text, 10)
    assert " of x5000, " in behind.text, behind.text
    errs = []
    end = time.monotonic() + 4.0
    while time.monotonic() < end:
        v = m.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=0.5)
        if v is not None and v.name == "CLOCK_ERR":
            errs.append(-v.value / 1e3 / 5000)  # wall s late
    # The first report is the window the words were said in: late by more than BEHIND_LAG_S,
    # anywhere up to the bound (0.47 s once in CI). Then the lag grows about a wall second a
    # second until the deadlines move on, and stays at the bound.
    assert len(errs) >= 2, errs
    assert all(BEHIND_LAG_S < e <= MAX_LAG_S * 1.001 for e in errs), errs
    assert errs[-1] > 0.9 * MAX_LAG_S, errs


def test_a_garbage_flood_that_keeps_a_socket_full_stays_inside_the_slice(tmp_path):
    """Reading and parsing is input work: datagrams that yield no message must count against
    the vehicle's slice, or a flood that keeps its socket full would hold the poll for ever."""
    from quad_sitl.mavlink_io import fleet as fleet_module

    fleet, _ = _fleet(tmp_path, 2)
    try:
        target = fleet.members[0].links[-1].sock.getsockname()
        junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(2000):  # more than one slice can read: the socket stays non-empty
            junk.sendto(b"\xfd\x09" + b"\x01" * 30, target)  # a frame cut short: no message
        t0 = time.perf_counter()
        fleet.poll(0)
        spent = time.perf_counter() - t0
        junk.close()
        assert fleet.members[0].parked  # its share used: its links left the poll
        # One slice and one batch past it, with room for a slow machine; unbounded, the
        # poll read all 2000 (or, with a flood that kept coming, never returned).
        assert spent < 20 * fleet_module.INPUT_SLICE_S, spent
        assert fleet.links[0].received + fleet.links[1].received < 2000
    finally:
        for link in fleet.links:
            link.close()


def _scripted_fleet(tmp_path, speedup: str) -> list[tuple[float, ...]]:
    """Three compiled vehicles (the default) flown by ``Fleet.run`` at ``speedup``, the same
    MAVLink messages handed to them at the same world ticks; their states every 0.25 s."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    tmp_path.mkdir()
    fleet, _ = _fleet(tmp_path, 3, "--speedup", speedup, "--set", "ARMING_CHECK=0",
                      "--each", "1:DIST_KIND=3", "--each", "2:POS_X_KP=9")  # fmt: skip
    client = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    parser = mavlink.MAVLink(None)

    def send(m, msg):
        for parsed in parser.parse_buffer(msg.pack(client)) or []:
            m.vehicle.handle(m.links[0], ("127.0.0.1", 0), parsed)

    script = {
        0: lambda s: [client.command_long_encode(s, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0),
                      client.command_long_encode(s, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
                      client.command_long_encode(s, 1, 22, 0, 0, 0, 0, 0, 0, 0, 3.0)],
        4: lambda s: [client.set_position_target_local_ned_encode(
            0, s, 1, 1, 2552, 1.0, 0.5 * s, -3.0, 0, 0, 0, 0, 0, 0, 0.5, 0)],
        6: lambda s: [client.param_set_encode(s, 1, b"ATT_ROLL_KP", 9.0, 9)],
    }  # fmt: skip
    states = []
    try:
        for segment in range(10):
            for m in fleet.members:
                for msg in script.get(segment, lambda s: [])(m.vehicle.system_id):
                    send(m, msg)
            fleet.run(0.25)
            states.extend(m.vehicle.fc.state for m in fleet.members)
    finally:
        for link in fleet.links:
            link.close()
    assert fleet.batch is not None and fleet.batch.rows > 2 * fleet.batch.calls  # batched
    return states


def test_a_batched_fleet_keeps_lockstep_at_any_speedup(tmp_path):
    """The same messages at the same ticks give every vehicle the same trajectory at 1x, 10x
    and flat out, however the loop cut its ticks into batches (at 1x, the few a deadline
    owes; flat out, whole stretches)."""
    at_1x = _scripted_fleet(tmp_path / "a", "1")
    assert at_1x[-1][2] > 2.0 and at_1x[-3] != at_1x[-2]  # flying, and the vehicles differ
    assert _scripted_fleet(tmp_path / "b", "10") == at_1x
    assert _scripted_fleet(tmp_path / "c", "max") == at_1x


def test_a_paced_fleet_flies_a_mode_period_at_a_time_and_keeps_the_wall_clock(tmp_path):
    """At 1x the fleet flies each mode period (20 ticks) as soon as its first tick is due:
    its clock leads the wall by less than a period, and keeps it over the run."""
    from quad_sitl.mavlink_io.fleet import PACE_TICKS

    fleet, _ = _fleet(tmp_path, 3, "--speedup", "1")
    ends, walls = [], []
    fly = fleet.step

    def step(n=1):
        fly(n)
        ends.append(fleet.world_tick)
        walls.append(time.monotonic())

    fleet.step = step
    try:
        fleet.run(2.0)
    finally:
        for link in fleet.links:
            link.close()
    assert PACE_TICKS == 20  # the mode period at the default rates
    assert ends[-1] == 2000 and all(e % 20 == 0 for e in ends), ends[:10]
    # the wall time each period's run ended, against the simulated time it reached: a lead
    # of at most one period, never a lag of more than a few milliseconds
    t0 = walls[0] - ends[0] * fleet.dt
    leads = [e * fleet.dt - (w - t0) for e, w in zip(ends, walls, strict=True)]
    assert max(leads) < PACE_TICKS * fleet.dt + 0.005 and min(leads) > -0.01, (
        min(leads),
        max(leads),
    )
    assert 1.95 < walls[-1] - walls[0] + ends[0] * fleet.dt < 2.05


def test_a_fleet_spreads_its_vehicles_streams_over_the_second(tmp_path):
    fleet, _ = _fleet(tmp_path, 60)
    try:
        phases = [m.vehicle.stream_phase for m in fleet.members]
    finally:
        for link in fleet.links:
            link.close()
    assert phases[0] == 0.0 and phases[1] == pytest.approx(0.02)
    assert len(set(phases)) == 50 and phases[50] == 0.0 and max(phases) < 1.0
