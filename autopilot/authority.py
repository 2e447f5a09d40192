"""What the airframe allows: lower bounds on rejecting a random disturbance on x or y.

Eq. (4) on x: x'' = g(theta + q_x), theta'' = (L/I_y)·u_theta. The paper's random disturbance
holds q_x for 1/rate seconds and then jumps to a new value drawn uniformly from [-peak, peak]
(sitl/disturbance.py). Cancelling a jump means tilting by it, and the tilt's acceleration is
bounded by the differential thrust the rotors have left around their collective:
|theta''| <= alpha = (L/I_y)·2·min(F_c, F_max - F_c), with F_c the thrust per rotor the
collective asks for and F_max its maximum (``tilt_acceleration_limit``). Three readings of F_c:

- hover: the collective held at hover;
- z first, as the default thrust-first mixer does: the collective is what z needs, hover plus
  the z disturbance (up to ±25 % of hover at 250 mg), so alpha varies; the bounds below take
  its RMS over that disturbance (``tilt_acceleration_rms``);
- full range, as the attitude-first mixer can: the collective moved to F_max/2, whatever z
  needs, so alpha = (L/I_y)·F_max.

Two bounds, both for a controller told q the instant it jumps, so no real controller does
better:

- ``rms_lower_bound`` starts each interval at rest with the old value cancelled and moves the
  tilt optimally until the next jump (a bounded least-squares problem per jump size, the
  expectation by quadrature). The cost-to-go is convex and even, so rest is the best state to
  meet a jump, and one interval from rest bounds the long-run cost per interval.
- ``long_run_bound`` keeps the state from one interval to the next and relaxes |theta''| <=
  alpha to E[theta''²] <= alpha² at each phase of the interval: a periodic stochastic LQ
  problem, whose Lagrangian dual is the bound. It is the tighter of the two unless the
  rotors have ample authority.

Both are bounds on the linear model of eq. (4): x'' uses g where the vehicle has T/m, which
differs from g by as much as the collective does. ``python -m quad_sitl.autopilot.authority`` prints
them for the default airframe and the varied plants of the study (``PLANTS``).
"""

from __future__ import annotations

import math

import numpy as np
from quad_sitl.sitl.airframe import Airframe, G
from scipy.linalg import expm
from scipy.optimize import lsq_linear, minimize


def tilt_acceleration_limit(
    af: Airframe, inertia: float | None = None, thrust: float | None = None
) -> float:
    """The largest |theta''| [rad/s²] the rotors give with each of the pair at ``thrust`` [N]
    (default: hover) and their sum held: each may move by the lesser of its thrust and its
    headroom. ``inertia`` [kg·m²] defaults to the airframe's I_yy."""
    f_max = af.k_f * af.omega_max**2  # N, one rotor
    f_c = af.hover_thrust / 4.0 if thrust is None else thrust  # N, one rotor
    room = max(0.0, min(f_c, f_max - f_c))
    return af.arm_length * 2.0 * room / (inertia or af.Iyy)


def tilt_acceleration_rms(
    af: Airframe, inertia: float | None = None, z_peak: float = 0.25, nodes: int = 4000
) -> float:
    """RMS [rad/s²] of ``tilt_acceleration_limit`` when z takes the collective first: each
    rotor at hover·(1 + d), d uniform on [-``z_peak``, ``z_peak``] (the z disturbance as a
    fraction of the weight)."""
    d = z_peak * ((np.arange(nodes) + 0.5) / nodes * 2.0 - 1.0)  # midpoints on [-1, 1]
    hover = af.hover_thrust / 4.0  # N, one rotor
    alpha = [tilt_acceleration_limit(af, inertia, hover * (1.0 + x)) for x in d]
    return math.sqrt(float(np.mean(np.square(alpha))))


def full_range_tilt_acceleration(af: Airframe, inertia: float | None = None) -> float:
    """|theta''| [rad/s²] with the pair's collective moved to F_max/2, whatever z needs."""
    return tilt_acceleration_limit(af, inertia, 0.5 * af.k_f * af.omega_max**2)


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


