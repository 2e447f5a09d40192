"""Compiled plant step: the same equations, run by numba (imported only for this backend).

The accelerations are ``sitl.dynamics.nonlinear_accel_trig`` and ``linear_accel`` compiled
from their Python source, so there is one statement of the model. What is written again here
is the four lines of RK4 and of eq. (2), over arrays instead of tuples (``RK4``, which the
batch stepper of ``autopilot/batch.py`` calls too). The RK4 carries the attitude's cosines and
sines from stage to stage by the addition formula (``_turn``) instead of calling sin and cos
at each stage; the results agree with ``sitl.dynamics`` to rounding. ``tests/test_fast.py``
holds this path to the reference case by case. Importing numba costs about a second, so only
long runs (``quad-sitl bench``, ``--backend numba``) use it.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from quad_sitl.sitl import airframe as airframe_module
from quad_sitl.sitl import dynamics
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.dynamics import linear_accel, nonlinear_accel_trig
from quad_sitl.sitl.jit_cache import drop_stale

_NONLINEAR = numba.njit(cache=True, inline="always")(nonlinear_accel_trig)
_LINEAR = numba.njit(cache=True, inline="always")(linear_accel)


@numba.njit(cache=True, inline="always")
def _linear_trig(x, cphi, sphi, cth, sth, cpsi, spsi, u_z, u_phi, u_theta, u_psi, om, q, m, L,
                 Ixx, Iyy, Izz, J_R):  # fmt: skip
    """``linear_accel`` in ``nonlinear_accel_trig``'s signature: the hover model has no trig."""
    return _LINEAR(x, u_z, u_phi, u_theta, u_psi, om, q, m, L, Ixx, Iyy, Izz, J_R)


@numba.njit(cache=True, inline="always")
def _turn(a0, c0, s0, d):
    """(cos, sin) of ``a0 + d`` from those of ``a0`` [rad]. An RK4 stage moves an angle by a
    fraction of a step times its rate, so d is small: the addition formula with d's cosine and
    sine by their series (truncated below 1e-18 for |d| <= 0.02) costs a few multiplies where
    sin and cos cost a library call each, which was 40 % of the batch kernel (measured)."""
    if abs(d) > 0.02:
        return math.cos(a0 + d), math.sin(a0 + d)
    d2 = d * d
    cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0))
    sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0 * (1.0 - d2 / 42.0)))
    return c0 * cd - s0 * sd, s0 * cd + c0 * sd


@numba.njit(cache=True, inline="always")
def _stage(x0, k, f, xs, a, b, c, ca, sa, cb, sb, cc, sc, trig):
    """An RK4 stage's state ``xs = x0 + f·k`` [f in s], and the cosines and sines of its phi,
    theta, psi turned from those of ``x0``'s (a, b, c) when ``trig``."""
    for i in range(12):
        xs[i] = x0[i] + f * k[i]
    if not trig:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    c1, s1 = _turn(a, ca, sa, f * k[3])
    c2, s2 = _turn(b, cb, sb, f * k[4])
    c3, s3 = _turn(c, cc, sc, f * k[5])
    return c1, s1, c2, s2, c3, s3


def _make_rk4(accel, trig, name: str):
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
        a, b, c = x0[3], x0[4], x0[5]  # phi, theta, psi at the step's start
        ca = sa = cb = sb = cc = sc = 0.0
        if trig:
            ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
            cc, sc = math.cos(c), math.sin(c)
        k1 = accel(x0, ca, sa, cb, sb, cc, sc, u_z, u_phi, u_theta, u_psi, om, q, m, L, Ixx, Iyy,
                   Izz, J_R)  # fmt: skip
        h = 0.5 * dt
        c1, s1_, c2, s2_, c3, s3_ = _stage(x0, k1, h, xs, a, b, c, ca, sa, cb, sb, cc, sc, trig)
        k2 = accel(xs, c1, s1_, c2, s2_, c3, s3_, u_z, u_phi, u_theta, u_psi, om, q, m, L, Ixx,
                   Iyy, Izz, J_R)  # fmt: skip
        c1, s1_, c2, s2_, c3, s3_ = _stage(x0, k2, h, xs, a, b, c, ca, sa, cb, sb, cc, sc, trig)
        k3 = accel(xs, c1, s1_, c2, s2_, c3, s3_, u_z, u_phi, u_theta, u_psi, om, q, m, L, Ixx,
                   Iyy, Izz, J_R)  # fmt: skip
        c1, s1_, c2, s2_, c3, s3_ = _stage(x0, k3, dt, xs, a, b, c, ca, sa, cb, sb, cc, sc, trig)
        k4 = accel(xs, c1, s1_, c2, s2_, c3, s3_, u_z, u_phi, u_theta, u_psi, om, q, m, L, Ixx,
                   Iyy, Izz, J_R)  # fmt: skip
        for i in range(12):
            out[i] = x0[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])

    # A name of its own: numba's on-disk cache files a function under its qualified name and
    # line, so the two closures of this factory shared one entry and a process could load one
    # model's machine code for the other (tests/test_fast.py caught the linear step flying
    # the nonlinear model).
    rk4.__name__ = rk4.__qualname__ = name
    return numba.njit(cache=True)(rk4)


RK4 = {
    "nonlinear": _make_rk4(_NONLINEAR, True, "rk4_nonlinear"),
    "linear": _make_rk4(_linear_trig, False, "rk4_linear"),
}


_RK4_NONLINEAR, _RK4_LINEAR = RK4["nonlinear"], RK4["linear"]


# One function per model, each at the top level: closures made by one factory share a name,
# and numba's on-disk cache keeps one of them, so the other was compiled again in every
# process (6 s a start, measured).
@numba.njit(cache=True)
def _step_nonlinear(x, w, q, p, dt):
    o = np.empty(12)
    _RK4_NONLINEAR(_array12(x), w, q, p, dt, np.empty(12), o)
    return _tuple12(o)


@numba.njit(cache=True)
def _step_linear(x, w, q, p, dt):
    o = np.empty(12)
    _RK4_LINEAR(_array12(x), w, q, p, dt, np.empty(12), o)
    return _tuple12(o)


@numba.njit(cache=True, inline="always")
def _array12(x):
    x0 = np.empty(12)
    for i in range(12):
        x0[i] = x[i]
    return x0


@numba.njit(cache=True, inline="always")
def _tuple12(o):
    # A tuple crosses into Python in 0.5 µs; an array and back costs about 4 µs.
    return (o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8], o[9], o[10], o[11])


_STEP = {"nonlinear": _step_nonlinear, "linear": _step_linear}
# Built from eq. (1) in sitl/dynamics.py, which compiles in sitl/airframe.py's gravity G.
SOURCES = (dynamics.__file__, airframe_module.__file__, __file__)
drop_stale([*RK4.values(), *_STEP.values()], SOURCES)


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


def warm_up(models: tuple[str, ...] = tuple(_STEP)) -> None:
    """Compile (or load from the cache) the step of each of ``models`` (default: both). A
    vehicle warms the model it flies; the other compiles on its first step, if it comes."""
    x, w, q = (0.0,) * 12, (0.0,) * 4, (0.0,) * 6  # the types Plant.step passes
    for model in models:
        _STEP[model](x, w, q, np.ones(8), 1e-3)
