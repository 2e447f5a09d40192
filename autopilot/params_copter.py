"""ArduCopter's parameters, by ArduCopter's names, units, ranges and defaults.

A name the vehicle shares with ArduPilot means what ArduPilot means, so a ground station
(QGroundControl reads every one through ArduPilot's metadata) shows and sets it right: RTL_ALT
is in cm, LAND_SPEED in cm/s, WPNAV_SPEED in cm/s. Defaults are ArduPilot SITL's where it sets
them (copter.parm: the RC calibration, the compass, the accelerometer offsets, BATT_MONITOR,
the flight modes), ArduCopter's otherwise, so that no QGroundControl setup page says a
component needs setup.

The ones that have nothing to act on here (a compass, a frame type) are stored, range-checked
and saved, and their description says they are stored only (``param_spec.STORED_ONLY``).
"""

from __future__ import annotations

from quad_sitl.autopilot.param_spec import ParamSpec
from quad_sitl.autopilot.param_spec import p as _p

MODE_NUMBERS = "0 STABILIZE, 2 ALT_HOLD, 3 AUTO, 4 GUIDED, 5 LOITER, 6 RTL, 9 LAND, 16 POSHOLD, "
MODE_NUMBERS += "17 BRAKE"
ACTIONS = "0 none, 1 RTL, 3 SmartRTL or RTL (RTL here), 4 SmartRTL or Land (Land here), 5 Land, "
ACTIONS += "6 DO_LAND_START or RTL (RTL here), 7 Brake or Land (Brake here)"
BATT_ACTIONS = "0 none, 1 Land, 2 RTL, 3 SmartRTL or RTL (RTL here), 4 SmartRTL or Land (Land "
BATT_ACTIONS += "here), 5 Terminate (disarm)"


def _rc(n: int) -> list[ParamSpec]:
    """Channel ``n``'s calibration, as ArduPilot SITL sets every channel: 1000..2000, 1500."""
    return [
        _p(f"RC{n}_MIN", 1000, "PWM", 800, 2200, f"RC channel {n} lowest PWM", int),
        _p(f"RC{n}_MAX", 2000, "PWM", 800, 2200, f"RC channel {n} highest PWM", int),
        _p(f"RC{n}_TRIM", 1500, "PWM", 800, 2200, f"RC channel {n} centre PWM", int),
        _p(f"RC{n}_REVERSED", 0, "", 0, 1, f"RC channel {n} reversed", int),
        _p(f"RC{n}_DZ", 30 if n == 3 else 20 if n <= 4 else 0, "PWM", 0, 200,
           f"RC channel {n} dead zone around trim (the throttle's is THR_DZ)", int),
        _p(f"RC{n}_OPTION", 0, "", 0, 300, f"RC channel {n} auxiliary function", int,
           acts=False),
    ]  # fmt: skip


def _compass(suffix: str, dev_id: int) -> list[ParamSpec]:
    n = suffix or "1"
    return [
        _p(f"COMPASS_DEV_ID{suffix}", dev_id, "", 0, 16_777_215,
           f"compass {n} device id (ArduPilot SITL's)", int, acts=False),
        _p(f"COMPASS_USE{suffix}", 1, "", 0, 1, f"use compass {n}", int, acts=False),
        *(_p(f"COMPASS_OFS{suffix}_{axis}", value, "mGauss", -400, 400,
             f"compass {n} offset, {axis}", acts=False)
          for axis, value in (("X", 5.0), ("Y", 13.0), ("Z", -18.0))),
    ]  # fmt: skip


