"""The PX4 personality (``--autopilot px4``): its wire through an in-memory link, then the
MAVSDK flows of MAVSDK-Python's examples against a real vehicle process over UDP.

What PX4 itself does is held in ``tests/test_compat.py`` (``tests/compat/px4_results.json``,
flown against PX4 v1.16.0 SIH); here is what must hold of the personality on its own.
"""

import json
import math
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.mode import Mode
from quad_sitl.autopilot.params import read_param_file
from quad_sitl.mavlink_io.identity_px4 import Px4Mode

from tests.mavlink_harness import Harness

M = mavlink
CLIENTS = Path(__file__).parent / "clients"
NAN = float("nan")
HOLD = (4 << 16) | (3 << 24)


def px4(**kw) -> Harness:
    """A PX4 vehicle with a ground station on its link: PX4 sends texts only where one is."""
    h = Harness(autopilot="px4", **kw)
    beat(h)
    return h


def beat(h: Harness) -> None:
    h.send(h.mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0))


def fly(h: Harness, seconds: float) -> list:
    """``seconds`` of flight, the ground station heartbeating each second; every message."""
    out = []
    while seconds > 1e-9:
        beat(h)
        step = min(1.0, seconds)
        out += h.run(step)
        seconds -= step
    return out


def heartbeat(h: Harness):
    return [m for m in fly(h, 1.1) if m.get_type() == "HEARTBEAT"][-1]


def said(h: Harness, cmd: int, *params: float) -> tuple[int, list[str]]:
    """COMMAND_LONG ``cmd``: (its result, the texts said with it)."""
    p = list(params) + [0.0] * (7 - len(params))
    h.send(h.mav.command_long_encode(1, 1, cmd, 0, *p))
    msgs = h.received()
    return next(m for m in msgs if m.get_type() == "COMMAND_ACK").result, h.texts(msgs)


def take_off(h: Harness) -> None:
    """Armed in Hold, AUTO.TAKEOFF to MIS_TAKEOFF_ALT, and there."""
    fly(h, 1.0)
    h.command(400, 1)
    h.command(22, -1, 0, 0, NAN, NAN, NAN, NAN)
    fly(h, 8.0)


def int32(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def test_heartbeat_says_px4_and_boots_in_hold():
    h = px4()
    hb = heartbeat(h)
    assert (hb.autopilot, hb.type) == (M.MAV_AUTOPILOT_PX4, M.MAV_TYPE_QUADROTOR)
    assert hb.custom_mode == HOLD and hb.base_mode == 29  # custom, auto, guided, stabilize
    assert hb.system_status == M.MAV_STATE_STANDBY
    h.send(h.mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0))
    av = h.received("AUTOPILOT_VERSION")[0]
    assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
    assert av.flight_sw_version >> 16 == (1 << 8) | 16  # 1.16


def test_takeoff_goes_to_auto_takeoff_at_mis_takeoff_alt_then_hold_and_land_disarms_to_hold():
    h = px4()
    fly(h, 1.0)
    assert h.command(400, 1, NAN)[0].result == 0
    assert said(h, 22, -1, 0, 0, NAN, NAN, NAN, NAN) == (
        0,
        ["Using default takeoff altitude: 2.5 m"],
    )
    assert h.vehicle.px4.mode is Px4Mode.TAKEOFF
    msgs = fly(h, 8.0)
    assert abs(h.fc.state[2] - 2.5) < 0.1
    assert [m for m in msgs if m.get_type() == "HEARTBEAT"][-1].custom_mode == HOLD
    assert "Takeoff detected" in h.texts(msgs)
    assert h.command(21)[0].result == 0
    msgs = fly(h, 12.0)
    texts = h.texts(msgs)
    assert texts.index("Landing detected") < texts.index("Disarmed by landing")
    assert not h.fc.armed and heartbeat(h).custom_mode == HOLD


def test_takeoff_altitude_is_amsl_and_below_the_vehicle_is_already_higher():
    h = px4()
    fly(h, 1.0)
    h.command(400, 1)
    home_amsl = h.vehicle.home.alt
    assert h.command(22, -1, 0, 0, NAN, NAN, NAN, home_amsl + 4.0)[0].result == 0
    fly(h, 10.0)
    assert abs(h.fc.state[2] - 4.0) < 0.1
    g = px4()
    fly(g, 1.0)
    g.command(400, 1)
    result, texts = said(g, 22, -1, 0, 0, NAN, NAN, NAN, 20.0)  # 20 m AMSL: below the ground
    assert (result, texts) == (0, ["Already higher than takeoff altitude"])
    fly(g, 0.5)
    assert not g.fc.flying


