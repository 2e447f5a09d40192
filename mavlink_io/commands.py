"""COMMAND_LONG, COMMAND_INT and SET_MODE: each gets exactly one COMMAND_ACK.

A repeat (confirmation > 0) of a command already answered in the last few seconds, with the
same parameters, gets the same result again without being run twice: clients retry after
0.5 s, so a slow ack must not turn "arm" into "arm, then refuse because already armed". The
window is on the wall clock, the one clients retry by: at --speedup 100 their 0.5 s is 50 s
of the vehicle's.
NaN is accepted where MAVLink gives it a meaning ("keep the current value": yaw in LAND and
DO_REPOSITION, lat/lon in LAND); elsewhere a non-finite parameter is DENIED.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.flight import FORCE_CODE, Mode
from quad_sitl.autopilot.mode_auto import yaw_target
from quad_sitl.mavlink_io import frames, identity
from quad_sitl.mavlink_io.telemetry import DEFAULT_RATES_HZ

M = mavlink
ACCEPTED = M.MAV_RESULT_ACCEPTED
TEMP_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
DENIED = M.MAV_RESULT_DENIED
UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
FAILED = M.MAV_RESULT_FAILED
REPEAT_WINDOW_S = 5.0  # wall s
GLOBAL_FRAMES_AMSL = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT}
GLOBAL_FRAMES_RELATIVE = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}


class Command:
    """The fields of COMMAND_LONG and COMMAND_INT in one shape (x, y as degrees for INT)."""

    def __init__(self, msg, is_int: bool) -> None:
        self.command = msg.command
        self.confirmation = 0 if is_int else msg.confirmation
        self.frame = msg.frame if is_int else M.MAV_FRAME_GLOBAL_RELATIVE_ALT
        self.is_int = is_int
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        if is_int:
            p += [msg.x * 1e-7, msg.y * 1e-7, msg.z]  # COMMAND_INT: x, y in degE7
        else:
            p += [msg.param5, msg.param6, msg.param7]
        self.p = [float(v) for v in p]
        self.key = (msg.get_srcSystem(), msg.get_srcComponent(), self.command)


def on_command_long(vehicle, link, msg) -> None:
    _run(vehicle, link, msg, Command(msg, is_int=False))


def on_command_int(vehicle, link, msg) -> None:
    _run(vehicle, link, msg, Command(msg, is_int=True))


def on_set_mode(vehicle, link, msg) -> None:
    """The SET_MODE message; acked like ArduPilot, as COMMAND_ACK for command 11."""
    if vehicle.px4 is not None:
        result, text = vehicle.px4.set_mode(msg.base_mode, msg.custom_mode)
    else:
        result, text = _set_mode(vehicle, msg.base_mode, msg.custom_mode)
    _ack(vehicle, link, msg, M.MAVLINK_MSG_ID_SET_MODE, result, text)


def same_params(a, b) -> bool:
    """The same parameters, NaN matching NaN: MAVSDK and QGroundControl send "no value" as
    NaN (a takeoff's yaw), and a retry of such a command is the same command."""
    return len(a) == len(b) and all(
        x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True)
    )


def _run(vehicle, link, msg, cmd: Command) -> None:
    now = vehicle.wall_clock()
    cached = vehicle.command_cache.get(cmd.key)
    if (
        cached is not None
        and cmd.confirmation > 0
        and same_params(cached[0], cmd.p)
        and now - cached[2] < REPEAT_WINDOW_S
    ):
        _ack(vehicle, link, msg, cmd.command, cached[1], None)
        return
    handler = HANDLERS.get(cmd.command)
    px4 = None if vehicle.px4 is None else vehicle.px4.on_command(cmd)
    if px4 is not None:  # the PX4 personality reads this command its own way
        result, text = px4
    elif handler is None:
        result, text = UNSUPPORTED, None
    else:
        result, text = handler(vehicle, link, cmd)
    vehicle.command_cache[cmd.key] = (tuple(cmd.p), result, now)
    if len(vehicle.command_cache) > 256:
        vehicle.command_cache.clear()
    if result != ACCEPTED:
        vehicle.counters["refused_commands"] += 1
    _ack(vehicle, link, msg, cmd.command, result, text)


