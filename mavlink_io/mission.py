"""The mission protocol, as far as a vehicle that flies setpoints and no missions needs it.

Ground stations ask for the mission when they connect. QGroundControl does so on every
connect; a vehicle that stays silent costs it about 10 s (a 1.5 s timeout, six retries) and
a "mission request list failed" error. So the vehicle answers as ArduPilot does with an
empty mission: the list has one item, home, at sequence 0 (MAV_CMD_NAV_WAYPOINT in
MAV_FRAME_GLOBAL, altitude above mean sea level). The geofence and rally lists are empty;
``identity.CAPABILITIES`` does not claim them, so clients do not ask.

Uploads are refused with MISSION_ACK MAV_MISSION_UNSUPPORTED and a STATUSTEXT saying why, so
a client reports a clear error rather than timing out. Uploading nothing and clearing are
accepted: they leave what there is, home. Every reply goes to the link and the component
that asked.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
MISSION, FENCE, RALLY, ALL = (
    M.MAV_MISSION_TYPE_MISSION,
    M.MAV_MISSION_TYPE_FENCE,
    M.MAV_MISSION_TYPE_RALLY,
    M.MAV_MISSION_TYPE_ALL,
)
LISTS = (MISSION, FENCE, RALLY)  # the mission types a vehicle holds; ALL only clears
NO_UPLOADS = "Missions not supported: fly GUIDED with setpoints or commands"


def on_request_list(vehicle, link, msg) -> None:
    """MISSION_REQUEST_LIST: MISSION_COUNT, 1 for the mission (home), 0 for fence and rally."""
    kind = msg.mission_type
    if kind not in LISTS:
        _ack(vehicle, link, msg, M.MAV_MISSION_UNSUPPORTED)
        return
    count = 1 if kind == MISSION else 0
    reply = vehicle._builder.mission_count_encode(
        msg.get_srcSystem(), msg.get_srcComponent(), count, kind
    )
    vehicle.send(link, reply)


def on_request_int(vehicle, link, msg) -> None:
    """MISSION_REQUEST_INT: the item as MISSION_ITEM_INT (lat, lon in 1e-7 degrees)."""
    _send_item(vehicle, link, msg, as_int=True)


def on_request(vehicle, link, msg) -> None:
    """MISSION_REQUEST (deprecated, still sent by older clients): the item as MISSION_ITEM."""
    _send_item(vehicle, link, msg, as_int=False)


def on_count(vehicle, link, msg) -> None:
    """MISSION_COUNT starts an upload: refused, unless it uploads nothing."""
    if msg.mission_type in LISTS and msg.count == 0:
        _ack(vehicle, link, msg, M.MAV_MISSION_ACCEPTED)
        return
    _ack(vehicle, link, msg, M.MAV_MISSION_UNSUPPORTED)
    if msg.mission_type in LISTS:
        vehicle.statustext(NO_UPLOADS, "warning", link)


def on_item(vehicle, link, msg) -> None:
    """MISSION_ITEM(_INT) outside an upload (none is ever in progress): refused."""
    _ack(vehicle, link, msg, M.MAV_MISSION_UNSUPPORTED)


def on_clear_all(vehicle, link, msg) -> None:
    """MISSION_CLEAR_ALL: nothing to clear but home, which stays, as in ArduPilot."""
    if msg.mission_type not in (*LISTS, ALL):
        _ack(vehicle, link, msg, M.MAV_MISSION_UNSUPPORTED)
    else:
        _ack(vehicle, link, msg, M.MAV_MISSION_ACCEPTED)


def _send_item(vehicle, link, msg, as_int: bool) -> None:
    if msg.mission_type != MISSION or msg.seq != 0:
        _ack(vehicle, link, msg, M.MAV_MISSION_INVALID_SEQUENCE)
        return
    h = vehicle.home
    lat, lon = (round(h.lat * 1e7), round(h.lon * 1e7)) if as_int else (h.lat, h.lon)
    encode = (
        vehicle._builder.mission_item_int_encode if as_int else vehicle._builder.mission_item_encode
    )
    reply = encode(
        msg.get_srcSystem(),
        msg.get_srcComponent(),
        0,  # seq
        M.MAV_FRAME_GLOBAL,
        M.MAV_CMD_NAV_WAYPOINT,
        0,  # current
        1,  # autocontinue
        0.0,
        0.0,
        0.0,
        0.0,
        lat,
        lon,
        h.alt,
        MISSION,
    )
    vehicle.send(link, reply)


def _ack(vehicle, link, msg, result: int) -> None:
    kind = getattr(msg, "mission_type", MISSION)
    ack = vehicle._builder.mission_ack_encode(
        msg.get_srcSystem(), msg.get_srcComponent(), result, kind
    )
    vehicle.send(link, ack)