def _position_setpoint(h: Harness, down: float):
    h.send(
        h.mav.set_position_target_local_ned_encode(
            0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 0, down, 0, 0, 0, 0, 0, 0, 0, 0
        )
    )


def test_offboard_needs_streaming_setpoints_and_their_loss_is_a_failsafe():
    h = px4()
    take_off(h)
    result, texts = said(h, 176, 1, 6, 0)
    assert result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert texts == ["Switching to Offboard is currently not available"]
    _position_setpoint(h, -2.5)  # ignored outside OFFBOARD, but it is the signal
    assert h.fc.ref.z == pytest.approx(2.5, abs=0.05)
    assert h.command(176, 1, 6, 0)[0].result == 0
    for _ in range(50):
        _position_setpoint(h, -5.0)
        fly(h, 0.1)
    assert h.fc.state[2] == pytest.approx(5.0, abs=0.2)
    msgs = fly(h, 1.5)  # silent past COM_OF_LOSS_T (1 s)
    assert "Failsafe activated" in h.texts(msgs)
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"][-1]
    assert hb.system_status == M.MAV_STATE_CRITICAL and h.fc.mode is Mode.LAND


def test_params_are_px4s_with_a_hash_first_bytewise_ints_and_the_paper_gains():
    h = px4()
    h.send(h.mav.param_request_list_encode(1, 1))
    values = h.received("PARAM_VALUE")
    assert values[0].param_id == "_HASH_CHECK" and values[0].param_type == M.MAV_PARAM_TYPE_UINT32
    assert values[0].param_index == 65535
    by_name = {v.param_id: v for v in values[1:]}
    assert {v.param_type for v in values[1:]} == {M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32}
    assert [v.param_index for v in values[1:]] == list(range(len(values) - 1))
    assert int32(by_name["NAV_RCL_ACT"].param_value) == 2
    assert by_name["RTL_RETURN_ALT"].param_value == 30.0
    assert by_name["POS_X_KP"].param_value == 13.0
    assert "WPNAV_SPEED" not in by_name and "FS_GCS_ENABLE" not in by_name
    hash_before = values[0].param_value
    one = struct.unpack("<f", struct.pack("<i", 3))[0]
    h.send(h.mav.param_set_encode(1, 1, b"NAV_DLL_ACT", one, M.MAV_PARAM_TYPE_INT32))
    echo = h.received("PARAM_VALUE")[0]
    assert int32(echo.param_value) == 3 and h.fc.params["FS_GCS_ENABLE"] == 5  # Land
    h.send(h.mav.param_set_encode(1, 1, b"RTL_RETURN_ALT", 12.0, M.MAV_PARAM_TYPE_REAL32))
    assert h.fc.params["RTL_ALT"] == 1200
    h.received()
    h.send(h.mav.param_request_read_encode(1, 1, b"_HASH_CHECK", -1))
    assert h.received("PARAM_VALUE")[0].param_value != hash_before
    # out of range: refused, said, nothing changed
    h.send(
        h.mav.param_set_encode(
            1,
            1,
            b"NAV_DLL_ACT",
            struct.unpack("<f", struct.pack("<i", 6))[0],
            M.MAV_PARAM_TYPE_INT32,
        )
    )
    msgs = h.received()
    assert any("outside the valid range [0, 3]" in t for t in h.texts(msgs))
    assert h.fc.params["NAV_DLL_ACT"] == 3 and h.fc.params["FS_GCS_ENABLE"] == 5


