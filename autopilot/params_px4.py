"""PX4's parameters, for the PX4 personality (``quad-sitl run --autopilot px4``).

Names, units, types and defaults are PX4 v1.16.0's (its firmware defaults, not its SITL
start-up's, which stretches the link timeouts by the speed factor: this vehicle counts both
clocks instead). Each one is stored in the ``ParameterSet`` like any other; what the vehicle
acts on is computed from them by ``derive``: the flight code reads ArduCopter's names
(``params_copter.py``), and ``derive`` says, in one place, which of those each PX4 parameter
drives and in what unit. A PX4 parameter whose PX4 meaning this vehicle does not fly says so
in its description (stored only).

PX4's actions that this vehicle has no equivalent of (flight termination, disarm in the air)
are outside the ranges, or refused by ``derive``, so that setting one is refused with a reason
instead of flying something else.
"""

from __future__ import annotations

from collections.abc import Mapping

from quad_sitl.autopilot.param_spec import ParameterError, ParamSpec
from quad_sitl.autopilot.param_spec import p as _p

LINK_ACTIONS = "0 disabled, 1 Hold, 2 Return, 3 Land (5 Terminate and 6 Disarm: not here)"
GF_ACTIONS = "0 none, 1 warning, 2 Hold, 3 Return, 5 Land (4 Terminate: not here)"

