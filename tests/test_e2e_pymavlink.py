"""End to end over real UDP: the vehicle as a process, pymavlink as the ground station."""

import math
import subprocess
import sys
import time

import pytest

from tests.conftest import command, connect, free_udp_port, run_cli, wait_for

pytestmark = pytest.mark.slow


def test_identity_telemetry_and_status_line(vehicle):
    v = vehicle()
    m = connect(v.port)
    m.mav.heartbeat_send(6, 8, 0, 0, 0)  # a client counts once it has said something
    hb = wait_for(m, "HEARTBEAT", lambda h: h.get_srcComponent() == 1, 3)
    assert hb.autopilot == 3 and hb.type == 2 and m.flightmode == "LOITER"
    assert m.WIRE_PROTOCOL_VERSION == "2.0" or hb.get_msgbuf()[0] == 0xFD
    seen = set()
    wait_for(m, None, lambda msg: seen.add(msg.get_type()) or len(seen) >= 14, 8)
    wait_for(m, "SYS_STATUS", lambda s: True, 2)  # another second: the status line counts
    assert {"ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "SYS_STATUS"} <= seen
    # The status line comes once a wall second after the clock starts; the compiled vehicle's
    # clock starts after its code has loaded (BOOT), so the telemetry can be seen before it.
    deadline = time.monotonic() + 5.0
    while "clients 1" not in (out := v.output()) and time.monotonic() < deadline:
        m.recv_match(blocking=True, timeout=0.2)
    assert "mavproxy.py --master=udpin:127.0.0.1:" in out and "mavlink_connection(" in out
    status = [line for line in out.splitlines() if line.startswith("t=")]
    assert status and "LOITER" in status[-1] and "clients 1" in out, out


def test_fly_takeoff_setpoint_land(vehicle):
    v = vehicle("--quiet", "--set", "LAND_SPEED=150")
    m = connect(v.port)
    m.set_mode("GUIDED")
    assert wait_for(m, "COMMAND_ACK", lambda a: a.command in (11, 176), 3).result == 0
    assert command(m, 400, 1) == 0
    assert command(m, 22, 0, 0, 0, 0, 0, 0, 3.0) == 0
    wait_for(m, "LOCAL_POSITION_NED", lambda p: p.z < -2.95, 15)
    m.mav.set_position_target_local_ned_send(
        0, m.target_system, 1, 1, 2552, 2.0, 1.0, -3.0, 0, 0, 0, 0, 0, 0, math.pi / 2, 0
    )
    p = wait_for(m, "LOCAL_POSITION_NED", lambda p: abs(p.x - 2) < 0.02 and abs(p.y - 1) < 0.02, 15)
    assert p.z == pytest.approx(-3.0, abs=0.05)
    att = wait_for(m, "ATTITUDE", lambda a: abs(a.yaw - math.pi / 2) < 0.02, 10)
    assert att is not None
    assert command(m, 21, 0, 0, 0, math.nan) == 0
    wait_for(m, "HEARTBEAT", lambda h: h.get_srcSystem() == 1 and not h.base_mode & 128, 20)
    wait_for(m, "EXTENDED_SYS_STATE", lambda s: s.landed_state == 1, 3)


def test_parameters_persist_across_restart_and_load_from_file(vehicle, tmp_path):
    v = vehicle("--quiet")
    m = connect(v.port)
    m.mav.param_set_send(m.target_system, 1, b"ATT_ROLL_KP", 9.5, 9)
    pv = wait_for(m, "PARAM_VALUE", lambda p: p.param_id == "ATT_ROLL_KP", 3)
    assert pv.param_value == 9.5
    m.close()
    v.stop()
    assert "ATT_ROLL_KP" in (tmp_path / "quad-sitl-sys1.parm").read_text()
    parm = tmp_path / "extra.parm"
    parm.write_text("# MAVProxy format\nPOS_Z_KD 4.5\n")
    v2 = vehicle("--quiet", "--params", str(parm), port=free_udp_port())
    m2 = connect(v2.port)
    for name, expected in ((b"ATT_ROLL_KP", 9.5), (b"POS_Z_KD", 4.5)):
        m2.mav.param_request_read_send(m2.target_system, 1, name, -1)
        pv = wait_for(m2, "PARAM_VALUE", lambda p, n=name: p.param_id == n.decode(), 3)
        assert pv.param_value == expected


def test_param_download_is_complete_by_index(vehicle):
    from quad_sitl.autopilot.params import PARAMS

    v = vehicle("--quiet")
    m = connect(v.port)
    m.mav.param_request_list_send(m.target_system, 1)
    got = {}
    wait_for(
        m, "PARAM_VALUE", lambda p: got.setdefault(p.param_index, p) and len(got) == len(PARAMS), 5
    )
    assert sorted(got) == list(range(len(PARAMS)))


def test_listen_link_serves_clients_that_connect(vehicle, tmp_path):
    from pymavlink import mavutil

    listen = free_udp_port()
    vehicle("--quiet", "--listen", f"udp:127.0.0.1:{listen}")
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{listen}", source_system=255)
    for _ in range(20):
        m.mav.heartbeat_send(6, 8, 0, 0, 0)
        if m.wait_heartbeat(timeout=0.5):
            break
    assert m.target_system == 1
    assert command(m, 512, 242) == 0


def test_two_instances_share_a_ground_station_port(vehicle, tmp_path):
    from pymavlink import mavutil

    gcs = free_udp_port()
    a = vehicle("--quiet", "--instance", "0", port=gcs)
    b = vehicle("--quiet", "--instance", "1", port=gcs, state_dir=tmp_path)
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs}", source_system=255)
    systems = set()
    wait_for(m, "HEARTBEAT", lambda h: systems.add(h.get_srcSystem()) or len(systems) == 2, 10)
    assert systems == {1, 2}
    assert a.proc.poll() is None and b.proc.poll() is None


