"""PX4's identity: MAV_AUTOPILOT_PX4, its custom-mode encoding and the modes this vehicle has.

PX4 packs its mode into HEARTBEAT's custom_mode as main mode (byte 2) and sub-mode (byte 3):
AUTO (4) has READY, TAKEOFF, LOITER (Hold), MISSION, RTL and LAND. MAVSDK, QGroundControl
and pymavlink read these when the heartbeat says MAV_AUTOPILOT_PX4.
"""

from __future__ import annotations

import enum

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.mode import Mode

M = mavlink
AUTOPILOT = M.MAV_AUTOPILOT_PX4
VEHICLE_TYPE = M.MAV_TYPE_QUADROTOR
# PX4 v1.16 SITL advertises 59647; less FTP (none here) and FLIGHT_TERMINATION (no such action).
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
COMPATIBLE_VERSION = (1, 16, 0)  # the PX4 whose behaviour is followed, type DEV (not a claim)

# SYS_STATUS's sensor words as PX4 v1.16's stream fills them from its health report
# (streams/SYS_STATUS.hpp): a component PX4 has is present, enabled and healthy; one it
# checks and this frame lacks (airspeed, ESC telemetry, a parachute) is healthy only; what its
# report has no component for (rate, yaw and altitude control, the geofence) is no bit at all.
# The pilot's input (RC_RECEIVER) and the battery follow the vehicle (``Px4.sensor_words``).
SENSORS_PRESENT = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL  # PX4's local position estimate
)
# No onboard log is written, so LOGGING is not present, as PX4's once its logger stops.
HEALTHY_ABSENT = (
    M.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION  # PX4's attitude estimate, also AHRS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_LOGGING
)
EXTENDED = (0, 0, M.MAV_SYS_STATUS_RECOVERY_SYSTEM)  # present, enabled, health: no parachute

CUSTOM = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PILOT_FLAGS = CUSTOM | M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
AUTO_FLAGS = (CUSTOM | M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
              | M.MAV_MODE_FLAG_STABILIZE_ENABLED)  # fmt: skip
OFFBOARD_FLAGS = CUSTOM | M.MAV_MODE_FLAG_STABILIZE_ENABLED


class Px4Mode(enum.Enum):
    """PX4's modes this vehicle has: (main mode, sub-mode, the mode of ``autopilot/`` that
    flies it, the name PX4 says it by)."""

    MANUAL = (1, 0, Mode.STABILIZE, "Manual")
    ALTCTL = (2, 0, Mode.ALT_HOLD, "Altitude")
    POSCTL = (3, 0, Mode.LOITER, "Position")
    READY = (4, 1, Mode.GUIDED, "Hold")
    TAKEOFF = (4, 2, Mode.GUIDED, "Takeoff")
    HOLD = (4, 3, Mode.GUIDED, "Hold")  # AUTO.LOITER
    MISSION = (4, 4, Mode.AUTO, "Mission")
    RTL = (4, 5, Mode.RTL, "Return")
    LAND = (4, 6, Mode.LAND, "Land")
    FOLLOW = (4, 8, Mode.GUIDED, "Follow target")  # AUTO.FOLLOW_TARGET
    OFFBOARD = (6, 0, Mode.GUIDED, "Offboard")
    STABILIZED = (7, 0, Mode.STABILIZE, "Stabilized")

    def __init__(self, main: int, sub: int, flies: Mode, title: str) -> None:
        self.main, self.sub, self.flies, self.title = main, sub, flies, title

    @property
    def custom_mode(self) -> int:
        return (self.main << 16) | (self.sub << 24)

    @property
    def pilot(self) -> bool:
        return self.main in (1, 2, 3, 7)

    def base_mode(self, armed: bool) -> int:
        flags = PILOT_FLAGS if self.pilot else OFFBOARD_FLAGS if self.main == 6 else AUTO_FLAGS
        return flags | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)


BY_CUSTOM = {m.custom_mode: m for m in Px4Mode}
OTHER_MAIN = {5: "Acro", 8: "Rattitude"}
OTHER_AUTO = {7: "Return to ground station", 9: "Precision land",
              10: "VTOL takeoff"}  # fmt: skip
# What a mode of the flight controller shows as when it was not asked for by PX4's name (a
# failsafe's RTL or LAND, the fence's BRAKE).
SHOWN_AS = {Mode.STABILIZE: Px4Mode.STABILIZED, Mode.ALT_HOLD: Px4Mode.ALTCTL,
            Mode.LOITER: Px4Mode.POSCTL, Mode.POSHOLD: Px4Mode.POSCTL,
            Mode.GUIDED: Px4Mode.HOLD, Mode.BRAKE: Px4Mode.HOLD, Mode.AUTO: Px4Mode.MISSION,
            Mode.RTL: Px4Mode.RTL, Mode.LAND: Px4Mode.LAND}  # fmt: skip


def mode_title(custom_mode: int) -> str:
    """PX4's name for ``custom_mode``, for refusals."""
    known = BY_CUSTOM.get(custom_mode)
    if known is not None:
        return known.title
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    if main == 4:
        return OTHER_AUTO.get(sub, f"auto sub-mode {sub}")
    return OTHER_MAIN.get(main, f"mode {main}")


def flight_sw_version() -> int:
    major, minor, patch = COMPATIBLE_VERSION
    return (major << 24) | (minor << 16) | (patch << 8)  # FIRMWARE_VERSION_TYPE_DEV 0
