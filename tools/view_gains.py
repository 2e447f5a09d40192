"""What the live view shows beside the gains: poles, margins and the paper's Routh condition.

For gains the page has typed but not yet sent, so a reader sees what a gain does to the
linear cascade (``autopilot/linear.py``) before the vehicle flies it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.autopilot.linear import cascade_poles, loop_margins
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.sitl.airframe import Airframe, G


def analyse(values: Mapping[str, float], airframe: Airframe) -> dict:
    """Poles per axis, margins per loop and the Routh condition of x and y, as plain data
    (JSON-ready: infinities as None). ``values`` are parameters over the defaults; a value
    out of range raises ``InputError`` from ``ParameterSet``."""
    p = ParameterSet(values)
    g, lim = Gains.from_params(p), Limits.from_params(p)
    poles = {
        axis: {
            "poles": [
                [float(z.real), float(z.imag)] for z in sorted(a.poles, key=lambda z: z.real)
            ],
            "stable": a.stable,
            "damping": a.damping,
        }
        for axis, a in cascade_poles(g, lim, airframe).items()
    }
    margins = [
        {
            "loop": m.loop,
            "gain_margin_db": _finite(m.gain_margin_db),
            "phase_margin_deg": _finite(m.phase_margin_deg),
            "crossover_rad_s": _finite(m.crossover_rad_s),
        }
        for m in loop_margins(g, lim, airframe)
    ]
    # With the D term on the measured rate (ATT_D_MODE 1) the x loop's characteristic
    # polynomial is s⁴ + bK^d s³ + bK^p s² + g·bK^p k^d s + g·bK^p k^p (FIELD-NOTES, linear.py),
    # and y's the same with the roll gains. Routh-Hurwitz asks a3·a2 > a1, which is the
    # paper's condition K^p k^d > K^d k^p (Table I fails it on x: 8·3 < 2.5·13), and then
    # a3·a2·a1 > a1² + a3²·a0, which also asks b to be large enough.
    routh = {
        "x": _routh(
            g.pitch_kp,
            g.pitch_kd,
            g.x_kp,
            g.x_kd,
            airframe.arm_length / airframe.Iyy,
            "ATT_PITCH",
            "POS_X",
        ),
        "y": _routh(
            g.roll_kp,
            g.roll_kd,
            g.y_kp,
            g.y_kd,
            airframe.arm_length / airframe.Ixx,
            "ATT_ROLL",
            "POS_Y",
        ),
    }
    return {
        "poles": poles,
        "margins": margins,
        "routh": routh,
        "routh_applies": not lim.error_rate_d,  # ATT_D_MODE 1: the D term on the measured rate
    }


def _routh(Kp: float, Kd: float, kp: float, kd: float, b: float, inner: str, outer: str) -> dict:
    a3, a2, a1, a0 = b * Kd, b * Kp, G * b * Kp * kd, G * b * Kp * kp
    paper = Kp * kd > Kd * kp
    full = min(a3, a2, a1, a0) > 0 and a3 * a2 > a1 and a3 * a2 * a1 > a1 * a1 + a3 * a3 * a0
    return {
        "holds": paper and full,
        "paper": paper,
        "text": f"{inner}_KP·{outer}_KD = {Kp * kd:.4g} {'>' if paper else '≤'} "
        f"{inner}_KD·{outer}_KP = {Kd * kp:.4g}"
        + (
            "" if paper == full else f"; and a3·a2·a1 > a1² + a3²·a0 {'holds' if full else 'fails'}"
        ),
    }


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None
