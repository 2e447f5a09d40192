"""The PX4 column: scenarios flown unchanged against PX4's own SITL (v1.16.0, SIH quadrotor)
and against ``quad-sitl run --autopilot px4``, through ``quad_sitl.testing``.

    python -m tests.compat.px4 --px4 PX4/build/px4_sitl_default/bin/px4 [NAME ...]

records both results in ``tests/compat/px4_results.json`` and writes the PX4 section of
``docs/compatibility.md`` (after the ArduCopter table, which ``tests.compat.table`` writes).
``tests/test_compat.py`` flies the quad-sitl half in CI and holds it to PX4's recorded
results, except where ``PX4_DIFFERENCES`` says why it differs.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

from quad_sitl.testing import Sitl, SitlError, start_px4, start_quad_sitl

from tests.compat import table
from tests.compat.scenarios import Scenario, said

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "px4_results.json"
TABLE = HERE.parents[1] / "docs" / "compatibility.md"
MARK = table.PX4_MARK
SPEEDUP = 5  # PX4 SIH keeps up with 5x here; flat out it runs at about 23x
NAN = float("nan")

PX4_SCENARIOS: dict[str, Scenario] = {}


def scenario(what: str, params=None, px4_params=None, quad_params=None):
    """A scenario; ``px4_params`` for PX4 SITL alone (its simulated pack), ``quad_params`` for
    quad-sitl alone (its own)."""

    def register(fn):
        PX4_SCENARIOS[fn.__name__] = Scenario(fn.__name__, what, fn, params or {},
                                              px4_params or {}, quad_params or {})  # fmt: skip
        return fn

    return register


def since(v: Sitl, n: int) -> list[str]:
    """The texts from index ``n`` on, as compared: PX4's log-file notice and quad-sitl's
    compile notice left out, Return's start without its heights (the two plants stop at
    different heights)."""
    out = []
    for t in v.texts[n:]:
        t = t.strip()
        if not t or t.startswith(("[logger]", "Flight code ready")):
            continue  # (an empty text is a long text's last chunk: PX4 ends each with a tab)
        out.append("RTL: start return at ..." if t.startswith("RTL: start return at") else t)
    return out


def take_off(v: Sitl) -> None:
    v.wait_ready()
    v.arm()
    if v.takeoff(NAN) != 0:
        raise SitlError(f"{v.kind}: takeoff refused; said {v.texts[-3:]}")
    v.wait_altitude(2.0, 3.5, timeout=40)
    v.wait_mode("HOLD", timeout=20)
    v.wait(2.0)


@scenario("Boot: the heartbeat's identity, mode and status once ready to arm")
def boot(v):
    v.wait_ready()
    v.wait(1.0)
    hb = v.last["HEARTBEAT"]
    return {"autopilot": hb.autopilot, "type": hb.type, "mode": v.mode,
            "base_mode": hb.base_mode, "status": hb.system_status}  # fmt: skip


@scenario("Arm, NAV_TAKEOFF without an altitude: AUTO.TAKEOFF to MIS_TAKEOFF_ALT, then Hold")
def takeoff_default(v):
    v.wait_ready()
    n = len(v.texts)
    v.arm()
    status = v.system_status
    result = v.takeoff(NAN)
    v.wait_mode("TAKEOFF", timeout=10)
    v.wait_mode("HOLD", timeout=40)
    v.wait(2.0)
    return {"result": result, "armed_status": status, "height": round(v.altitude),
            "landed_state": v.landed_state, "texts": since(v, n)}  # fmt: skip


@scenario("Land from Hold: AUTO.LAND, landed, disarmed, back in Hold")
def land(v):
    take_off(v)
    n = len(v.texts)
    result = v.command(21)
    v.wait_mode("LAND", timeout=10)
    v.wait_armed(False, timeout=60)
    v.wait(2.0)
    return {"result": result, "mode": v.mode, "armed": v.armed, "status": v.system_status,
            "texts": since(v, n)}  # fmt: skip


@scenario("OFFBOARD asked for in the air with no setpoints streaming: refused")
def offboard_refused(v):
    take_off(v)
    n = len(v.texts)
    result = v.set_mode("OFFBOARD", wait=False)
    v.wait(2.0)
    return {"result": result, "mode": v.mode, "texts": since(v, n)}


@scenario("OFFBOARD with setpoints streaming, then silence: the offboard-loss failsafe",
          params={"COM_OF_LOSS_T": 1.0})  # fmt: skip
def offboard_loss(v):
    take_off(v)

    def stream(seconds: float) -> None:
        end = v.sim_time + seconds
        while v.sim_time < end:
            v.master.mav.set_position_target_local_ned_send(
                0, v.system, 1, 1, 0b110111111000, 0, 0, -4.0, 0, 0, 0, 0, 0, 0, 0, 0
            )
            v.wait(0.1)

    stream(1.0)
    result = v.set_mode("OFFBOARD", wait=False)
    stream(6.0)
    height = round(v.altitude)
    n = len(v.texts)
    v.wait_until(lambda: v.system_status == 5, 20, "a failsafe")
    v.wait(1.0)
    during = [v.mode, v.system_status]
    v.wait_armed(False, timeout=60)
    v.wait(2.0)
    return {"result": result, "height": height, "texts": since(v, n), "mode_after": v.mode,
            "armed": v.armed, "during": during, "status_after": v.system_status}  # fmt: skip


@scenario("Return from 30 m north at 10 m: climbs to RTL_RETURN_ALT, returns, lands, Hold")
def rtl(v):
    take_off(v)
    hp = v.last["HOME_POSITION"]
    lat = hp.latitude * 1e-7 + 30.0 / 111319.49
    v.command(192, -1, 1, 0, NAN, lat, hp.longitude * 1e-7, hp.altitude / 1000.0 + 10.0)
    v.wait_position(30.0, 0.0, tolerance=1.5, timeout=60)
    v.wait(3.0)
    n = len(v.texts)
    result = v.command(20)
    top = 0.0

    def done():
        nonlocal top
        top = max(top, v.altitude)
        return not v.armed

    v.wait_until(done, 120, "landed and disarmed")
    v.wait(2.0)
    north, east = v.position_ne()
    texts = since(v, n)
    return {"result": result, "top": round(top), "home_within_2m": math.hypot(north, east) < 2,
            "mode": v.mode, "texts": texts}  # fmt: skip


@scenario("Armed on the ground and never taken off: COM_DISARM_PRFLT disarms")
def preflight_disarm(v):
    v.wait_ready()
    n = len(v.texts)
    v.arm()
    v.wait_armed(False, timeout=30)
    v.wait(1.0)
    return {"armed": v.armed, "mode": v.mode, "texts": since(v, n)}


@scenario("Parameters: the list's first entry, wire types, a set and its echo")
def params(v):
    v.wait_ready()
    v.master.mav.param_request_list_send(v.system, 1)
    first = v.wait_message("PARAM_VALUE", timeout=10)
    types = {}
    for name in ("NAV_DLL_ACT", "MIS_TAKEOFF_ALT", "RTL_RETURN_ALT", "COM_OBL_RC_ACT"):
        types[name] = v.get_param(name).param_type
    v.set_param("MIS_TAKEOFF_ALT", 4.0)
    v.set_param("NAV_DLL_ACT", 2)
    back = v.param_number(v.get_param("NAV_DLL_ACT"))
    return {"first": [first.param_id, first.param_type, first.param_index], "types": types,
            "set_int": back, "set_float": v.get_param("MIS_TAKEOFF_ALT").param_value}  # fmt: skip


def sensor_bits(v: Sitl, logging: list) -> dict:
    """SYS_STATUS's sensor words of the next SYS_STATUS, as the names of their bits; whether
    LOGGING is present is appended to ``logging`` instead (compared on its own: quad-sitl
    writes no onboard log)."""
    from pymavlink.dialects.v20 import common

    names = {bit: e.name.removeprefix("MAV_SYS_STATUS_").removeprefix("SENSOR_")
             for bit, e in common.enums["MAV_SYS_STATUS_SENSOR"].items()}  # fmt: skip
    ss = v.wait_message("SYS_STATUS", timeout=5)
    log = common.MAV_SYS_STATUS_LOGGING
    logging.append(bool(ss.onboard_control_sensors_present & log))

    def words(x: int) -> list[str]:
        return [names.get(1 << b, str(b)) for b in range(32) if x >> b & 1 and 1 << b != log]

    return {"present": words(ss.onboard_control_sensors_present),
            "enabled": words(ss.onboard_control_sensors_enabled),
            "health": words(ss.onboard_control_sensors_health),
            "extended": [ss.onboard_control_sensors_present_extended,
                         ss.onboard_control_sensors_enabled_extended,
                         ss.onboard_control_sensors_health_extended]}  # fmt: skip


@scenario("SYS_STATUS's sensor bits: ready, flying, landed with manual control streaming, "
          "then with it lost")  # fmt: skip
def sys_status(v):
    logging: list[bool] = []
    v.wait_ready()
    v.wait(1.0)
    ready = sensor_bits(v, logging)
    take_off(v)
    flying = sensor_bits(v, logging)
    v.command(21)
    v.wait_armed(False, timeout=60)
    end = v.sim_time + 2.0
    while v.sim_time < end:
        v.master.mav.manual_control_send(v.system, 0, 0, 500, 0, 0)
        v.wait(0.1)
    sticks = sensor_bits(v, logging)
    v.wait(6.0)  # PX4 shows the loss some seconds after COM_RC_LOSS_T
    return {"ready": ready, "flying": flying, "manual_control": sticks,
            "lost": sensor_bits(v, logging), "logging_present": logging}  # fmt: skip


def record(v: Sitl, until, timeout: float, kinds=("MISSION_ITEM_REACHED", "MISSION_CURRENT")):
    """Receive until ``until()`` (within ``timeout`` simulated s): the distinct (type, seq) of
    the messages of ``kinds``, in the order first seen (PX4 repeats MISSION_ITEM_REACHED)."""
    seen: list = []
    pump = v._pump

    def capture(timeout: float = 0.05):
        msg = pump(timeout)
        if msg is not None and msg.get_type() in kinds:
            entry = [msg.get_type(), msg.seq]
            if entry not in seen:
                seen.append(entry)
        return msg

    v._pump = capture
    try:
        v.wait_until(until, timeout, "the end of the recording")
    finally:
        v._pump = pump
    return seen


def ne_to_latlon(v: Sitl, north: float, east: float) -> tuple[float, float]:
    hp = v.last.get("HOME_POSITION") or v.wait_message("HOME_POSITION", timeout=10)
    lat0, lon0 = hp.latitude * 1e-7, hp.longitude * 1e-7
    return (lat0 + north / 111319.49,
            lon0 + east / (111319.49 * math.cos(math.radians(lat0))))  # fmt: skip


def goto(v: Sitl, north: float, east: float, up: float) -> None:
    """DO_REPOSITION to a point from home, ``up`` m above it (param7 AMSL, as PX4 reads it)."""
    hp = v.last["HOME_POSITION"]
    lat, lon = ne_to_latlon(v, north, east)
    v.command(192, -1, 1, 0, NAN, lat, lon, hp.altitude / 1000.0 + up)


@scenario("Mission of two waypoints and RTL, started on the ground: no home item, the items "
          "reached, MISSION_CURRENT, landed at home, in Mission again")  # fmt: skip
def mission(v):
    v.wait_ready()
    rel = 6  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, as MISSION_ITEM_INT carries it
    a, b = ne_to_latlon(v, 15.0, 0.0), ne_to_latlon(v, 15.0, 15.0)
    items = [
        (16, rel, 0, 1, 0, NAN, *a, 6.0),
        (16, rel, 0, 1, 0, NAN, *b, 6.0),
        (20, 2, 0, 0, 0, 0, 0, 0, 0),
    ]  # fmt: skip  (the RTL in MAV_FRAME_MISSION, as MAVSDK)
    ack = v.upload_mission(items)
    v.arm()
    n = len(v.texts)
    result = v.set_mode("MISSION", wait=False)
    seen = record(v, lambda: not v.armed, 200)
    v.wait(2.0)
    north, east = v.position_ne()
    reached = [s for k, s in seen if k == "MISSION_ITEM_REACHED"]
    texts = since(v, n)
    current = [s for k, s in seen if k == "MISSION_CURRENT"]
    return {"ack": ack, "result": result, "reached": reached, "current": current,
            "mode": v.mode, "home_within_2m": math.hypot(north, east) < 2,
            "texts": texts}  # fmt: skip


@scenario("Data link lost in Hold with NAV_DLL_ACT 2 (Return): said, Return, landed; regained",
          params={"NAV_DLL_ACT": 2, "COM_DL_LOSS_T": 5})  # fmt: skip
def datalink_loss(v):
    take_off(v)
    n = len(v.texts)
    v.heartbeats = False
    v.wait_until(lambda: v.mode != "HOLD", 30, "a mode other than HOLD")
    mode = v.mode
    status = v.system_status
    v.wait_armed(False, timeout=90)
    v.wait(2.0)
    v.heartbeats = True
    v.wait(4.0)
    return {"mode": mode, "status": status, "after": v.mode, "texts": since(v, n)}


@scenario("Mission items PX4 refuses: RTL in a global frame, a waypoint in LOCAL_NED, "
          "CONDITION_YAW")  # fmt: skip
def mission_frames(v):
    v.wait_ready()
    a = ne_to_latlon(v, 10.0, 0.0)
    wp = (16, 6, 0, 1, 0, 0, *a, 5.0)
    acks = {
        "rtl_global": v.upload_mission([wp, (20, 6, 0, 0, 0, 0, 0, 0, 0)]),
        "local_ned": v.upload_mission([(16, 1, 0, 1, 0, 0, 10.0, 0.0, -5.0)]),
        "condition_yaw": v.upload_mission([wp, (115, 2, 90, 0, 1, 0, 0, 0, 0)]),
        "good": v.upload_mission([wp, (20, 2, 0, 0, 0, 0, 0, 0, 0)]),
    }
    v.master.mav.mission_request_list_send(v.system, 1, 0)
    return {**acks, "count": v.wait_message("MISSION_COUNT", timeout=5).count}


def offboard_to(v: Sitl, north: float, east: float, up: float, until, timeout: float) -> None:
    """OFFBOARD, streaming a position setpoint (NED from home) until ``until()``: PX4 checks a
    reposition's target against the geofence and refuses one outside it, but flies
    setpoints, so a fence is crossed this way."""

    def send() -> None:
        v.master.mav.set_position_target_local_ned_send(
            0, v.system, 1, 1, 0b110111111000, north, east, -up, 0, 0, 0, 0, 0, 0, 0, 0
        )

    for _ in range(10):
        send()
        v.wait(0.1)
    v.set_mode("OFFBOARD", wait=False)
    end = v.sim_time + timeout
    while v.sim_time < end and not until():
        send()
        v.wait(0.1)
    if not until():
        raise SitlError(f"{v.kind}: not there within {timeout:g} s")


@scenario("Altitude geofence GF_MAX_VER_DIST 10 m, GF_ACTION 3 (Return), climbed through in "
          "OFFBOARD (a geofence text said again is left out)",
          params={"GF_MAX_VER_DIST": 10.0, "GF_ACTION": 3, "RTL_RETURN_ALT": 8.0})  # fmt: skip
def geofence_altitude(v):
    take_off(v)
    n = len(v.texts)
    offboard_to(v, 0.0, 0.0, 15.0, lambda: v.mode not in ("HOLD", "OFFBOARD"), 60)
    mode, top = v.mode, v.altitude
    v.wait_armed(False, timeout=120)
    v.wait(2.0)
    # PX4 says its geofence text again while landing in some runs and not in others (its
    # arming checks' report, GEOFENCE_TEXT): the first time is compared.
    texts = since(v, n)
    texts = [t for i, t in enumerate(texts) if not t.startswith("Geofence:") or t not in texts[:i]]
    return {"mode": mode, "held_within_3m_of_it": top < 13, "after": v.mode,
            "texts": texts}  # fmt: skip


@scenario("Circle geofence GF_MAX_HOR_DIST 40 m, GF_ACTION 2 (Hold), flown through north in "
          "OFFBOARD", params={"GF_MAX_HOR_DIST": 40.0, "GF_ACTION": 2})  # fmt: skip
def geofence_circle(v):
    take_off(v)
    n = len(v.texts)
    offboard_to(v, 70.0, 0.0, 2.5, lambda: v.mode != "OFFBOARD" or said(v, "Geofence", n), 60)
    mode = v.mode
    v.wait(8.0)
    north, _ = v.position_ne()
    return {"mode": mode, "stopped_within_50m": north < 50, "armed": v.armed,
            "mode_after": v.mode, "texts": since(v, n)}  # fmt: skip


@scenario("A reposition past the altitude geofence (GF_MAX_VER_DIST 10 m, GF_ACTION 2): "
          "refused, held", params={"GF_MAX_VER_DIST": 10.0})  # fmt: skip
def reposition_outside_fence(v):
    take_off(v)
    n = len(v.texts)
    hp = v.last["HOME_POSITION"]
    lat, lon = ne_to_latlon(v, 0.0, 0.0)
    result = v.command(192, -1, 1, 0, NAN, lat, lon, hp.altitude / 1000.0 + 15.0)
    v.wait(6.0)
    return {"result": result, "mode": v.mode, "held_at_takeoff": abs(v.altitude - 2.5) < 1,
            "texts": since(v, n)}  # fmt: skip


# Where quad-sitl differs from PX4, scenario by scenario: the key, whether on purpose, and why.
GEOFENCE_TEXT = (
    "deliberate",
    "PX4's geofence texts are its arming checks' report, sent only when it runs those checks "
    "with reporting on (at the ceiling breach, and in some runs again while landing; at the "
    "circle breach, not at all, in every run); quad-sitl says each breach once, when it "
    "happens",
)


@scenario("Battery draining in Hold (COM_LOW_BAT_ACT 3): low, critical, emergency; held, landed",
          px4_params={"SIM_BAT_MIN_PCT": 0.0, "SIM_BAT_DRAIN": 100.0},
          quad_params={"SIM_BATT_CAP_AH": 0.4})  # fmt: skip
def battery(v):
    take_off(v)
    n = len(v.texts)
    modes, charges, statuses = [v.mode], [], []

    def watch() -> bool:
        b = v.last.get("BATTERY_STATUS")
        for seen, now in ((modes, v.mode), (charges, b.charge_state if b else None),
                          (statuses, v.system_status)):  # fmt: skip
            if now is not None and (not seen or seen[-1] != now):
                seen.append(now)
        return not v.armed

    v.wait_until(watch, 200, "the battery's landing")
    # Up to the landing's disarm, and without "System does not support shutdown": PX4 SITL's
    # board answering the power-off PX4 asks for at a critical pack, said at a varying place
    # (quad-sitl asks for none). PX4 SITL's simulated pack refills at the disarm: what its
    # charge state does after the last stage is not the pack's.
    texts = [t for t in since(v, n) if t != "System does not support shutdown"]
    texts = (
        texts[: texts.index("Disarmed by landing") + 1] if "Disarmed by landing" in texts else texts
    )
    charges = charges[: charges.index(4) + 1] if 4 in charges else charges
    v.wait(2.0)
    return {"modes": modes, "charge_states": charges, "statuses": statuses, "texts": texts,
            "mode_after": v.mode}  # fmt: skip


@scenario("Manual control (MANUAL_CONTROL) flying POSCTL, then lost: NAV_RCL_ACT 2 (Return)")
def manual_control_loss(v):
    take_off(v)

    def sticks(seconds: float) -> None:
        end = v.sim_time + seconds
        while v.sim_time < end:
            v.master.mav.manual_control_send(v.system, 0, 0, 500, 0, 0)
            v.wait(0.1)

    sticks(2.0)
    result = v.set_mode("POSCTL", wait=False)
    sticks(5.0)
    # Held near the takeoff's 2.5 m: rounded to the metre, PX4's own runs gave 2 and 3.
    mode, held = v.mode, abs(v.altitude - 2.5) < 0.75
    n = len(v.texts)
    v.wait_until(lambda: v.mode != "POSCTL", 20, "a mode other than POSCTL")
    lost_to = v.mode
    v.wait_armed(False, timeout=120)
    v.wait(2.0)
    return {"result": result, "mode": mode, "held_height": held, "lost_to": lost_to,
            "after": v.mode, "texts": since(v, n)}  # fmt: skip


@scenario("Setpoints as PX4's receiver reads them: all ignored is no offboard signal; force "
          "and LOCAL_OFFSET_NED are refused")  # fmt: skip
def setpoint_rules(v):
    take_off(v)
    n = len(v.texts)

    def send(frame: int, mask: int, afx: float = 0.0) -> None:
        v.master.mav.set_position_target_local_ned_send(
            0, v.system, 1, frame, mask, 0, 0, -2.5, 0, 0, 0, afx, 0, 0, 0, 0
        )

    for _ in range(5):  # in a tenth of a wall second: quad-sitl says the refusal once
        send(1, 0b111111111)  # nothing to follow
        v.wait(0.1)
    nothing = v.set_mode("OFFBOARD", wait=False)
    v.wait(1.0)
    send(1, 0b1000111111, afx=1.0)  # acceleration as a force
    v.wait(1.0)
    send(7, 0b110111111000)  # MAV_FRAME_LOCAL_OFFSET_NED
    v.wait(2.0)
    return {"offboard_without_signal": nothing, "mode": v.mode, "texts": since(v, n)}


DOUBLE_ACK = (
    "deliberate",
    "PX4 v1.16 answers DO_SET_MODE twice: its MAVLink receiver ACCEPTED at once "
    "(mavlink_receiver.cpp sends an ack for every command it forwards, DO_SET_MODE "
    "included), then its commander TEMPORARILY_REJECTED; a client reading the first "
    "ack believes the switch was made. quad-sitl sends one ack, the commander's",
)
PX4_DIFFERENCES: dict[str, dict[str, tuple[str, str]]] = {
    "offboard_refused": {"result": DOUBLE_ACK},
    "setpoint_rules": {
        "offboard_without_signal": DOUBLE_ACK,
        "texts": (
            "deliberate",
            "the same texts, but PX4 says 'SET_POSITION_TARGET_LOCAL_NED invalid' for every "
            "such setpoint (5 here, in a tenth of a second); quad-sitl says a refusal at most "
            "once a wall second, so that a client streaming at 20 Hz does not flood its "
            "ground station",
        ),
    },
    "geofence_circle": {"texts": GEOFENCE_TEXT},
    "battery": {
        "statuses": (
            "deliberate",
            "after the landing PX4 SITL is STANDBY because its simulated pack refills at the "
            "disarm and its checks pass again; this pack stays empty, and PX4's battery check "
            "blocks arming from the critical stage on, so it is UNINIT, as PX4 with a pack "
            "that does not refill",
        )
    },
    "sys_status": {
        "logging_present": (
            "deliberate",
            "PX4 SITL logs from boot to a few seconds after the disarm (its logger, SDLOG_MODE "
            "1 in SITL) and says LOGGING present meanwhile; quad-sitl writes no onboard log "
            "(a telemetry log is `--log`'s, of the links) and says it absent and healthy, as "
            "PX4 once its logger stops",
        )
    },
}


def fly(name: str, target: str, workdir: Path, binary: Path | None = None) -> dict:
    sc = PX4_SCENARIOS[name]
    if target == "px4":  # Scenario's arducopter_params: the other autopilot's own, here PX4's
        v = start_px4(binary, workdir, {**sc.params, **sc.arducopter_params}, SPEEDUP)
    else:
        v = start_quad_sitl(workdir, {**sc.params, **sc.quad_params}, SPEEDUP, autopilot="px4")
    try:
        return json.loads(json.dumps(sc.run(v)))
    except SitlError as e:
        return {"error": str(e).splitlines()[0][:200]}
    finally:
        v.close()


def compare(name: str, px4: dict, quad: dict) -> tuple[list[str], list[str], list[str]]:
    """(keys the same, deliberately different, open) of one scenario, by PX4_DIFFERENCES."""
    return table.compare(name, px4, quad, PX4_DIFFERENCES)


def write_section(results: dict) -> str:
    meta = results["meta"]
    rows, totals = [], {"scenarios": 0, "same": 0, "deliberate": 0, "open": 0}
    for name, sc in PX4_SCENARIOS.items():
        r = results["scenarios"].get(name)
        if r is None:
            continue
        _, diff, open_ = compare(name, r["px4"], r["quad-sitl"])
        totals["scenarios"] += 1
        verdict = "same" if not diff and not open_ else ("open" if open_ else "deliberate")
        totals[verdict] += 1
        mine = "the same"
        if verdict != "same":  # only what differs: the rest is PX4's cell
            mine = "otherwise the same<br>" + table.cell({k: r["quad-sitl"].get(k)
                                                          for k in diff + open_})  # fmt: skip
        rows.append(f"| `{name}` | {sc.what} | {table.cell(r['px4'])} | {mine} | **{verdict}** |")
        for key in diff + open_:
            kind, why = PX4_DIFFERENCES.get(name, {}).get(key, ("open", "not yet explained"))
            rows.append(f"| | `{key}` differs | | | **{kind}**: {why} |")
    section = (
        f"""{MARK}