def long_run_bound(alpha: float, peak: float, rate_hz: float, dt: float = 1e-3) -> float:
    """Lower bound [m] on the long-run RMS of x under the random disturbance of ``peak``
    [rad] held for 1/``rate_hz`` [s], for any controller with |theta''| <= ``alpha``
    [rad/s²], even one told q the instant it jumps.

    |theta''| <= alpha at every instant implies E[theta''²] <= alpha² at every phase of the
    interval. With only those constraints the problem is a periodic stochastic LQ problem
    (state x, x', theta, theta', q; q redrawn at each jump), and by weak duality its
    Lagrangian dual, for any multipliers >= 0 (one per phase step of ``dt`` [s]), is a lower
    bound. This is the dual at its maximum. The LQ policy is the best of all policies, not
    only of linear ones: q's redraw is independent of the past and has zero mean. theta'' is
    held over each ``dt``; at 1 and 2 ms the bound differs by 0.02 %, so a controller that
    moves it continuously gains nothing measurable.
    """
    return _dual_optimum(alpha, peak, rate_hz, dt)[0]


class _PeriodicLQ:
    """min E[∫ x² + lambda_k theta''² dt] per interval of n steps of dt [s], theta'' held over
    each step and q redrawn with variance ``var`` [rad²] at each interval's start."""

    def __init__(self, n: int, dt: float, var: float) -> None:
        self.n, self.var = n, var
        a = np.zeros((6, 6))  # (x, x', theta, theta', q, theta'') with theta'' held
        a[0, 1] = a[2, 3] = a[3, 5] = 1.0
        a[1, 2] = a[1, 4] = G
        quad = []
        for i in (0, 5):  # exact ∫ over a step of x² and of theta''² (Van Loan)
            q = np.zeros((6, 6))
            q[i, i] = 1.0
            z = np.block([[-a.T, q], [np.zeros((6, 6)), a]])
            e = expm(z * dt)
            m = e[6:, 6:].T @ e[:6, 6:]
            quad.append(0.5 * (m + m.T))
        self.phi = e[6:, 6:][:5, :]  # (x, x', theta, theta', q) after the step, shape (5, 6)
        self.mx, self.mw = quad
        self._p = np.zeros((5, 5))
        self._cov = np.zeros((5, 5))

    def solve(
        self, lams: np.ndarray, rtol: float = 1e-12
    ) -> tuple[float, np.ndarray, list[np.ndarray]]:
        """(least cost per interval [m²·s + lambda·rad²/s³], E[theta''²] per step [rad²/s⁴],
        the feedback gains per step, theta'' = -K·state) for multipliers ``lams``, shape
        (n,)."""
        phi, n = self.phi, self.n
        redraw = np.diag([1.0, 1.0, 1.0, 1.0, 0.0])
        p = self._p  # warm starts: the optimiser calls this with nearby multipliers
        gains: list[np.ndarray] = [np.zeros(5)] * n
        last = math.inf
        for _ in range(10_000):  # backward over intervals until the cost per interval settles
            for k in range(n - 1, -1, -1):
                h = self.mx + lams[k] * self.mw + phi.T @ p @ phi
                gains[k] = h[5, :5] / h[5, 5]
                p = h[:5, :5] - np.outer(h[:5, 5], gains[k])
            cost = self.var * p[4, 4]  # the only noise enters at the redraw
            p = redraw @ p @ redraw
            if abs(cost - last) <= rtol * abs(cost):
                break
            last = cost
        self._p = p
        closed = [phi[:, :5] - np.outer(phi[:, 5], k) for k in gains]
        cov = self._cov
        w2 = np.zeros(n)
        for _ in range(10_000):  # forward to the periodic covariance
            start = cov
            cov = redraw @ cov @ redraw
            cov[4, 4] += self.var
            for k in range(n):
                w2[k] = gains[k] @ cov @ gains[k]
                cov = closed[k] @ cov @ closed[k].T
            if np.max(np.abs(cov - start)) <= rtol * np.max(np.abs(cov)):
                break
        self._cov = cov
        return cost, w2, gains


