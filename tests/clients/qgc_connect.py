"""QGroundControl's connect and guided actions, played over pymavlink from QGC's own rules.

QGroundControl cannot run here, so this client does what its source does with an ArduCopter
identity (../shared/FIELD-NOTES.md, "QGroundControl's connect"), with QGC's timeouts, and
checks what QGC would complain about. It prints one line per check, ``CHECK name ok|FAIL
detail``, and exits non-zero if any failed. Usage: qgc_connect.py PORT
"""

from __future__ import annotations

import math
import sys
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as M  # noqa: N812 (pymavlink's own name)

GCS_SYSID, GCS_COMPID = 255, 190  # QGC's own ids
failures: list[str] = []


def check(name: str, ok: bool, detail: str = "") -> bool:
    print(f"CHECK {name} {'ok' if ok else 'FAIL'} {detail}".rstrip(), flush=True)
    if not ok:
        failures.append(name)
    return ok


class Gcs:
    def __init__(self, port: int) -> None:
        self.m = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=GCS_SYSID, source_component=GCS_COMPID,
            dialect="ardupilotmega",
        )  # fmt: skip
        self.last_beat_sent = 0.0
        self.heartbeats: list[float] = []  # wall times of the vehicle's heartbeats
        self.last_hb = None
        self.seen: dict[str, float] = {}
        self.errors: list[str] = []  # STATUSTEXT at ERROR or worse: QGC's console and pop-ups
        self.texts: list[str] = []
        self.param_types: dict[str, int] = {}
        self.t0 = time.monotonic()

    def pump(self, seconds: float = 0.0, until=None, kind: str | None = None):
        """Read for ``seconds`` (or until ``until(msg)`` holds for a ``kind`` message),
        heartbeating at 1 Hz as QGC does; returns the matching message or None."""
        deadline = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if now - self.last_beat_sent >= 1.0:
                self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self.last_beat_sent = now
            msg = self.m.recv_match(blocking=True, timeout=0.05)
            if msg is not None:
                self._note(msg)
                if until is not None and (kind is None or msg.get_type() == kind) and until(msg):
                    return msg
            if time.monotonic() >= deadline:
                return None

    def _note(self, msg) -> None:
        t = msg.get_type()
        self.seen[t] = time.monotonic()
        if t == "HEARTBEAT" and msg.get_srcComponent() == 1:
            self.heartbeats.append(time.monotonic())
            self.last_hb = msg
        elif t == "STATUSTEXT":
            self.texts.append(msg.text)
            if msg.severity <= M.MAV_SEVERITY_ERROR:
                self.errors.append(msg.text)

    def command(self, cmd: int, *p: float, timeout: float = 3.0) -> int | None:
        """COMMAND_LONG as QGC sends it: the result within its 3 s ack timeout."""
        p = list(p) + [0.0] * (7 - len(p))
        self.m.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = self.pump(timeout, lambda a: a.command == cmd, "COMMAND_ACK")
        return None if ack is None else ack.result

    def command_int(self, cmd: int, frame: int, p: list[float], x: int, y: int, z: float):
        self.m.mav.command_int_send(1, 1, frame, cmd, 0, 0, *p, x, y, z)
        ack = self.pump(3.0, lambda a: a.command == cmd, "COMMAND_ACK")
        return None if ack is None else ack.result

    def set_mode(self, number: int) -> tuple[int | None, float | None]:
        """DO_SET_MODE, then the time until a heartbeat shows the mode (QGC re-sends after
        1.3 s without one)."""
        t = time.monotonic()
        result = self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        hb = self.pump(3.0, lambda h: h.custom_mode == number and h.get_srcComponent() == 1,
                       "HEARTBEAT")  # fmt: skip
        return result, None if hb is None else time.monotonic() - t


def request_message(g: Gcs, msg_id: int, name: str) -> tuple[int | None, float | None]:
    """REQUEST_MESSAGE: the ack, and how long until the message came (None if it did not)."""
    t = time.monotonic()
    result = g.command(M.MAV_CMD_REQUEST_MESSAGE, msg_id)
    got = None
    if result == M.MAV_RESULT_ACCEPTED:  # the message may come before the ack or after it
        if g.seen.get(name, 0.0) < t:
            g.pump(1.0, lambda m: True, name)
        got = None if g.seen.get(name, 0.0) < t else g.seen[name] - t
    return result, got