def _ack(vehicle, link, msg, command: int, result: int, text: str | None) -> None:
    ack = vehicle._builder.command_ack_encode(
        command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
    )
    vehicle.send(link, ack)
    if text:
        vehicle.statustext(text, "warning" if result != ACCEPTED else "info")


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


# --- handlers: (vehicle, link, cmd) -> (MAV_RESULT, text for a STATUSTEXT or None) ----------


def _arm_disarm(vehicle, link, cmd):
    arm, code = cmd.p[0], cmd.p[1]
    if not _finite(arm, code) or arm not in (0.0, 1.0):
        return DENIED, "Arm: param1 must be 1 (arm) or 0 (disarm)"
    force = round(code) == FORCE_CODE
    fc = vehicle.fc
    ok, reason = fc.arm(force) if arm == 1.0 else fc.disarm(force)
    return (ACCEPTED, None) if ok else (FAILED, reason)


def _takeoff(vehicle, link, cmd):
    alt = cmd.p[6]
    if not _finite(alt):
        return DENIED, "Takeoff: altitude (param7) must be a finite number"
    ok, reason = vehicle.fc.takeoff(alt)
    return (ACCEPTED, None) if ok else (FAILED, reason)


def _land(vehicle, link, cmd):
    # param4 yaw and param5/6 position: NaN or 0 mean "here, as is"; the vehicle lands here.
    vehicle.fc.set_mode(Mode.LAND)
    return ACCEPTED, None


def _rtl(vehicle, link, cmd):
    vehicle.fc.set_mode(Mode.RTL)
    return ACCEPTED, None


def _do_set_mode(vehicle, link, cmd):
    if not _finite(cmd.p[0], cmd.p[1]):
        return DENIED, "Mode: base and custom mode must be numbers"
    return _set_mode(vehicle, int(cmd.p[0]), int(cmd.p[1]))


def _set_mode(vehicle, base_mode: int, custom_mode: int):
    if not base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return DENIED, "Mode: only custom (ArduCopter) modes are supported"
    mode = identity.MODE_BY_NUMBER.get(custom_mode)
    if mode is None:
        return DENIED, f"Mode {identity.mode_name(custom_mode)} not available"
    ok, reason = vehicle.fc.set_mode(mode)
    if ok:
        vehicle.state_changed()  # clients confirm by the heartbeat: send it now
    return (ACCEPTED, None) if ok else (FAILED, reason)


def _reposition(vehicle, link, cmd):
    fc = vehicle.fc
    yaw, lat, lon, alt = cmd.p[3], cmd.p[4], cmd.p[5], cmd.p[6]  # yaw in rad, as MAVSDK sends
    flags = int(cmd.p[1]) if math.isfinite(cmd.p[1]) else 0
    if not _finite(lat, lon, alt):
        return DENIED, "Reposition: latitude, longitude and altitude must be numbers"
    if cmd.frame in GLOBAL_FRAMES_AMSL:
        rel_alt = alt - vehicle.home.alt
    elif cmd.frame in GLOBAL_FRAMES_RELATIVE:
        rel_alt = alt
    else:
        return DENIED, f"Reposition: frame {cmd.frame} not supported"
    if fc.mode is not Mode.GUIDED:
        if not flags & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
            return DENIED, "Reposition: needs GUIDED"
        if not (fc.armed and fc.flying):
            return TEMP_REJECTED, "Reposition: take off first"
        fc.set_mode(Mode.GUIDED)
    x = fc.state
    if lat == 0.0 and lon == 0.0:  # "here", as ArduPilot reads it
        north, east = x[0], -x[1]
    else:
        north, east, _ = vehicle.home.ned(lat, lon, vehicle.home.alt)
    psi = None if not math.isfinite(yaw) else frames.wrap_pi(-yaw)
    ok, reason = fc.goto(north, -east, rel_alt, psi)
    return (ACCEPTED, None) if ok else (TEMP_REJECTED, reason)


