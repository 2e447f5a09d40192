"""GUIDED (4): a ground station or a companion computer flies the vehicle with setpoints.

How each setpoint becomes the reference that eq. (6) tracks (``cascade.Reference``):

- position: the shaper's target (XY and Z POSITION); the shaped reference moves to it at
  WPNAV_SPEED horizontally, as a vector: each horizontal axis at its share of the speed and
  of POS_ACC_MAX along the line to the target, so the two arrive together and a diagonal is
  no faster than a move along an axis; WPNAV_SPEED_UP and _DN vertically;
- velocity: the shaper's velocity command (VELOCITY), reached at POS_ACC_MAX and capped by
  the same speeds; the position follows;
- acceleration: integrated into the velocity command each update, within the same caps; a
  new acceleration goes on from the velocity the last one reached (from the vehicle's own
  velocity when it starts), as ArduCopter's position controller integrates it;
- position and velocity: the target moves at the velocity, which the shaper also takes as a
  feed-forward, so it follows without the square-root law's lag;
- velocity and acceleration: the velocity command, moved by the acceleration;
- attitude (SET_ATTITUDE_TARGET): the horizontal loop released (ATTITUDE) to the target's
  roll and pitch, at most ANGLE_MAX of lean; its thrust a climb-rate demand (0.5 holds, 1
  climbs at WPNAV_SPEED_UP, 0 descends at WPNAV_SPEED_DN), or with GUID_OPTIONS bit 8 the
  collective itself; body rates, when given, turn the target at that rate.

The heading: an angle, an angle with a rate (the angle is held), a rate alone, or neither,
when it follows the direction of travel. Velocity, acceleration and attitude targets not
renewed within GUID_TIMEOUT stop (an attitude target levels, keeping yaw); a position target
holds for ever. As ArduCopter.
"""

from __future__ import annotations

import math

from quad_sitl.autopilot.cascade import XY, Yaw, Z
from quad_sitl.autopilot.mode import FlightMode, Mode, YawSlew
from quad_sitl.autopilot.shaping import ShaperLimits
from quad_sitl.sitl.dynamics import MODEL_TILT_MAX

