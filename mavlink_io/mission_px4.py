"""Mission items as PX4 v1.16 takes them (its ``mavlink_mission.cpp``): which commands each
frame may carry, and NaN as "unused".

A global frame carries the commands with a position; MAV_FRAME_MISSION the ones without
(DO_JUMP, DO_CHANGE_SPEED, NAV_RETURN_TO_LAUNCH, the conditions...); any other frame is
UNSUPPORTED_FRAME, and a command a frame does not carry UNSUPPORTED. What PX4 accepts and
this vehicle does not fly is still refused by the shared checks (``autopilot/mission.py``).
"""

from __future__ import annotations

from dataclasses import replace

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.mission import FENCE, MISSION, NAV_COMMANDS, RALLY, Item

M = mavlink
GLOBAL = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
          M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}  # fmt: skip
WITH_POSITION = {
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME,
    M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LOITER_TO_ALT, M.MAV_CMD_NAV_ROI,
    M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_NAV_VTOL_TAKEOFF,
    M.MAV_CMD_NAV_VTOL_LAND, M.MAV_CMD_CONDITION_GATE, M.MAV_CMD_NAV_FENCE_RETURN_POINT,
    M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
    M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
    M.MAV_CMD_NAV_RALLY_POINT,
}  # fmt: skip
WITHOUT_POSITION = {
    M.MAV_CMD_DO_JUMP, M.MAV_CMD_NAV_ROI, M.MAV_CMD_DO_SET_ROI, M.MAV_CMD_DO_WINCH,
    M.MAV_CMD_DO_GRIPPER, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_HOME,
    M.MAV_CMD_DO_LAND_START, M.MAV_CMD_DO_TRIGGER_CONTROL, M.MAV_CMD_DO_DIGICAM_CONTROL,
    M.MAV_CMD_DO_MOUNT_CONFIGURE, M.MAV_CMD_DO_MOUNT_CONTROL, M.MAV_CMD_IMAGE_START_CAPTURE,
    M.MAV_CMD_IMAGE_STOP_CAPTURE, M.MAV_CMD_VIDEO_START_CAPTURE, M.MAV_CMD_VIDEO_STOP_CAPTURE,
    M.MAV_CMD_DO_CONTROL_VIDEO, M.MAV_CMD_DO_SET_CAM_TRIGG_DIST, M.MAV_CMD_OBLIQUE_SURVEY,
    M.MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL, M.MAV_CMD_SET_CAMERA_MODE,
    M.MAV_CMD_DO_VTOL_TRANSITION, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    M.MAV_CMD_DO_SET_ROI_WPNEXT_OFFSET, M.MAV_CMD_DO_SET_ROI_NONE, M.MAV_CMD_CONDITION_DELAY,
    M.MAV_CMD_CONDITION_DISTANCE, M.MAV_CMD_DO_SET_ACTUATOR,
}  # fmt: skip


def refusal(item: Item, kind: int) -> tuple[int, str] | None:
    """(MAV_MISSION_RESULT, why) where PX4 refuses ``item`` of list ``kind``, else None."""
    if kind not in (MISSION, FENCE, RALLY):
        return None
    if item.frame in GLOBAL:
        if item.command not in WITH_POSITION:
            return M.MAV_MISSION_UNSUPPORTED, f"command {item.command} has no position"
        return None
    if item.frame == M.MAV_FRAME_MISSION:
        if item.command not in WITHOUT_POSITION:
            return M.MAV_MISSION_UNSUPPORTED, f"command {item.command} needs a global frame"
        return None
    return M.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {item.frame} is not supported"


def unused_as_zero(it: Item) -> Item:
    """NaN in a field the command does not use is "unused" to PX4 (MAVSDK sends the yaw of a
    waypoint, DO_CHANGE_SPEED and the final RTL so): stored as 0, where ArduPilot refuses NaN
    anywhere. A waypoint's position is used: NaN there is still refused."""
    fields = ["param1", "param2", "param3", "param4"]
    if it.command not in NAV_COMMANDS or it.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        fields += ["x", "y", "z"]
    return replace(it, **{f: 0.0 for f in fields if getattr(it, f) != getattr(it, f)})