def _reboot(vehicle, link, cmd):
    """param1 = 1 reboots the autopilot; shutdown and other components are not supported."""
    if cmd.p[0] != 1.0:
        return UNSUPPORTED, "Reboot: only param1 = 1 (reboot autopilot) is supported"
    ok, reason = vehicle.fc.reboot()
    if ok:
        vehicle.rebooted()
    return (ACCEPTED, None) if ok else (DENIED, reason)


def _message_id(value: float) -> int | None:
    if not math.isfinite(value) or value != int(value) or not 0 <= value < 2**24:
        return None
    return int(value)


def _set_message_interval(vehicle, link, cmd):
    mid, interval_us = _message_id(cmd.p[0]), cmd.p[1]
    if mid is None or not math.isfinite(interval_us):
        return DENIED, "Message interval: bad message id or interval"
    if mid not in vehicle.telemetry.builders:
        return UNSUPPORTED, None
    if interval_us == -1:
        vehicle.set_interval(link, mid, 0.0)
    elif interval_us == 0:
        hz = DEFAULT_RATES_HZ[mid]
        vehicle.set_interval(link, mid, 1.0 / hz if hz > 0 else 0.0)
    elif interval_us > 0:
        vehicle.set_interval(link, mid, interval_us * 1e-6)
    else:
        return DENIED, "Message interval: interval must be -1, 0 or positive"
    return ACCEPTED, None


def _request_message(vehicle, link, cmd):
    mid = _message_id(cmd.p[0])
    if mid is None:
        return DENIED, "Request message: bad message id"
    builder = vehicle.telemetry.builders.get(mid)
    if builder is None:
        return UNSUPPORTED, None  # at once: clients otherwise retry for seconds
    vehicle.send(link, builder())
    return ACCEPTED, None


def _autopilot_capabilities(vehicle, link, cmd):
    vehicle.send(link, vehicle.telemetry.autopilot_version())
    return ACCEPTED, None


def _get_home(vehicle, link, cmd):
    vehicle.send(link, vehicle.telemetry.home_position())
    return ACCEPTED, None


def _mission_start(vehicle, link, cmd):
    """MISSION_START (params 1, 2: first and last item, 0 for the whole mission): AUTO from
    the first item. On the ground and armed this takes off, as ArduCopter's (auto-armed)."""
    first, last = cmd.p[0], cmd.p[1]
    if not _finite(first, last) or first < 0 or last < 0:
        return DENIED, "Mission start: first and last item must be 0 or item numbers"
    if last not in (0.0, float(len(vehicle.fc.mission.items))):
        return UNSUPPORTED, "Mission start: only the whole mission (last item 0) is supported"
    fc = vehicle.fc
    if not fc.mission.items:
        return FAILED, "Mission start: no mission"
    if first > 0:
        refusal = vehicle.missions.set_current(int(first), reset=True)
        if refusal:
            return DENIED, refusal
    elif fc.mode is not Mode.AUTO:
        fc.mission.restart()
    if fc.mode is not Mode.AUTO:
        ok, reason = fc.set_mode(Mode.AUTO)
        if not ok:
            return FAILED, reason
        vehicle.state_changed()
    return ACCEPTED, None


def _set_mission_current(vehicle, link, cmd):
    """DO_SET_MISSION_CURRENT: param1 the item (-1: keep it), param2 1 resets the mission's
    jump counters and progress, as MAVLink 2's definition."""
    seq, reset = cmd.p[0], cmd.p[1]
    if not _finite(seq, reset) or seq != int(seq):
        return DENIED, "Set mission current: param1 must be an item number"
    fc = vehicle.fc
    # -1 keeps the item; another is the wire's number (PX4's has no home at item 0)
    seq = fc.mission.current if seq == -1 else vehicle.missions.mission_seq(int(seq))
    refusal = vehicle.missions.set_current(int(seq), reset=reset == 1)
    return (ACCEPTED, None) if refusal is None else (DENIED, refusal)


