"""The robust compensator the paper's conclusion asks for: a low-pass disturbance observer.

Per channel, after Liu, Li & Zuo (2016), the paper's reference [15]: with the channel written
as y'' = b(u + q) (eq. 4, b known nominally), the equivalent disturbance is estimated through
F(s) = f²/(s+f)² from the measured output and the applied input, and subtracted from u.

*Measured output.* The observer takes the output's rate v = y' (velocity, or the gyro's
angular rate), which every flight controller measures. Over each loop interval T the
equivalent disturbance is known exactly from the increment of the rate and the mean input,
q_k = (v_k - v_(k-1))/(b·T) - mean(u), and the estimate is F applied to that signal:

    q_hat = F(s)·((s/b)·v - u).

Nothing is differentiated numerically beyond that exact increment, which F then filters. A
first version fed the position through F(s)·s²; its direct term f²/b met the staircase of
the sampled position, and the sawtooth reached the tilt-rate references as several rad/s of
noise.

*Rate of the estimate.* The x and y channels act through the attitude loop, whose D term needs
the rate of its reference (attitude.py); without it the compensation passes through the
attitude loop's slow pole (-3.3 rad/s on Table I) and does nothing. It comes from the same
filter state, q_hat' = F(s)·s·q, with no numerical difference.

*Discretisation.* F is realised as 1/(s+f)² scaled by f² and discretised exactly by zero-order
hold at the loop's own rate, over the interval that just ended (closed form in
``zoh_double_pole``; ``tests/test_compensator.py`` checks it against
``scipy.signal.cont2discrete``). The estimate at tick k uses the inputs applied up to tick k
and the rates measured up to tick k, never the control computed at tick k, which acts only
from then on: there is no algebraic loop.

*What limits f.* The sample rate: the discretisation is exact, so the observer is right at
any f, but its estimate acts one interval late, a phase lag of f·T at the observer's own
bandwidth. At the 250 Hz position loop, f = 80 rad/s (the default on z, 5x under the paper's
disturbance) costs 0.32 rad (18°); keep f·T well below 1. Noise: the rate's increment is
divided by b·T, so noise on v is amplified up to 2/(b·T) before F, which leaves about
(f·T/π)² of it at the sample rate: the estimate's noise grows as f². The simulation has none;
a real vehicle does.

For x and y, the vehicle's authority: to cancel q_x the vehicle must tilt by -q_x, and the
paper's random disturbance asks for a new tilt of up to ±0.25 rad every 0.1 s, while the
rotors' differential thrust around hover allows |theta''| <= 106 rad/s² (63 on a vehicle 30 %
heavy with 20 % more inertia). Over 16 disturbance seeds (tools/study.seed_rows), thrust first
and f = 10, the median seed gains 1.2x on x and 1.45x on y on the nominal plant, and a heavy
vehicle gets worse (0.8x, 0.44x): the tilt the compensation asks for takes torque the heavy
vehicle has no room for above its collective. With the attitude-first mixer (MIX_PRIORITY 1)
and f = 15 the median seed gains 1.5-1.7x, nominal or heavy, and none does worse. F's delay,
2/f, is what is left: at f = 20 it is a whole 0.1 s interval of the disturbance, and a faster
estimate asks for tilt changes the rotors cannot make. ``authority.py`` bounds what any
controller could do there, even one told each jump at once: on the heavy plant 6.88 mm RMS
thrust first and 4.94 mm attitude first, where the 5x target over the PD asks for 4.45-5.87 mm,
so no controller reaches it there on a typical seed; nominal, 4.65 mm thrust first (5x asks
for 4.84 on x, 4.47 on y) and 4.00 mm attitude first. The best simulated flight leaves
8.9 mm. At 50 mg, f = 80 gives the median seed 5-6x on x and y.
"""

from __future__ import annotations

import math

from quad_sitl.sitl.airframe import Airframe, G

CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")


