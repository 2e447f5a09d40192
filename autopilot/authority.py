"""What the airframe allows: a lower bound on rejecting a random disturbance on x or y.

Eq. (4) on x: x'' = g(theta + q_x), theta'' = (L/I_y)·u_theta. The paper's random disturbance
holds q_x for 1/rate seconds and then jumps to a new value drawn uniformly from [-peak, peak]
(sitl/disturbance.py). Cancelling a jump means tilting by it, and the tilt's acceleration is
bounded by the differential thrust the rotors have left around hover:
|theta''| <= alpha = (L/I_y)·2·min(F_h, F_max - F_h), with F_h the hover thrust per rotor and
F_max its maximum (``tilt_acceleration_limit``).

``rms_lower_bound`` takes a controller that knows each jump the instant it happens, starts
each interval at rest with the old value cancelled, and then moves the tilt optimally (a
bounded least-squares problem, ``scipy.optimize.lsq_linear``, with the tilt acceleration held
over ``dt``) to keep x near zero until the next jump, ignoring where that leaves it. No real
controller does better: the cost-to-go is convex and even (the jumps are symmetric), so rest
is the best state to meet a jump, and one interval from rest is a lower bound on the long-run
cost per interval. The expectation over jumps (the difference of two uniform draws) is taken
by quadrature, not sampling.

It is a bound on the hover model of eq. (4): it leaves out the thrust's own lever on x when
tilted, and it is loose (the state after an interval is not rest). ``python -m
autopilot.authority`` prints it for the default airframe and the varied plants of issue 6.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import lsq_linear

from sitl.airframe import Airframe, G


def tilt_acceleration_limit(af: Airframe, inertia: float | None = None) -> float:
    """The largest |theta''| [rad/s²] the rotors give around hover with the collective held:
    each of the pair may move by the lesser of its hover thrust and its headroom."""
    f_max = af.k_f * af.omega_max**2  # N, one rotor
    f_h = af.hover_thrust / 4.0  # N, one rotor at hover
    return af.arm_length * 2.0 * min(f_h, f_max - f_h) / (inertia or af.Iyy)


def interval_cost(jump: float, alpha: float, interval: float, dt: float = 1e-3) -> float:
    """Least ∫ x² dt [m²·s] over one interval after a jump of ``jump`` [rad] in q, from rest,
    with |theta''| <= ``alpha`` [rad/s²] held over steps of ``dt`` [s]."""
    n = round(interval / dt)
    # x at 4 points a step, integrated by Simpson's rule: the Riemann sum at the steps' ends
    # overstates a growing x², and a lower bound must not.
    m = 4 * n
    t = np.linspace(0.0, n * dt, m + 1)  # s
    simpson = np.ones(m + 1)
    simpson[1:-1:2], simpson[2:-1:2] = 4.0, 2.0
    w = np.sqrt(simpson * (n * dt) / (3.0 * m))
    # x(t) = g·jump·t²/2 - g·Σ_j u_j·((t - t_j)⁴ - (t - t_j - dt)⁴)/24 over t > t_j = j·dt
    s = t[:, None] - np.arange(n)[None, :] * dt
    effect = -G * (np.clip(s, 0.0, None) ** 4 - np.clip(s - dt, 0.0, None) ** 4) / 24.0
    free = G * jump * t**2 / 2.0
    if alpha <= 0.0:
        return float(np.sum((free * w) ** 2))
    # In units of alpha, solved to a tight tolerance: an optimiser that stops early overstates
    # the least cost, and so the bound (bvls on the raw problem did, by 11 % at 106 rad/s²).
    scaled = effect * w[:, None] * alpha
    res = lsq_linear(
        scaled, -free * w, bounds=(-1.0, 1.0), method="trf", tol=1e-14, max_iter=10_000
    )
    return float(2.0 * res.cost)


def rms_lower_bound(
    alpha: float, peak: float, rate_hz: float, nodes: int = 24, dt: float = 1e-3
) -> float:
    """Lower bound [m] on the RMS of x under a random disturbance of ``peak`` [rad] held for
    1/``rate_hz`` [s], for any controller whose tilt acceleration is at most ``alpha``."""
    interval = 1.0 / rate_hz
    # jump = u1 - u2 with u uniform on [-peak, peak]: triangular density on [-2 peak, 2 peak],
    # even, so integrate over [0, 2 peak] with twice the weight.
    z, wts = np.polynomial.legendre.leggauss(nodes)
    d = peak * (z + 1.0)  # [0, 2 peak]
    density = (2.0 * peak - d) / (4.0 * peak * peak)
    costs = np.array([interval_cost(float(j), alpha, interval, dt) for j in d])
    mean_cost = 2.0 * float(np.sum(wts * peak * density * costs))
    return math.sqrt(mean_cost / interval)


def _main() -> None:
    af = Airframe()
    peak = 0.25  # rad: the paper's disturbance as sitl/disturbance.py reads it
    plants = {
        "nominal": af,
        "mass +30 %, inertia +20 %": af.scaled(mass=1.3, Iyy=1.2),
        "mass +30 %, inertia -20 %": af.scaled(mass=1.3, Iyy=0.8),
    }
    for name, plant in plants.items():
        alpha = tilt_acceleration_limit(plant)
        bound = rms_lower_bound(alpha, peak, 10.0)
        print(f"{name}: |theta''| <= {alpha:.1f} rad/s², x RMS >= {1000 * bound:.2f} mm")
    print(f"with no tilt authority at all: {1000 * rms_lower_bound(0.0, peak, 10.0):.2f} mm")


if __name__ == "__main__":
    _main()