# fmt: off
PX4: tuple[ParamSpec, ...] = (
    # Commander: arming, link losses, failsafes.
    _p("COM_DISARM_PRFLT", 10.0, "s", 0.0, 127.0, "armed on the ground and never taken off: disarm after this; 0 off"),  # noqa: E501
    _p("COM_DL_LOSS_T", 10, "s", 2, 120, "data link (GCS heartbeat) loss before NAV_DLL_ACT", int),
    _p("COM_RC_LOSS_T", 0.5, "s", 0.1, 10.0, "pilot input (manual control) silent this long is an RC loss"),  # noqa: E501
    _p("COM_OF_LOSS_T", 1.0, "s", 0.0, 60.0, "offboard setpoints silent this long: COM_OBL_RC_ACT"),
    _p("COM_OBL_RC_ACT", 0, "", 0, 7, "offboard loss action: 0 Position, 1 Altitude, 2 Manual (each Land without pilot input), 3 Return, 4 Land, 5 Hold, 6 Terminate (Land here), 7 Disarm", int),  # noqa: E501
    _p("COM_FAIL_ACT_T", 5.0, "s", 0.0, 25.0, "a geofence or battery failsafe's Return or Land holds this long first"),  # noqa: E501
    _p("COM_LOW_BAT_ACT", 3, "", 0, 3, "battery action: 0 warning, 2 Land at critical, 3 Return at critical and Land at emergency (1: as 3)", int),  # noqa: E501
    _p("NAV_DLL_ACT", 0, "", 0, 3, f"data link loss action: {LINK_ACTIONS}", int),
    _p("NAV_RCL_ACT", 2, "", 0, 3, f"RC loss action: {LINK_ACTIONS}", int),
    _p("COM_RC_IN_MODE", 1, "", 0, 4, "manual control source (MAVLink only here)", int, acts=False),
    _p("COM_ARM_WO_GPS", 1, "", 0, 2, "arming without GPS (the simulated fix is always 3D)", int, acts=False),  # noqa: E501
    # Battery: the fractions of the pack left at which each stage starts.
    _p("BAT_LOW_THR", 0.15, "", 0.12, 0.5, "low battery: a warning"),
    _p("BAT_CRIT_THR", 0.07, "", 0.05, 0.5, "critical battery: COM_LOW_BAT_ACT"),
    _p("BAT_EMERGEN_THR", 0.05, "", 0.03, 0.5, "emergency battery: Land"),
    _p("BAT1_CAPACITY", -1.0, "mAh", -1.0, 100000.0, "pack capacity, for the fraction left; -1 the simulated pack's"),  # noqa: E501
    _p("BAT1_N_CELLS", 4, "", 1, 20, "cells in series", int, acts=False),
    _p("BAT1_V_CHARGED", 4.05, "V", 1.0, 5.0, "full cell voltage", acts=False),
    _p("BAT1_V_EMPTY", 3.6, "V", 1.0, 5.0, "empty cell voltage", acts=False),
    # Geofence: a circle and a ceiling around home, and the uploaded polygons.
    _p("GF_ACTION", 2, "", 0, 5, f"geofence breach action: {GF_ACTIONS}", int),
    _p("GF_MAX_HOR_DIST", 0.0, "m", 0.0, 10000.0, "fence circle around home; 0 none"),
    _p("GF_MAX_VER_DIST", 0.0, "m", 0.0, 1000.0, "fence ceiling above home; 0 none"),
    # Mission, takeoff and return.
    _p("MIS_TAKEOFF_ALT", 2.5, "m", 0.0, 100.0, "takeoff height of NAV_TAKEOFF without an altitude, and of AUTO.TAKEOFF"),  # noqa: E501
    _p("NAV_ACC_RAD", 2.0, "m", 0.05, 10.0, "a waypoint is reached within this"),
    _p("RTL_RETURN_ALT", 30.0, "m", 2.0, 3000.0, "Return climbs to this above home first"),
    _p("RTL_CONE_ANG", 45, "deg", 0, 90, "half angle of the cone above home Return stays in within RTL_MIN_DIST; 0 no cone", int),  # noqa: E501
    _p("RTL_MIN_DIST", 10.0, "m", 0.5, 100.0, "within this of home, Return's height follows the cone"),  # noqa: E501
    _p("RTL_DESCEND_ALT", 10.0, "m", 2.0, 100.0, "height Return descends to before landing", acts=False),  # noqa: E501
    _p("RTL_LAND_DELAY", 0.0, "s", 0.0, 60.0, "Return hovers above home this long, then lands"),
    # Follow-me (AUTO.FOLLOW_TARGET): where the vehicle flies relative to the target.
    _p("FLW_TGT_HT", 8.0, "m", 8.0, 100.0, "height above home while following"),
    _p("FLW_TGT_DST", 8.0, "m", 1.0, 100.0, "horizontal distance from the target"),
    _p("FLW_TGT_FA", 180.0, "deg", -180.0, 180.0, "angle from the target's heading: 180 behind, 90 to its right"),  # noqa: E501
    _p("FLW_TGT_RS", 0.1, "", 0.0, 1.0, "responsiveness to the target's movements", acts=False),
    _p("FLW_TGT_ALT_M", 0, "", 0, 2, "altitude mode: 0 constant above home (1 terrain, 2 the target's: not here)", int),  # noqa: E501
    _p("FLW_TGT_MAX_VEL", 5.0, "m/s", 0.0, 20.0, "orbital speed limit", acts=False),
    # Position control.
    _p("MPC_XY_CRUISE", 5.0, "m/s", 0.2, 20.0, "horizontal speed of missions, Return, goto"),
    _p("MPC_XY_VEL_MAX", 12.0, "m/s", 0.2, 20.0, "horizontal speed limit", acts=False),
    _p("MPC_Z_VEL_MAX_UP", 3.0, "m/s", 0.1, 10.0, "climb speed of the automatic modes"),
    _p("MPC_Z_VEL_MAX_DN", 1.5, "m/s", 0.1, 5.0, "descent speed of the automatic modes"),
    _p("MPC_ACC_HOR", 3.0, "m/s²", 0.5, 5.0, "horizontal acceleration of missions"),
    _p("MPC_LAND_SPEED", 0.7, "m/s", 0.3, 2.0, "final descent speed of a landing"),
    _p("MPC_TILTMAX_AIR", 45.0, "deg", 10.0, 80.0, "tilt limit of the pilot's modes"),
    _p("MPC_TKO_SPEED", 1.5, "m/s", 0.1, 5.0, "takeoff climb speed", acts=False),
    _p("MC_YAWRATE_MAX", 200.0, "deg/s", 1.0, 1800.0, "yaw rate at full yaw stick (500 flown at most)"),  # noqa: E501
)
# fmt: on

PX4_NAMES: tuple[str, ...] = tuple(s.name for s in PX4)

# NAV_DLL_ACT -> FS_GCS_ENABLE (ArduCopter's: 7 Brake, else Land; 1 RTL; 5 Land): PX4 takes a
# data-link loss's action at once, as ArduCopter's GCS failsafe does.
_LINK = {0: 0, 1: 7, 2: 1, 3: 5}


