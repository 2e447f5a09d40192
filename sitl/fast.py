"""Compiled plant step: the same equations, run by numba (imported only for this backend).

The accelerations are ``sitl.dynamics.nonlinear_accel`` and ``linear_accel`` compiled from their
Python source, so there is one statement of the model. What is written again here is the four
lines of RK4 and of eq. (2), over arrays instead of tuples (``RK4``, which the batch stepper
of ``autopilot/batch.py`` calls too); ``tests/test_fast.py`` holds this path to the reference
case by case. Importing numba costs about a second, so only long runs
(``quad-sitl bench``, ``--backend numba``) use it.
"""

from __future__ import annotations

import numba
import numpy as np

from sitl.airframe import Airframe
from sitl.dynamics import linear_accel, nonlinear_accel

_ACCEL = {
    "nonlinear": numba.njit(cache=True)(nonlinear_accel),
    "linear": numba.njit(cache=True)(linear_accel),
}


def _make_rk4(accel):
    @numba.njit(cache=True)
    def rk4(x0, w, q, p, dt, xs, out):
        """One RK4 step of ``dt`` [s] from state ``x0`` (12,) with rotor speeds ``w`` (4,)
        held, into ``out`` (12,); ``xs`` (12,) is scratch, ``p`` is ``airframe_vector``."""
        k_f, k_tau = p[6], p[7]
        s1, s2, s3, s4 = w[0] * w[0], w[1] * w[1], w[2] * w[2], w[3] * w[3]
        u_z = k_f * (s1 + s2 + s3 + s4)  # eq. (2), as sitl.dynamics.rotor_inputs
        u_phi = k_f * (s2 - s4)
        u_theta = k_f * (s1 - s3)
        u_psi = k_tau * (s1 - s2 + s3 - s4)
        om = w[0] - w[1] + w[2] - w[3]
        m, L, Ixx, Iyy, Izz, J_R = p[0], p[1], p[2], p[3], p[4], p[5]
        k1 = accel(x0, u_z, u_phi, u_theta, u_psi, om, q, m, L, Ixx, Iyy, Izz, J_R)
        for i in range(12):
            xs[i] = x0[i] + 0.5 * dt * k1[i]
        k2 = accel(xs, u_z, u_phi, u_theta, u_psi, om, q, m, L, Ixx, Iyy, Izz, J_R)
        for i in range(12):
            xs[i] = x0[i] + 0.5 * dt * k2[i]
        k3 = accel(xs, u_z, u_phi, u_theta, u_psi, om, q, m, L, Ixx, Iyy, Izz, J_R)
        for i in range(12):
            xs[i] = x0[i] + dt * k3[i]
        k4 = accel(xs, u_z, u_phi, u_theta, u_psi, om, q, m, L, Ixx, Iyy, Izz, J_R)
        for i in range(12):
            out[i] = x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])

    return rk4


RK4 = {name: _make_rk4(accel) for name, accel in _ACCEL.items()}


def _make_step(rk4):
    @numba.njit(cache=True)
    def step(x, w, q, p, dt):
        x0 = np.empty(12)
        for i in range(12):
            x0[i] = x[i]
        o = np.empty(12)
        rk4(x0, w, q, p, dt, np.empty(12), o)
        # A tuple crosses into Python in 0.5 µs; an array and back costs about 4 µs.
        return (o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8], o[9], o[10], o[11])

    return step


_STEP = {name: _make_step(rk4) for name, rk4 in RK4.items()}


def airframe_vector(af: Airframe) -> np.ndarray:
    """The airframe constants in the order the compiled step reads them."""
    return np.array([af.mass, af.arm_length, af.Ixx, af.Iyy, af.Izz, af.J_R, af.k_f, af.k_tau])


class CompiledStep:
    """``step(x, omega, q) -> new x`` for one airframe, model and step ``dt``."""

    def __init__(self, model: str, af: Airframe, dt: float) -> None:
        self._f = _STEP[model]
        self._p = airframe_vector(af)
        self._dt = dt

    def __call__(self, x: tuple, omega: tuple, q: tuple) -> tuple[float, ...]:
        """All three are tuples of floats (12, 4 and 6)."""
        return self._f(x, omega, q, self._p, self._dt)