COPTER: list[ParamSpec] = [
    # Identity and frame.
    _p("SYSID_MYGCS", 255, "", 1, 255,
       "the ground station's system id: pilot input (RC_CHANNELS_OVERRIDE, MANUAL_CONTROL) is "
       "taken from it alone", int),
    _p("FRAME_CLASS", 1, "", 0, 15, "1 quad (the paper's airframe)", int, acts=False),
    _p("FRAME_TYPE", 0, "", 0, 19, "0 plus: rotors front, back, left and right (sitl/dynamics.py)",
       int, acts=False),
    _p("ARMING_CHECK", 1, "", 0, 1_048_575,
       "pre-arm checks: 0 none, any other value all of them (battery, fence, position)", int),
    _p("DISARM_DELAY", 10, "s", 0, 127,
       "disarm this long after landing, or after arming on the ground without taking off; 0 "
       "never", int),
    # Failsafes.
    _p("FS_GCS_ENABLE", 0, "", 0, 7,
       f"ground-station loss action: {ACTIONS}. 0 by default, as ArduCopter's (before format 2 "
       "this vehicle always landed: set 5 for that)", int),
    _p("FS_GCS_TIMEOUT", 5.0, "s", 2.0, 120.0, "ground-station heartbeat loss before its failsafe"),
    _p("FS_OPTIONS", 16, "", 0, 63,
       "bits: 1 continue AUTO on radio loss, 2 continue AUTO on ground-station loss, 4 continue "
       "GUIDED on radio loss, 8 continue landing on any failsafe, 16 continue in pilot modes "
       "on ground-station loss", int),
    _p("FS_THR_ENABLE", 1, "", 0, 7, f"radio (pilot input) loss action: {ACTIONS}", int),
    _p("FS_THR_VALUE", 975, "PWM", 910, 1100,
       "a throttle override below this PWM is a radio failsafe", int),
    _p("RC_FS_TIMEOUT", 1.0, "s", 0.1, 10.0, "pilot input silent this long is a radio failsafe"),
    _p("RC_OVERRIDE_TIME", 3.0, "s", -1.0, 120.0,
       "an RC override held without renewal ends after this; -1 never"),
    # Takeoff, landing, return.
    _p("PILOT_TKOFF_ALT", 0.0, "cm", 0.0, 1000.0,
       "default takeoff height: a NAV_TAKEOFF without an altitude, or the throttle raised on the "
       "ground in ALT_HOLD, LOITER or POSHOLD"),
    _p("LAND_SPEED", 50, "cm/s", 30, 200, "descent speed in the final stage of landing", int),
    _p("LAND_SPEED_HIGH", 0, "cm/s", 0, 500,
       "descent speed above LAND_ALT_LOW; 0: WPNAV_SPEED_DN", int),
    _p("LAND_ALT_LOW", 1000, "cm", 100, 10000, "height at which landing slows to LAND_SPEED", int),
    _p("RTL_ALT", 1500, "cm", 200, 300000,
       "RTL climbs to at least this height above home before returning", int),
    _p("RTL_SPEED", 0, "cm/s", 0, 2000, "RTL's horizontal speed; 0: WPNAV_SPEED", int),
    _p("RTL_ALT_FINAL", 0, "cm", 0, 1000, "height RTL ends at above home; 0 lands", int),
    _p("RTL_LOIT_TIME", 5000, "ms", 0, 60000, "time RTL loiters above home before descending",
       int),
    _p("RTL_CLIMB_MIN", 0, "cm", 0, 3000, "RTL climbs at least this much first", int),
    # Speeds and accelerations of the reference shaper (autopilot/shaping.py).
    _p("WPNAV_SPEED", 1000.0, "cm/s", 20.0, 2000.0,
       "horizontal speed of GUIDED, AUTO and RTL (the shaper's limit)"),
    _p("WPNAV_SPEED_UP", 250.0, "cm/s", 10.0, 1000.0, "climb speed of GUIDED, AUTO and RTL"),
    _p("WPNAV_SPEED_DN", 150.0, "cm/s", 10.0, 500.0, "descent speed of GUIDED, AUTO and RTL"),
    _p("WPNAV_ACCEL", 250.0, "cm/s²", 50.0, 500.0, "horizontal acceleration of AUTO's legs"),
    _p("WPNAV_RADIUS", 200.0, "cm", 5.0, 1000.0, "a waypoint is reached within this"),
    _p("ANGLE_MAX", 3000, "cdeg", 1000, 8000,
       "largest lean a pilot or an attitude target may ask for", int),
    _p("GUID_TIMEOUT", 3.0, "s", 0.1, 5.0,
       "GUIDED velocity, acceleration and attitude targets not renewed in this stop"),
    _p("GUID_OPTIONS", 0, "", 0, 511,
       "bits: 8 SET_ATTITUDE_TARGET's thrust is thrust, not a climb-rate demand", int),
    # Pilot input (autopilot/pilot.py) and the pilot's modes.
    _p("PILOT_SPEED_UP", 250, "cm/s", 50, 500, "ALT_HOLD's climb rate at full throttle", int),
    _p("PILOT_SPEED_DN", 0, "cm/s", 0, 500, "ALT_HOLD's descent rate at zero throttle; 0: "
       "PILOT_SPEED_UP", int),
    _p("PILOT_ACCEL_Z", 250, "cm/s²", 50, 500, "vertical acceleration under the pilot", int),
    _p("PILOT_Y_RATE", 202.5, "deg/s", 1.0, 500.0, "yaw rate at full yaw stick"),
    _p("THR_DZ", 100, "PWM", 0, 300, "throttle dead band around mid-stick in ALT_HOLD, LOITER "
       "and POSHOLD", int),
    _p("LOIT_SPEED", 1250.0, "cm/s", 20.0, 3500.0, "LOITER's speed at full stick"),
    _p("LOIT_ACC_MAX", 500.0, "cm/s²", 100.0, 981.0, "LOITER's acceleration at full stick"),
    _p("LOIT_BRK_ACCEL", 250.0, "cm/s²", 25.0, 250.0, "LOITER's braking after the sticks centre"),
    _p("LOIT_BRK_DELAY", 1.0, "s", 0.0, 2.0, "LOITER waits this long before braking"),
    _p("RCMAP_ROLL", 1, "", 1, 16, "RC channel of roll", int),
    _p("RCMAP_PITCH", 2, "", 1, 16, "RC channel of pitch", int),
    _p("RCMAP_THROTTLE", 3, "", 1, 16, "RC channel of throttle", int),
    _p("RCMAP_YAW", 4, "", 1, 16, "RC channel of yaw", int),
    *(row for n in range(1, 9) for row in _rc(n)),
    *(_p(f"FLTMODE{i}", mode, "", 0, 27, f"mode at switch position {i}: {MODE_NUMBERS}", int)
      for i, mode in enumerate((7, 9, 6, 3, 5, 0), start=1)),
    _p("FLTMODE_CH", 5, "", 0, 16, "RC channel of the mode switch; 0 none", int),
    # Sensors QGroundControl checks, with ArduPilot SITL's calibration.
    *_compass("", 97539),
    *_compass("2", 131874),
    *_compass("3", 263178),
    _p("COMPASS_DEC", 0.0, "rad", -3.142, 3.142, "magnetic declination", acts=False),
    *(_p(f"INS_ACCOFFS_{axis}", 0.001, "m/s²", -3.5, 3.5, f"accelerometer offset, {axis}",
         acts=False) for axis in "XYZ"),
    # The battery monitor and its failsafes (sitl/battery.py, autopilot/flight.py).
    _p("BATT_MONITOR", 4, "", 0, 30, "0: no battery reported; any other value: the simulated "
       "pack's voltage and current (4, analog, in ArduPilot SITL)", int),
    _p("BATT_CAPACITY", 3300, "mAh", 0, 1_000_000, "pack capacity, for the remaining %", int),
    _p("BATT_LOW_VOLT", 10.5, "V", 0.0, 120.0, "low-battery failsafe below this; 0 off"),
    _p("BATT_CRT_VOLT", 0.0, "V", 0.0, 120.0, "critical-battery failsafe below this; 0 off"),
    _p("BATT_LOW_MAH", 0.0, "mAh", 0.0, 1_000_000.0, "low failsafe below this left; 0 off"),
    _p("BATT_CRT_MAH", 0.0, "mAh", 0.0, 1_000_000.0, "critical failsafe below this left; 0 off"),
    _p("BATT_FS_LOW_ACT", 0, "", 0, 5, f"low-battery action: {BATT_ACTIONS}", int),
    _p("BATT_FS_CRT_ACT", 0, "", 0, 5, f"critical-battery action: {BATT_ACTIONS}", int),
    _p("BATT_LOW_TIMER", 10, "s", 0, 120, "voltage below a threshold this long triggers", int),
    # Missions (autopilot/mission.py, autopilot/mode_auto.py) and the geofence.
    _p("MIS_RESTART", 0, "", 0, 1, "AUTO re-entered: 0 resumes, 1 restarts the mission", int),
    _p("FENCE_ENABLE", 0, "", 0, 1, "geofence on", int),
    _p("FENCE_TYPE", 7, "", 0, 15, "bits: 1 maximum altitude, 2 circle around home, 4 polygons",
       int),
    _p("FENCE_ACTION", 1, "", 0, 7,
       "breach action: 0 report only, 1 RTL or Land, 2 Land, 3 SmartRTL or RTL (RTL), 4 Brake "
       "or Land (Brake), 5 SmartRTL or Land (Land)", int),
    _p("FENCE_ALT_MAX", 100.0, "m", 10.0, 1000.0, "fence ceiling above home"),
    _p("FENCE_RADIUS", 300.0, "m", 30.0, 10000.0, "fence circle around home"),
    _p("FENCE_MARGIN", 2.0, "m", 1.0, 10.0, "a GUIDED target closer than this to the fence is "
       "refused"),
    # SITL's battery, as ArduPilot SITL names it (sitl/battery.py).
    _p("SIM_BATT_VOLTAGE", 12.6, "V", 0.0, 100.0, "full pack voltage (3 cells at 4.2 V)"),
    _p("SIM_BATT_CAP_AH", 0.0, "Ah", 0.0, 1000.0, "pack capacity; 0 never drains"),
]  # fmt: skip