def _clamp(value: float, lo: float, hi: float) -> float:
    return min(hi, max(lo, value))


def derive(values: Mapping[str, float | int], capacity_mah: float) -> dict[str, float | int]:
    """The ArduCopter-named parameters the flight code reads, from the PX4 ones in ``values``;
    ``capacity_mah`` is the simulated pack's (BAT1_CAPACITY -1). Where PX4's range is wider
    than the flight code's, the value flown is the nearest it takes (a 5 m fence radius flies
    as FENCE_RADIUS's 30 m floor): ``docs/px4.md`` lists these. The fence is ArduCopter's
    report-only one (FENCE_ACTION 0), on whenever GF_ACTION is: it says each breach, and the
    PX4 personality takes GF_ACTION's action as PX4's failsafe framework does."""
    v = values
    if v["GF_ACTION"] == 4:
        raise ParameterError("GF_ACTION 4 (Terminate) is not supported here: this vehicle "
                             "has no flight termination")  # fmt: skip
    capacity = v["BAT1_CAPACITY"] if v["BAT1_CAPACITY"] > 0 else capacity_mah
    kinds = (1 if v["GF_MAX_VER_DIST"] > 0 else 0) | (2 if v["GF_MAX_HOR_DIST"] > 0 else 0) | 4
    return {
        "FS_GCS_ENABLE": _LINK[int(v["NAV_DLL_ACT"])],
        "FS_GCS_TIMEOUT": float(v["COM_DL_LOSS_T"]),
        "FS_THR_ENABLE": 0,  # NAV_RCL_ACT is the personality's, as PX4's framework runs it
        "RC_FS_TIMEOUT": v["COM_RC_LOSS_T"],
        "FS_OPTIONS": 0,
        "DISARM_DELAY": round(v["COM_DISARM_PRFLT"]),
        "BATT_CAPACITY": round(capacity),
        # The battery's stages are the PX4 personality's (BAT_*_THR of the fraction left):
        # ArduCopter's battery failsafe is off.
        "BATT_LOW_MAH": 0.0,
        "BATT_CRT_MAH": 0.0,
        "BATT_FS_LOW_ACT": 0,
        "BATT_FS_CRT_ACT": 0,
        "BATT_LOW_VOLT": 0.0,
        "BATT_CRT_VOLT": 0.0,
        "FENCE_ENABLE": 1 if v["GF_ACTION"] else 0,
        "FENCE_ACTION": 0,
        "FENCE_TYPE": kinds,
        "FENCE_RADIUS": _clamp(v["GF_MAX_HOR_DIST"], 30.0, 10000.0),
        "FENCE_ALT_MAX": _clamp(v["GF_MAX_VER_DIST"], 10.0, 1000.0),
        "PILOT_TKOFF_ALT": _clamp(100.0 * v["MIS_TAKEOFF_ALT"], 0.0, 1000.0),
        "WPNAV_RADIUS": _clamp(100.0 * v["NAV_ACC_RAD"], 5.0, 1000.0),
        "RTL_ALT": round(100.0 * v["RTL_RETURN_ALT"]),
        "RTL_LOIT_TIME": round(1000.0 * v["RTL_LAND_DELAY"]),
        "RTL_ALT_FINAL": 0,
        "RTL_CLIMB_MIN": 0,
        "RTL_SPEED": 0,
        "WPNAV_SPEED": 100.0 * v["MPC_XY_CRUISE"],
        "WPNAV_SPEED_UP": 100.0 * v["MPC_Z_VEL_MAX_UP"],
        "WPNAV_SPEED_DN": 100.0 * v["MPC_Z_VEL_MAX_DN"],
        "WPNAV_ACCEL": _clamp(100.0 * v["MPC_ACC_HOR"], 50.0, 500.0),
        "LAND_SPEED": round(_clamp(100.0 * v["MPC_LAND_SPEED"], 30, 200)),
        "LAND_SPEED_HIGH": round(100.0 * v["MPC_Z_VEL_MAX_DN"]),
        "ANGLE_MAX": round(100.0 * v["MPC_TILTMAX_AIR"]),
        "PILOT_Y_RATE": _clamp(v["MC_YAWRATE_MAX"], 1.0, 500.0),
    }