def test_instance_defaults_are_printed(tmp_path):
    r = run_cli(
        "run",
        "--instance",
        "3",
        "--duration",
        "0.2",
        "--state-dir",
        str(tmp_path),
        "--quiet",
        timeout=30,
    )
    assert r.returncode == 0, r.stderr
    assert "sysid 4" in r.stdout and "udp:127.0.0.1:14550" in r.stdout
    assert "udp:127.0.0.1:14543" in r.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["--out", "udp:10.1.2.3:14550"], "not a loopback address"),
        (["--out", "udp:127.0.0.1:notaport"], "is not a number"),
        (["--sysid", "300"], "--sysid must be in 1..255"),
        (["--set", "POS_X_KP=nan"], "POS_X_KP"),
        (["--home", "91,0,0"], "out of range"),
    ],
)
def test_run_user_errors(tmp_path, args, message):
    r = run_cli("run", "--state-dir", str(tmp_path), "--duration", "1", *args, timeout=30)
    assert r.returncode == 2 and message in r.stderr and "Traceback" not in r.stderr


def test_tlog_is_readable_by_mavlogdump_and_plots(vehicle, tmp_path):
    logdir = tmp_path / "logs"
    v = vehicle("--quiet", "--log", str(logdir))
    m = connect(v.port)
    command(m, 176, 1, 4)
    command(m, 400, 1)
    command(m, 22, 0, 0, 0, 0, 0, 0, 2.0)
    wait_for(m, "LOCAL_POSITION_NED", lambda p: p.z < -1.9, 10)
    v.stop()
    (log,) = logdir.glob("*.tlog")
    dump = subprocess.run(
        [
            sys.executable,
            "-m",
            "pymavlink.tools.mavlogdump",
            "--types",
            "COMMAND_LONG,LOCAL_POSITION_NED",
            str(log),
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert "COMMAND_LONG" in dump.stdout and "LOCAL_POSITION_NED" in dump.stdout
    png = tmp_path / "plot.png"
    r = run_cli("plot", str(log), "--out", str(png), timeout=120)
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.xdist_group("cores")  # measures the speedup
def test_speedup_keeps_peer_timers_sane(vehicle):
    import statistics
    import time

    v = vehicle(
        "--quiet", "--speedup", "20", "--set", "FS_GCS_TIMEOUT=3", "--set", "FS_GCS_ENABLE=5"
    )
    m = connect(v.port)
    m.mav.heartbeat_send(6, 8, 0, 0, 0)
    # 5 s: the compiled vehicle heartbeats BOOT while its code loads (about 0.5 s, more on a
    # busy machine), and streams only once its clock runs
    t0_wall, t0_sim = time.monotonic(), wait_for(m, "ATTITUDE", lambda a: True, 5).time_boot_ms
    command(m, 176, 1, 4)
    command(m, 400, 1)
    command(m, 22, 0, 0, 0, 0, 0, 0, 3.0)
    n_att, speedups = 0, []
    t_end = time.monotonic() + 4.0
    next_hb = 0.0
    while time.monotonic() < t_end:  # a ground station heartbeating at 1 Hz of wall time
        if time.monotonic() >= next_hb:
            m.mav.heartbeat_send(6, 8, 0, 0, 0)
            next_hb = time.monotonic() + 1.0
        msg = m.recv_match(type=["ATTITUDE", "NAMED_VALUE_FLOAT"], blocking=True, timeout=0.1)
        if msg is None:
            continue
        if msg.get_type() == "ATTITUDE":
            n_att += 1
            last_sim = msg.time_boot_ms
        elif msg.name == "SPEEDUP":
            speedups.append(msg.value)
    wall = time.monotonic() - t0_wall
    # How near 20x it gets is a benchmark (quad-sitl bench); what this test needs is that the
    # vehicle runs well faster than the ground station's wall clock, as its own report says.
    assert (last_sim - t0_sim) / 1000 / wall > 2.0
    assert speedups and statistics.median(speedups) > 2.0
    assert n_att / 4.0 < 65  # 10 Hz simulated would be 200 Hz of wall time: capped near 50 Hz
    hb = wait_for(m, "HEARTBEAT", lambda h: h.get_srcSystem() == 1, 2)
    assert hb.custom_mode == 4, "the 1 Hz wall-clock ground station tripped the failsafe"
    # now the ground station goes quiet for longer than FS_GCS_TIMEOUT of wall time
    time.sleep(3.5)
    hb = wait_for(m, "HEARTBEAT", lambda h: h.get_srcSystem() == 1 and h.custom_mode == 9, 3)
    assert hb.custom_mode == 9  # LAND


def test_client_vanishing_mid_download_or_mid_command_leaves_nothing_stuck(vehicle):
    from pymavlink import mavutil
    from quad_sitl.autopilot.params import PARAMS

    port = free_udp_port()
    v = vehicle("--quiet", "--listen", f"udp:127.0.0.1:{port}")
    for _ in range(3):  # ask for everything, or start a command, and vanish at once
        gone = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=201)
        gone.mav.param_request_list_send(1, 1)
        gone.mav.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)
        gone.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        gone.close()
    m = connect(v.port)
    m.mav.param_request_list_send(m.target_system, 1)
    got = {}
    wait_for(
        m, "PARAM_VALUE", lambda p: got.setdefault(p.param_index, p) and len(got) == len(PARAMS), 5
    )
    assert command(m, 400, 0) == 0  # the vanished client's arm is undone by this one
    assert command(m, 176, 1, 5) == 0
    assert v.proc.poll() is None


def test_a_listen_port_in_use_is_a_clear_error(tmp_path):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        r = run_cli(
            "run",
            "--state-dir",
            str(tmp_path),
            "--duration",
            "1",
            "--listen",
            f"udp:127.0.0.1:{port}",
            timeout=30,
        )
    assert r.returncode == 2 and "in use" in r.stderr and "Traceback" not in r.stderr
