"""The flight controller: arming, flight modes, takeoff, landing and the ground-station failsafe.

It wraps one ``Simulation`` and turns pilot-level requests into references for the cascade.
Nothing here knows MAVLink: ``mavlink_io`` maps messages to these calls, and mode names to
ArduCopter numbers. Positions are in the paper's NWU frame, metres from home, z up.

Modes:

- GUIDED holds the last setpoint and accepts position and attitude setpoints;
- LOITER holds the position where it was entered; BRAKE stops and holds likewise;
- LAND descends at LAND_SPEED and disarms on the ground;
- RTL climbs to RTL_ALT, returns above home and lands.

Each request returns ``(ok, reason)``. Events a pilot should see are queued in ``events`` as
``(severity, text)`` for the MAVLink side to send as STATUSTEXT.
"""

from __future__ import annotations

import enum
import math
from collections import deque
from dataclasses import dataclass

from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.autopilot.simulation import Simulation
from quad_sitl.autopilot.snapshot import Snapshot
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.dynamics import MODEL_TILT_MAX

GROUND_REFERENCE = -1.0  # m: below ground, so an armed vehicle on the ground idles at THR_MIN
LANDED_DISARM_S = 1.0  # s on the ground in LAND before disarming
FORCE_CODE = 21196  # MAVLink's arm/disarm force code in param2
MODE_PERIOD_TICKS = 20  # mode logic every 20 physics ticks (50 Hz at 1 kHz)
RUNAWAY_TILT = MODEL_TILT_MAX  # rad: a vehicle tilted further is a runaway
RUNAWAY_RATE = 50.0  # rad/s on any axis


class Mode(enum.Enum):
    GUIDED = "GUIDED"
    LOITER = "LOITER"
    BRAKE = "BRAKE"
    LAND = "LAND"
    RTL = "RTL"


