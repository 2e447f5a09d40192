"""Closed-loop poles of the linear cascade, per axis (hover model, eq. 3, small angles, yaw 0).

Continuous time: the loop rates (250 Hz and 500 Hz by default) are far above the poles, so
sampling is neglected. x pairs with pitch and y with roll, as in eq. (6).

x axis, states (x, x', theta, theta'), b = L/I_y:
    x'' = g·theta,  theta_r = -(k_x^p x + k_x^d x'),
    theta'' = -b[K^p (theta - theta_r) + K^d (theta' - theta_r')]
with ``theta_r' = -(k_x^p x' + k_x^d g·theta)`` when the D term acts on the error rate
(ATT_D_MODE 0) and 0 when it acts on the measured rate alone (ATT_D_MODE 1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.sitl.airframe import Airframe, G

AXES = ("x", "y", "z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class AxisPoles:
    axis: str
    poles: np.ndarray  # complex, rad/s
    stable: bool  # every pole strictly in the left half-plane
    damping: float  # smallest damping ratio among the poles (1 for real poles)

    def describe(self) -> str:
        text = ", ".join(_fmt(p) for p in sorted(self.poles, key=lambda p: (p.real, p.imag)))
        flag = "" if self.stable else "   UNSTABLE: pole in the right half-plane"
        return f"{self.axis:>5}: {text}   (min damping {self.damping:.2f}){flag}"


def _fmt(p: complex) -> str:
    if abs(p.imag) < 1e-9:
        return f"{p.real:.3f}"
    return f"{p.real:.3f}{p.imag:+.3f}j"


def _horizontal(kp, kd, Kp, Kd, b, sign, error_rate: bool) -> np.ndarray:
    """Outer position PD around the inner attitude PD; ``sign`` is +1 for x, -1 for y."""
    # Position: p'' = sign·g·a, reference a_r = -sign(kp p + kd p'), a_r' = -sign(kp p' + kd p'').
    # With p'' = sign·g·a: a_r' = -sign·kp·p' - kd·g·a.
    A = np.zeros((4, 4))
    A[0, 1] = 1.0
    A[1, 2] = sign * G
    A[2, 3] = 1.0
    # a'' = -b[Kp (a - a_r) + Kd (a' - a_r')]
    ar = np.array([-sign * kp, -sign * kd, 0.0, 0.0])  # a_r as a row over the state
    ard = np.array([0.0, -sign * kp, -kd * G, 0.0]) if error_rate else np.zeros(4)
    A[3] = -b * (Kp * (np.array([0.0, 0.0, 1.0, 0.0]) - ar) + Kd * (np.array([0, 0, 0, 1.0]) - ard))
    return A


def closed_loop_matrix(axis: str, g: Gains, lim: Limits, af: Airframe) -> np.ndarray:
    """State matrix of one axis of the linear closed loop."""
    if axis == "x":
        return _horizontal(
            g.x_kp, g.x_kd, g.pitch_kp, g.pitch_kd, af.arm_length / af.Iyy, 1.0, lim.error_rate_d
        )
    if axis == "y":
        return _horizontal(
            g.y_kp, g.y_kd, g.roll_kp, g.roll_kd, af.arm_length / af.Ixx, -1.0, lim.error_rate_d
        )
    if axis == "z":
        return np.array([[0.0, 1.0], [-g.z_kp / af.mass, -g.z_kd / af.mass]])
    if axis in ("roll", "pitch"):
        b = af.arm_length / (af.Ixx if axis == "roll" else af.Iyy)
        kp, kd = (g.roll_kp, g.roll_kd) if axis == "roll" else (g.pitch_kp, g.pitch_kd)
        return np.array([[0.0, 1.0], [-b * kp, -b * kd]])
    if axis == "yaw":
        return np.array([[0.0, 1.0], [-g.yaw_kp / af.Izz, -g.yaw_kd / af.Izz]])
    raise ValueError(f"axis must be one of {', '.join(AXES)}, got {axis!r}")


def axis_poles(axis: str, g: Gains, lim: Limits, af: Airframe) -> AxisPoles:
    poles = np.linalg.eigvals(closed_loop_matrix(axis, g, lim, af))
    stable = bool(np.all(poles.real < 0))
    zetas = [(-p.real / abs(p)) if abs(p) > 0 else 0.0 for p in poles]
    return AxisPoles(axis, poles, stable, float(min(zetas)))


def cascade_poles(g: Gains, lim: Limits, af: Airframe) -> dict[str, AxisPoles]:
    """Poles of every axis, keyed by axis name."""
    return {axis: axis_poles(axis, g, lim, af) for axis in AXES}


@dataclass(frozen=True)
class LoopMargins:
    """Stability margins of one open loop, broken at the plant input."""

    loop: str
    gain_margin_db: float  # inf when the phase never reaches -180°
    phase_margin_deg: float
    crossover_rad_s: float  # gain crossover, rad/s

    def describe(self) -> str:
        gm = "inf" if math.isinf(self.gain_margin_db) else f"{self.gain_margin_db:.1f} dB"
        return (
            f"{self.loop:>12}: gain margin {gm:>9}, phase margin "
            f"{self.phase_margin_deg:6.1f}° at {self.crossover_rad_s:7.2f} rad/s"
        )


def _margins(name: str, L, w: np.ndarray) -> LoopMargins:
    s = 1j * w
    resp = L(s)
    mag = np.abs(resp)
    phase = np.unwrap(np.angle(resp))
    pm, wc = math.inf, math.nan
    cross = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
    if len(cross):
        i = cross[-1]
        wc = float(w[i])
        pm = float(np.degrees(phase[i]) + 180.0)
        pm = (pm + 180.0) % 360.0 - 180.0
    gm = math.inf
    ph = np.degrees(phase) + 180.0
    pc = np.nonzero(np.diff(np.sign(((ph + 180.0) % 360.0) - 180.0)))[0]
    for i in pc:
        if abs(((ph[i] + 180.0) % 360.0) - 180.0) < 5.0:  # a real crossing, not a wrap
            gm = min(gm, float(-20.0 * np.log10(mag[i])))
    return LoopMargins(name, gm, pm, wc)


def loop_margins(g: Gains, lim: Limits, af: Airframe) -> list[LoopMargins]:
    """Margins of the inner (attitude, yaw, altitude) and outer (x, y) loops.

    Inner: L = b(K^p + K^d s)/s² with b = L/I. Outer: the position PD around the closed inner
    loop, L = (k^p + k^d s)·g·T_in(s)/s², where T_in is the inner response to its reference
    (with the error-rate D term it is b(K^d s + K^p)/(s² + b K^d s + b K^p)).
    """
    w = np.logspace(-2, 4, 20000)
    out = []
    inner = {"roll": (g.roll_kp, g.roll_kd, af.arm_length / af.Ixx),
             "pitch": (g.pitch_kp, g.pitch_kd, af.arm_length / af.Iyy),
             "yaw": (g.yaw_kp, g.yaw_kd, 1.0 / af.Izz),
             "z": (g.z_kp, g.z_kd, 1.0 / af.mass)}  # fmt: skip
    for name, (kp, kd, b) in inner.items():
        out.append(
            _margins(f"{name} (inner)", lambda s, kp=kp, kd=kd, b=b: b * (kp + kd * s) / s**2, w)
        )
    for name, (kp, kd, key) in {
        "x": (g.x_kp, g.x_kd, "pitch"),
        "y": (g.y_kp, g.y_kd, "roll"),
    }.items():
        Kp, Kd, b = inner[key]
        if lim.error_rate_d:

            def t_in(s, Kp=Kp, Kd=Kd, b=b):
                return b * (Kd * s + Kp) / (s**2 + b * Kd * s + b * Kp)
        else:

            def t_in(s, Kp=Kp, Kd=Kd, b=b):
                return b * Kp / (s**2 + b * Kd * s + b * Kp)

        out.append(
            _margins(
                f"{name} (outer)",
                lambda s, kp=kp, kd=kd, t=t_in: (kp + kd * s) * G * t(s) / s**2,
                w,
            )
        )
    return out


def warnings_for(g: Gains, lim: Limits, af: Airframe, min_damping: float = 0.15) -> list[str]:
    """One line per axis of the linear cascade that is unstable or badly damped."""
    out = []
    for p in cascade_poles(g, lim, af).values():
        worst = max(p.poles, key=lambda z: z.real)
        if not p.stable:
            out.append(f"{p.axis} loop unstable (pole {_fmt(worst)})")
        elif p.damping < min_damping:
            out.append(f"{p.axis} loop badly damped (damping {p.damping:.2f})")
    return out


def circle_criterion_holds(
    g: Gains,
    lim: Limits,
    af: Airframe,
    k1: float,
    delay_s: float,
    headings: int = 13,
    w: np.ndarray | None = None,
) -> bool:
    """Whether the multivariable circle criterion proves the horizontal cascade absolutely
    stable for every memoryless tilt limit in the sector [k1, 1], at every heading.

    The loop is cut at the tilt limit (``position.limit_tilt``, one per body axis): its input
    is the PD's demand, rotated into the body frame, and its output the tilt reference the
    attitude loops track. What is left is linear: ``H(s)`` (2×2, body pitch and roll) maps the
    limited references back to the demand through the inner loops (error-rate D term, as
    ``closed_loop_matrix``), the hover model x'' = g·theta, y'' = -g·phi rotated by the heading,
    the outer PDs, and a lumped delay ``delay_s`` [s] for the loops' sampling. The criterion
    asks that (I + H)(I + k1·H)^-1 be strictly positive real: its Hermitian part positive
    definite at every frequency. ``H`` is stable under the linear gain k1 (the outer loops
    have no phase crossover, ``loop_margins``), which the criterion also needs.
    """
    if not lim.error_rate_d:
        return False  # the measured-rate D term is unstable already in the linear loop
    w = np.logspace(-3, 4, 4000) if w is None else w
    s = 1j * w
    b_p, b_r = af.arm_length / af.Iyy, af.arm_length / af.Ixx
    lag = np.exp(-s * delay_s)
    t_p = b_p * (g.pitch_kd * s + g.pitch_kp) / (s**2 + b_p * g.pitch_kd * s + b_p * g.pitch_kp)
    t_r = b_r * (g.roll_kd * s + g.roll_kp) / (s**2 + b_r * g.roll_kd * s + b_r * g.roll_kp)
    c_x, c_y = g.x_kp + g.x_kd * s, g.y_kp + g.y_kd * s
    eye = np.eye(2)[None]
    for psi in np.linspace(0.0, math.pi, headings):
        c, sn = math.cos(psi), math.sin(psi)
        rot = np.array([[c, -sn], [sn, c]])  # world demand (a, b) -> body (theta_r, phi_r)
        acc = np.array([[c, sn], [sn, -c]])  # body tilt -> world (x'', y'') / g
        # demand = -H · limited reference, with H = -rot · diag(-C_x, C_y) · g/s² · acc · T
        H = np.zeros((len(w), 2, 2), dtype=complex)
        for i in range(2):
            for j in range(2):
                H[:, i, j] = (
                    -(rot[i, 0] * -c_x * acc[0, j] + rot[i, 1] * c_y * acc[1, j])
                    * G
                    / s**2
                    * (t_p if j == 0 else t_r)
                    * lag
                )
        Z = (eye + H) @ np.linalg.inv(eye + k1 * H)
        herm = 0.5 * (Z + np.conj(np.transpose(Z, (0, 2, 1))))
        if not np.all(np.linalg.eigvalsh(herm)[:, 0] > 0.0):
            return False
    return True


def leash_sector(lim: Limits) -> float:
    """The least ratio of the smooth tilt limit's output to its input over the demands the
    leash allows, |d| <= leash: tanh(L/m)·m/L. Without a leash the demand is unbounded and
    the ratio falls to 0, where no circle criterion holds for a loop with two integrators."""
    if lim.leash <= 0.0 or not lim.smooth_tilt:
        return 0.0
    r = lim.leash / lim.tilt_max
    return math.tanh(r) / r
