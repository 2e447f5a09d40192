"""A complete ArduCopter over real UDP: QGroundControl's connect (played from its rules),
missions and fences from MAVProxy and MAVSDK, velocity setpoints and sticks from MAVSDK,
MAVProxy and a dronekit-style script, and missions that survive kill -9."""

import math
import re
import signal
import subprocess
import sys
import time

import pytest
from quad_sitl.mavlink_io.frames import Home

from tests.conftest import connect, run_cli, wait_for
from tests.test_e2e_clients import CLIENTS, MavproxyConsole, _mavsdk

pytestmark = pytest.mark.slow
HOME = Home()


def _wpl(rows: list[tuple]) -> str:
    """QGC WPL 110 text: rows of (frame, command, p1, north m, east m, alt m)."""
    lines = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{HOME.lat:.8f}\t{HOME.lon:.8f}\t584\t1"]
    for seq, (frame, cmd, p1, n, e, alt) in enumerate(rows, start=1):
        lat, lon = (HOME.geodetic(n, e, 0.0)[:2]) if (n or e) else (0.0, 0.0)
        lines.append(f"{seq}\t0\t{frame}\t{cmd}\t{p1}\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t{alt}\t1")
    return "\n".join(lines) + "\n"


PLAN = [(3, 22, 0, 0, 0, 5), (3, 16, 0, 10, 0, 5), (3, 16, 0, 10, 10, 6), (3, 20, 0, 0, 0, 0)]


def test_qgroundcontrol_connects_clean_and_every_guided_action_works(vehicle):
    v = vehicle("--quiet", "--speedup", "4")
    r = subprocess.run([sys.executable, str(CLIENTS / "qgc_connect.py"), str(v.port)],
                       capture_output=True, text=True, timeout=240)  # fmt: skip
    checks = dict(re.findall(r"^CHECK (\S+) (ok|FAIL)", r.stdout, re.M))
    failed = [name for name, result in checks.items() if result != "ok"]
    assert r.returncode == 0 and not failed, r.stdout[-3000:] + r.stderr[-2000:]
    for name in ("no_missing_parameters", "radio_calibrated", "compass_calibrated",
                 "accel_calibrated", "ready_to_fly", "battery_shown", "firmware_no_nag",
                 "takeoff", "goto_mission_item", "change_altitude", "mode_auto_in_air",
                 "mission_start_on_ground", "never_communication_lost"):  # fmt: skip
        assert checks.get(name) == "ok", name


def test_mavsdk_offboard_velocity_and_manual_control(vehicle):
    # MAVSDK speaks as system 245: ArduPilot takes sticks only from SYSID_MYGCS
    v = vehicle("--quiet", "--set", "SYSID_MYGCS=245", "--speedup", "4")
    steps = _mavsdk("mavsdk_offboard.py", v.port, 4)
    assert steps["offboard"]["mode"] == "OFFBOARD"  # MAVSDK's name for GUIDED
    ned = steps["velocity_ned"]
    assert ned["worst_error"] < 0.1 * ned["speed"]  # within 10 % of the commanded speed
    assert steps["velocity_body"]["worst_error"] < 0.15  # 10 % of 1.5 m/s, forward is east
    assert steps["position_velocity"]["error"] < 0.1
    ended = steps["stream_ended"]  # MAVSDK's offboard stop selects HOLD (LOITER): it stops
    assert ended["mode_after"] == "HOLD" and ended["speed_6s"] < 0.05
    m = steps["manual"]
    assert m["alt_mode"] == "ALTCTL" and m["pos_mode"] == "POSCTL"  # ALT_HOLD, POSHOLD
    assert m["climbed"] > 2.0 and m["forward"] > 5.0
    assert m["held_drift"] < 0.1  # sticks centred in POSHOLD: it holds where it stopped
    assert "landed" in steps