def download_params(g: Gcs) -> dict[str, float]:
    # FTP @PARAM/param.pck first (OpenFileRO), as QGC: it must be refused fast
    payload = bytearray(251)
    payload[3] = 4  # OpenFileRO
    path = b"@PARAM/param.pck"
    payload[4] = len(path)
    payload[12 : 12 + len(path)] = path
    t = time.monotonic()
    g.m.mav.file_transfer_protocol_send(0, 1, 1, payload)
    nak = g.pump(2.0, lambda m: m.payload[3] == 129, "FILE_TRANSFER_PROTOCOL")
    check("ftp_param_refused_fast", nak is not None and time.monotonic() - t < 1.0,
          "NAK" if nak else "no answer")  # fmt: skip
    values: dict[str, float] = {}
    count = [None]

    def take(m):
        count[0] = m.param_count
        values[m.param_id] = m.param_value
        g.param_types[m.param_id] = m.param_type
        return len(values) == m.param_count

    t = time.monotonic()
    g.m.mav.param_request_list_send(1, 1)
    done = g.pump(20.0, take, "PARAM_VALUE")
    check("parameters_complete", done is not None,
          f"{len(values)} of {count[0]} in {time.monotonic() - t:.1f} s")  # fmt: skip
    return values


def connect_checks(g: Gcs) -> dict[str, float]:
    hb = g.pump(10.0, lambda h: h.get_srcComponent() == 1, "HEARTBEAT")
    check("heartbeat", hb is not None)
    check("identity", hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and
          hb.type == M.MAV_TYPE_QUADROTOR, f"autopilot {hb.autopilot} type {hb.type}")  # fmt: skip
    # streams, each request 5 times, and the two intervals at 1 s
    for stream, rate in ((1, 2), (2, 2), (3, 2), (6, 3), (10, 10), (11, 10), (12, 3)):
        for _ in range(5):
            g.m.mav.request_data_stream_send(1, 1, stream, rate, 1)
    for mid in (M.MAVLINK_MSG_ID_HOME_POSITION, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE):
        r = g.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1_000_000)
        check(f"interval_{mid}", r == M.MAV_RESULT_ACCEPTED, f"result {r}")
    r, got = request_message(g, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION")
    check("autopilot_version", r == M.MAV_RESULT_ACCEPTED and got is not None and got < 1.0)
    av = [m for m in [g.m.messages.get("AUTOPILOT_VERSION")] if m is not None]
    if av:
        v = av[0].flight_sw_version
        major, minor, kind = v >> 24, (v >> 16) & 0xFF, v & 0xFF
        check("firmware_no_nag", kind == 0 and (major, minor) == (4, 6),
              f"{major}.{minor} type {kind}")  # fmt: skip
    for name, mid in (("available_modes", 435), ("component_metadata", 397)):
        t = time.monotonic()
        r, _ = request_message(g, mid, name.upper())
        check(f"{name}_answered", r is not None and r != M.MAV_RESULT_ACCEPTED and
              time.monotonic() - t < 1.0, f"result {r}")  # fmt: skip
    values = download_params(g)
    return values


def parameter_checks(p: dict[str, float]) -> None:
    names = ["RCMAP_ROLL", "RCMAP_PITCH", "RCMAP_THROTTLE", "RCMAP_YAW", "COMPASS_DEV_ID",
             "COMPASS_DEV_ID2", "COMPASS_DEV_ID3", "INS_ACCOFFS_X", "INS_ACCOFFS_Y",
             "INS_ACCOFFS_Z", "FLTMODE1", "FLTMODE2", "FLTMODE3", "FLTMODE4", "FLTMODE5",
             "FLTMODE6", "FLTMODE_CH", "COMPASS_DEC", "BATT_MONITOR", "FRAME_CLASS",
             "BATT_LOW_VOLT", "BATT_LOW_MAH", "BATT_CRT_VOLT", "BATT_CRT_MAH", "BATT_FS_LOW_ACT",
             "BATT_FS_CRT_ACT", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT", "FS_OPTIONS", "RTL_ALT",
             "PILOT_TKOFF_ALT", "WPNAV_SPEED", "BATT_CAPACITY", "DISARM_DELAY", "FRAME_TYPE",
             "ARMING_CHECK", "SYSID_MYGCS"]  # fmt: skip
    for ch in {int(p.get(n, 0)) for n in names[:4]} - {0}:
        names += [f"RC{ch}_MIN", f"RC{ch}_MAX", f"RC{ch}_TRIM"]
    for suffix in ("", "2", "3"):
        if p.get(f"COMPASS_DEV_ID{suffix}"):
            names.append(f"COMPASS_USE{suffix}")
            names += [f"COMPASS_OFS{suffix}_{a}" for a in "XYZ"]
    missing = [n for n in names if n not in p]
    check("no_missing_parameters", not missing, " ".join(missing))
    # "Setup required" rules
    check("frame_set", p.get("FRAME_CLASS", 0) != 0)
    mapped = [int(p.get(f"RCMAP_{a}", 0)) for a in ("ROLL", "PITCH", "THROTTLE", "YAW")]
    stock = all((p.get(f"RC{c}_MIN"), p.get(f"RC{c}_MAX"), p.get(f"RC{c}_TRIM")) ==
                (1100, 1900, 1500) for c in mapped if c)  # fmt: skip
    check("radio_calibrated", all(mapped) and not stock, f"RCMAP {mapped}")
    bad = [s for s in ("", "2", "3") if p.get(f"COMPASS_DEV_ID{s}") and p.get(f"COMPASS_USE{s}")
           and any(p.get(f"COMPASS_OFS{s}_{a}", 0) == 0 for a in "XYZ")]  # fmt: skip
    check("compass_calibrated", not bad, " ".join(bad))
    check("accel_calibrated", any(p.get(f"INS_ACCOFFS_{a}", 0) != 0 for a in "XYZ"))
    # ArduPilot's units, as QGC's 4.6 metadata shows them
    units = {"RTL_ALT": 1500, "LAND_SPEED": 50, "WPNAV_SPEED": 1000}
    for name, want in units.items():
        check(f"unit_{name}", p.get(name) == want, f"{p.get(name)} (want {want})")


def param_set_checks(g: Gcs, p: dict[str, float]) -> None:
    """QGC needs the PARAM_VALUE echo of a PARAM_SET (same name, type, value) within 1 s."""
    for name, value in (("WPNAV_SPEED", 800.0), ("FS_GCS_ENABLE", 1.0),
                        ("WPNAV_SPEED", p["WPNAV_SPEED"])):  # fmt: skip
        t = time.monotonic()
        kind = g.param_types[name]  # QGC sets with the type the list gave
        g.m.mav.param_set_send(1, 1, name.encode(), value, kind)
        echo = g.pump(1.0, lambda m, n=name: m.param_id == n, "PARAM_VALUE")
        ok = echo is not None and echo.param_value == value and echo.param_type == kind
        check(f"param_set_echo_{name}", ok and time.monotonic() - t < 1.0,
              "" if echo is None else f"{echo.param_value} type {echo.param_type}")  # fmt: skip
    g.m.mav.param_set_send(1, 1, b"FS_GCS_ENABLE", p["FS_GCS_ENABLE"],
                           g.param_types["FS_GCS_ENABLE"])  # fmt: skip
    g.pump(0.5)


def stream_checks(g: Gcs) -> None:
    # QGC re-requests its streams while BATTERY_STATUS or HOME_POSITION is 10 s unseen
    g.pump(10.0 - (time.monotonic() - g.t0)) if time.monotonic() - g.t0 < 10.0 else g.pump(0.5)
    for kind in ("BATTERY_STATUS", "HOME_POSITION", "SYS_STATUS", "EXTENDED_SYS_STATE",
                 "GLOBAL_POSITION_INT", "ATTITUDE", "GPS_RAW_INT", "MISSION_CURRENT"):  # fmt: skip
        check(f"stream_{kind}", kind in g.seen)
    bs = g.m.messages.get("BATTERY_STATUS")
    if bs is not None:
        check("battery_shown", 10000 < bs.voltages[0] < 13000 and bs.battery_remaining >= 0,
              f"{bs.voltages[0]} mV {bs.battery_remaining} %")  # fmt: skip
    ss = g.m.messages["SYS_STATUS"]
    bit = M.MAV_SYS_STATUS_PREARM_CHECK
    ready = bool(ss.onboard_control_sensors_present & ss.onboard_control_sensors_enabled
                 & ss.onboard_control_sensors_health & bit)  # fmt: skip
    check("ready_to_fly", ready)
    ext = g.m.messages["EXTENDED_SYS_STATE"]
    check("standby_on_ground", g.last_hb.system_status == M.MAV_STATE_STANDBY and
          ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND)  # fmt: skip


def download_checks(g: Gcs) -> None:
    for kind in (0, 1, 2):
        t = time.monotonic()
        g.m.mav.mission_request_list_send(1, 1, kind)
        count = g.pump(1.5, lambda m, k=kind: m.mission_type == k, "MISSION_COUNT")
        ok = count is not None
        slow = 0
        for seq in range(count.count if ok else 0):
            t_item = time.monotonic()
            g.m.mav.mission_request_int_send(1, 1, seq, kind)
            item = g.pump(0.25, lambda m, s=seq: m.seq == s, "MISSION_ITEM_INT")
            slow += item is None or time.monotonic() - t_item > 0.25
        if ok:
            g.m.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, kind)
        check(f"download_type_{kind}", ok and slow == 0,
              f"count {count.count if ok else None} in {time.monotonic() - t:.2f} s")  # fmt: skip