The PX4 column: the scenarios of `tests/compat/px4.py` flown unchanged against PX4's own SITL
and against `quad-sitl run --autopilot px4` ([px4.md](px4.md)), at a speed-up of {SPEEDUP}.
Made {meta["date"]} with PX4 {meta["px4_version"]} (commit `{meta["px4_commit"]}`), its SIH
quadrotor (`sihsim_quadx`, headless), on this project's development machine:
`python -m tests.compat.px4 --px4 PX4/build/px4_sitl_default/bin/px4`. CI flies the
quad-sitl half against the results recorded here (`tests/compat/px4_results.json`).

**{totals["scenarios"]} scenarios: {totals["same"]} the same, {totals["deliberate"]} with
deliberate differences, {totals["open"]} open.**

| scenario | what is flown | PX4's result | quad-sitl's | verdict |
|---|---|---|---|---|
"""
        + "\n".join(rows)
        + "\n"
    )
    text = TABLE.read_text()
    head = text.split(MARK)[0].rstrip("\n") + "\n"
    TABLE.write_text(head + section + FOOTER)
    return f"{totals}"


FOOTER = """
## Deliberate differences from PX4 outside the scenarios

- **One COMMAND_ACK per command** (PX4 v1.16 acks DO_SET_MODE twice, see `offboard_refused`),
  and **a parameter value out of its range is refused** with PARAM_VALUE unchanged and a
  STATUSTEXT naming the range: PX4 SITL took NAV_DLL_ACT 42 (`tests/test_px4.py`, the MAVSDK
  params flow, flown against both). PX4's actions this vehicle has no equivalent of (flight
  termination; disarm as a data-link or RC-loss action) are refused the same way.
