"""Reference shaping: turns a position step into a reference the cascade can follow.

With Table I gains a raw 1 m step asks eq. (6) for 13 rad of tilt. Clipped to the tilt limit,
the attitude reference then stands still while the vehicle accelerates, the attitude loop
tracks it through its slow pole (-3.3 rad/s for pitch: s² + b·K_d·s + b·K_p), and the
vehicle overshoots in a limit cycle. Flight stacks never hand a raw step to the position PD:
ArduPilot shapes it with a square-root controller and PX4 with a jerk-limited trajectory.

This shaper moves the reference toward the target with acceleration at most ``acc_max`` and
speed at most ``vel_max``, braking on the square-root curve v = sqrt(2·a·d) and converging
exponentially (rate ``k``) in the last ``a/k²`` metres, so it never overshoots. A critically
damped second-order filter (``w_f``) follows it, so that the reference acceleration is
continuous: Table I's k_x^p = 13 rad/m leaves a linear band of 0.52/13 = 4 cm before the tilt
limit, and a jump in reference acceleration alone would push the error out of it. The filter's
impulse response is positive, so it does not overshoot either. The position loop gets the
filtered reference with its velocity and acceleration, so the error e = x - r and its
derivatives stay those of eq. (6). Turned off (POS_SHAPE 0) the raw step goes through, as in
the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class ShaperLimits:
    """One axis's limits: speeds toward + and - (a climb and a descent differ:
    WPNAV_SPEED_UP and WPNAV_SPEED_DN), acceleration, and the shaper's own constants."""

    vel_up: float = 10.0  # m/s, toward +: WPNAV_SPEED horizontally, WPNAV_SPEED_UP on z
    vel_dn: float = 10.0  # m/s, toward -: WPNAV_SPEED horizontally, WPNAV_SPEED_DN on z
    acc_max: float = 3.0  # m/s², about 0.3 g: 17° of tilt, leaving margin under the limit
    k: float = 4.0  # 1/s, gain of the final linear approach
    w_f: float = 8.0  # rad/s, natural frequency of the smoothing filter

    def speed_toward(self, d: float) -> float:
        """The speed limit [m/s] for a move of sign ``d``."""
        return self.vel_up if d >= 0.0 else self.vel_dn


class AxisShaper:
    """One axis: output position ``r`` [m], velocity ``v`` [m/s], acceleration ``a`` [m/s²]."""

    def __init__(self, r: float = 0.0) -> None:
        self.reset(r)

    def reset(
        self, r: float, v: float = 0.0, a: float = 0.0, lim: ShaperLimits | None = None
    ) -> None:
        """Start at position ``r`` [m], velocity ``v`` [m/s] and acceleration ``a`` [m/s²].

        The square-root stage is put where the smoothing filter has it in steady motion:
        r_s = r + (a + 2·w·v)/w² makes the filter's acceleration a, and v_s = v + 2·a/w its
        jerk zero. Starting both stages at r instead would ask for -2·w_f·v at once
        (-32 m/s² at 2 m/s): a vehicle caught moving would be kicked, not caught.
        """
        w = (lim or ShaperLimits()).w_f
        self.r, self.v, self.a = r, v, a
        self._r_s = r + (a + 2.0 * w * v) / (w * w)  # square-root stage
        self._v_s = v + 2.0 * a / w

    def shift(self, dr: float, dv: float, lim: ShaperLimits) -> None:
        """Move the reference by ``dr`` [m] and its velocity by ``dv`` [m/s], keeping its
        acceleration and both stages' relative state (the leash, ``cascade.py``). A reset
        from the moved state instead would rebuild the square-root stage from the
        acceleration each tick, and done every tick that feeds back: the acceleration grows
        without bound (measured: -0.1 to -1500 m/s² in 0.4 s)."""
        w = lim.w_f
        self.r += dr
        self.v += dv
        self._r_s += dr + 2.0 * dv / w
        self._v_s += dv

    @property
    def velocity_target(self) -> float:
        """The square-root stage's velocity, m/s: where the filtered reference is heading."""
        return self._v_s

    def stopping_point(self, lim: ShaperLimits) -> float:
        """Where the reference comes to rest if its target is put there now [m]."""
        return self._r_s + self._v_s * abs(self._v_s) / (2.0 * lim.acc_max)

    def update(self, target: float, dt: float, lim: ShaperLimits, v_ff: float = 0.0) -> None:
        """Advance by ``dt`` seconds toward ``target`` [m], which moves at ``v_ff`` [m/s]
        (a velocity feed-forward: a target carried along a path is followed without the lag
        a square-root law alone would leave, v²/2a)."""
        d = target - self._r_s
        linear = lim.acc_max / (lim.k * lim.k)
        if abs(d) <= linear:
            v_t = lim.k * d
        else:
            v_t = math.copysign(math.sqrt(2.0 * lim.acc_max * (abs(d) - 0.5 * linear)), d)
        self._advance(v_ff + v_t, dt, lim)

    def update_velocity(self, v_cmd: float, dt: float, lim: ShaperLimits) -> None:
        """Advance by ``dt`` seconds moving at ``v_cmd`` [m/s] (a velocity command: the
        position follows), reached at the acceleration limit."""
        self._advance(v_cmd, dt, lim)

    def _advance(self, v_t: float, dt: float, lim: ShaperLimits) -> None:
        v_t = min(max(v_t, -lim.vel_dn), lim.vel_up)
        a_s = min(max((v_t - self._v_s) / dt, -lim.acc_max), lim.acc_max)
        self._v_s += a_s * dt
        self._r_s += self._v_s * dt
        # Smoothing filter r'' = w²(r_s - r) - 2w r', semi-implicit Euler (w·dt << 2).
        w = lim.w_f
        self.a = w * w * (self._r_s - self.r) - 2.0 * w * self.v
        self.v += self.a * dt
        self.r += self.v * dt

    def arrival_bound(self, target: float, lim: ShaperLimits, tol: float = 0.05) -> float:
        """An upper bound [s] on when the filtered reference has come to rest within ``tol``
        [m] of ``target``, from the shaper's state now.

        Each term is one phase of the square-root stage, taken at its worst: braking from
        its speed at ``acc_max`` (|v|/a); travelling from the farthest point it can reach
        (the stopping point) to the target, accelerating, cruising at the speed limit toward
        it and braking (D/v + v/a, which also bounds the 2·sqrt(D/a) of a short move); the
        exponential approach at rate k from the a/k² linear zone down to ``tol``; and the
        critically damped filter's settling, 6/w_f (its residue after t is (1 + w·t)e^(-w·t),
        below 2 % at 6/w).
        """
        a = lim.acc_max
        v = self._v_s
        stop = self._r_s + v * abs(v) / (2.0 * a)
        distance = abs(target - stop)
        vm = lim.speed_toward(target - stop)
        linear = a / (lim.k * lim.k)
        tail = math.log(max(linear, tol) / tol) / lim.k
        return abs(v) / a + distance / vm + vm / a + tail + 6.0 / lim.w_f