def upload_plan(g: Gcs, items: list[tuple]) -> int | None:
    """QGC's Plan upload: MISSION_COUNT, answer each request with MISSION_ITEM_INT."""
    g.m.mav.mission_count_send(1, 1, len(items), 0)
    while True:
        msg = g.pump(3.0, lambda m: m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT",
                                                    "MISSION_ACK"))  # fmt: skip
        if msg is None or msg.get_type() == "MISSION_ACK":
            return None if msg is None else msg.type
        frame, cmd, p1, x, y, z = items[msg.seq]
        yaw = math.nan if cmd in (16, 22) else 0.0  # QGC leaves a waypoint's yaw as it is
        g.m.mav.mission_item_int_send(1, 1, msg.seq, frame, cmd, 0, 1, p1, 0, 0, yaw, x, y, z,
                                      0)  # fmt: skip


def guided_actions(g: Gcs, params: dict[str, float]) -> None:
    home = g.m.messages["HOME_POSITION"]
    r, seen = g.set_mode(4)
    check("mode_guided", r == M.MAV_RESULT_ACCEPTED and seen is not None and seen < 1.3,
          f"heartbeat after {seen}")  # fmt: skip
    t = time.monotonic()
    r = g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    hb = g.pump(1.5, lambda h: h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "HEARTBEAT")
    check("arm_shown_within_1.5s", r == M.MAV_RESULT_ACCEPTED and hb is not None,
          f"{time.monotonic() - t:.2f} s")  # fmt: skip
    alt = max(5.0, params["PILOT_TKOFF_ALT"] / 100.0)
    r = g.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, alt)
    pos = g.pump(30.0, lambda m: m.relative_alt > (alt - 0.3) * 1000, "GLOBAL_POSITION_INT")
    check("takeoff", r == M.MAV_RESULT_ACCEPTED and pos is not None, f"to {alt} m")
    g.pump(1.2)
    check("flying_active", g.last_hb.system_status == M.MAV_STATE_ACTIVE and
          g.m.messages["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_IN_AIR)  # fmt: skip
    # Go to: DO_REPOSITION (frame GLOBAL, z AMSL now, yaw NaN), and the MISSION_ITEM go-to
    lat = home.latitude + round(8.0 / 111319.49 * 1e7)
    amsl = g.m.messages["GLOBAL_POSITION_INT"].alt / 1000.0
    r = g.command_int(M.MAV_CMD_DO_REPOSITION, M.MAV_FRAME_GLOBAL, [-1, 1, 0, math.nan], lat,
                      home.longitude, amsl)  # fmt: skip
    pos = g.pump(20.0, lambda m: abs(m.lat - lat) < 10, "GLOBAL_POSITION_INT")
    check("goto_reposition", r == M.MAV_RESULT_ACCEPTED and pos is not None)
    t = time.monotonic()
    g.m.mav.mission_item_int_send(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, 2, 1, 0, 0,
                                  0, math.nan, home.latitude, home.longitude, alt)  # fmt: skip
    ack = g.pump(1.5, lambda m: True, "MISSION_ACK")
    check("goto_mission_item", ack is not None and ack.type == M.MAV_MISSION_ACCEPTED,
          f"{time.monotonic() - t:.2f} s")  # fmt: skip
    g.pump(12.0, lambda m: abs(m.lat - home.latitude) < 10, "GLOBAL_POSITION_INT")
    # Change altitude: LOCAL_OFFSET_NED, mask 0xFFF8, z = -delta
    g.m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_OFFSET_NED, 0xFFF8, 0,
                                               0, -3.0, 0, 0, 0, 0, 0, 0, 0, 0)  # fmt: skip
    pos = g.pump(15.0, lambda m: m.relative_alt > (alt + 2.8) * 1000, "GLOBAL_POSITION_INT")
    check("change_altitude", pos is not None)
    r = g.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 3.0, -1)
    check("change_speed", r == M.MAV_RESULT_ACCEPTED, f"result {r}")
    r, seen = g.set_mode(17)  # Pause: BRAKE
    check("pause_brake", r == M.MAV_RESULT_ACCEPTED and seen is not None, f"result {r}")
    g.set_mode(4)
    r = g.command(M.MAV_CMD_CONDITION_YAW, 90, 30, 1, 0)  # set heading: east
    vfr = g.pump(15.0, lambda m: abs(m.heading - 90) <= 1, "VFR_HUD")
    check("set_heading", r == M.MAV_RESULT_ACCEPTED and vfr is not None, f"result {r}")
    # Mission in the air: upload, then mode AUTO
    per_m = 1.0 / 111319.49
    plan = [
        (0, 16, 0, home.latitude, home.longitude, home.altitude / 1000.0),
        (3, 22, 0, 0, 0, alt),
        (3, 16, 0, home.latitude + round(6 * per_m * 1e7), home.longitude, alt),
        (3, 20, 0, 0, 0, 0),
    ]
    result = upload_plan(g, plan)
    check("plan_upload", result == M.MAV_MISSION_ACCEPTED, f"ack {result}")
    r, seen = g.set_mode(3)
    check("mode_auto_in_air", r == M.MAV_RESULT_ACCEPTED and seen is not None)
    reached = g.pump(60.0, lambda m: m.seq == 3, "MISSION_ITEM_REACHED")
    hb = g.pump(30.0, lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "HEARTBEAT")
    check("mission_flown_and_landed", reached is not None and hb is not None)
    # Mission start on the ground: GUIDED, arm, MISSION_START
    g.set_mode(4)
    g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    r = g.command(M.MAV_CMD_MISSION_START, 0, 0)
    pos = g.pump(30.0, lambda m: m.relative_alt > 3000, "GLOBAL_POSITION_INT")
    check("mission_start_on_ground", r == M.MAV_RESULT_ACCEPTED and pos is not None, f"r {r}")
    r, seen = g.set_mode(6)  # RTL, then LAND on the way
    check("rtl", r == M.MAV_RESULT_ACCEPTED and seen is not None)
    g.pump(2.0)
    r = g.command(M.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan, 0, 0, 0)
    hb = g.pump(60.0, lambda h: not h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED, "HEARTBEAT")
    check("land_and_disarm", r == M.MAV_RESULT_ACCEPTED and hb is not None)


def main(port: int) -> int:
    g = Gcs(port)
    params = connect_checks(g)
    parameter_checks(params)
    param_set_checks(g, params)
    stream_checks(g)
    download_checks(g)
    check("no_error_texts_at_connect", not g.errors, "; ".join(g.errors))
    guided_actions(g, params)
    gaps = [b - a for a, b in zip(g.heartbeats, g.heartbeats[1:], strict=False)]
    check("never_communication_lost", max(gaps, default=0.0) < 3.5,
          f"longest heartbeat gap {max(gaps, default=0.0):.2f} s")  # fmt: skip
    check("no_error_texts", not g.errors, "; ".join(g.errors))
    print(f"DONE {len(failures)} failed: {' '.join(failures)}", flush=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1])))