def test_missions_have_no_home_at_item_0():
    h = px4()
    h.send(h.mav.mission_count_encode(1, 1, 2, 0))
    req = h.received("MISSION_REQUEST_INT")[0]
    assert req.seq == 0
    lat, lon = round(h.vehicle.home.lat * 1e7), round(h.vehicle.home.lon * 1e7)
    for seq in (0, 1):
        h.send(
            h.mav.mission_item_int_encode(
                1, 1, seq, 6, 16, 0, 1, 0, 0, 0, NAN, lat + 1000 * seq, lon, 5.0, 0
            )
        )
    assert h.received("MISSION_ACK")[0].type == 0
    assert len(h.fc.mission.items) == 2 and h.fc.mission.item(2).x == pytest.approx(
        (lat + 1000) * 1e-7
    )
    h.send(h.mav.mission_request_list_encode(1, 1, 0))
    assert h.received("MISSION_COUNT")[0].count == 2
    h.send(h.mav.mission_request_int_encode(1, 1, 0, 0))
    assert h.received("MISSION_ITEM_INT")[0].x == lat
    cur = [m for m in fly(h, 1.1) if m.get_type() == "MISSION_CURRENT"][-1]
    assert (cur.seq, cur.total) == (0, 2)


def test_the_arducopter_identity_is_unchanged_by_the_personality():
    h = Harness()
    hb = heartbeat(h)
    assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == int(Mode.LOITER)
    h.send(h.mav.param_request_list_encode(1, 1))
    names = {v.param_id for v in h.received("PARAM_VALUE")}
    assert "WPNAV_SPEED" in names and "MIS_TAKEOFF_ALT" not in names


# --- MAVSDK, as its own process, against `quad-sitl run --autopilot px4` over UDP -------------

SPEEDUP = 4


def _flow(vehicle, flow: str) -> dict:
    v = vehicle("--quiet", "--autopilot", "px4", "--speedup", str(SPEEDUP))
    r = subprocess.run([sys.executable, str(CLIENTS / "mavsdk_px4.py"), str(v.port), flow,
                        str(SPEEDUP)], capture_output=True, text=True, timeout=240)  # fmt: skip
    steps = {d["step"]: d for d in map(json.loads, filter(lambda s: s.startswith("{"),
                                                           r.stdout.splitlines()))}  # fmt: skip
    assert r.returncode == 0 and "done" in steps, r.stdout[-2000:] + r.stderr[-3000:]
    steps["vehicle"] = v
    return steps


@pytest.mark.slow
def test_mavsdk_telemetry(vehicle):
    s = _flow(vehicle, "telemetry")["telemetry"]
    assert s["mode"] == "HOLD" and not s["armed"] and not s["in_air"]
    assert s["voltage"] > 10 and s["remaining"] > 90 and abs(s["lat"]) > 1


@pytest.mark.slow
def test_mavsdk_params(vehicle):
    s = _flow(vehicle, "params")
    assert s["all"]["nav_dll_act"] == 0 and s["all"]["takeoff_alt"] == 2.5
    assert s["all"]["gain"] == 13.0 and s["all"]["ints"] > 10 and s["all"]["floats"] > 10
    assert s["set"] == {**s["set"], "nav_dll_act": 2, "takeoff_alt": 4.5, "gain": 14.25}
    assert s["refused"]["ok"]
    saved = read_param_file(s["vehicle"].state_dir / "quad-sitl-px4-sys1.parm")
    assert saved["NAV_DLL_ACT"] == 2 and saved["POS_X_KP"] == 14.25


@pytest.mark.slow
def test_mavsdk_takeoff_and_land(vehicle):
    s = _flow(vehicle, "takeoff_and_land")
    assert s["took_off"]["mode"] == "HOLD" and abs(s["height"]["rel"] - 2.5) < 0.3
    assert s["landed"]["mode"] == "HOLD"


@pytest.mark.slow
def test_mavsdk_goto_and_return(vehicle):
    s = _flow(vehicle, "goto")
    assert s["moved"]["mode"] == "HOLD" and abs(s["moved"]["rel"] - 4.5) < 0.5
    assert math.hypot(s["returned"]["north"], s["returned"]["east"]) < 1.0
    assert s["returned"]["mode"] == "HOLD"