def channels(
    comp_xy: float, comp_z: float, comp_att: float, af: Airframe, pos_dt: float, att_dt: float
) -> list[tuple[str, float, float, float]]:
    """(name, f [rad/s], b, dt [s]) of each observer in ``CHANNELS`` order; f = 0 is off.

    b is the nominal input gain of eq. (4): y'' = b(u + q).
    """
    return [
        ("x", comp_xy, G, pos_dt),  # x'' = g(A_x + q_x)
        ("y", comp_xy, G, pos_dt),
        ("z", comp_z, 1.0 / af.mass, pos_dt),  # z'' = (u + q_z)/m
        ("roll", comp_att, af.arm_length / af.Ixx, att_dt),  # phi'' = L/Ix (u_phi + q_phi)
        ("pitch", comp_att, af.arm_length / af.Iyy, att_dt),
        ("yaw", comp_att, 1.0 / af.Izz, att_dt),
    ]


def position_inputs(
    x, a_x: float, a_y: float, thrust: float, mass: float
) -> tuple[float, float, float]:
    """Inputs of the x, y, z observers now: the tilts A_x = a_x/g, A_y = a_y/g [rad] of the
    hover model's acceleration (``position.hover_acceleration``) and the vertical part of the
    applied thrust beyond the nominal weight [N]."""
    return a_x / G, a_y / G, thrust * math.cos(x[3]) * math.cos(x[4]) - mass * G


class DisturbanceObserver:
    """One channel y'' = b(u + q). ``update(v, u)`` returns (q_hat, q_hat'): the estimate in the
    units of u, and its rate in units of u per second.

    ``v`` is the rate y' measured now, ``u`` the mean input over the interval since the last
    call (the held input, or the mean of a measured one at both ends).
    """

    def __init__(self, f: float, b: float, dt: float) -> None:
        if not (f > 0 and b != 0 and dt > 0):
            raise ValueError("observer needs f > 0, b != 0 and dt > 0")
        self.f, self.b, self.dt = f, b, dt
        self.ad, self.bd = zoh_double_pole(f, dt)
        self.v = 0.0  # rate at the last call
        self.x = (0.0, 0.0)  # state (x1, x1') of 1/(s+f)² driven by the interval's q

    def reset(self, v: float, q: float = 0.0) -> None:
        """Start at rest at the rate ``v``, with the estimate at ``q``."""
        self.v = v
        self.x = (q / (self.f * self.f), 0.0)

    def update(self, v: float, u: float) -> tuple[float, float]:
        """(q_hat, q_hat') at the end of an interval over which the rate went from its last
        value to ``v`` and the mean input was ``u``."""
        # The equivalent disturbance over the interval, exactly: y'' = b(u + q) integrated.
        q = (v - self.v) / (self.b * self.dt) - u
        self.v = v
        (a11, a12), (a21, a22) = self.ad
        b1, b2 = self.bd
        x1, x2 = self.x
        x1, x2 = a11 * x1 + a12 * x2 + b1 * q, a21 * x1 + a22 * x2 + b2 * q
        self.x = (x1, x2)
        f2 = self.f * self.f
        return f2 * x1, f2 * x2  # F·q and F·s·q


def zoh_double_pole(
    f: float, dt: float
) -> tuple[tuple[tuple[float, float], tuple[float, float]], tuple[float, float]]:
    """Exact zero-order-hold discretisation (Ad, Bd) of x'' + 2f·x' + f²·x = w, state (x, x').

    With A = [[0, 1], [-f², -2f]], e^(AT) = e^(-fT)·[[1 + fT, T], [-f²T, 1 - fT]] and
    Bd = ∫₀ᵀ e^(Aτ)·[0, 1]ᵀ dτ = [(1 - e^(-fT)(1 + fT))/f², T·e^(-fT)].
    """
    e = math.exp(-f * dt)
    ad = ((e * (1.0 + f * dt), e * dt), (-e * f * f * dt, e * (1.0 - f * dt)))
    bd = ((1.0 - e * (1.0 + f * dt)) / (f * f), dt * e)
    return ad, bd