def _dual_optimum(
    alpha: float, peak: float, rate_hz: float, dt: float
) -> tuple[float, _PeriodicLQ, list[np.ndarray]]:
    """(the bound [m], the LQ problem, the gains at the optimal multipliers)."""
    lq = _PeriodicLQ(round(1.0 / (rate_hz * dt)), dt, peak * peak / 3.0)
    interval = 1.0 / rate_hz
    # Multipliers in units that put the optimum near 1 for this airframe's limits.
    scale = 1e-9 * (106.0 / max(alpha, 1e-3)) ** 4

    def negative_dual(m: np.ndarray) -> tuple[float, np.ndarray]:
        cost, w2, _ = lq.solve(m * scale)
        dual = (cost - np.sum(m * scale) * alpha**2 * dt) / interval  # m²
        grad = scale * (w2 - alpha**2) * dt / interval
        return -dual * 1e6, -grad * 1e6  # mm², where L-BFGS-B's tolerances suit it

    res = minimize(
        negative_dual,
        np.ones(lq.n),
        jac=True,
        method="L-BFGS-B",
        bounds=[(1e-2, None)] * lq.n,  # 0 would free theta'': a deadbeat, slow to converge
        options={"maxiter": 1000, "ftol": 1e-13, "gtol": 1e-11},
    )
    _, _, gains = lq.solve(res.x * scale)
    return math.sqrt(max(-res.fun, 0.0) * 1e-6), lq, gains


# The plants the study varies, unknown to the controller: parameters over the defaults
# (tools/study.py flies them; simulation.plant_airframe turns them into airframes).
PLANTS = {
    "nominal": {},
    "mass +30 %, inertia +20 %": {
        "SIM_MASS_SCALE": 1.3, "SIM_IXX_SCALE": 1.2, "SIM_IYY_SCALE": 1.2, "SIM_IZZ_SCALE": 1.2
    },
    "mass +30 %, inertia -20 %": {
        "SIM_MASS_SCALE": 1.3, "SIM_IXX_SCALE": 0.8, "SIM_IYY_SCALE": 0.8, "SIM_IZZ_SCALE": 0.8
    },
}  # fmt: skip
READINGS = ("hover", "z first", "full range")


def tilt_limit(plant: Airframe, axis: str, reading: str, z_peak: float = 0.25) -> float:
    """The |theta''| (``axis`` "x") or |phi''| ("y") limit [rad/s²] of ``plant`` under one of
    ``READINGS`` of the collective; ``z_peak`` is the z disturbance as a fraction of the
    weight, for "z first"."""
    inertia = plant.Iyy if axis == "x" else plant.Ixx
    if reading == "hover":
        return tilt_acceleration_limit(plant, inertia)
    if reading == "z first":
        return tilt_acceleration_rms(plant, inertia, z_peak=z_peak)
    if reading == "full range":
        return full_range_tilt_acceleration(plant, inertia)
    raise ValueError(f"reading must be one of {', '.join(READINGS)}, got {reading!r}")


def bound_rows(
    axis: str = "x", peak: float = 0.25, rate_hz: float = 10.0, dt: float = 1e-3
) -> list[dict[str, object]]:
    """Both bounds [m] on ``axis`` ("x" or "y") for each of ``PLANTS`` under each of
    ``READINGS`` of the collective, with the alpha [rad/s²] each gives; ``dt`` [s] is the
    long-run bound's step."""
    rows = []
    from quad_sitl.autopilot.params import ParameterSet
    from quad_sitl.autopilot.simulation import plant_airframe

    for name, values in PLANTS.items():
        plant = plant_airframe(ParameterSet(values), Airframe())
        for reading in READINGS:
            alpha = tilt_limit(plant, axis, reading, peak)
            rows.append(
                {
                    "plant": name,
                    "collective": reading,
                    "alpha": alpha,
                    "one_interval": rms_lower_bound(alpha, peak, rate_hz),
                    "long_run": long_run_bound(alpha, peak, rate_hz, dt),
                }
            )
    return rows


def _main() -> None:
    print("| plant | collective | |theta''| limit rad/s² | one interval mm | long run mm |")
    print("|---|---|---|---|---|")
    for r in bound_rows():
        print(
            f"| {r['plant']} | {r['collective']} | {r['alpha']:.1f} | "
            f"{1000 * r['one_interval']:.2f} | {1000 * r['long_run']:.2f} |"
        )
    drift = rms_lower_bound(0.0, 0.25, 10.0)
    print(f"with no tilt authority at all, one interval: {1000 * drift:.2f} mm")


if __name__ == "__main__":
    _main()
