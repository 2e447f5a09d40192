"""Telemetry: what each message says, how often it streams, and the ArduPilot stream groups.

Every builder reads the flight controller and returns one pymavlink message; nothing here
sends. Rates are per link, in simulated time; ``SET_MESSAGE_INTERVAL`` and
``REQUEST_DATA_STREAM`` change them and ``REQUEST_MESSAGE`` sends one message at once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.flight import FlightController, LandedState
from quad_sitl.mavlink_io import frames, identity
from quad_sitl.mavlink_io import identity_px4 as px4
from quad_sitl.mavlink_io.frames import Home

M = mavlink
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
    | M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_PREARM_CHECK
)

# Default rates in Hz, streamed unasked; 0 means on request only.
DEFAULT_RATES_HZ = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 2.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 4.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 4.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: 0.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_RC_CHANNELS: 2.0,
}
MAX_RATE_HZ = 200.0  # a faster request is clamped to this

# REQUEST_DATA_STREAM groups, as ArduPilot fills them.
STREAM_GROUPS = {
    M.MAV_DATA_STREAM_RAW_SENSORS: [M.MAVLINK_MSG_ID_GPS_RAW_INT],
    M.MAV_DATA_STREAM_EXTENDED_STATUS: [
        M.MAVLINK_MSG_ID_SYS_STATUS,
        M.MAVLINK_MSG_ID_GPS_RAW_INT,
        M.MAVLINK_MSG_ID_MISSION_CURRENT,
    ],
    M.MAV_DATA_STREAM_RC_CHANNELS: [
        M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
        M.MAVLINK_MSG_ID_RC_CHANNELS,
    ],
    M.MAV_DATA_STREAM_POSITION: [
        M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ],
    M.MAV_DATA_STREAM_EXTRA1: [M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION],
    M.MAV_DATA_STREAM_EXTRA2: [M.MAVLINK_MSG_ID_VFR_HUD],
    M.MAV_DATA_STREAM_EXTRA3: [
        M.MAVLINK_MSG_ID_SYSTEM_TIME,
        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
        M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
        M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
        M.MAVLINK_MSG_ID_BATTERY_STATUS,
    ],
}
STREAM_GROUPS[M.MAV_DATA_STREAM_ALL] = sorted({i for g in STREAM_GROUPS.values() for i in g})

# POSITION_TARGET_LOCAL_NED type_mask per GUIDED submode, as ArduCopter sends it: position
# (velocity, acceleration, yaw and yaw rate ignored), position with velocity and acceleration,
# velocity with acceleration, acceleration alone.
MASK_POSITION = 0x0DF8
MASK_POSITION_VELOCITY = 0x0DC0
TARGET_MASKS = {"hold": MASK_POSITION, "takeoff": MASK_POSITION, "pos": MASK_POSITION,
                "posvel": 0x0C00, "vel": 0x0C07, "accel": 0x0C3F}  # fmt: skip

CHARGE_STATES = (  # the battery failsafe's stage, as ArduPilot's get_mavlink_charge_state
    M.MAV_BATTERY_CHARGE_STATE_OK,
    M.MAV_BATTERY_CHARGE_STATE_LOW,
    M.MAV_BATTERY_CHARGE_STATE_CRITICAL,
)
LANDED_STATES = {
    LandedState.ON_GROUND: M.MAV_LANDED_STATE_ON_GROUND,
    LandedState.TAKEOFF: M.MAV_LANDED_STATE_TAKEOFF,
    LandedState.IN_AIR: M.MAV_LANDED_STATE_IN_AIR,
    LandedState.LANDING: M.MAV_LANDED_STATE_LANDING,
}


class Telemetry:
    """Builds messages from the flight controller's state (NWU) in MAVLink's frames (NED)."""

    def __init__(self, fc: FlightController, home: Home, mav: mavlink.MAVLink) -> None:
        self.fc = fc
        self.home = home
        self.mav = mav  # used only to build messages; each link packs them itself
        self.unix_start_us = int(time.time() * 1e6)  # SYSTEM_TIME = this + simulated time
        self.load_percent = 0.0  # main-loop load, set by the server from its statistics
        self.px4 = None  # the vehicle's PX4 personality (mavlink_io/px4.py), if it speaks PX4
        self.builders: dict[int, Callable[[], object]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self.servo_output_raw,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self.attitude_target,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target_local_ned,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_RC_CHANNELS: self.rc_channels,
        }

    # --- helpers --------------------------------------------------------------------------

    @property
    def time_boot_ms(self) -> int:
        return int(self.fc.t * 1000) & 0xFFFFFFFF

    def ned(self) -> tuple[float, float, float, float, float, float]:
        x = self.fc.state
        n, e, d = frames.ned_from_nwu(x[0], x[1], x[2])
        vn, ve, vd = frames.ned_from_nwu(x[6], x[7], x[8])
        return n, e, d, vn, ve, vd

    def euler(self) -> tuple[float, float, float]:
        x = self.fc.state
        return frames.euler_ned_from_paper(x[3], x[4], x[5])

    def rates(self) -> tuple[float, float, float]:
        """Body rates (p, q, r) of the FRD body, rad/s, as ATTITUDE's rollspeed, pitchspeed
        and yawspeed mean them: the model's state holds Euler-angle rates (eq. 1)."""
        return frames.body_rates_frd(self.fc.state)

    # --- builders -------------------------------------------------------------------------

    def heartbeat(self, booting: bool = False):
        """HEARTBEAT; ``booting``: system_status BOOT, while the flight code is compiled."""
        v = self.fc.snapshot()
        if self.px4 is not None:
            base, custom, status = self.px4.heartbeat_fields(booting, v)
            return self.mav.heartbeat_encode(px4.VEHICLE_TYPE, px4.AUTOPILOT, base, custom,
                                             status)  # fmt: skip
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
        base |= M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if v.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return self.mav.heartbeat_encode(
            identity.VEHICLE_TYPE,
            identity.AUTOPILOT,
            base,
            int(v.mode),
            M.MAV_STATE_BOOT if booting else system_status(v),
        )

    def sys_status(self):
        v = self.fc.snapshot()
        load = min(1000, round(self.load_percent * 10))  # in 0.1 % units
        volt, current, remaining = self._battery_fields(v)
        if self.px4 is not None:
            return self.mav.sys_status_encode(*self.px4.sensor_words(), load, volt, current,
                                              remaining, 0, 0, 0, 0, 0, 0,
                                              *px4.EXTENDED)  # fmt: skip
        # GEOFENCE healthy means "no breach" (as ArduPilot reports it with no fence): without it
        # MAVProxy announces "fence breach" for a vehicle that has no fence at all.
        present = SENSORS
        health = SENSORS | M.MAV_SYS_STATUS_GEOFENCE
        if self.fc.params["BATT_MONITOR"]:
            present |= M.MAV_SYS_STATUS_SENSOR_BATTERY
            health |= M.MAV_SYS_STATUS_SENSOR_BATTERY
        if not (v.armed or v.prearm_ok):
            # QGroundControl's "Ready to fly" is this bit healthy; armed, the checks are past.
            health &= ~M.MAV_SYS_STATUS_PREARM_CHECK
        return self.mav.sys_status_encode(
            present, present, health, load, volt, current, remaining, 0, 0, 0, 0, 0, 0
        )

    def _battery_fields(self, v) -> tuple[int, int, int]:
        """(mV, cA, %) as SYS_STATUS and BATTERY_STATUS carry them; unknown without a monitor."""
        if not self.fc.params["BATT_MONITOR"]:
            return 65535, -1, -1
        volt = min(65534, max(0, round(v.battery_voltage * 1000)))
        current = min(32767, max(-1, round(v.battery_current * 100)))
        return volt, current, v.battery_remaining

    def battery_status(self):
        """The pack as ArduPilot reports it: voltages[0] the pack in mV, the other cells
        unknown (65535), current in cA, consumed mAh and hJ, remaining %, and the charge state
        from the battery failsafe's stage (OK, LOW, CRITICAL; UNDEFINED without a monitor)."""
        v = self.fc.snapshot()
        volt, current, remaining = self._battery_fields(v)
        consumed = round(v.battery_used_mah) if volt != 65535 else -1
        energy = round(v.battery_energy_j / 100.0) if volt != 65535 else -1
        return self.mav.battery_status_encode(
            0,
            M.MAV_BATTERY_FUNCTION_ALL,
            M.MAV_BATTERY_TYPE_LIPO,
            32767,  # temperature unknown
            [volt] + [65535] * 9,
            current,
            consumed,
            energy,
            remaining,
            0,  # time remaining unknown
            (CHARGE_STATES[v.battery_stage] if self.px4 is None else self.px4.charge_state())
            if volt != 65535
            else M.MAV_BATTERY_CHARGE_STATE_UNDEFINED,
        )

    def mission_current(self):
        """The mission's current item, its length without home, and its state and mode."""
        m = self.fc.mission
        state, mode = self.fc.auto.mission_state()
        seq = m.current if m.items else 0
        if self.px4 is not None and m.items:  # no home at item 0 on PX4's wire
            seq -= 1
        return self.mav.mission_current_encode(seq, len(m.items), state, mode)

    def rc_channels(self):
        """What the pilot's input holds now, per channel (UINT16_MAX where nothing is held)."""
        ch = [65535 if c is None else c for c in self.fc.pilot.channels]
        count = len(ch) if self.fc.pilot.active else 0
        return self.mav.rc_channels_encode(self.time_boot_ms, count, *ch, 65535, 65535, 255)

    def system_time(self):
        t_us = int(self.fc.t * 1e6)
        return self.mav.system_time_encode(self.unix_start_us + t_us, self.time_boot_ms)

    def gps_raw_int(self):
        n, e, d, vn, ve, _ = self.ned()
        lat, lon, alt = self.home.geodetic(n, e, d)
        vel = math.hypot(vn, ve)
        cog = int(math.degrees(math.atan2(ve, vn)) % 360 * 100) if vel > 0.2 else 65535
        return self.mav.gps_raw_int_encode(
            int(self.fc.t * 1e6),
            M.GPS_FIX_TYPE_3D_FIX,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            80,
            120,
            round(vel * 100),
            cog,
            16,
        )

    def attitude(self):
        r, p, y = self.euler()
        rr, pr, yr = self.rates()
        return self.mav.attitude_encode(self.time_boot_ms, r, p, y, rr, pr, yr)

    def attitude_quaternion(self):
        q = frames.quaternion_from_euler(*self.euler())
        rr, pr, yr = self.rates()
        return self.mav.attitude_quaternion_encode(self.time_boot_ms, *q, rr, pr, yr)

    def local_position_ned(self):
        return self.mav.local_position_ned_encode(self.time_boot_ms, *self.ned())

    def global_position_int(self):
        n, e, d, vn, ve, vd = self.ned()
        lat, lon, alt = self.home.geodetic(n, e, d)
        hdg = round(math.degrees(self.euler()[2]) % 360 * 100) % 36000
        return self.mav.global_position_int_encode(
            self.time_boot_ms,
            round(lat * 1e7),
            round(lon * 1e7),
            round(alt * 1000),
            round(-d * 1000),
            round(vn * 100),
            round(ve * 100),
            round(vd * 100),
            hdg,
        )

    def servo_output_raw(self):
        # Rotor speed as PWM, 1000 us stopped to 2000 us at omega_max, rotors 1-4 in order.
        v = self.fc.snapshot()
        pwm = [round(1000 + 1000 * w / v.omega_max) for w in v.omega]
        return self.mav.servo_output_raw_encode(
            int(self.fc.t * 1e6) & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0
        )

    def vfr_hud(self):
        n, e, d, vn, ve, vd = self.ned()
        _, _, alt = self.home.geodetic(n, e, d)
        heading = round(math.degrees(self.euler()[2])) % 360
        v = self.fc.snapshot()
        # thrust is k_f·w² per rotor, so its fraction of the maximum is that of sum(w²)
        fraction = sum(w * w for w in v.omega) / (4.0 * v.omega_max**2)
        throttle = min(100, max(0, round(100 * fraction)))
        speed = math.hypot(vn, ve)
        return self.mav.vfr_hud_encode(speed, speed, heading, throttle, alt, -vd)

    def attitude_target(self):
        v = self.fc.snapshot()
        r, p, y = frames.euler_ned_from_paper(v.target_phi, v.target_theta, v.target_psi)
        q = frames.quaternion_from_euler(r, p, y)
        thrust = min(max(v.target_thrust / v.max_thrust, 0.0), 1.0)
        return self.mav.attitude_target_encode(
            self.time_boot_ms, 0b00000111, q, 0.0, 0.0, 0.0, thrust
        )

    def position_target_local_ned(self):
        """What the position loop is after: in GUIDED the active target, with the type_mask
        ArduCopter sends for its submode; in the other modes the shaped reference."""
        v = self.fc.snapshot()
        mask = TARGET_MASKS.get(v.guided_submode)
        if mask is None:  # not GUIDED, or GUIDED flying an attitude target
            pos, vel, mask = v.position_target, v.velocity_target, MASK_POSITION_VELOCITY
        else:
            pos, vel = v.command_position, v.command_velocity
        n, e, d = frames.ned_from_nwu(*pos)
        vn, ve, vd = frames.ned_from_nwu(*vel)
        yaw = frames.wrap_pi(-v.target_psi)
        return self.mav.position_target_local_ned_encode(
            self.time_boot_ms,
            M.MAV_FRAME_LOCAL_NED,
            mask,
            n,
            e,
            d,
            vn,
            ve,
            vd,
            0.0,
            0.0,
            0.0,
            yaw,
            0.0,
        )

    def home_position(self):
        h = self.home
        return self.mav.home_position_encode(
            round(h.lat * 1e7),
            round(h.lon * 1e7),
            round(h.alt * 1000),
            0.0,
            0.0,
            0.0,
            [1.0, 0.0, 0.0, 0.0],
            0.0,
            0.0,
            0.0,
            int(self.fc.t * 1e6),
        )

    def extended_sys_state(self):
        return self.mav.extended_sys_state_encode(
            M.MAV_VTOL_STATE_UNDEFINED, LANDED_STATES[self.fc.landed_state]
        )

    def autopilot_version(self):
        """Firmware type DEV at ArduCopter 4.6 (``identity.COMPATIBLE_VERSION``): what picks
        QGroundControl's ArduCopter 4.6 parameter metadata without a firmware-update nag. The
        package's own version travels as the middleware version."""
        caps, version = identity.CAPABILITIES, identity.flight_sw_version()
        if self.px4 is not None:
            caps, version = px4.CAPABILITIES, px4.flight_sw_version()
        return self.mav.autopilot_version_encode(
            caps,
            version,
            identity.package_version_number(),
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            0,
        )


def system_status(v) -> int:
    """HEARTBEAT system_status, as ArduCopter's: CRITICAL while a radio, ground-station or
    battery failsafe is on (landed or not), else STANDBY landed and ACTIVE flying."""
    if v.failsafe:
        return M.MAV_STATE_CRITICAL
    if v.landed_state is LandedState.ON_GROUND:
        return M.MAV_STATE_STANDBY
    return M.MAV_STATE_ACTIVE
