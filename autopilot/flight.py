"""The flight controller: arming, the modes, takeoff, landing and the failsafes.

It wraps one ``Simulation`` and runs the ArduCopter modes of ``mode_*.py`` (one file each,
behind ``mode.FlightMode``) on it. Nothing here knows MAVLink: ``mavlink_io`` maps messages
to these calls. Positions are in the paper's NWU frame, metres from the origin (where the
vehicle booted), z up; ``home`` is where RTL returns to, the origin unless moved.

Each request returns ``(ok, reason)``. Events a pilot should see are queued in ``events`` as
``(severity, text)`` for the MAVLink side to send as STATUSTEXT.

Whether the vehicle is flying is the land detector's (``land_detector.py``), in every mode;
the failsafes are events with a flag each (``failsafe.py``). Deciding that a ground station
or a pilot is gone belongs to the link side, which knows both clocks; this acts.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

from quad_sitl.autopilot.cascade import XY, Yaw, Z
from quad_sitl.autopilot.failsafe import Failsafes
from quad_sitl.autopilot.fence import Fence
from quad_sitl.autopilot.land_detector import LandDetector
from quad_sitl.autopilot.mission import Mission
from quad_sitl.autopilot.mode import FlightMode, Mode
from quad_sitl.autopilot.mode_alt_hold import AltHold
from quad_sitl.autopilot.mode_auto import Auto
from quad_sitl.autopilot.mode_brake import Brake
from quad_sitl.autopilot.mode_guided import Guided
from quad_sitl.autopilot.mode_land import Land
from quad_sitl.autopilot.mode_loiter import Loiter
from quad_sitl.autopilot.mode_poshold import PosHold
from quad_sitl.autopilot.mode_rtl import Rtl
from quad_sitl.autopilot.mode_stabilize import Stabilize
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.autopilot.pilot import PilotInput, Sticks
from quad_sitl.autopilot.shaping import ShaperLimits
from quad_sitl.autopilot.simulation import Simulation
from quad_sitl.autopilot.snapshot import Snapshot
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.dynamics import MODEL_TILT_MAX

GROUND_REFERENCE = -1.0  # m: below ground, so an armed vehicle on the ground idles at THR_MIN
FORCE_CODE = 21196  # MAVLink's arm/disarm force code in param2
MODE_PERIOD_TICKS = 20  # mode logic every 20 physics ticks (50 Hz at 1 kHz)
RUNAWAY_TILT = MODEL_TILT_MAX  # rad: a vehicle tilted further is a runaway
RUNAWAY_RATE = 50.0  # rad/s on any axis
BOOT_MODE = Mode.LOITER
MODES: dict[Mode, type[FlightMode]] = {
    m.mode: m for m in (Stabilize, AltHold, Auto, Guided, Loiter, Rtl, Land, PosHold, Brake)
}
THROTTLE_ZERO = 0.03  # of the stick: at or below this the throttle is at zero (RC3_DZ 30 of 1000)


class LandedState(enum.Enum):
    ON_GROUND = "on_ground"
    TAKEOFF = "takeoff"
    IN_AIR = "in_air"
    LANDING = "landing"


@dataclass
class Event:
    severity: str  # "info", "notice", "warning", "error", "critical"
    text: str


class FlightController:
    """One vehicle: its simulation, mode, arming state and failsafes."""

    def __init__(
        self,
        params: ParameterSet | None = None,
        airframe: Airframe | None = None,
        backend: str = "python",
        fallback: bool = False,
    ) -> None:
        """``backend`` and ``fallback`` as ``Simulation``'s."""
        self.sim = Simulation(params, airframe, armed=False, backend=backend, fallback=fallback)
        self.params = self.sim.params
        self.events: deque[Event] = deque(maxlen=100)
        self.boots = 1  # grows at every reboot: a new simulation, whose clock restarts at 0
        self.pilot = PilotInput()
        self.mission = Mission()
        self.fence = Fence()
        self.home = (0.0, 0.0, 0.0)  # m, NWU: where RTL returns (DO_SET_HOME moves it)
        self._boot()

    def reboot(self) -> tuple[bool, str]:
        """Restart the simulation landed at the origin, disarmed, with the same parameters
        (and the stored mission, fence and rally points)."""
        if self.armed and not self.on_ground:
            return False, "Reboot: vehicle is flying"
        self.sim = Simulation(self.params, self.sim.nominal, armed=False, backend=self.sim.backend)
        self.boots += 1
        self.home = (0.0, 0.0, 0.0)
        self.pilot.release()
        self._boot()
        self.event("notice", "Rebooted: landed at home, parameters kept")
        return True, ""

    def _boot(self) -> None:
        self.land = LandDetector()  # landed or flying, in every mode
        self.failsafes = Failsafes(self)  # a flag per failsafe, and its events
        self._disarm_since: float | None = None  # s, landed with the throttle at zero since
        self.last_disarm = ""  # why the last disarm came, for tests and logs
        self._battery_below_since: dict[int, float] = {}
        self._takeoff_alt: float | None = None  # m, climbing to it after a takeoff
        self._pilot_slot: int | None = None  # FLTMODEn the mode switch was last at
        self._modes = {m: cls(self) for m, cls in MODES.items()}
        self._mode = self._modes[BOOT_MODE]
        self.idle()

    # --- state ----------------------------------------------------------------------------

    @property
    def mode(self) -> Mode:
        return self._mode.mode

    @property
    def current(self) -> FlightMode:
        """The running mode's object (``mode`` is its number)."""
        return self._mode

    @property
    def guided(self) -> Guided:
        return self._modes[Mode.GUIDED]

    @property
    def auto(self) -> Auto:
        return self._modes[Mode.AUTO]

    @property
    def t(self) -> float:
        return self.sim.t

    @property
    def tick(self) -> int:
        """Physics ticks since boot."""
        return self.sim.tick

    @property
    def dt(self) -> float:
        """The physics step, s (1/SIM_RATE_HZ as it was at boot)."""
        return self.sim.plant.dt

    @property
    def plant_airframe(self) -> Airframe:
        """The airframe the plant flies (the nominal one scaled by SIM_*_SCALE)."""
        return self.sim.plant.airframe

    @property
    def armed(self) -> bool:
        return self.sim.armed

    @property
    def flying(self) -> bool:
        """Armed and not landed: a takeoff has started and the land detector has not seen a
        landing since."""
        return self.sim.armed and not self.land.land_complete

    @property
    def throttle_zero(self) -> bool:
        """The pilot's throttle at zero, or no pilot (ArduCopter's throttle_zero, with a
        receiver at rest)."""
        s = self.sticks
        return s is None or s.throttle <= THROTTLE_ZERO

    @property
    def state(self) -> tuple[float, ...]:
        return self.sim.state

    @property
    def ref(self):
        """The ``cascade.Reference`` the modes set."""
        return self.sim.reference

    @property
    def on_ground(self) -> bool:
        return self.sim.plant.on_ground

    @property
    def sticks(self) -> Sticks | None:
        """The pilot's sticks now, or None without pilot input."""
        return self.pilot.sticks(self.params)

    @property
    def landed_state(self) -> LandedState:
        if not self.flying:
            return LandedState.ON_GROUND
        if self._mode.landing_now:
            return LandedState.LANDING
        if self._takeoff_alt is not None:
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    def snapshot(self) -> Snapshot:
        """The vehicle now, read-only, for the wire layer."""
        sim = self.sim
        plant, tg = sim.plant, sim.cascade.target
        sx, sy, sz = sim.cascade.shapers
        b = sim.battery
        ref = sim.reference
        return Snapshot(
            t=sim.t,
            state=plant.state,
            omega=plant.omega,
            omega_max=plant.airframe.omega_max,
            max_thrust=plant.airframe.max_thrust,
            mode=self.mode,
            armed=self.armed,
            flying=self.flying,
            landed_state=self.landed_state,
            failsafe=self.failsafes.any,
            battery_stage=self.failsafes.battery,
            target_phi=tg.phi_r,
            target_theta=tg.theta_r,
            target_psi=tg.psi_r,
            target_thrust=tg.u_z,
            position_target=(sx.r, sy.r, sz.r),
            velocity_target=(sx.v, sy.v, sz.v),
            battery_voltage=b.voltage,
            battery_current=b.current,
            battery_used_mah=1000.0 * b.used_ah,
            battery_energy_j=b.energy_j,
            battery_remaining=self._battery_remaining_pct(),
            prearm_ok=not self.arm_checks(),
            guided_submode=self.guided.submode if self.mode is Mode.GUIDED else "",
            command_position=(ref.x, ref.y, ref.z),
            command_velocity=(ref.vx, ref.vy, ref.vz),
        )

    def event(self, severity: str, text: str) -> None:
        self.events.append(Event(severity, text))

    # --- what the modes use ---------------------------------------------------------------

    def idle(self) -> None:
        """On the ground: hold x, y, heading, and ask for height below ground (idle thrust)."""
        x = self.state
        ref = self.ref
        self._set_position_reference(x[0], x[1], GROUND_REFERENCE, x[5])
        self.sim.cascade.reset(x[0], x[1], GROUND_REFERENCE)
        ref.limits_xy = ref.limits_y = ref.limits_z = None

    def hold_position(self, limits_xy: ShaperLimits | None = None) -> tuple[float, float, float]:
        """Brake from the vehicle's motion and hold where it stops (BRAKE, LOITER, a GUIDED
        with nothing to do); returns that point."""
        x = self.state
        ref = self.ref
        ref.limits_xy, ref.limits_y, ref.limits_z = limits_xy, None, None
        stop = self.sim.cascade.stop_here(x, ref)
        self._set_position_reference(stop[0], stop[1], max(stop[2], 0.0), x[5])
        return stop

    def _set_position_reference(self, x: float, y: float, z: float, psi: float) -> None:
        ref = self.ref
        ref.x, ref.y, ref.z, ref.psi = x, y, z, psi
        ref.vx = ref.vy = ref.vz = 0.0
        ref.xy, ref.z_mode, ref.yaw = XY.POSITION, Z.POSITION, Yaw.ANGLE

    def xy_limits(self, speed: float, acc: float | None = None) -> ShaperLimits:
        """Horizontal shaper limits at ``speed`` [m/s] (and ``acc`` [m/s²], POS_ACC_MAX by
        default)."""
        acc = self.params["POS_ACC_MAX"] if acc is None else acc
        return ShaperLimits(speed, speed, acc)

    def takeoff_started(self) -> None:
        """A mode has started a takeoff: the vehicle is flying (the land detector only ever
        declares a landing)."""
        self.land.takeoff()

    def climbing_to(self, altitude: float | None) -> None:
        """A takeoff's climb to ``altitude`` [m] starts (None: done)."""
        self._takeoff_alt = altitude
        if altitude is not None:
            self.takeoff_started()

    # --- requests -------------------------------------------------------------------------

    def arm_checks(self) -> list[str]:
        """Why arming would be refused now, ArduCopter's pre-arm wording ([] if it would
        not): what QGroundControl shows as "Ready to fly" or the reason it is not."""
        if self.params["ARMING_CHECK"] == 0:
            return []
        out = []
        if self.failsafes.gcs:
            out.append("PreArm: GCS failsafe on")
        if self.failsafes.radio:
            out.append("PreArm: Radio failsafe on")
        if self._battery_level() >= 2:
            out.append("PreArm: Battery critical")
        if self.fence.enabled(self.params) and self.fence.breached(
            self.state, self.home, self.params
        ):
            out.append("PreArm: Vehicle outside fence")
        if self.params["BATT_MONITOR"] and self.sim.battery.voltage <= 0.0:
            out.append("PreArm: Battery unhealthy")
        return out

    def arm(self, force: bool = False) -> tuple[bool, str]:
        if self.armed:
            return True, "already armed"
        if not force:
            if not self._mode.armable:
                return False, f"Arm: Mode not armable ({self.mode.name})"
            checks = self.arm_checks()
            if checks:
                return False, checks[0]
            if not self.on_ground:
                return False, "Arm: vehicle is not on the ground"
        self.sim.armed = True
        self.land.reset(landed=self.on_ground)
        self._disarm_since = None
        if self.flying:
            self.hold_position()
        else:
            self.idle()
        self.event("info", "Arming motors")
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self.armed:
            return True, "already disarmed"
        if not force and not self.on_ground:
            return False, "Disarm: vehicle is flying (use force to stop the motors)"
        self._disarm()
        return True, ""

    def disarm_landed(self) -> None:
        """A landing mode has touched down (the land detector): disarm."""
        self.disarm_by("landed")

    def disarm_by(self, reason: str) -> None:
        """A failsafe or the fence disarms (``reason`` kept in ``last_disarm``; ArduCopter
        says only "Disarming motors")."""
        if self.armed:
            self.last_disarm = reason
            self._disarm()

    def _disarm(self) -> None:
        self.sim.armed = False
        self.land.reset(landed=True)
        self._takeoff_alt = None
        self._disarm_since = None
        self.idle()
        self.event("info", "Disarming motors")

    def set_mode(self, mode: Mode, reason: str = "") -> tuple[bool, str]:
        """Switch to ``mode``; the new mode may refuse (AUTO without a mission)."""
        if mode is self.mode:
            return True, ""
        new = self._modes.get(mode)
        if new is None:
            return False, f"Mode {mode} not available"
        previous = self._mode
        self._mode = new
        refusal = new.enter()
        if refusal is not None:
            self._mode = previous
            return False, refusal
        previous.exit()
        self._takeoff_alt = None
        self.failsafes.mode_changed()
        self.event("info", f"Mode {mode.name}" + (f" ({reason})" if reason else "") +
                    f" (was {previous.mode.name})")  # fmt: skip
        return True, ""

    def takeoff(self, altitude: float) -> tuple[bool, str]:
        """Climb to ``altitude`` m above home (0: PILOT_TKOFF_ALT); GUIDED, armed and on the
        ground only."""
        if self.mode is not Mode.GUIDED:
            return False, f"Takeoff: needs GUIDED, mode is {self.mode.name}"
        return self.guided.takeoff(altitude)

    def goto(self, x: float, y: float, z: float, psi: float | None = None) -> tuple[bool, str]:
        """GUIDED position setpoint [m, NWU]; ``psi`` [rad] or None to keep yaw."""
        return self.guided.set_position(x, y, z, psi)

    def attitude_step(self, phi: float, theta: float, psi: float | None = None) -> tuple[bool, str]:
        """GUIDED attitude reference [rad]: horizontal loop released, altitude held."""
        return self.guided.set_attitude(phi, theta, psi)

    # --- failsafes (failsafe.py acts; these are what the link side calls) ------------------

    def gcs_lost(self) -> None:
        """The ground station is gone (FS_GCS_TIMEOUT without its heartbeat)."""
        self.failsafes.set_gcs(True)

    def gcs_regained(self) -> None:
        self.failsafes.set_gcs(False)

    def pilot_lost(self) -> None:
        """The pilot's input stopped (RC_FS_TIMEOUT) or its throttle fell below FS_THR_VALUE."""
        self.failsafes.set_radio(True)

    def pilot_regained(self) -> None:
        self.failsafes.set_radio(False)

    def _battery_remaining_pct(self) -> int:
        p = self.params
        b = self.sim.battery
        capacity = p["BATT_CAPACITY"]
        if b.spec.capacity_ah <= 0.0 or capacity <= 0:
            return b.remaining_pct
        return max(0, round(100.0 * (1.0 - 1000.0 * b.used_ah / capacity)))

    def _battery_level(self) -> int:
        """0 fine, 1 low, 2 critical, as the BATT_* thresholds say (voltage for
        BATT_LOW_TIMER, or mAh left)."""
        p = self.params
        if not p["BATT_MONITOR"]:
            return 0
        b = self.sim.battery
        left = p["BATT_CAPACITY"] - 1000.0 * b.used_ah
        level = 0
        for lvl, volt, mah in ((1, p["BATT_LOW_VOLT"], p["BATT_LOW_MAH"]),
                               (2, p["BATT_CRT_VOLT"], p["BATT_CRT_MAH"])):  # fmt: skip
            low_v = volt > 0 and b.voltage < volt
            if low_v:
                self._battery_below_since.setdefault(lvl, self.t)
            else:
                self._battery_below_since.pop(lvl, None)
            timed = low_v and self.t - self._battery_below_since[lvl] >= p["BATT_LOW_TIMER"]
            if timed or (mah > 0 and left < mah):
                level = lvl
        return level

    def _check_battery(self) -> None:
        b = self.sim.battery
        self.failsafes.set_battery(self._battery_level(), b.voltage, 1000.0 * b.used_ah)

    # --- the loop -------------------------------------------------------------------------

    def step(self) -> None:
        """One physics tick, with the mode logic every MODE_PERIOD_TICKS."""
        self.sim.step()
        if self.sim.tick % MODE_PERIOD_TICKS == 0:
            self._update_modes(MODE_PERIOD_TICKS * self.sim.plant.dt)

    def advance(self, n: int) -> None:
        """``n`` physics ticks, as ``n`` calls of ``step``: between mode updates the
        reference is held, so the compiled backend flies each stretch in one chunk."""
        sim = self.sim
        while n > 0:
            m = min(n, MODE_PERIOD_TICKS - sim.tick % MODE_PERIOD_TICKS)
            sim.advance(m)
            n -= m
            self.after_ticks()

    def after_ticks(self) -> None:
        """The mode logic, when the ticks flown end on its period (``advance``; and a fleet's
        ``chunk.ChunkBatch``, which flies the ticks of many vehicles at once)."""
        if self.sim.tick % MODE_PERIOD_TICKS == 0:
            self._update_modes(MODE_PERIOD_TICKS * self.sim.plant.dt)

    def ticks_to_mode_update(self) -> int:
        """Ticks until (and including) the next one that ends with the mode logic."""
        return MODE_PERIOD_TICKS - self.sim.tick % MODE_PERIOD_TICKS

    def check_faults(self) -> str | None:
        """Numerical divergence of the plant or the controllers, as a reason, or None."""
        x = self.state
        # A finite sum has finite terms: one call where twelve were (the loop's 50 Hz check).
        if not math.isfinite(sum(x)) and not all(math.isfinite(v) for v in x):
            return "state is not finite"
        if max(abs(x[3]), abs(x[4])) > RUNAWAY_TILT:
            return f"runaway attitude (tilt {max(abs(x[3]), abs(x[4])):.2f} rad)"
        if max(abs(x[9]), abs(x[10]), abs(x[11])) > RUNAWAY_RATE:
            return "runaway attitude rate"
        plant = self.sim.plant
        if plant.last_impact_speed > self.params["FS_CRASH_SPEED"]:
            speed, plant.last_impact_speed = plant.last_impact_speed, 0.0
            return f"hit the ground at {speed:.1f} m/s"
        plant.last_impact_speed = 0.0
        return None

    def _fault(self, reason: str) -> None:
        """Stop the motors and disarm; a non-finite state is put back on the ground at home."""
        if not all(math.isfinite(v) for v in self.state):
            self.sim.reset_state((0.0,) * 12)
        self.event("critical", f"Fault: {reason}; motors stopped, disarmed")
        self.last_disarm = f"fault: {reason}"
        self._disarm()

    def _mode_switch(self) -> None:
        """The pilot's mode switch: a new position selects FLTMODE1..6."""
        slot = self.pilot.mode_slot(self.params)
        if slot is None or slot == self._pilot_slot:
            self._pilot_slot = slot
            return
        self._pilot_slot = slot
        number = self.params[f"FLTMODE{slot}"]
        try:
            mode = Mode(number)
        except ValueError:
            self.event("warning", f"Mode {number} (switch position {slot}) not available")
            return
        ok, why = self.set_mode(mode, "RC")
        if not ok:
            self.event("warning", why)

    def _update_modes(self, dt: float) -> None:
        self._mode_switch()
        self._check_battery()
        if not self.armed:
            self._mode.update(dt)
            return
        fault = self.check_faults()
        if fault:
            self._fault(fault)
            return
        self._detect_landing()
        x = self.state
        if self._takeoff_alt is not None and x[2] >= self._takeoff_alt - 0.5:
            self._takeoff_alt = None
        self.failsafes.check_fence()
        if not self.armed:
            return
        self._mode.update(dt)
        if self.armed:
            self._auto_disarm()

    def _detect_landing(self) -> None:
        """The land detector's check; a landing it completes ends a landing mode with a
        disarm (LAND, RTL's descent, AUTO's NAV_LAND), and in any other mode idles the motors
        on the ground until the mode takes off again."""
        sim = self.sim
        tg, lim, af = sim.cascade.target, sim.cascade.limits, sim.cascade.airframe
        x = self.state
        landed = self.land.update(
            MODE_PERIOD_TICKS * sim.plant.dt,
            self.armed,
            (x[6], x[7], x[8]),
            tg.u_z,
            lim.thrust_min * af.max_thrust,
            af.max_thrust,
            math.hypot(tg.phi_r, tg.theta_r),
        )
        if not landed:
            return
        self._takeoff_alt = None
        self._mode.landed()

    def _auto_disarm(self) -> None:
        """DISARM_DELAY s landed with the throttle at zero: disarm (ArduCopter's
        auto_disarm_check)."""
        delay = self.params["DISARM_DELAY"]
        if delay <= 0 or not self.land.land_complete or not self.throttle_zero:
            self._disarm_since = None
            return
        if self._disarm_since is None:
            self._disarm_since = self.t
        elif self.t - self._disarm_since >= delay:
            self.last_disarm = "DISARM_DELAY"
            self._disarm()