@pytest.mark.slow
def test_mavsdk_offboard_position_velocity_attitude(vehicle):
    s = _flow(vehicle, "offboard")
    assert s["start_without_setpoint"]["refused"]
    assert s["started"]["mode"] == "OFFBOARD"
    assert abs(s["position"]["north"] - 5) < 0.3 and abs(s["position"]["down"] + 5) < 0.3
    assert abs(s["position"]["heading"] - 90) < 3
    assert abs(s["velocity_ned"]["east_speed"] - 1) < 0.15
    assert abs(s["velocity_body"]["east_speed"] - 1) < 0.15
    assert abs(s["attitude"]["roll"] - 5) < 1.5
    assert s["stopped"]["mode"] == "HOLD" and s["landed"]["mode"] == "HOLD"


@pytest.mark.slow
def test_mavsdk_mission_with_return_after_it(vehicle):
    s = _flow(vehicle, "mission")
    assert s["uploaded"]["count"] == 3
    assert s["finished"]["progress"][-1] == 3 and 1 in s["finished"]["progress"]
    assert math.hypot(s["landed"]["north"], s["landed"]["east"]) < 1.0


@pytest.mark.slow
def test_mavsdk_geofence(vehicle):
    s = _flow(vehicle, "geofence")
    assert s["uploaded"]["points"] == 4
    stored = (s["vehicle"].state_dir / "quad-sitl-sys1.fence").read_text().splitlines()
    vertices = [line.split("\t") for line in stored[2:]]  # after the header and home
    assert [int(v[3]) for v in vertices] == [M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 4
    assert {float(v[4]) for v in vertices} == {4.0}  # each names the polygon's vertex count


@pytest.mark.slow
def test_mavproxy_downloads_sets_arms_and_takes_off_as_px4(vehicle, tmp_path):
    """MAVProxy (PyPI, its own process) reads the PX4 identity with its PX4 mode names. Its
    ``mode NAME`` cannot set a PX4 mode (pymavlink's set_mode_px4 is handed mode_mapping's
    tuple: "required argument is not a float", against PX4 SITL alike), so it is not used."""
    from quad_sitl.autopilot.params import listed
    from quad_sitl.mavlink_io.frames import Home

    from tests.test_e2e_clients import MavproxyConsole

    v = vehicle("--quiet", "--autopilot", "px4")
    mp = MavproxyConsole(v.port, tmp_path)
    try:
        mp.wait(r"Detected vehicle 1:1", 15)
        mp.wait(r"Mode LOITER", 10)  # MAVProxy's name for AUTO.LOITER, PX4's Hold
        _, line = mp.wait(r"Received \d+ parameters", 20)
        assert int(line.split()[1]) == len(listed("px4"))
        mp.send("param set MIS_TAKEOFF_ALT 3.5")
        for _ in range(20):  # the echo may still be on its way
            time.sleep(0.25)
            mp.send("param show MIS_TAKEOFF_ALT")
            if any("MIS_TAKEOFF_ALT  " in line and "3.5" in line for _, line in mp.lines):
                break
        saved = read_param_file(v.state_dir / "quad-sitl-px4-sys1.parm")
        assert saved["MIS_TAKEOFF_ALT"] == 3.5
        mp.send("arm throttle")
        mp.wait(r"COMPONENT_ARM_DISARM: ACCEPTED", 10)
        time.sleep(1.5)  # MAVProxy refuses takeoff until a heartbeat shows the vehicle armed
        mp.send(f"takeoff {Home().alt + 3.5:.1f}")  # param7 AMSL, as PX4 reads it
        mp.wait(r"NAV_TAKEOFF: ACCEPTED", 10)
        mp.wait(r"Mode TAKEOFF", 5)
        z = mp.poll_position("z", lambda z: z < -3.3)
        assert z < -3.3, "MAVProxy did not see the vehicle climb to 3.5 m"
        end = time.monotonic() + 10  # Hold after the takeoff, as PX4
        while sum("Mode LOITER" in line for _, line in mp.lines) < 2 and time.monotonic() < end:
            time.sleep(0.1)
        assert sum("Mode LOITER" in line for _, line in mp.lines) == 2, mp.lines[-20:]
    finally:
        mp.close()


def test_texts_go_only_where_a_ground_station_is_and_recent_ones_wait_for_it():
    h = px4()
    fly(h, 1.0)
    h.run(3.0)  # no heartbeat for 3 s: the link has no ground station (2.5 s)
    h.vehicle.statustext("said while away", "info")
    assert "said while away" not in h.texts(h.run(0.1))
    beat(h)  # back within 5 s: the text it missed comes first
    assert h.texts(h.received())[:1] == ["said while away"]
    h.run(3.0)
    h.vehicle.statustext("said long ago", "info")
    h.run(6.0)
    beat(h)  # back after more than 5 s: too old, dropped, as PX4 drops it
    assert "said long ago" not in h.texts(fly(h, 0.5))


def test_data_link_loss_is_said_and_regained_with_nav_dll_act_off():
    h = px4()
    fly(h, 2.0)
    h.run(12.0)  # past COM_DL_LOSS_T (10 s): nothing to act, NAV_DLL_ACT 0, but said
    msgs = fly(h, 1.0)
    texts = h.texts(msgs)
    assert texts[:2] == ["Connection to ground station lost", "GCS connection regained"]
    assert "Failsafe activated" not in texts


@pytest.mark.slow
def test_mavsdk_follow_me(vehicle):
    s = _flow(vehicle, "follow_me")
    assert s["started"]["mode"] == "FOLLOW_ME" and s["stopped"]["mode"] == "HOLD"
    f = s["following"]
    assert abs(f["behind"] - 8) < 1.5 and abs(f["east"]) < 0.5 and abs(f["up"] - 8) < 0.5
    assert s["landed"]["mode"] == "HOLD"


# --- the same flows against PX4's own SITL, where a build is given (--px4 BINARY) ----------

PX4_MODES_SEEN = {
    "telemetry": lambda s: s["telemetry"]["mode"] == "HOLD" and not s["telemetry"]["armed"],
    "params": lambda s: s["set"]["nav_dll_act"] == 2 and s["set"]["takeoff_alt"] == 4.5,
    "takeoff_and_land": lambda s: s["took_off"]["mode"] == s["landed"]["mode"] == "HOLD",
    "goto": lambda s: s["moved"]["mode"] == s["returned"]["mode"] == "HOLD",
    "offboard": lambda s: (
        s["start_without_setpoint"]["refused"]
        and s["started"]["mode"] == "OFFBOARD"
        and s["stopped"]["mode"] == "HOLD"
    ),
    "mission": lambda s: s["finished"]["progress"][-1] == 3,
    "geofence": lambda s: s["uploaded"]["points"] == 4,
    "follow_me": lambda s: (
        s["started"]["mode"] == "FOLLOW_ME"
        and s["stopped"]["mode"] == "HOLD"
        and abs(s["following"]["behind"] - 8) < 2
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("flow", list(PX4_MODES_SEEN))
def test_the_mavsdk_flows_fly_against_px4_sitl_itself(flow, tmp_path, px4_binary):
    """The oracle: each flow above, unchanged, against PX4 v1.16 SIH, with the modes MAVSDK
    reports the same. (PX4 accepts NAV_DLL_ACT 42; quad-sitl refuses it: bad input.)"""
    from quad_sitl.testing import launch_px4

    proc, port, _, _ = launch_px4(px4_binary, tmp_path, SPEEDUP)
    try:
        r = subprocess.run([sys.executable, str(CLIENTS / "mavsdk_px4.py"), str(port), flow,
                            str(SPEEDUP)], capture_output=True, text=True, timeout=240)  # fmt: skip
    finally:
        proc.terminate()
        proc.wait(10)
    steps = {d["step"]: d for d in map(json.loads, filter(lambda s: s.startswith("{"),
                                                           r.stdout.splitlines()))}  # fmt: skip
    assert r.returncode == 0 and "done" in steps, r.stdout[-2000:] + r.stderr[-2000:]
    assert PX4_MODES_SEEN[flow](steps), steps
    if flow == "params":
        assert not steps["refused"]["ok"]  # PX4 takes an out-of-range value


def test_a_fleet_of_px4_vehicles_boots_in_hold_and_flies_in_one_batch(tmp_path):
    """``--count 3 --autopilot px4``: each vehicle is PX4 (Hold, its own PX4 parameter file),
    and a takeoff asked of one flies that one alone."""
    from quad_sitl.mavlink_io.links import free_udp_block, free_udp_port
    from quad_sitl.tools.cli import build_parser
    from quad_sitl.tools.run import build_fleet

    args = build_parser().parse_args(["run", "--count", "3", "--autopilot", "px4",
                                      "--gcs-port", str(free_udp_port()), "--sdk-port",
                                      str(free_udp_block(3)), "--state-dir", str(tmp_path),
                                      "--each", "1:MIS_TAKEOFF_ALT=4"])  # fmt: skip
    fleet, _ = build_fleet(args)
    try:
        vehicles = [m.vehicle for m in fleet.members]
        assert all(v.px4 is not None and v.px4.mode is Px4Mode.HOLD for v in vehicles)
        second = vehicles[1]
        assert second.fc.arm()[0]
        second.px4.takeoff(NAN)
        for _ in range(400):
            fleet.step(20)
        assert second.fc.state[2] == pytest.approx(4.0, abs=0.1)
        assert second.px4.mode is Px4Mode.HOLD
        assert [v.fc.state[2] for v in (vehicles[0], vehicles[2])] == [0.0, 0.0]
        assert (tmp_path / "quad-sitl-px4-sys2.parm").read_text().count("MIS_TAKEOFF_ALT") == 1
    finally:
        for link in fleet.links:
            link.close()


def test_return_height_follows_px4s_cone_near_home():
    from quad_sitl.mavlink_io.px4 import return_height

    p = {"RTL_RETURN_ALT": 30.0, "NAV_ACC_RAD": 2.0, "RTL_CONE_ANG": 45, "RTL_MIN_DIST": 10.0}
    assert return_height(30.0, 10.0, p) == 30.0  # far: RTL_RETURN_ALT
    assert return_height(30.0, 40.0, p) == 40.0  # never a descent
    assert return_height(6.0, 2.5, p) == pytest.approx(6.0)  # the cone: 45 degrees
    assert return_height(3.0, 2.5, p) == pytest.approx(4.0)  # twice NAV_ACC_RAD at least
    assert return_height(1.0, 0.5, p) == pytest.approx(2.0)  # inside NAV_ACC_RAD: 2 d
    assert return_height(6.0, 2.5, {**p, "RTL_CONE_ANG": 0}) == 30.0


def test_the_battery_stages_are_px4s_low_critical_then_emergency_land():
    h = px4(params={"SIM_BATT_CAP_AH": 0.06})  # a pack empty after about 15 s of hover
    fly(h, 1.0)
    h.command(400, 1)
    h.command(22, -1, 0, 0, NAN, NAN, NAN, NAN)
    msgs = fly(h, 40.0)
    texts = h.texts(msgs)
    stages = [t for t in texts if "battery" in t.lower() or t.startswith("Failsafe")]
    assert stages[:6] == ["Low battery", "Failsafe activated", "Critical battery",
                          "Failsafe activated: entering Hold for 5 seconds",
                          "Emergency battery level", "Failsafe activated"]  # fmt: skip
    charges = [m.charge_state for m in msgs if m.get_type() == "BATTERY_STATUS"]
    assert M.MAV_BATTERY_CHARGE_STATE_EMERGENCY in charges
    assert not h.fc.armed and "Disarmed by landing" in texts


def test_manual_control_lost_holds_then_returns():
    h = px4()
    take_off(h)
    for _ in range(20):
        h.send(h.mav.manual_control_encode(1, 0, 0, 500, 0, 0))
        fly(h, 0.1)
    assert said(h, 176, 1, 3, 0)[0] == 0  # POSCTL, with manual control
    for _ in range(20):
        h.send(h.mav.manual_control_encode(1, 0, 0, 500, 0, 0))
        fly(h, 0.1)
    msgs = fly(h, 1.0)  # silent past COM_RC_LOSS_T (0.5 s)
    assert "Failsafe activated: entering Hold for 5 seconds" in h.texts(msgs)
    assert h.vehicle.px4.mode is Px4Mode.HOLD
    fly(h, 5.0)
    assert h.vehicle.px4.mode is Px4Mode.RTL


def test_sys_status_is_px4s_health_report():
    """SYS_STATUS's sensor words as PX4's stream fills them (the compat scenario sys_status
    holds them to PX4's own): no geofence bit, the pilot's input present while it comes, the
    battery unhealthy from its low stage, the pre-arm bit as PX4's canArm."""
    rc, battery = M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER, M.MAV_SYS_STATUS_SENSOR_BATTERY
    prearm, fence = M.MAV_SYS_STATUS_PREARM_CHECK, M.MAV_SYS_STATUS_GEOFENCE
    h = px4(params={"SIM_BATT_CAP_AH": 0.06})  # a pack empty after about 15 s of hover

    def status(msgs):
        s = [m for m in msgs if m.get_type() == "SYS_STATUS"][-1]
        return (s.onboard_control_sensors_present, s.onboard_control_sensors_enabled,
                s.onboard_control_sensors_health)  # fmt: skip

    s = [m for m in fly(h, 1.1) if m.get_type() == "SYS_STATUS"][-1]
    assert s.onboard_control_sensors_health_extended == M.MAV_SYS_STATUS_RECOVERY_SYSTEM
    present, enabled, health = status([s])
    assert not (present | enabled | health) & fence
    assert enabled & rc and not (present | health) & rc  # PX4's "No manual control input"
    assert present & battery and health & battery and health & prearm
    msgs = []
    for _ in range(10):
        h.send(h.mav.manual_control_encode(1, 0, 0, 500, 0, 0))
        msgs += fly(h, 0.1)
    present, enabled, health = status(msgs)
    assert present & enabled & health & rc
    present, enabled, health = status(fly(h, 1.1))  # silent past COM_RC_LOSS_T (0.5 s)
    assert enabled & rc and not (present | health) & rc
    h.command(400, 1)
    h.command(22, -1, 0, 0, NAN, NAN, NAN, NAN)
    msgs = fly(h, 8.0)
    assert status(msgs)[2] & prearm  # armed: PX4 still asks canArm, and it holds
    low = None
    for _ in range(40):
        msgs = fly(h, 1.0)
        if h.vehicle.px4.battery_stage == 1 and low is None:
            low = status(msgs)
        if not h.fc.armed:
            break
    assert low is not None and low[0] & battery and not low[2] & battery
    assert not h.fc.armed  # the emergency stage landed it: now PX4 would not arm
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"][-1]
    assert not status(fly(h, 1.1))[2] & prearm and hb.system_status == M.MAV_STATE_UNINIT
    result, texts = said(h, 400, 1)
    assert result == M.MAV_RESULT_FAILED and not h.fc.armed
    assert texts == ["Arming denied: Resolve system health failures first"]


def test_set_mission_current_counts_from_the_first_item():
    h = px4()
    lat, lon = round(h.vehicle.home.lat * 1e7), round(h.vehicle.home.lon * 1e7)
    h.send(h.mav.mission_count_encode(1, 1, 3, 0))
    for seq in range(3):
        h.send(h.mav.mission_item_int_encode(1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0,
                                             lat + 1000 * seq, lon, 5.0, 0))  # fmt: skip
    h.received()
    assert said(h, M.MAV_CMD_DO_SET_MISSION_CURRENT, 2)[0] == 0
    assert h.fc.mission.current == 3  # the wire's item 2 is the mission's third
    cur = [m for m in fly(h, 1.1) if m.get_type() == "MISSION_CURRENT"][-1]
    assert cur.seq == 2
    h.send(h.mav.mission_set_current_encode(1, 1, 0))
    assert h.fc.mission.current == 1


def test_setpoints_are_read_as_px4s_receiver_reads_them():
    h = px4()
    fly(h, 1.0)
    nothing = 0b111111111  # position, velocity and acceleration all ignored
    h.send(h.mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, nothing,
                                                      0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    assert not h.vehicle.px4.offboard_signal()  # no signal: OFFBOARD stays out of reach
    assert h.texts() == ["SET_POSITION_TARGET_LOCAL_NED invalid"]
    force = 0b1000111111  # acceleration as a force
    h.send(h.mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, force,
                                                      0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0))  # fmt: skip
    assert h.texts() == ["SET_POSITION_TARGET_LOCAL_NED force not supported"]
    h.send(h.mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_OFFSET_NED,
                                                      0b110111111000, 0, 0, -5, 0, 0, 0, 0, 0,
                                                      0, 0, 0))  # fmt: skip
    assert h.texts() == ["SET_POSITION_TARGET_LOCAL_NED coordinate frame 7 unsupported"]
    assert not h.vehicle.px4.offboard_signal()
    _position_setpoint(h, -3.0)
    assert h.vehicle.px4.offboard_signal()
