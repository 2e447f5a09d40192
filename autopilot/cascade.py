"""The cascade: position loop (eq. 6) -> attitude loop (eq. 7) -> mixer (eq. 2).

Contract: the loops are called by a scheduler at their own rates with the simulated time and
the measured state; ``attitude_update`` returns the rotor speed commands to hold until its next
call. The controller knows only the *nominal* airframe, never the plant's scaled one.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from quad_sitl.autopilot.attitude import attitude_pd, wrap_pi
from quad_sitl.autopilot.compensator import DisturbanceObserver, channels, position_inputs
from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.autopilot.mixer import mix
from quad_sitl.autopilot.position import (
    collective_thrust,
    hover_acceleration,
    leash_scale,
    tilt_references,
)
from quad_sitl.autopilot.shaping import AxisShaper, ShaperLimits
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.dynamics import MODEL_TILT_MAX, rotor_inputs


class XY(enum.IntEnum):
    """What the horizontal loop tracks."""

    POSITION = 0  # a target position (moving at vx, vy when those are set: a feed-forward)
    VELOCITY = 1  # a velocity command; the position follows
    ATTITUDE = 2  # released: phi and theta are the attitude references (the paper's steps)


class Z(enum.IntEnum):
    """What the vertical loop tracks."""

    POSITION = 0  # a target height (moving at vz: a feed-forward)
    VELOCITY = 1  # a climb-rate command
    THRUST = 2  # released: ``thrust`` is the collective (STABILIZE's throttle)


class Yaw(enum.IntEnum):
    ANGLE = 0  # psi is the heading to hold
    RATE = 1  # psi_rate is the yaw rate; the heading reference follows from where it is


@dataclass
class Reference:
    """What the controllers track, in the paper's NWU frame, and how.

    The modes (autopilot/mode_*.py) set it; the cascade reads it at every position tick.
    Position and velocity targets go through the shaper of ``shaping.py`` unless it is turned
    off, with the limits ``limits_xy`` and ``limits_z`` when a mode sets its own (LOITER's
    speed, LAND's descent), else the cascade's (WPNAV_SPEED, WPNAV_SPEED_UP/DN, POS_ACC_MAX).
    """

    x: float = 0.0  # m, north
    y: float = 0.0  # m, west
    z: float = 0.0  # m, up
    psi: float = 0.0  # rad
    phi: float = 0.0  # rad, with xy ATTITUDE
    theta: float = 0.0  # rad, with xy ATTITUDE
    vx: float = 0.0  # m/s: the command with xy VELOCITY, the target's motion with POSITION
    vy: float = 0.0  # m/s
    vz: float = 0.0  # m/s, up
    thrust: float = 0.0  # N, the collective with z THRUST
    psi_rate: float = 0.0  # rad/s, with yaw RATE
    xy: XY = XY.POSITION
    z_mode: Z = Z.POSITION
    yaw: Yaw = Yaw.ANGLE
    limits_xy: ShaperLimits | None = None
    limits_z: ShaperLimits | None = None
    # y's own limits when a mode sets them apart from x's (GUIDED's move along a line, each
    # axis at its share of the speed); None: the same as x. Whoever sets limits_xy sets it.
    limits_y: ShaperLimits | None = None

    @property
    def positional(self) -> bool:
        """Whether the horizontal position loop is engaged (eq. 6 on x and y)."""
        return self.xy is not XY.ATTITUDE


@dataclass
class AttitudeTarget:
    """The attitude loop's references at the last position tick, for telemetry and plots."""

    phi_r: float = 0.0  # rad
    theta_r: float = 0.0  # rad
    psi_r: float = 0.0  # rad
    phid_r: float = 0.0  # rad/s
    thetad_r: float = 0.0  # rad/s
    u_z: float = 0.0  # N
    psid_r: float = 0.0  # rad/s, the yaw reference's rate (yaw RATE)


ATTITUDE_REF_MAX = MODEL_TILT_MAX  # rad, the largest attitude step reference


class Cascade:
    """Controller state: the shapers, the position loop's last output and when it was computed."""

    def __init__(self, gains: Gains, limits: Limits, airframe: Airframe) -> None:
        self.gains = gains
        self.limits = limits
        self.airframe = airframe
        self.target = AttitudeTarget(u_z=airframe.hover_thrust)
        self.shapers = (AxisShaper(), AxisShaper(), AxisShaper())
        self._shaper_key: tuple | None = None
        self._limits_xy = self._limits_z = ShaperLimits()
        self._t_pos: float | None = None
        self._psi_r: float | None = None  # rad, the heading reference under yaw RATE
        self.u = (0.0, 0.0, 0.0, 0.0)  # last virtual inputs (u_z, u_phi, u_theta, u_psi)
        self.pos_dt, self.att_dt = 1.0 / 250, 1.0 / 500  # s, set by the scheduler
        self._applied = (airframe.hover_thrust, 0.0, 0.0, 0.0)  # after the mixer's limits
        self._observers: dict[str, DisturbanceObserver] = {}
        self._observer_config: tuple | None = None
        self._observers_fresh = True
        self.q_hat = (0.0,) * 6  # the compensator's estimates, x y z roll pitch yaw
        self._u_then = (0.0, 0.0, 0.0)  # x, y, z observer inputs at the last position tick

    def reset(
        self, x: float, y: float, z: float, vx: float = 0.0, vy: float = 0.0, vz: float = 0.0
    ) -> None:
        """Start the shaped reference at a position [m] and velocity [m/s] at rest."""
        lims = self.shaper_limits
        for shaper, r, v, lim in zip(self.shapers, (x, y, z), (vx, vy, vz), lims, strict=True):
            shaper.reset(r, v, 0.0, lim)
        self._t_pos = None
        self._observers_fresh = True

    def start_from(self, x, horizontal: bool = True, vertical: bool = True) -> None:
        """Start the shaped reference of the chosen axes at the vehicle's own position,
        velocity and (hover-model) acceleration, from the state ``x``.

        Every entry into position control goes through here (mode changes, the end of an
        attitude step, takeoff), so the loop never starts far from its reference: a
        reference left at rest beside a vehicle moving at 5 m/s asks eq. (6) for tens of
        radians, and the saturated cascade then oscillates (docs/recovery.md).
        """
        self._follow(x, horizontal, vertical)
        self._t_pos = None
        self._observers_fresh = True

    def stop_here(self, x, ref: Reference | None = None) -> tuple[float, float, float]:
        """Brake the shaped reference from the vehicle's state; returns where it will stop,
        under the limits ``ref`` sets (or the cascade's)."""
        self.start_from(x)
        lims = self.limits_for(ref) if ref is not None else self.shaper_limits
        return tuple(s.stopping_point(lim) for s, lim in zip(self.shapers, lims, strict=True))

    def _follow(self, x, horizontal: bool, vertical: bool) -> None:
        lxy, _, lz = self.shaper_limits
        if horizontal:
            a_x, a_y = hover_acceleration(x)
            self.shapers[0].reset(x[0], x[6], a_x, lxy)
            self.shapers[1].reset(x[1], x[7], a_y, lxy)
        if vertical:
            self.shapers[2].reset(x[2], x[8], 0.0, lz)

    @property
    def shaper_limits(self) -> tuple[ShaperLimits, ShaperLimits, ShaperLimits]:
        """The shaper's limits on x, y, z under the current ``limits`` (WPNAV_SPEED,
        WPNAV_SPEED_UP, WPNAV_SPEED_DN, POS_ACC_MAX)."""
        lim = self.limits
        key = (lim.vel_xy, lim.vel_up, lim.vel_dn, lim.acc_max)
        if key != self._shaper_key:
            self._shaper_key = key
            self._limits_xy = ShaperLimits(lim.vel_xy, lim.vel_xy, lim.acc_max)
            self._limits_z = ShaperLimits(lim.vel_up, lim.vel_dn, lim.acc_max)
        return self._limits_xy, self._limits_xy, self._limits_z

    def limits_for(self, ref: Reference) -> tuple[ShaperLimits, ShaperLimits, ShaperLimits]:
        """The limits each axis's shaper flies under ``ref``."""
        lxy, _, lz = self.shaper_limits
        lxy = ref.limits_xy or lxy
        return lxy, ref.limits_y or lxy, ref.limits_z or lz

    @property
    def shaped_reference(self) -> tuple[float, float, float]:
        """The position the loop is tracking now, m."""
        return tuple(s.r for s in self.shapers)

    def update_position(self, t: float, x, ref: Reference) -> AttitudeTarget:
        g, lim = self.gains, self.limits
        self._last_state = x
        sx, sy, sz = self.shapers
        dt = 0.0 if self._t_pos is None else t - self._t_pos
        a_x, a_y = hover_acceleration(x)
        if lim.shaping:
            if dt > 0.0:
                lx, ly, lz = self.limits_for(ref)
                if ref.z_mode is Z.POSITION:
                    sz.update(ref.z, dt, lz, ref.vz)
                elif ref.z_mode is Z.VELOCITY:
                    sz.update_velocity(ref.vz, dt, lz)
                if ref.xy is XY.POSITION:
                    sx.update(ref.x, dt, lx, ref.vx)
                    sy.update(ref.y, dt, ly, ref.vy)
                elif ref.xy is XY.VELOCITY:
                    sx.update_velocity(ref.vx, dt, lx)
                    sy.update_velocity(ref.vy, dt, ly)
        else:
            sz.reset(ref.z)
            sx.reset(ref.x)
            sy.reset(ref.y)
        if ref.positional and lim.leash > 0.0:
            # The leash (position.leash_scale): beyond it the reference is pulled toward the
            # vehicle, keeping its acceleration, so the PD's demand stays where the attitude
            # loop can follow it and the shaper brings the vehicle home.
            e_x, e_y = x[0] - sx.r, x[1] - sy.r
            de_x, de_y = x[6] - sx.v, x[7] - sy.v
            s = leash_scale(e_x, de_x, e_y, de_y, g, lim.leash)
            if s < 1.0:
                lx, ly, _ = self.limits_for(ref)
                sx.shift((1.0 - s) * e_x, (1.0 - s) * de_x, lx)
                sy.shift((1.0 - s) * e_y, (1.0 - s) * de_y, ly)
        q_x = q_y = q_z = dq_x = dq_y = 0.0
        if lim.comp_xy or lim.comp_z or lim.comp_att:
            obs = self._compensator()
            # x, y: the tilt (x'' = g(A_x + q_x), eq. 4) is measured, so its mean over the
            # interval is that of both ends; z: the vertical part of the applied thrust.
            u_now = position_inputs(x, a_x, a_y, self._applied[0], self.airframe.mass)
            u_mean = [0.5 * (a + b) for a, b in zip(self._u_then, u_now, strict=True)]
            self._u_then = u_now
            if lim.comp_xy:
                q_x, dq_x = obs["x"].update(x[6], u_mean[0])
                q_y, dq_y = obs["y"].update(x[7], u_mean[1])
            if lim.comp_z:
                q_z, _ = obs["z"].update(x[8], u_mean[2])  # z'' = (u + q_z)/m
            self.q_hat = (q_x, q_y, q_z, *self.q_hat[3:])
        if ref.positional:
            phi_r, theta_r, phid_r, thetad_r = tilt_references(
                x, a_x, a_y, sx.r, sy.r, sx.v, sy.v, sx.a, sy.a, g, lim, q_x, q_y, dq_x, dq_y
            )
        else:
            # Released: the paper's attitude step; the horizontal shapers follow the vehicle,
            # so re-engaging the loop starts from where it is and how it moves.
            self._follow(x, horizontal=True, vertical=False)
            m = ATTITUDE_REF_MAX
            phi_r, theta_r = min(max(ref.phi, -m), m), min(max(ref.theta, -m), m)
            phid_r = thetad_r = 0.0
        if ref.z_mode is Z.THRUST:
            # The pilot's collective, with the tilt compensation the loop would add (ArduCopter's
            # angle boost); the vertical shaper follows the vehicle for a seamless hand-back.
            self._follow(x, horizontal=False, vertical=True)
            u_z = ref.thrust
            if lim.tilt_compensation:
                u_z /= max(math.cos(x[3]) * math.cos(x[4]), 0.5)
        else:
            u_z = collective_thrust(x, sz.r, sz.v, g, lim, self.airframe.mass, q_z)
        if ref.yaw is Yaw.RATE:
            if self._psi_r is None:
                self._psi_r = x[5]
            self._psi_r = wrap_pi(self._psi_r + ref.psi_rate * dt)
            psi_r, psid_r = self._psi_r, ref.psi_rate
        else:
            self._psi_r = None
            psi_r, psid_r = ref.psi, 0.0
        self.target = AttitudeTarget(phi_r, theta_r, psi_r, phid_r, thetad_r, u_z, psid_r)
        self._t_pos = t
        return self.target

    def update_attitude(self, t: float, x) -> tuple[float, float, float, float]:
        """Rotor speed commands [rad/s] from eq. (7) and the mixer."""
        tg, lim = self.target, self.limits
        self._last_state = x
        # First-order hold: between position ticks the references move at their rates.
        dt = 0.0 if self._t_pos is None else t - self._t_pos
        m = max(lim.tilt_max, abs(tg.phi_r), abs(tg.theta_r))
        phi_r = min(max(tg.phi_r + tg.phid_r * dt, -m), m)
        theta_r = min(max(tg.theta_r + tg.thetad_r * dt, -m), m)
        u_phi, u_theta, u_psi = attitude_pd(
            x, phi_r, theta_r, tg.psi_r, tg.phid_r, tg.thetad_r, self.gains, lim, tg.psid_r
        )
        if lim.comp_att:
            obs = self._compensator()
            _, a_phi, a_theta, a_psi = self._applied
            q_phi, _ = obs["roll"].update(x[9], a_phi)  # phi'' = L/Ix (u_phi + q_phi), eq. (4)
            q_theta, _ = obs["pitch"].update(x[10], a_theta)
            q_psi, _ = obs["yaw"].update(x[11], a_psi)
            u_phi, u_theta, u_psi = u_phi - q_phi, u_theta - q_theta, u_psi - q_psi
            self.q_hat = (*self.q_hat[:3], q_phi, q_theta, q_psi)
        self.u = (tg.u_z, u_phi, u_theta, u_psi)
        omega = mix(tg.u_z, u_phi, u_theta, u_psi, self.airframe, lim.thrust_min,
                    lim.thrust_max, lim.attitude_first)  # fmt: skip
        if lim.comp_xy or lim.comp_z or lim.comp_att:
            self._applied = rotor_inputs(omega, self.airframe)[:4]  # what the mixer delivered
        return omega

    def _compensator(self) -> dict[str, DisturbanceObserver]:
        """The observers, rebuilt when their settings change and restarted at rest after a
        reset (takeoff, mode change), so no stale estimate kicks the vehicle."""
        lim, af = self.limits, self.airframe
        config = (lim.comp_xy, lim.comp_z, lim.comp_att, self.pos_dt, self.att_dt)
        if config != self._observer_config:
            self._observer_config = config
            self._observers = {}
            for name, f, b, dt in channels(*config[:3], af, self.pos_dt, self.att_dt):
                if f > 0:
                    self._observers[name] = DisturbanceObserver(f, b, dt)
            self._observers_fresh = True
        if self._observers_fresh:
            self._observers_fresh = False
            x = self._last_state
            # at the measured rates, with zero estimates
            start = {"x": x[6], "y": x[7], "z": x[8], "roll": x[9], "pitch": x[10], "yaw": x[11]}
            for name, o in self._observers.items():
                o.reset(start[name])
            self._u_then = position_inputs(x, *hover_acceleration(x), self._applied[0], af.mass)
        return self._observers