def test_mavproxy_missions_fence_velocity_and_rc(vehicle, tmp_path):
    v = vehicle("--quiet", "--speedup", "4")
    plan = [(3, 22, 0, 0, 0, 5), (3, 16, 0, 10, 0, 5), (3, 16, 0, 10, 10, 6),
            (3, 19, 2, 0, 0, 6), (2, 177, 2, 0, 0, 0), (3, 20, 0, 0, 0, 0)]  # fmt: skip
    text = _wpl(plan).replace("\t177\t2\t0\t0\t0", "\t177\t2\t1\t0\t0")  # jump once
    (tmp_path / "plan.txt").write_text(text)
    corners = [(-50, -50), (-50, 50), (50, 50), (50, -50)]
    fence = ["QGC WPL 110"]  # MAVProxy's fence files: every line an item, from 0
    for i, (n, e) in enumerate(corners):
        lat, lon, _ = HOME.geodetic(n, e, 0.0)
        fence.append(f"{i}\t0\t0\t5001\t4\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t0\t1")
    (tmp_path / "fence.txt").write_text("\n".join(fence) + "\n")
    mp = MavproxyConsole(v.port, tmp_path)
    try:
        mp.wait(r"Received \d+ parameters", 20)
        mp.send(f"wp load {tmp_path / 'plan.txt'}")
        mp.wait(r"Flight plan received", 10)
        mp.wait(r"MISSION_ACK: TYPE_MISSION: ACCEPTED", 5)
        mp.send("wp list")
        mp.wait(r"Saved 7 waypoints", 10)
        mp.send(f"fence load {tmp_path / 'fence.txt'}")
        mp.wait(r"MISSION_ACK: TYPE_FENCE: ACCEPTED", 10)
        stored = (v.state_dir / "quad-sitl-sys1.fence").read_text().splitlines()
        assert len(stored) == 6 and stored[2].split("\t")[3] == "5001"  # header, home, 4
        mp.send("mode guided")
        mp.wait(r"Mode GUIDED", 10)
        mp.send("arm throttle")
        mp.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", 10)
        time.sleep(1.0)
        mp.send("takeoff 5")
        mp.wait(r"NAV_TAKEOFF: ACCEPTED", 10)
        assert mp.poll_position("z", lambda z: z < -4.9) < -4.9
        for _ in range(3):  # MAVProxy's velocity: BODY_NED, velocity only (mask 4039)
            mp.send("velocity 1 0 0")
            time.sleep(0.5)
        assert mp.poll_position("x", lambda x: x > 1.0, timeout=10) > 1.0
        # sticks: STABILIZE with mid throttle (hover), roll right flies east
        mp.send("rc 3 1500")
        mp.send("mode stabilize")
        mp.wait(r"Mode STABILIZE", 10)
        mp.send("rc 1 1700")
        y = mp.poll_position("y", lambda y: y > 3.0, timeout=15)
        assert y > 3.0, f"rc 1 1700 in STABILIZE did not fly east: y {y}"
        mp.send("rc 1 1500")
        mp.send("mode alt_hold")
        mp.wait(r"Mode ALT_HOLD", 10)
        mp.send("rc 3 1900")  # throttle up: climb
        z = mp.poll_position("z", lambda z: z < -8.0, timeout=15)
        assert z < -8.0, f"rc 3 1900 in ALT_HOLD did not climb: z {z}"
        mp.send("rc 3 1500")
        mp.send("mode guided")
        mp.wait(r"Mode GUIDED \(was ALT_HOLD\)", 10)
        mp.send("rc 3 0")  # overrides released: the mission flies without sticks
        mp.send("wp set 2")
        mp.wait(r"DO_SET_MISSION_CURRENT: ACCEPTED", 10)
        start = len(mp.lines)
        mp.send("mode auto")
        mp.wait(r"Disarming motors", 120)
        mp.wait(r"Mission complete", 10)  # RTL is complete once landed
        reached = [int(m.group(1)) for _, line in mp.lines[start:]
                   if (m := re.search(r"Reached command #(\d+)", line))]  # fmt: skip
        assert reached == [2, 3, 4, 2, 3, 4, 6], reached  # jumped back once, no item for 5
        assert abs(mp.poll_position("x", lambda x: abs(x) < 0.5, timeout=5)) < 0.5  # home
    finally:
        mp.close()


