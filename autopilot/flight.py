"""The flight controller: arming, the modes, takeoff, landing and the failsafes.

It wraps one ``Simulation`` and runs the ArduCopter modes of ``mode_*.py`` (one file each,
behind ``mode.FlightMode``) on it. Nothing here knows MAVLink: ``mavlink_io`` maps messages
to these calls. Positions are in the paper's NWU frame, metres from the origin (where the
vehicle booted), z up; ``home`` is where RTL returns to, the origin unless moved.

Each request returns ``(ok, reason)``. Events a pilot should see are queued in ``events`` as
``(severity, text)`` for the MAVLink side to send as STATUSTEXT.

Failsafes, as ArduCopter's: the ground station lost (FS_GCS_ENABLE), the pilot's input lost
(FS_THR_ENABLE), the battery low or critical (BATT_FS_LOW_ACT, BATT_FS_CRT_ACT), a fence
breached (FENCE_ACTION); FS_OPTIONS says when a mode carries on. Deciding that a ground
station or a pilot is gone belongs to the link side, which knows both clocks; this acts.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

from quad_sitl.autopilot.cascade import XY, Yaw, Z
from quad_sitl.autopilot.fence import Fence
from quad_sitl.autopilot.mission import Mission
from quad_sitl.autopilot.mode import LAND_DETECT_S, FlightMode, Mode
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
# FS_GCS_ENABLE, FS_THR_ENABLE and FENCE_ACTION to the mode they switch to (SmartRTL and
# DO_LAND_START are not here: their RTL or Land stands in, as ArduCopter falls back).
FS_ACTIONS = {1: Mode.RTL, 3: Mode.RTL, 4: Mode.LAND, 5: Mode.LAND, 6: Mode.RTL, 7: Mode.BRAKE}
BATT_ACTIONS = {1: Mode.LAND, 2: Mode.RTL, 3: Mode.RTL, 4: Mode.LAND}
FENCE_ACTIONS = {1: Mode.RTL, 2: Mode.LAND, 3: Mode.RTL, 4: Mode.BRAKE, 5: Mode.LAND}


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
    ) -> None:
        self.sim = Simulation(params, airframe, armed=False, backend=backend)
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
        self.flying = False  # a takeoff was commanded and no landing has completed since
        self.failsafe: str | None = None  # the failsafe acting now ("gcs", "radio", ...)
        self._ground_since: float | None = None  # s, on the ground while armed since
        self._battery_fs = 0  # 0 none, 1 low, 2 critical: what has already been acted on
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
        if not self.armed or not self.flying:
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
            failsafe=self.failsafe is not None,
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
        ref.limits_xy = ref.limits_z = None

    def hold_position(self, limits_xy: ShaperLimits | None = None) -> tuple[float, float, float]:
        """Brake from the vehicle's motion and hold where it stops (BRAKE, LOITER, a GUIDED
        with nothing to do); returns that point."""
        x = self.state
        ref = self.ref
        ref.limits_xy, ref.limits_z = limits_xy, None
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

    def landed_on_ground_for(self) -> float:
        """Seconds the armed vehicle has been on the ground (0 if not)."""
        return 0.0 if self._ground_since is None else self.t - self._ground_since

    def land_complete(self) -> None:
        """A landing has touched down: disarm (LAND, RTL and AUTO's NAV_LAND end so)."""
        self._disarm("Landed, disarming")

    def climbing_to(self, altitude: float | None) -> None:
        """A takeoff's climb to ``altitude`` [m] starts (None: done)."""
        self._takeoff_alt = altitude
        if altitude is not None:
            self.flying = True

    # --- requests -------------------------------------------------------------------------

    def arm_checks(self) -> list[str]:
        """Why arming would be refused now, ArduCopter's pre-arm wording ([] if it would
        not): what QGroundControl shows as "Ready to fly" or the reason it is not."""
        if self.params["ARMING_CHECK"] == 0:
            return []
        out = []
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
        self.flying = not self.on_ground
        self._ground_since = self.t if self.on_ground else None
        if self.flying:
            self.hold_position()
        else:
            self.idle()
        self.failsafe = None
        self.event("info", "Arming motors" + (" (forced)" if force else ""))
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self.armed:
            return True, "already disarmed"
        if not force and not self.on_ground:
            return False, "Disarm: vehicle is flying (use force to stop the motors)"
        self._disarm("Disarming motors" + (" (forced)" if force else ""))
        return True, ""

    def _disarm(self, text: str) -> None:
        self.sim.armed = False
        self.flying = False
        self._takeoff_alt = None
        self._ground_since = None
        self.idle()
        self.event("info", text)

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

    # --- failsafes ------------------------------------------------------------------------

    def gcs_lost(self) -> bool:
        """The ground station is gone: FS_GCS_ENABLE's action if flying, once per loss.
        Returns whether it acted."""
        p = self.params
        action = FS_ACTIONS.get(p["FS_GCS_ENABLE"])
        if action is None or not (self.armed and self.flying) or self.failsafe == "gcs":
            return False
        options = p["FS_OPTIONS"]
        if (options & 16 and self._mode.pilot) or (options & 2 and self.mode is Mode.AUTO):
            self.event("warning", "GCS failsafe: continuing in " + self.mode.name)
            return False
        return self._failsafe("gcs", action, "GCS Failsafe")

    def gcs_regained(self) -> None:
        if self.failsafe == "gcs":
            self.failsafe = None
            self.event("info", "GCS Failsafe Cleared")

    def pilot_lost(self) -> bool:
        """The pilot's input stopped (RC_FS_TIMEOUT) or its throttle fell below FS_THR_VALUE:
        FS_THR_ENABLE's action if flying a mode the pilot flies, once per loss."""
        p = self.params
        action = FS_ACTIONS.get(p["FS_THR_ENABLE"])
        if action is None or not (self.armed and self.flying) or self.failsafe == "radio":
            return False
        options = p["FS_OPTIONS"]
        if (options & 1 and self.mode is Mode.AUTO) or (options & 4 and self.mode is Mode.GUIDED):
            return False
        if not self._mode.pilot and self.mode not in (Mode.AUTO, Mode.GUIDED):
            return False
        return self._failsafe("radio", action, "Radio Failsafe")

    def pilot_regained(self) -> None:
        if self.failsafe == "radio":
            self.failsafe = None
            self.event("info", "Radio Failsafe Cleared")

    def _failsafe(self, kind: str, action: Mode, what: str) -> bool:
        options = self.params["FS_OPTIONS"]
        if options & 8 and self._mode.landing_now:
            self.event("warning", f"{what}: continuing to land")
            return False
        if self.mode is action or (self.mode is Mode.LAND and action is Mode.RTL):
            return False  # already doing it, or doing more (landing)
        self.failsafe = kind
        self.event("critical", f"{what}: switching to {action.name}")
        self.set_mode(action, what)
        return True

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
        level = self._battery_level()
        if level <= self._battery_fs:
            return
        self._battery_fs = level
        p = self.params
        if level == 1:
            name, act = "low", p["BATT_FS_LOW_ACT"]
        else:
            name, act = "critical", p["BATT_FS_CRT_ACT"]
        b = self.sim.battery
        text = f"Battery 1 is {name} {b.voltage:.2f}V used {1000 * b.used_ah:.0f} mAh"
        self.event("critical", text)
        if not (self.armed and self.flying):
            return
        if act == 5:
            self.failsafe = "battery"
            self._disarm("Battery failsafe: motors stopped (terminate)")
            return
        mode = BATT_ACTIONS.get(act)
        if mode is not None and not (self.params["FS_OPTIONS"] & 8 and self._mode.landing_now):
            self.failsafe = "battery"
            self.set_mode(mode, "Battery Failsafe")

    def _check_fence(self) -> None:
        p = self.params
        if not (self.fence.enabled(p) and self.armed and self.flying):
            return
        breach = self.fence.breached(self.state, self.home, p)
        if breach is None or self.failsafe == "fence":
            if breach is None and self.failsafe == "fence":
                self.failsafe = None
            return
        self.event("critical", f"Fence breach: {breach}")
        mode = FENCE_ACTIONS.get(p["FENCE_ACTION"])
        if mode is not None and self.mode is not mode and self.mode is not Mode.LAND:
            self.failsafe = "fence"
            self.set_mode(mode, "Fence breach")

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
            if sim.tick % MODE_PERIOD_TICKS == 0:
                self._update_modes(MODE_PERIOD_TICKS * sim.plant.dt)

    def ticks_to_mode_update(self) -> int:
        """Ticks until (and including) the next one that ends with the mode logic."""
        return MODE_PERIOD_TICKS - self.sim.tick % MODE_PERIOD_TICKS

    def check_faults(self) -> str | None:
        """Numerical divergence of the plant or the controllers, as a reason, or None."""
        x = self.state
        if not all(math.isfinite(v) for v in x):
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
        self._disarm(f"Fault: {reason}; motors stopped, disarmed")
        self.events[-1].severity = "critical"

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
        on_ground = self.on_ground
        if on_ground:
            if self._ground_since is None:
                self._ground_since = self.t
        else:
            self._ground_since = None
        x = self.state
        if self._takeoff_alt is not None and x[2] >= self._takeoff_alt - 0.5:
            self._takeoff_alt = None
        self._check_fence()
        self._mode.update(dt)
        if not self.armed:
            return
        # Disarm after DISARM_DELAY on the ground without flying (armed and left there, or
        # landed in a mode that does not disarm by itself), as ArduCopter's auto-disarm.
        delay = self.params["DISARM_DELAY"]
        idle = not self.flying or self.landed_on_ground_for() > LAND_DETECT_S
        if delay > 0 and on_ground and idle and self.landed_on_ground_for() >= delay:
            self._disarm("Auto disarmed")
