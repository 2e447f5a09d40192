"""What a vehicle shows the outside: one read-only record of its state at an instant.

The wire layer (``mavlink_io``) builds every message from a ``Snapshot`` and never reaches
into the simulation's plant or cascade, so it does not depend on how the vehicle is stepped
(the readable Python loop, or the compiled kernel). All quantities are in the paper's frame
(NWU, z up, Z-Y-X Euler angles); ``mavlink_io.frames`` converts them to MAVLink's.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Snapshot:
    t: float  # s, simulated time
    state: tuple[float, ...]  # (12,) sitl.dynamics.STATE_NAMES order, SI units
    omega: tuple[float, ...]  # (4,) rad/s, rotor speeds after the plant's clipping
    omega_max: float  # rad/s, the plant's rotor speed limit
    max_thrust: float  # N, the plant's thrust with every rotor at omega_max
    mode: object  # autopilot.mode.Mode (ArduCopter's number)
    armed: bool
    flying: bool  # a takeoff was commanded and no landing has completed since
    landed_state: object  # autopilot.flight.LandedState
    failsafe: bool  # a radio, ground-station or battery failsafe is on (failsafe.Failsafes.any)
    battery_stage: int  # 0 fine, 1 low, 2 critical: the battery failsafe's stage acted on
    target_phi: float  # rad, the attitude loop's references at the last position tick
    target_theta: float  # rad
    target_psi: float  # rad
    target_thrust: float  # N, collective thrust asked of the mixer
    position_target: tuple[float, float, float]  # m, the shaped reference the loop tracks
    velocity_target: tuple[float, float, float]  # m/s, its velocity
    battery_voltage: float  # V, as the monitor reads it (filtered)
    battery_current: float  # A
    battery_used_mah: float  # mAh drawn since boot
    battery_energy_j: float  # J drawn since boot
    battery_remaining: int  # %, of BATT_CAPACITY (or of the pack) left
    prearm_ok: bool  # arming would pass its checks now (flight.arm_checks)
    guided_submode: str  # in GUIDED: "hold", "takeoff", "pos", "posvel", "vel", "accel", "angle"
    command_position: tuple[float, float, float]  # m, the target the mode set (before shaping)
    command_velocity: tuple[float, float, float]  # m/s, the velocity command or feed-forward