FOLLOW_SPEED = 0.5  # m/s: slower than this, a heading that follows travel stays as it is
LINE_FLOOR = 0.05  # the least share of the speed an axis gets on a line (it still holds)


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class Guided(FlightMode):
    mode = Mode.GUIDED

    def __init__(self, fc) -> None:
        super().__init__(fc)
        self.submode = "hold"
        self.speed: float | None = None  # m/s, DO_CHANGE_SPEED's horizontal speed
        self.speed_up: float | None = None  # m/s, DO_CHANGE_SPEED's climb speed (type 2)
        self.speed_dn: float | None = None  # m/s, its descent speed (type 3)
        self._slew: YawSlew | None = None  # CONDITION_YAW turning at its rate
        self._stamp = 0.0  # s, when the last timed target came
        self._timed = False  # the target stops at GUID_TIMEOUT (velocity, accel, attitude)
        self._vel = (0.0, 0.0, 0.0)  # m/s, the velocity command (NWU)
        self._acc = (0.0, 0.0, 0.0)  # m/s², the acceleration command
        self._yaw_follows = False
        self._rates: tuple[float, float, float] | None = None  # rad/s, attitude's body rates
        self._attitude = (0.0, 0.0, 0.0)  # rad, the attitude target (paper frame)
        self._climb_rate = 0.0  # m/s, the attitude target's climb-rate demand

    def enter(self) -> str | None:
        self.submode = "hold"
        self._timed = False
        self.speed = self.speed_up = self.speed_dn = None
        self._slew = None
        if self.fc.flying:
            self.fc.hold_position(self._xy_limits())
        else:
            self.fc.idle()
        return None

    # --- what setpoints ask ---------------------------------------------------------------

    def _xy_limits(self):
        return None if self.speed is None else self.fc.xy_limits(self.speed)

    def _line_limits(self, target) -> tuple[ShaperLimits | None, ShaperLimits | None]:
        """(x's, y's) limits for a move to ``target`` [m, NWU] from the shaped reference:
        the horizontal speed and acceleration split along the line, so the vector speed stays
        within it (each axis shaped alone would reach it on both: 1.41 times it diagonally).
        A share never falls below LINE_FLOOR of the whole, so each axis still holds itself."""
        sx, sy, _ = self.fc.sim.cascade.shapers
        dx, dy = target[0] - sx.r, target[1] - sy.r
        d = math.hypot(dx, dy)
        if d < 0.01:
            return self._xy_limits(), None
        lim = self.fc.sim.cascade.limits
        speed = self.speed if self.speed is not None else lim.vel_xy
        acc = self.fc.params["POS_ACC_MAX"]

        def share(c: float) -> ShaperLimits:
            c = max(abs(c) / d, LINE_FLOOR)
            return ShaperLimits(speed * c, speed * c, acc * c)

        return share(dx), share(dy)

    def _z_limits(self) -> ShaperLimits | None:
        """The vertical shaper's limits with DO_CHANGE_SPEED's climb or descent speed, or
        None for the defaults (WPNAV_SPEED_UP, _DN)."""
        if self.speed_up is None and self.speed_dn is None:
            return None
        lim = self.fc.sim.cascade.limits
        return ShaperLimits(self.speed_up or lim.vel_up, self.speed_dn or lim.vel_dn,
                            lim.acc_max)  # fmt: skip

    def _ready(self, what: str) -> str | None:
        if self.fc.mode is not Mode.GUIDED:
            return f"{what} ignored: mode is {self.fc.mode.name}, not GUIDED"
        if not (self.fc.armed and self.fc.flying):
            return f"{what} ignored: take off first"
        return None

    def _leave_attitude(self) -> None:
        """Back from an attitude target: the horizontal shaper starts from the motion."""
        if not self.fc.ref.positional:
            self.fc.sim.cascade.start_from(self.fc.state, vertical=False)
        if self.fc.ref.z_mode is not Z.POSITION and self.submode == "angle":
            self.fc.sim.cascade.start_from(self.fc.state, horizontal=False)

    def takeoff(self, altitude: float) -> tuple[bool, str]:
        """Climb to ``altitude`` m above home; 0 takes PILOT_TKOFF_ALT."""
        fc = self.fc
        if altitude == 0.0:
            altitude = fc.params["PILOT_TKOFF_ALT"] / 100.0
        if not math.isfinite(altitude) or not 0.5 <= altitude <= 500.0:
            return False, f"Takeoff: altitude {altitude:g} m outside [0.5, 500]"
        if not fc.armed:
            return False, "Takeoff: not armed"
        if fc.flying:
            return False, "Takeoff: already flying"
        x = fc.state
        fc.sim.cascade.reset(x[0], x[1], x[2])
        ref = fc.ref
        ref.x, ref.y, ref.z, ref.psi = x[0], x[1], fc.home[2] + altitude, x[5]
        ref.xy, ref.z_mode, ref.yaw = XY.POSITION, Z.POSITION, Yaw.ANGLE
        ref.vx = ref.vy = ref.vz = 0.0
        fc.climbing_to(ref.z)
        self.submode = "takeoff"
        self._timed = False
        fc.event("info", f"Takeoff to {altitude:g} m")
        return True, ""

    def set_position(
        self, x: float, y: float, z: float, psi: float | None = None, follow: bool = False
    ) -> tuple[bool, str]:
        """Fly to (x, y, z) [m, NWU] and hold; heading ``psi`` [rad], or the direction of
        travel with ``follow``, or as it is."""
        return self.set_target(position=(x, y, z), yaw=psi, yaw_follows=follow)

    def set_target(
        self,
        position: tuple[float, float, float] | None = None,
        velocity: tuple[float, float, float] | None = None,
        acceleration: tuple[float, float, float] | None = None,
        yaw: float | None = None,
        yaw_rate: float | None = None,
        yaw_follows: bool = False,
    ) -> tuple[bool, str]:
        """A SET_POSITION_TARGET_* pattern ArduCopter accepts, in the paper's frame (m, m/s,
        m/s², rad, rad/s; heights above the origin). The caller has checked the pattern."""
        why = self._ready("setpoint")
        if why:
            return False, why
        values = [*(position or ()), *(velocity or ()), *(acceleration or ())]
        values += [v for v in (yaw, yaw_rate) if v is not None]
        if not _finite(*values):
            return False, "setpoint ignored: non-finite value"
        if position is not None and position[2] < self.fc.home[2] - 0.01:
            return False, f"setpoint ignored: {position[2] - self.fc.home[2]:g} m is below home"
        fc = self.fc
        self._leave_attitude()
        ref = fc.ref
        accelerating = position is None and velocity is None
        if accelerating and self.submode not in ("vel", "accel"):
            x = fc.state  # an acceleration starts from where the vehicle is going
            self._vel = (x[6], x[7], x[8])
        elif not accelerating:
            self._vel = velocity or (0.0, 0.0, 0.0)
        ref.limits_xy, ref.limits_z = self._xy_limits(), self._z_limits()
        ref.limits_y = None
        if position is not None and velocity is None:
            ref.limits_xy, ref.limits_y = self._line_limits(position)
        self._acc = acceleration or (0.0, 0.0, 0.0)
        if position is not None:
            ref.x, ref.y, ref.z = position
            ref.xy, ref.z_mode = XY.POSITION, Z.POSITION
            ref.vx, ref.vy, ref.vz = self._vel
            self.submode = "posvel" if velocity is not None else "pos"
        else:
            ref.xy, ref.z_mode = XY.VELOCITY, Z.VELOCITY
            ref.vx, ref.vy, ref.vz = self._vel
            self.submode = "vel" if velocity is not None else "accel"
        # Velocity and acceleration stop at GUID_TIMEOUT; a position alone never times out.
        self._timed = velocity is not None or acceleration is not None
        self._stamp = fc.t
        self._yaw_follows = False
        if yaw is not None or yaw_rate is not None or yaw_follows:
            self._slew = None  # a setpoint's own heading replaces a CONDITION_YAW turn
        if yaw is not None:
            ref.yaw, ref.psi = Yaw.ANGLE, yaw
        elif yaw_rate is not None:
            ref.yaw, ref.psi_rate = Yaw.RATE, yaw_rate
        elif yaw_follows:
            self._yaw_follows = True
            ref.yaw = Yaw.ANGLE
        elif ref.yaw is Yaw.RATE:  # a rate held before and not renewed: hold where it is
            ref.yaw, ref.psi = Yaw.ANGLE, fc.state[5]
        return True, ""

    def set_attitude(
        self,
        phi: float,
        theta: float,
        psi: float | None = None,
        climb: float | None = None,
        thrust: float | None = None,
        rates: tuple[float, float, float] | None = None,
    ) -> tuple[bool, str]:
        """An attitude target (rad, paper frame): lean ``phi``, ``theta`` (at most ANGLE_MAX
        of lean together), heading ``psi``; ``climb`` [m/s] holds, or ``thrust`` [fraction
        of the maximum collective] sets the collective; ``rates`` [rad/s, paper frame Euler
        rates] turn the target. Neither climb nor thrust: the altitude is held."""
        why = self._ready("attitude target")
        if why:
            return False, why
        if not _finite(phi, theta, *(v for v in (psi, climb, thrust) if v is not None)):
            return False, "attitude target ignored: non-finite value"
        if max(abs(phi), abs(theta)) > MODEL_TILT_MAX:
            limit = f"±{MODEL_TILT_MAX:g} rad"
            return False, f"attitude target ignored: roll and pitch must be within {limit}"
        fc = self.fc
        ref = fc.ref
        phi, theta = self._lean_limited(phi, theta)
        ref.xy = XY.ATTITUDE
        ref.phi, ref.theta = phi, theta
        self._attitude = (phi, theta, psi if psi is not None else fc.state[5])
        self._rates = rates
        if psi is not None:
            ref.yaw, ref.psi = Yaw.ANGLE, psi
        if thrust is not None:
            ref.z_mode = Z.THRUST
            ref.thrust = thrust * fc.sim.nominal.max_thrust
        elif climb:
            ref.z_mode, ref.vz = Z.VELOCITY, climb
            self._climb_rate = climb
        elif ref.z_mode is not Z.POSITION:  # 0.5 thrust, or none: hold the height
            fc.sim.cascade.start_from(fc.state, horizontal=False)
            ref.z_mode, ref.z, ref.vz = Z.POSITION, fc.state[2], 0.0
        self.submode = "angle"
        self._timed = True
        self._stamp = fc.t
        return True, ""

    def _lean_limited(self, phi: float, theta: float) -> tuple[float, float]:
        angle_max = math.radians(self.fc.params["ANGLE_MAX"] / 100.0)
        lean = math.hypot(phi, theta)
        if lean > angle_max:
            phi, theta = phi * angle_max / lean, theta * angle_max / lean
        return phi, theta

    def set_heading(self, psi: float, rate: float = 0.0) -> tuple[bool, str]:
        """Turn to ``psi`` [rad] and hold it, the target otherwise as it is (CONDITION_YAW), at
        ``rate`` [rad/s] when positive, else as fast as the attitude loop turns."""
        if not (math.isfinite(psi) and math.isfinite(rate)):
            return False, "heading ignored: not a number"
        self._yaw_follows = False
        ref = self.fc.ref
        if rate > 0.0:
            start = ref.psi if ref.yaw is Yaw.ANGLE else self.fc.state[5]
            self._slew = YawSlew(psi, rate)
            ref.yaw, ref.psi = Yaw.ANGLE, start
        else:
            self._slew = None
            ref.yaw, ref.psi = Yaw.ANGLE, psi
        return True, ""

    def brake_and_hold(self) -> None:
        """Stop where the vehicle can and hold (a pattern ArduCopter refuses)."""
        if self.fc.flying:
            self.fc.hold_position(self._xy_limits())
        self.submode = "hold"
        self._timed = False

    def change_speed(self, speed: float, kind: int = 0) -> tuple[bool, str]:
        """DO_CHANGE_SPEED in GUIDED: the horizontal (kind 0, 1), climb (2) or descent (3)
        speed of targets from now on [m/s]."""
        if not (math.isfinite(speed) and 0.2 <= speed <= 50.0):
            return False, f"Change speed: {speed:g} m/s outside [0.2, 50]"
        if kind == 2:
            self.speed_up = speed
        elif kind == 3:
            self.speed_dn = speed
        else:
            self.speed = speed
        ref = self.fc.ref
        ref.limits_xy, ref.limits_z = self._xy_limits(), self._z_limits()
        if self.submode == "pos":
            ref.limits_xy, ref.limits_y = self._line_limits((ref.x, ref.y))
        return True, ""

    # --- the mode's update ----------------------------------------------------------------

    def update(self, dt: float) -> None:
        fc = self.fc
        if not (fc.armed and fc.flying):
            return
        ref = fc.ref
        if self.submode == "takeoff" and fc.landed_state.name != "TAKEOFF":
            self.submode = "pos"
        if self._slew is not None and ref.yaw is Yaw.ANGLE:
            ref.psi, done = self._slew.step(ref.psi, dt)
            if done:
                self._slew = None
        if self._timed and fc.t - self._stamp > fc.params["GUID_TIMEOUT"]:
            self._timeout()
            return
        if self.submode == "angle":
            self._turn_attitude(dt)
            return
        ax, ay, az = self._acc
        if self.submode in ("vel", "accel"):
            vx, vy, vz = self._vel
            self._vel = (vx + ax * dt, vy + ay * dt, vz + az * dt)
            self._vel = self._capped(self._vel)
            ref.vx, ref.vy, ref.vz = self._vel
        elif self.submode == "posvel":
            vx, vy, vz = self._capped((self._vel[0] + ax * dt, self._vel[1] + ay * dt,
                                       self._vel[2] + az * dt))  # fmt: skip
            self._vel = (vx, vy, vz)
            ref.x, ref.y, ref.z = ref.x + vx * dt, ref.y + vy * dt, max(ref.z + vz * dt, 0.0)
            ref.vx, ref.vy, ref.vz = vx, vy, vz
        if self._yaw_follows:
            self._follow_travel()

    def _capped(self, v: tuple[float, float, float]) -> tuple[float, float, float]:
        """A velocity command within the horizontal speed (as a vector) and the climb and
        descent speeds."""
        lim = self.fc.sim.cascade.limits
        speed = self.speed if self.speed is not None else lim.vel_xy
        h = math.hypot(v[0], v[1])
        vx, vy = (v[0], v[1]) if h <= speed else (v[0] * speed / h, v[1] * speed / h)
        up, dn = self.speed_up or lim.vel_up, self.speed_dn or lim.vel_dn
        return vx, vy, min(max(v[2], -dn), up)

    def _follow_travel(self) -> None:
        fc = self.fc
        ref = fc.ref
        x = fc.state
        if ref.xy is XY.POSITION:
            dx, dy = ref.x - x[0], ref.y - x[1]
            heading_ok = math.hypot(dx, dy) > 1.0
        else:
            dx, dy = ref.vx, ref.vy
            heading_ok = math.hypot(dx, dy) > FOLLOW_SPEED
        if heading_ok:
            ref.psi = math.atan2(dy, dx)  # paper frame: x north, y west, psi from north

    def _turn_attitude(self, dt: float) -> None:
        if self._rates is None:
            return
        phi, theta, psi = self._attitude
        p, q, r = self._rates
        phi, theta = self._lean_limited(phi + p * dt, theta + q * dt)
        psi = psi + r * dt
        self._attitude = (phi, theta, psi)
        ref = self.fc.ref
        ref.phi, ref.theta = phi, theta
        ref.yaw, ref.psi = Yaw.ANGLE, psi

    def _timeout(self) -> None:
        """GUID_TIMEOUT without a new target: velocities and accelerations go to zero, an
        attitude target levels keeping its yaw."""
        fc = self.fc
        ref = fc.ref
        self._timed = False
        self._acc = (0.0, 0.0, 0.0)
        if self.submode == "angle":
            ref.phi = ref.theta = 0.0
            self._rates = None
            if ref.z_mode is not Z.POSITION:
                ref.z_mode, ref.vz = Z.VELOCITY, 0.0
            return
        self._vel = (0.0, 0.0, 0.0)
        if self.submode == "posvel":  # the target stops moving and is held
            ref.vx = ref.vy = ref.vz = 0.0
            self.submode = "pos"
        else:  # brake at POS_ACC_MAX and hold where the vehicle stops
            psi = ref.psi if ref.yaw is Yaw.ANGLE else fc.state[5]
            fc.hold_position(self._xy_limits())
            ref.psi = psi
            self.submode = "hold"
        if ref.yaw is Yaw.RATE:
            ref.yaw, ref.psi = Yaw.ANGLE, fc.state[5]