ARMABLE_MODES = {Mode.GUIDED, Mode.LOITER}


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
    """One vehicle: its simulation, mode, arming state and the references the modes set."""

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
        self._boot()

    def reboot(self) -> tuple[bool, str]:
        """Restart the simulation landed at home, disarmed, with the same parameters."""
        if self.armed and not self.sim.plant.on_ground:
            return False, "Reboot: vehicle is flying"
        self.sim = Simulation(self.params, self.sim.nominal, armed=False, backend=self.sim.backend)
        self.boots += 1
        self._boot()
        self._event("notice", "Rebooted: landed at home, parameters kept")
        return True, ""

    def _boot(self) -> None:
        self.mode = Mode.LOITER
        self.flying = False  # a takeoff was commanded and no landing has completed since
        self._rtl_phase = ""
        self._ground_since: float | None = None
        self._failsafe = False
        self._takeoff_alt: float | None = None  # m, while climbing after a takeoff
        self._idle()

    # --- state ----------------------------------------------------------------------------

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
    def landed_state(self) -> LandedState:
        if not self.armed or not self.flying:
            return LandedState.ON_GROUND
        if self.mode is Mode.LAND or self._rtl_phase == "land":
            return LandedState.LANDING
        if self._takeoff_alt is not None:
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    def snapshot(self) -> Snapshot:
        """The vehicle now, read-only, for the wire layer."""
        sim = self.sim
        plant, tg = sim.plant, sim.cascade.target
        sx, sy, sz = sim.cascade.shapers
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
            failsafe=self._failsafe,
            target_phi=tg.phi_r,
            target_theta=tg.theta_r,
            target_psi=tg.psi_r,
            target_thrust=tg.u_z,
            position_target=(sx.r, sy.r, sz.r),
            velocity_target=(sx.v, sy.v, sz.v),
        )

    def _event(self, severity: str, text: str) -> None:
        self.events.append(Event(severity, text))

    # --- references -----------------------------------------------------------------------

    def _idle(self) -> None:
        """On the ground: hold x, y, heading, and ask for height below ground (idle thrust)."""
        x = self.state
        ref = self.sim.reference
        ref.x, ref.y, ref.z, ref.psi = x[0], x[1], GROUND_REFERENCE, x[5]
        ref.horizontal = True
        self.sim.cascade.reset(x[0], x[1], GROUND_REFERENCE)

    def _hold_here(self) -> None:
        """Brake from the current velocity and hold where the vehicle stops (BRAKE, LOITER)."""
        x = self.state
        ref = self.sim.reference
        ref.x, ref.y, ref.z = self.sim.cascade.stop_here(x)
        ref.z = max(ref.z, 0.0)
        ref.psi = x[5]
        ref.horizontal = True

    # --- requests -------------------------------------------------------------------------

    def arm(self, force: bool = False) -> tuple[bool, str]:
        if self.armed:
            return True, "already armed"
        if not force:
            if self.mode not in ARMABLE_MODES:
                return False, f"Arm: mode {self.mode.value} not armable"
            if not self.sim.plant.on_ground:
                return False, "Arm: vehicle is not on the ground"
        self.sim.armed = True
        self.flying = not self.sim.plant.on_ground
        if self.flying:
            self._hold_here()
        else:
            self._idle()
        self._failsafe = False
        self._event("info", "Arming motors" + (" (forced)" if force else ""))
        return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        if not self.armed:
            return True, "already disarmed"
        if not force and not self.sim.plant.on_ground:
            return False, "Disarm: vehicle is flying (use force to stop the motors)"
        self._disarm("Disarming motors" + (" (forced)" if force else ""))
        return True, ""

    def _disarm(self, text: str) -> None:
        self.sim.armed = False
        self.flying = False
        self._rtl_phase = ""
        self._takeoff_alt = None
        self._idle()
        self._event("info", text)

    def set_mode(self, mode: Mode) -> tuple[bool, str]:
        if mode is self.mode:
            return True, ""
        previous = self.mode
        self.mode = mode
        self._rtl_phase = ""
        self._takeoff_alt = None
        self._ground_since = None
        if (mode in (Mode.LOITER, Mode.BRAKE, Mode.GUIDED) and self.flying) or (
            mode is Mode.LAND and self.flying
        ):
            self._hold_here()
        elif mode is Mode.RTL and self.flying:
            self._hold_here()
            self._rtl_phase = "climb"
        if not self.flying:
            self._idle()
        self._event("info", f"Mode {mode.value} (was {previous.value})")
        return True, ""

    def takeoff(self, altitude: float) -> tuple[bool, str]:
        """Climb to ``altitude`` m above home; GUIDED, armed and on the ground only."""
        if not math.isfinite(altitude) or not 0.5 <= altitude <= 500.0:
            return False, f"Takeoff: altitude {altitude:g} m outside [0.5, 500]"
        if self.mode is not Mode.GUIDED:
            return False, f"Takeoff: needs GUIDED, mode is {self.mode.value}"
        if not self.armed:
            return False, "Takeoff: not armed"
        if self.flying:
            return False, "Takeoff: already flying"
        x = self.state
        self.sim.cascade.reset(x[0], x[1], x[2])
        self.sim.reference.z = altitude
        self._takeoff_alt = altitude
        self.flying = True
        self._event("info", f"Takeoff to {altitude:g} m")
        return True, ""

    def goto(self, x: float, y: float, z: float, psi: float | None = None) -> tuple[bool, str]:
        """GUIDED position setpoint [m, NWU from home]; ``psi`` [rad] or None to keep yaw."""
        if self.mode is not Mode.GUIDED:
            return False, f"setpoint ignored: mode is {self.mode.value}, not GUIDED"
        if not (self.armed and self.flying):
            return False, "setpoint ignored: take off first"
        values = (x, y, z) + (() if psi is None else (psi,))
        if not all(math.isfinite(v) for v in values):
            return False, "setpoint ignored: non-finite value"
        if z < 0.0:
            return False, f"setpoint ignored: {z:g} m is below home"
        ref = self.sim.reference
        if not ref.horizontal:  # leaving an attitude step: start from the vehicle's motion
            self.sim.cascade.start_from(self.state, vertical=False)
        ref.horizontal = True
        ref.x, ref.y, ref.z = x, y, z
        if psi is not None:
            ref.psi = psi
        return True, ""

    def attitude_step(self, phi: float, theta: float, psi: float | None = None) -> tuple[bool, str]:
        """GUIDED attitude reference [rad]: horizontal loop released, altitude held."""
        if self.mode is not Mode.GUIDED:
            return False, f"attitude target ignored: mode is {self.mode.value}, not GUIDED"
        if not (self.armed and self.flying):
            return False, "attitude target ignored: take off first"
        tilt = max(abs(phi), abs(theta))
        if not all(math.isfinite(v) for v in (phi, theta)) or tilt > MODEL_TILT_MAX:
            limit = f"±{MODEL_TILT_MAX:g} rad"
            return False, f"attitude target ignored: roll and pitch must be within {limit}"
        ref = self.sim.reference
        ref.horizontal = False
        ref.phi, ref.theta = phi, theta
        if psi is not None and math.isfinite(psi):
            ref.psi = psi
        return True, ""

    def gcs_lost(self) -> bool:
        """The ground station is gone: land if flying. Returns whether the failsafe acted.

        Deciding that it is gone belongs to the link side (``mavlink_io.vehicle``), which
        knows both clocks; this only acts, once per loss.
        """
        if not (self.armed and self.flying) or self._failsafe:
            return False
        if self.mode in (Mode.LAND, Mode.RTL):
            return False
        self._failsafe = True
        self._event("critical", "Failsafe: ground station lost, landing")
        self.set_mode(Mode.LAND)
        return True

    def gcs_regained(self) -> None:
        self._failsafe = False

    # --- the loop -------------------------------------------------------------------------

    def step(self) -> None:
        """One physics tick, with the mode logic every MODE_PERIOD_TICKS."""
        self.sim.step()
        if self.sim.tick % MODE_PERIOD_TICKS == 0:
            self._update_modes(MODE_PERIOD_TICKS * self.sim.plant.dt)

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

    def _update_modes(self, dt: float) -> None:
        if not self.armed:
            return
        fault = self.check_faults()
        if fault:
            self._fault(fault)
            return
        p = self.params
        x = self.state
        ref = self.sim.reference
        if not self.flying:
            return
        if self._takeoff_alt is not None and x[2] >= self._takeoff_alt - 0.5:
            self._takeoff_alt = None
        landing = self.mode is Mode.LAND or (self.mode is Mode.RTL and self._rtl_phase == "land")
        if self.mode is Mode.RTL and self._rtl_phase == "climb":
            ref.z = max(p["RTL_ALT"], ref.z)
            if x[2] >= ref.z - 0.3:
                self._rtl_phase = "return"
                ref.x, ref.y = 0.0, 0.0
        elif (
            self.mode is Mode.RTL
            and self._rtl_phase == "return"
            and math.hypot(x[0], x[1]) < 0.3
            and math.hypot(x[6], x[7]) < 0.2
        ):
            self._rtl_phase = "land"
        if landing:
            ref.z = max(ref.z - p["LAND_SPEED"] * dt, GROUND_REFERENCE)
            if self.sim.plant.on_ground:
                if self._ground_since is None:
                    self._ground_since = self.t
                elif self.t - self._ground_since >= LANDED_DISARM_S:
                    self._ground_since = None
                    self._disarm("Landed, disarming")
            else:
                self._ground_since = None