- **Link timeouts count both clocks** (the simulated and the wall): PX4 SITL's start-up
  multiplies COM_DL_LOSS_T and COM_OF_LOSS_T by its speed factor instead. The scenarios set
  PX4's back to its firmware defaults, so the two fly alike.
- **No events protocol and no MAVLink FTP**: texts are STATUSTEXT only (without the tab PX4
  ends each with, which tells an events-aware ground station an event follows), and FTP is
  answered NAK at once, so QGroundControl reads parameters over the parameter protocol and
  has no component metadata (PX4's parameter descriptions) to show.
- **The simulated pack does not refill at the disarm** (PX4 SITL's battery simulator does,
  going back through LOW to OK), and no power-off is asked for at a critical pack (PX4 SITL's
  board answers its request with "System does not support shutdown"); the `battery`
  scenario compares the stages up to the landing, and the status after it (UNINIT here: an
  empty pack blocks arming, as PX4's battery check does until its pack refills).
- **Partial mission writes** (MISSION_WRITE_PARTIAL_LIST) are refused; **follow-me** keeps
  the target's height constant (FLW_TGT_ALT_M 0) and stores FLW_TGT_RS and FLW_TGT_MAX_VEL
  without acting on them; **one component** heartbeats (PX4 SITL has several).
- **PX4's own runs vary a little**: its geofence texts (said again while landing in some
  runs; in some, a "Landing detected" during the circle breach's Hold, in the air) and its
  battery run's tail. `test_px4_as_recorded` (`--px4` only) holds PX4's half to the one run
  recorded here, so it can fail on these; the quad-sitl half, which CI flies, has given its
  recorded result in every run so far.
- What PX4 accepts in a mission and this vehicle does not fly (VTOL items, gates, camera and
  gimbal commands) is refused by the shared checks, UNSUPPORTED.
"""


def px4_tree(binary: Path) -> tuple[str, str]:
    tree = binary.resolve().parents[3]
    git = ["git", "-C", str(tree)]
    commit = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True)
    version = subprocess.run([*git, "describe", "--tags"], capture_output=True, text=True)
    return commit.stdout.strip(), version.stdout.strip()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--px4", required=True, type=Path, metavar="BINARY")
    ap.add_argument("names", nargs="*")
    args = ap.parse_args(argv)
    names = args.names or list(PX4_SCENARIOS)
    results = json.loads(RESULTS.read_text()) if RESULTS.exists() else {"scenarios": {}}
    commit, version = px4_tree(args.px4)
    results["meta"] = {"date": datetime.date.today().isoformat(), "px4_commit": commit,
                       "px4_version": version}  # fmt: skip
    with tempfile.TemporaryDirectory(prefix="compat-px4-") as tmp:
        for name in names:
            r = {t: fly(name, t, Path(tmp) / f"{name}-{t}", args.px4) for t in ("px4", "quad-sitl")}
            results["scenarios"][name] = r
            same, diff, open_ = compare(name, r["px4"], r["quad-sitl"])
            print(f"{name}: same {same}, deliberate {diff}, open {open_}", flush=True)
            for key in open_:
                print(
                    f"    {key}: PX4 {r['px4'].get(key)!r}, quad-sitl {r['quad-sitl'].get(key)!r}"
                )
            RESULTS.write_text(json.dumps(results, indent=1, sort_keys=True) + "\n")
    print(write_section(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