# The integer width ArduCopter 4.6.2 declares each shared integer parameter with (AP_Int8,
# AP_Int16; the rest AP_Int32), as its SITL reports them in PARAM_VALUE.param_type (read
# from the running binary, 2026-12-20); they travel as MAV_PARAM_TYPE_INT8 and _INT16 here too.
INT8_NAMES = frozenset(
    (
        "BATT_FS_CRT_ACT",
        "BATT_FS_LOW_ACT",
        "BATT_LOW_TIMER",
        "BATT_MONITOR",
        "COMPASS_USE",
        "COMPASS_USE2",
        "COMPASS_USE3",
        "DISARM_DELAY",
        "FENCE_ACTION",
        "FENCE_ENABLE",
        "FENCE_TYPE",
        "FLTMODE1",
        "FLTMODE2",
        "FLTMODE3",
        "FLTMODE4",
        "FLTMODE5",
        "FLTMODE6",
        "FLTMODE_CH",
        "FRAME_CLASS",
        "FRAME_TYPE",
        "FS_GCS_ENABLE",
        "FS_THR_ENABLE",
        "MIS_RESTART",
        "RC1_REVERSED",
        "RC2_REVERSED",
        "RC3_REVERSED",
        "RC4_REVERSED",
        "RC5_REVERSED",
        "RC6_REVERSED",
        "RC7_REVERSED",
        "RC8_REVERSED",
        "RCMAP_PITCH",
        "RCMAP_ROLL",
        "RCMAP_THROTTLE",
        "RCMAP_YAW",
    )
)
INT16_NAMES = frozenset(
    (
        "ANGLE_MAX",
        "FS_THR_VALUE",
        "LAND_ALT_LOW",
        "LAND_SPEED",
        "LAND_SPEED_HIGH",
        "PILOT_ACCEL_Z",
        "PILOT_SPEED_DN",
        "PILOT_SPEED_UP",
        "RC1_DZ",
        "RC1_MAX",
        "RC1_MIN",
        "RC1_OPTION",
        "RC1_TRIM",
        "RC2_DZ",
        "RC2_MAX",
        "RC2_MIN",
        "RC2_OPTION",
        "RC2_TRIM",
        "RC3_DZ",
        "RC3_MAX",
        "RC3_MIN",
        "RC3_OPTION",
        "RC3_TRIM",
        "RC4_DZ",
        "RC4_MAX",
        "RC4_MIN",
        "RC4_OPTION",
        "RC4_TRIM",
        "RC5_DZ",
        "RC5_MAX",
        "RC5_MIN",
        "RC5_OPTION",
        "RC5_TRIM",
        "RC6_DZ",
        "RC6_MAX",
        "RC6_MIN",
        "RC6_OPTION",
        "RC6_TRIM",
        "RC7_DZ",
        "RC7_MAX",
        "RC7_MIN",
        "RC7_OPTION",
        "RC7_TRIM",
        "RC8_DZ",
        "RC8_MAX",
        "RC8_MIN",
        "RC8_OPTION",
        "RC8_TRIM",
        "RTL_ALT_FINAL",
        "RTL_CLIMB_MIN",
        "RTL_SPEED",
        "SIM_RATE_HZ",
        "SYSID_MYGCS",
        "THR_DZ",
    )
)