def _change_speed(vehicle, link, cmd):
    """DO_CHANGE_SPEED: param1 the speed type (0/1 ground or air, 2 climb, 3 descent),
    param2 m/s (-1 or 0 keeps the current one). In GUIDED and AUTO, as ArduCopter."""
    kind, speed = cmd.p[0], cmd.p[1]
    if not _finite(kind, speed) or kind not in (0, 1, 2, 3):
        return DENIED, "Change speed: param1 must be 0-3 and param2 a speed in m/s"
    fc = vehicle.fc
    if fc.mode is Mode.AUTO:
        fc.auto.change_speed(int(kind), speed)
        return ACCEPTED, None
    if fc.mode is Mode.GUIDED:
        if speed <= 0:
            return ACCEPTED, None
        ok, reason = fc.guided.change_speed(speed, int(kind))
        return (ACCEPTED, None) if ok else (DENIED, reason)
    return TEMP_REJECTED, f"Change speed: needs GUIDED or AUTO, not {fc.mode.name}"


def _condition_yaw(vehicle, link, cmd):
    """CONDITION_YAW in GUIDED: param1 deg, param2 deg/s (0: as fast as the attitude loop
    turns), param3 direction (-1 counter-clockwise), param4 1 relative."""
    angle, rate, direction, relative = cmd.p[0], cmd.p[1], cmd.p[2], cmd.p[3]
    if not _finite(angle, rate, direction, relative) or not -360.0 <= angle <= 360.0:
        return DENIED, "Condition yaw: param1 must be an angle in degrees"
    fc = vehicle.fc
    if fc.mode is not Mode.GUIDED or not (fc.armed and fc.flying):
        return FAILED, "Condition yaw: needs GUIDED and flying"
    target = yaw_target(angle, direction, relative, fc.state[5])
    ok, reason = fc.guided.set_heading(target, math.radians(max(rate, 0.0)))
    return (ACCEPTED, None) if ok else (FAILED, reason)


def _set_home(vehicle, link, cmd):
    """DO_SET_HOME: param1 1 here, else lat, lon, alt (AMSL; frame GLOBAL, as ArduPilot)."""
    fc = vehicle.fc
    if cmd.p[0] == 1.0:
        x = fc.state
        fc.home = (x[0], x[1], x[2])
    else:
        lat, lon, alt = cmd.p[4], cmd.p[5], cmd.p[6]
        if not _finite(lat, lon, alt) or not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return DENIED, "Set home: latitude, longitude and altitude must be valid numbers"
        if lat == 0.0 and lon == 0.0:
            return DENIED, "Set home: latitude 0, longitude 0 is not a home"
        # COMMAND_LONG's altitude is AMSL (ArduPilot reads DO_SET_HOME in MAV_FRAME_GLOBAL);
        # COMMAND_INT's is in the frame it names.
        if cmd.is_int and cmd.frame in GLOBAL_FRAMES_RELATIVE:
            alt += vehicle.home.alt + fc.home[2]
        fc.home = vehicle.home.to_local(lat, lon, alt)
    vehicle.send(link, vehicle.telemetry.home_position())
    return ACCEPTED, None


HANDLERS = {
    M.MAV_CMD_MISSION_START: _mission_start,
    M.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
    M.MAV_CMD_DO_CHANGE_SPEED: _change_speed,
    M.MAV_CMD_CONDITION_YAW: _condition_yaw,
    M.MAV_CMD_DO_SET_HOME: _set_home,
    M.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    M.MAV_CMD_NAV_TAKEOFF: _takeoff,
    M.MAV_CMD_NAV_LAND: _land,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: _rtl,
    M.MAV_CMD_DO_SET_MODE: _do_set_mode,
    M.MAV_CMD_DO_REPOSITION: _reposition,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    M.MAV_CMD_REQUEST_MESSAGE: _request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _autopilot_capabilities,
    M.MAV_CMD_GET_HOME_POSITION: _get_home,
    M.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: _reboot,
}
