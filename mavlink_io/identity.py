"""Who the vehicle says it is: ArduCopter identity, mode numbers and capabilities.

pymavlink, MAVProxy and MAVSDK all read ArduCopter custom-mode numbers when the heartbeat says
MAV_AUTOPILOT_ARDUPILOTMEGA and MAV_TYPE_QUADROTOR with CUSTOM_MODE_ENABLED in base_mode, so
one identity is understood the same way by all three.
"""

from __future__ import annotations

from importlib import metadata

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.mode import Mode

COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1: QGroundControl makes vehicles only for this id
AUTOPILOT = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
VEHICLE_TYPE = mavlink.MAV_TYPE_QUADROTOR

# The modes this vehicle has carry ArduCopter's numbers (autopilot.mode.Mode); the ArduCopter
# modes it does not have are named in refusals.
MODE_BY_NUMBER = {int(m): m for m in Mode}
OTHER_COPTER_MODES = {
    1: "ACRO",
    7: "CIRCLE",
    8: "POSITION",
    11: "DRIFT",
    13: "SPORT",
    14: "FLIP",
    15: "AUTOTUNE",
    18: "THROW",
    19: "AVOID_ADSB",
    20: "GUIDED_NOGPS",
    21: "SMART_RTL",
    22: "FLOWHOLD",
    23: "FOLLOW",
    24: "ZIGZAG",
    25: "SYSTEMID",
    26: "AUTOROTATE",
    27: "AUTO_RTL",
    28: "TURTLE",
}

# Only what the vehicle really does.
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST  # ints travel as cast floats
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT  # the mission is read as MISSION_ITEM_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
)


def package_version() -> str:
    """quad-sitl's version, from its installed metadata: pyproject.toml is the one source."""
    try:
        return metadata.version("quad-sitl")
    except metadata.PackageNotFoundError:  # run from a tree that was never installed
        return "0.0.0"


# The ArduCopter version whose behaviour and parameter set this vehicle follows: a
# compatibility level for ground stations (QGroundControl picks its ArduCopter 4.6 metadata by
# it), not a claim to be ArduPilot. Type DEV: an OFFICIAL version older than the current
# stable makes QGroundControl ask for a firmware update.
COMPATIBLE_VERSION = (4, 6, 0)
FIRMWARE_TYPE_DEV = 0


def flight_sw_version() -> int:
    major, minor, patch = COMPATIBLE_VERSION
    return (major << 24) | (minor << 16) | (patch << 8) | FIRMWARE_TYPE_DEV


def package_version_number() -> int:
    """quad-sitl's own version in AUTOPILOT_VERSION's encoding (major, minor, patch, 0)."""
    parts = [int(p) if p.isdigit() else 0 for p in package_version().split(".")[:3]]
    major, minor, patch = [*parts, 0, 0, 0][:3]
    return (major << 24) | (minor << 16) | (patch << 8)


def mode_name(number: int) -> str:
    if number in MODE_BY_NUMBER:
        return MODE_BY_NUMBER[number].name
    return OTHER_COPTER_MODES.get(number, f"mode {number}")