def test_dronekit_style_script_velocity_goto_and_float_mission(vehicle):
    """What dronekit's examples send, over raw pymavlink: send_ned_velocity (mask 0x0FC7 to
    0/0 at 1 Hz), simple_goto (MISSION_ITEM current = 2), and a mission uploaded with the
    float MISSION_ITEM in answer to MISSION_REQUEST."""
    from pymavlink import mavutil

    v = vehicle("--quiet", "--speedup", "2")
    m = connect(v.port)
    M = mavutil.mavlink
    m.mav.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)
    wait_for(m, "HEARTBEAT", lambda h: h.custom_mode == 4, 5)
    m.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    wait_for(m, "HEARTBEAT", lambda h: h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 5)
    m.mav.command_long_send(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 6)
    wait_for(m, "GLOBAL_POSITION_INT", lambda p: p.relative_alt > 5700, 30)
    for _ in range(4):
        m.mav.set_position_target_local_ned_send(0, 0, 0, M.MAV_FRAME_LOCAL_NED, 0x0FC7, 0, 0,
                                                 0, 0, 2.0, 0, 0, 0, 0, 0, 0)  # fmt: skip
        time.sleep(1.0)
    # east at 2 m/s (within 10 %), read from the newest telemetry
    wait_for(m, "LOCAL_POSITION_NED", lambda p: abs(p.vy - 2.0) < 0.2 and abs(p.vx) < 0.2, 3)
    pt = wait_for(m, "POSITION_TARGET_LOCAL_NED", lambda p: True, 2)
    assert pt.type_mask == 0x0C07  # velocity submode, as ArduCopter reports it
    stop = wait_for(m, "LOCAL_POSITION_NED", lambda p: math.hypot(p.vx, p.vy) < 0.05, 12)
    assert stop is not None  # GUID_TIMEOUT: not renewed, it stopped
    lat, lon, _ = HOME.geodetic(5.0, 0.0, 0.0)
    m.mav.mission_item_send(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, 16, 2, 0, 0, 0, 0, 0, lat,
                            lon, 6.0)  # fmt: skip
    assert wait_for(m, "MISSION_ACK", lambda a: True, 2).type == M.MAV_MISSION_ACCEPTED
    wait_for(m, "LOCAL_POSITION_NED", lambda p: abs(p.x - 5.0) < 0.1 and abs(p.y) < 0.1, 20)
    # dronekit's commands.clear(), add(), upload(): clear, count, float items on request
    m.mav.mission_clear_all_send(1, 1)
    assert wait_for(m, "MISSION_ACK", lambda a: True, 2).type == M.MAV_MISSION_ACCEPTED
    wps = [(16, 0, HOME.lat, HOME.lon, 0.0), (22, 3, 0, 0, 6.0)]
    for n, e in ((5, 5), (0, 5)):
        la, lo, _ = HOME.geodetic(n, e, 0.0)
        wps.append((16, 3, la, lo, 6.0))
    wps.append((20, 3, 0, 0, 0))
    m.mav.mission_count_send(1, 1, len(wps))
    while True:
        msg = m.recv_match(type=["MISSION_REQUEST", "MISSION_ACK"], blocking=True, timeout=3)
        assert msg is not None, "upload stalled"
        if msg.get_type() == "MISSION_ACK":
            assert msg.type == M.MAV_MISSION_ACCEPTED
            break
        cmd, frame, la, lo, alt = wps[msg.seq]
        m.mav.mission_item_send(1, 1, msg.seq, frame, cmd, 0, 1, 0, 0, 0, 0, la, lo, alt)
    m.mav.command_long_send(1, 1, 176, 0, 1, 3, 0, 0, 0, 0, 0)
    wait_for(m, "HEARTBEAT", lambda h: h.custom_mode == 3, 5)
    reached = wait_for(m, "MISSION_ITEM_REACHED", lambda r: r.seq == 3, 40)
    assert reached.seq == 3
    wait_for(m, "HEARTBEAT", lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, 60)
    pos = wait_for(m, "LOCAL_POSITION_NED", lambda p: True, 2)
    assert math.hypot(pos.x, pos.y) < 0.5  # RTL: home


def _upload_half(m, n_items: int, sent: int) -> None:
    m.mav.mission_count_send(1, 1, n_items, 0)
    for _ in range(sent):
        req = wait_for(m, "MISSION_REQUEST", lambda r: True, 3)
        lat, lon = (HOME.lat, HOME.lon) if req.seq == 0 else HOME.geodetic(req.seq, 0, 0)[:2]
        m.mav.mission_item_int_send(1, 1, req.seq, 3 if req.seq else 0, 22 if req.seq == 1 else
                                    16, 0, 1, 0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7),
                                    9.0, 0)  # fmt: skip


def test_missions_survive_kill_9_and_a_half_upload_changes_nothing(vehicle, tmp_path):
    plan = tmp_path / "plan.txt"
    plan.write_text(_wpl(PLAN))
    v = vehicle("--quiet", "--mission", str(plan))
    stored = v.state_dir / "quad-sitl-sys1.mission"
    m = connect(v.port)
    m.mav.mission_request_list_send(1, 1)
    assert wait_for(m, "MISSION_COUNT", lambda c: True, 3).count == 5
    _upload_half(m, 8, 3)  # home and two items of seven, then the process dies
    v.stop(signal.SIGKILL)
    assert len(stored.read_text().splitlines()) == 6  # header, home, 4: never half a list
    i = v.args.index("--mission")
    del v.args[i : i + 2]
    v.start()  # without --mission: the stored mission loads
    m.close()
    m = connect(v.port)
    m.mav.mission_request_list_send(1, 1)
    assert wait_for(m, "MISSION_COUNT", lambda c: True, 3).count == 5
    _upload_half(m, 3, 3)  # a whole new mission, accepted, then kill -9
    assert wait_for(m, "MISSION_ACK", lambda a: True, 3).type == 0
    v.stop(signal.SIGKILL)
    v.start()
    m.close()
    m = connect(v.port)
    m.mav.mission_request_list_send(1, 1)
    assert wait_for(m, "MISSION_COUNT", lambda c: True, 3).count == 3
    m.close()


def test_run_mission_file_errors_are_clear(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n1\t0\t3\t16\t0\t0\t0\t0\t95"
                   "\t0\t5\t1\n")  # fmt: skip
    r = run_cli("run", "--mission", str(bad), "--state-dir", str(tmp_path), "--duration", "1")
    assert r.returncode != 0 and "bad.txt:3: latitude 95 out of range" in r.stderr
    r = run_cli("run", "--mission", str(tmp_path / "none.txt"), "--state-dir", str(tmp_path),
                "--duration", "1")  # fmt: skip
    assert r.returncode != 0 and "cannot be read" in r.stderr
    assert not (tmp_path / "quad-sitl-sys1.mission").exists()  # nothing was stored
