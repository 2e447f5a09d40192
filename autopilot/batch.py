"""The batch stepper: N independent vehicles advanced in one compiled call.

Each vehicle has its own airframe scaling, disturbance (kind, magnitude, seed), gains,
limits, reference and state. ``BatchSimulation.run(seconds)`` advances them all with numba,
in parallel over vehicles. It is the fast path of ``autopilot.simulation.Simulation`` for
sweeps and benchmarks, and it is a second statement of the same laws: every line below
mirrors one of ``position.py`` (eq. 6), ``attitude.py`` (eq. 7), ``mixer.py`` (eq. 2),
``shaping.py``, ``sitl/dynamics.py`` (eq. 1) and ``sitl/plant.py``, in the same arithmetic
order. ``tests/test_batch.py`` holds it, case by case, to ``Simulation`` flying the compiled
plant step it shares, and ``tests/test_fast.py`` holds that step to the Python plant.

Vehicles fly the horizontal position loop (position references, no attitude steps), armed,
with the disturbance table precomputed from ``sitl.disturbance.Disturbance`` so the random
sequence is the reference's. The robust compensator (``compensator.py``, COMP_*) is here too.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
from quad_sitl.autopilot import attitude, mixer
from quad_sitl.autopilot.attitude import YAW_ERROR_MAX
from quad_sitl.autopilot.cascade import ATTITUDE_REF_MAX, Reference
from quad_sitl.autopilot.compensator import DisturbanceObserver, channels, position_inputs
from quad_sitl.autopilot.gains import Limits
from quad_sitl.autopilot.params import GAIN_NAMES, ParameterSet
from quad_sitl.autopilot.position import hover_acceleration
from quad_sitl.autopilot.recovery import POSITION_TOLERANCE, SPEED_TOLERANCE, YAW_TOLERANCE
from quad_sitl.autopilot.shaping import ShaperLimits
from quad_sitl.autopilot.simulation import disturbance_config, plant_airframe
from quad_sitl.sitl import airframe as airframe_module
from quad_sitl.sitl import dynamics, fast
from quad_sitl.sitl.airframe import Airframe, G
from quad_sitl.sitl.disturbance import KINDS, Disturbance
from quad_sitl.sitl.jit_cache import drop_stale

# Inlined into the tick: called, the same step cost a fifth of the kernel's speed (measured).
_rk4 = numba.njit(inline="always")(fast.RK4["nonlinear"].py_func)
_mix = numba.njit(cache=True)(mixer.mix_speeds)
TWO_PI = 2.0 * math.pi


def _columns(*blocks: tuple[str, int]) -> tuple[dict[str, int], int]:
    """Offsets of named blocks of columns laid end to end, and the total width: the one
    declaration of a row's layout, so that no offset is numbered by hand."""
    offsets, at = {}, 0
    for name, size in blocks:
        offsets[name] = at
        at += size
    return offsets, at


# State row: plant state, clipped rotor speeds, 3 shapers x (r, v, a, r_s, v_s), attitude
# target (phi_r, theta_r, psi_r, phid_r, thetad_r, u_z), t_pos, has_t_pos, tick, then the
# compensator: 6 observers x (v_prev, x1, x1') in the order x y z roll pitch yaw, the x, y, z
# observer inputs at the last position tick, and the virtual inputs last applied.
# The vehicle's chunks (autopilot/chunk.py) add: the yaw-rate reference's heading and whether
# it is set, the rotor command as the mixer gave it (before the plant's clip), the virtual
# inputs (u_z, u_phi, u_theta, u_psi) and the last touchdown's speed.
STATE_COLUMNS, N_STATE = _columns(
    ("X", 12), ("OMEGA", 4), ("SHAPER", 15), ("TARGET", 7), ("T_POS", 1), ("HAS_T_POS", 1),
    ("TICK", 1), ("OBS", 18), ("U_THEN", 3), ("APPLIED", 4), ("PSI_R", 1), ("HAS_PSI_R", 1),
    ("COMMAND", 4), ("U", 4), ("IMPACT", 1),
)  # fmt: skip
X, OMEGA, SHAPER, TARGET = (STATE_COLUMNS[n] for n in ("X", "OMEGA", "SHAPER", "TARGET"))
T_POS, HAS_T_POS, TICK = (STATE_COLUMNS[n] for n in ("T_POS", "HAS_T_POS", "TICK"))
OBS, U_THEN, APPLIED = (STATE_COLUMNS[n] for n in ("OBS", "U_THEN", "APPLIED"))
PSI_R, HAS_PSI_R, COMMAND, U, IMPACT = (
    STATE_COLUMNS[n] for n in ("PSI_R", "HAS_PSI_R", "COMMAND", "U", "IMPACT")
)
N_COMP = 9  # per observer: (on, b·dt, f², a11, a12, a21, a22, b1, b2)
# Parameter row: the reference (x, y, z, psi), the twelve gains in GAIN_NAMES order, the
# limits one by one, the nominal airframe (mass, k_f, k_tau, omega_max), the plant's
# (sitl.fast.airframe_vector's order, then omega_max), the loop periods in ticks and the step
# (n_pos, n_att, dt), the disturbance (kind, 6 peaks, t0, rate, freq), the observers.
# The reference's other fields and kinds (cascade.Reference: phi, theta, vx, vy, vz, thrust,
# psi_rate, then XY, Z and Yaw as numbers), the shaper limits the reference flies under on xy
# and on z (vel_up, vel_dn, acc_max, k, w_f: Cascade.limits_for), and whether it is armed.
PARAM_COLUMNS, N_PARAM = _columns(
    ("REF", 4), ("GAINS", 12), ("TILT_MAX", 1), ("THR_MIN", 1), ("THR_MAX", 1), ("Z_FF", 1),
    ("Z_TILT", 1), ("ERR_RATE_D", 1), ("SHAPING", 1), ("SHAPE_WF", 1), ("NOMINAL", 4),
    ("PLANT", 9), ("RATES", 3), ("DIST", 10),
    ("COMP", 6 * N_COMP), ("MIX", 1), ("SMOOTH_TILT", 1), ("LEASH", 1),
    ("REF_MORE", 7), ("REF_KINDS", 3), ("LIM_XY", 5), ("LIM_Z", 5), ("ARMED", 1),
    ("DIST_ROW0", 1), ("LIM_Y", 5),
)  # fmt: skip
REF, GAINS, NOMINAL, PLANT, RATES, DIST, COMP = (
    PARAM_COLUMNS[n] for n in ("REF", "GAINS", "NOMINAL", "PLANT", "RATES", "DIST", "COMP")
)
TILT_MAX, THR_MIN, THR_MAX, Z_FF, Z_TILT = (
    PARAM_COLUMNS[n] for n in ("TILT_MAX", "THR_MIN", "THR_MAX", "Z_FF", "Z_TILT")
)
ERR_RATE_D, SHAPING, SHAPE_WF = (PARAM_COLUMNS[n] for n in ("ERR_RATE_D", "SHAPING", "SHAPE_WF"))
MIX, SMOOTH_TILT, LEASH = (PARAM_COLUMNS[n] for n in ("MIX", "SMOOTH_TILT", "LEASH"))
DIST_ROW0 = PARAM_COLUMNS["DIST_ROW0"]  # the random sample the table's first row is (0 here)
LIM_Y = PARAM_COLUMNS["LIM_Y"]  # y's shaper limits (Reference.limits_y, else LIM_XY's)
REF_MORE, REF_KINDS, LIM_XY, LIM_Z, ARMED = (
    PARAM_COLUMNS[n] for n in ("REF_MORE", "REF_KINDS", "LIM_XY", "LIM_Z", "ARMED")
)
N_FLAGS = 5  # BatchSimulation.record's flags per vehicle
TOLERANCES = (POSITION_TOLERANCE, SPEED_TOLERANCE, YAW_TOLERANCE)  # m, m/s, rad


@dataclass
class Case:
    """One vehicle of a batch."""

    params: ParameterSet
    state: Sequence[float]  # initial state, sitl.dynamics.STATE_NAMES order
    reference: Reference  # position reference (horizontal loop engaged)


def pack(case: Case, nominal: Airframe) -> tuple[np.ndarray, np.ndarray, Disturbance]:
    """(state row, parameter row, disturbance) of one case."""
    p = case.params
    if p["SIM_MODEL"] != 0:
        raise ValueError("the batch stepper flies the nonlinear model only (SIM_MODEL 0)")
    if p["SIM_BATT_THRUST"]:
        raise ValueError("the batch stepper flies a full pack only (SIM_BATT_THRUST 0)")
    plant = plant_airframe(p, nominal)
    dist = Disturbance(disturbance_config(p), plant)
    s = np.zeros(N_STATE)
    s[X : X + 12] = case.state
    r = case.reference
    # Cascade.start_from: the shapers start at the vehicle's position, velocity and
    # hover-model acceleration (AxisShaper.reset).
    a_x0, a_y0 = hover_acceleration(case.state)
    w_f = ShaperLimits().w_f
    for i, a0 in enumerate((a_x0, a_y0, 0.0)):
        r0, v0 = case.state[i], case.state[6 + i]
        s[SHAPER + 5 * i : SHAPER + 5 * i + 5] = (
            r0,
            v0,
            a0,
            r0 + (a0 + 2.0 * w_f * v0) / (w_f * w_f),
            v0 + 2.0 * a0 / w_f,
        )
    s[TARGET + 5] = nominal.hover_thrust
    # Cascade._compensator's first call, at tick 0: observers at rest at the measured rates.
    x0 = case.state
    s[APPLIED : APPLIED + 4] = (nominal.hover_thrust, 0.0, 0.0, 0.0)
    for j in range(6):
        s[OBS + 3 * j] = x0[6 + j]
    a_x, a_y = hover_acceleration(x0)
    s[U_THEN : U_THEN + 3] = position_inputs(x0, a_x, a_y, nominal.hover_thrust, nominal.mass)
    q = param_row(p, nominal, plant, dist)
    lim = Limits.from_params(p)
    put_reference(q, r, ShaperLimits(lim.vel_xy, lim.vel_xy, lim.acc_max),
                  ShaperLimits(lim.vel_up, lim.vel_dn, lim.acc_max))  # fmt: skip
    q[ARMED] = 1.0
    return s, q, dist


def param_row(p: ParameterSet, nominal: Airframe, plant: Airframe, dist: Disturbance) -> np.ndarray:
    """The parameter row of a vehicle flying ``p`` on the ``plant`` airframe (the nominal one
    scaled) under ``dist``, without its reference (``put_reference``) and armed state."""
    cfg = dist.config
    q = np.zeros(N_PARAM)
    q[GAINS : GAINS + 12] = [p[n] for n in GAIN_NAMES]
    lim = Limits.from_params(p)
    shape = ShaperLimits(acc_max=lim.acc_max)
    q[TILT_MAX], q[THR_MIN], q[THR_MAX] = lim.tilt_max, lim.thrust_min, lim.thrust_max
    q[Z_FF], q[Z_TILT], q[ERR_RATE_D] = (
        lim.hover_feedforward,
        lim.tilt_compensation,
        lim.error_rate_d,
    )
    q[SHAPING], q[SHAPE_WF] = lim.shaping, shape.w_f  # SHAPE_WF: the cascade's own (_follow)
    q[NOMINAL : NOMINAL + 4] = (nominal.mass, nominal.k_f, nominal.k_tau, nominal.omega_max)
    q[PLANT : PLANT + 9] = (  # sitl.fast.airframe_vector's order, then omega_max
        plant.mass,
        plant.arm_length,
        plant.Ixx,
        plant.Iyy,
        plant.Izz,
        plant.J_R,
        plant.k_f,
        plant.k_tau,
        plant.omega_max,
    )
    rate = p["SIM_RATE_HZ"]
    q[RATES : RATES + 3] = (rate // p["POS_RATE_HZ"], rate // p["ATT_RATE_HZ"], 1.0 / rate)
    active = cfg.kind != "none" and any(dist.peak)
    q[DIST : DIST + 10] = (
        KINDS.index(cfg.kind) if active else 0,
        *dist.peak,
        cfg.t0,
        cfg.rate_hz,
        cfg.freq_hz,
    )
    pos_dt = (rate // p["POS_RATE_HZ"]) / rate
    att_dt = (rate // p["ATT_RATE_HZ"]) / rate
    observers = channels(lim.comp_xy, lim.comp_z, lim.comp_att, nominal, pos_dt, att_dt)
    for j, (_, f, b, dt) in enumerate(observers):
        if f > 0:
            obs = DisturbanceObserver(f, b, dt)
            (a11, a12), (a21, a22) = obs.ad
            q[COMP + N_COMP * j : COMP + N_COMP * (j + 1)] = (
                1.0,
                b * dt,
                f * f,
                a11,
                a12,
                a21,
                a22,
                *obs.bd,
            )
    q[MIX] = lim.attitude_first
    q[SMOOTH_TILT] = lim.smooth_tilt
    q[LEASH] = lim.leash
    return q


def put_reference(q: np.ndarray, r: Reference, lxy: ShaperLimits, lz: ShaperLimits) -> None:
    """Write the reference ``r`` into parameter row ``q``: its targets and kinds, and the
    shaper limits it flies under (its own, else ``lxy`` and ``lz``: Cascade.limits_for)."""
    put_reference_values(q, reference_values(r, lxy, lz))


def reference_values(r: Reference, lxy: ShaperLimits, lz: ShaperLimits) -> tuple:
    """What ``put_reference`` writes, as one tuple: a caller that flies the same reference
    again (a vehicle between two mode updates that changed nothing) can compare it and
    skip the write, which costs more than the comparison (numpy converts each tuple)."""
    lxy, lz = r.limits_xy or lxy, r.limits_z or lz
    ly = r.limits_y or lxy
    return (r.x, r.y, r.z, r.psi,
            ly.vel_up, ly.vel_dn, ly.acc_max, ly.k, ly.w_f,
            r.phi, r.theta, r.vx, r.vy, r.vz, r.thrust, r.psi_rate, r.xy, r.z_mode, r.yaw,
            lxy.vel_up, lxy.vel_dn, lxy.acc_max, lxy.k, lxy.w_f,
            lz.vel_up, lz.vel_dn, lz.acc_max, lz.k, lz.w_f)  # fmt: skip


def put_reference_values(q: np.ndarray, v: tuple) -> None:
    """Write ``reference_values``' tuple ``v`` into parameter row ``q``."""
    q[REF : REF + 4] = v[0:4]
    q[LIM_Y : LIM_Y + 5] = v[4:9]
    q[REF_MORE:ARMED] = v[9:]  # REF_MORE, REF_KINDS, LIM_XY and LIM_Z lie end to end


class BatchSimulation:
    """N vehicles. ``states`` is (N, 12); ``run`` advances them all."""

    def __init__(self, cases: Sequence[Case], duration: float, airframe: Airframe | None = None):
        """``duration`` [s]: how far the random disturbances' table is drawn at first; a run
        beyond it draws more (``_cover``), so it never runs out."""
        nominal = airframe or Airframe()
        packed = [pack(c, nominal) for c in cases]
        self.S = np.array([p[0] for p in packed])
        self.P = np.array([p[1] for p in packed])
        if len(set(self.P[:, RATES + 2])) > 1:
            raise ValueError("the vehicles of a batch share one clock: give them one SIM_RATE_HZ")
        self._disturbances = [p[2] for p in packed]
        self.D = np.zeros((len(cases), 1, 6))
        self._cover(duration)

    def _cover(self, t_end: float) -> None:
        """Draw the random disturbances' samples up to simulated time ``t_end`` [s]."""
        rows = 1
        for d in self._disturbances:
            cfg = d.config
            if cfg.kind == "random" and any(d.peak):
                rows = max(rows, math.floor(max(t_end - cfg.t0, 0.0) * cfg.rate_hz + 1e-9) + 2)
        if rows <= self.D.shape[1]:
            return
        D = np.zeros((len(self._disturbances), rows, 6))
        for i, d in enumerate(self._disturbances):
            if d.config.kind == "random" and any(d.peak):
                D[i] = d.table(rows)
        self.D = D

    @property
    def states(self) -> np.ndarray:
        return self.S[:, X : X + 12]

    @property
    def dt(self) -> float:
        """The physics step the vehicles share, s."""
        return float(self.P[0, RATES + 2])

    @property
    def t(self) -> np.ndarray:
        return self.S[:, TICK] * self.P[:, RATES + 2]

    def run(self, seconds: float, record_every: int = 0) -> np.ndarray | None:
        """Advance every vehicle by ``seconds``; with ``record_every`` > 0 return their states
        every that many ticks, shape (n_records, N, 12)."""
        n = round(seconds / self.P[0, RATES + 2])
        self._cover(float(self.t.max()) + seconds)
        if record_every <= 0:
            self._advance(n)
            return None
        out = []
        for _ in range(n // record_every):
            out.append(self.states.copy())
            self._advance(record_every)
        out.append(self.states.copy())
        return np.array(out)

    def _advance(self, n: int) -> None:
        # The recording kernel with one record: a second kernel would double the compile time
        # (the tick is inlined into each), and the flags cost nothing measurable.
        out, flags = np.empty((2, self.S.shape[0])), np.empty((self.S.shape[0], N_FLAGS))
        _launch(self.S, self.P, self.D, 1, n, 0, out, flags, np.array(TOLERANCES))

    def record(
        self,
        seconds: float,
        every: int,
        column: int,
        tolerances: tuple[float, float, float] = TOLERANCES,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``seconds``, sampling one state column every ``every`` ticks, in one
        compiled call. Returns (samples of shape (n_records, N), per-vehicle flags of shape
        (N, N_FLAGS)): what a sweep needs to call a flight diverged or converged. The flags,
        in order: the largest |roll| or |pitch| [rad] and the lowest altitude [m] seen at any
        tick; then, at the record points, the time [s since this call] of the last one at
        which the vehicle was not converged to its reference (farther than ``tolerances``
        [m, m/s, rad] in position, speed or yaw; -1 if never), the largest distance [m]
        from the reference, and the time of the last one at which it moved faster than the
        speed tolerance (-1 if never): when it came to rest, wherever that was."""
        n = round(seconds / self.P[0, RATES + 2])
        self._cover(float(self.t.max()) + seconds)
        n_rec = n // every
        out = np.empty((n_rec + 1, self.S.shape[0]))
        flags = np.empty((self.S.shape[0], N_FLAGS))
        # Small dynamic chunks of vehicles: a thread that loses its core to other work (the
        # sweep packs the next batch meanwhile) does not hold the others at the end.
        previous = numba.set_parallel_chunksize(8)
        try:
            _launch(self.S, self.P, self.D, n_rec, every, column, out, flags, np.array(tolerances))
        finally:
            numba.set_parallel_chunksize(previous)
        return out, flags


def fly_steps(
    axis: str,
    amplitude: float,
    duration: float,
    params: Sequence[dict],
    airframe: Airframe | None = None,
    every: int = 5,
) -> dict[str, np.ndarray]:
    """``experiment.fly_step`` for many parameter sets at once: a position step of
    ``amplitude`` [m] on ``axis`` from hover, for ``duration`` [s], sampled every ``every``
    ticks as ``fly_step`` records. Returns ``metrics.step_metrics_batch``'s arrays, shape
    (len(params),), in the order given."""
    from quad_sitl.autopilot.experiment import hover_state
    from quad_sitl.autopilot.metrics import step_metrics_batch

    column = {"x": 0, "y": 1, "z": 2}[axis]
    hover = hover_state()
    target = list(hover[:3])
    target[column] += amplitude
    ref = Reference(x=target[0], y=target[1], z=target[2])
    batch = BatchSimulation([Case(ParameterSet(p), hover, ref) for p in params], duration, airframe)
    Y, _ = batch.record(duration, every, column)
    t = np.arange(Y.shape[0]) * every * batch.P[0, RATES + 2]
    return step_metrics_batch(t, Y, amplitude, Y[0])


class _Launcher:
    """Runs the parallel kernel. Numba's ``workqueue`` threading layer, its fallback when
    neither TBB nor OpenMP is installed, aborts the process (status 134) when two threads
    launch parallel kernels at once, as a Dask worker with ``--nthreads K`` does. Under it,
    and until the first launch has shown which layer numba chose (once per process),
    launches take turns; under OpenMP or TBB they run side by side."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._threadsafe = False
        self._known = False

    def __call__(self, *args) -> None:
        if self._threadsafe:
            _advance_recording(*args)
            return
        with self._lock:
            _advance_recording(*args)
            if not self._known:
                self._known = True
                self._threadsafe = numba.threading_layer() != "workqueue"


_launch = _Launcher()  # one per process, as numba's threading layer is


@numba.njit(parallel=True, cache=True, nogil=True)
def _advance_recording(S, P, D, n_rec, every, col, out, flags, tol):
    for i in numba.prange(S.shape[0]):
        q, x0, xs = np.zeros(6), np.empty(12), np.empty(12)
        tilt, low = 0.0, math.inf
        last_out, far, last_moving = -1.0, 0.0, -1.0
        s, p = S[i], P[i]
        for r in range(n_rec + 1):
            out[r, i] = s[X + col]
            # Converged to the reference? (the recovery criterion, autopilot/recovery.py)
            d = math.sqrt((s[X] - p[REF]) ** 2 + (s[X + 1] - p[REF + 1]) ** 2
                          + (s[X + 2] - p[REF + 2]) ** 2)  # fmt: skip
            v = math.sqrt(s[X + 6] ** 2 + s[X + 7] ** 2 + s[X + 8] ** 2)
            e_psi = abs((s[X + 5] - p[REF + 3] + math.pi) % TWO_PI - math.pi)
            far = d if d > far else far
            if not (d < tol[0] and v < tol[1] and e_psi < tol[2]):
                last_out = r * every * p[RATES + 2]
            if not v < tol[1]:
                last_moving = r * every * p[RATES + 2]
            if r == n_rec:
                break
            for _ in range(every):
                _tick(s, P[i], D[i], q, x0, xs)
                a = max(abs(s[X + 3]), abs(s[X + 4]))
                # NaN compares false: a non-finite state is caught by the caller's isfinite
                tilt = a if a > tilt else tilt
                low = s[X + 2] if s[X + 2] < low else low
        flags[i, 0] = tilt
        flags[i, 1] = low
        flags[i, 2] = last_out
        flags[i, 3] = far
        flags[i, 4] = last_moving


# The kernel is built from the model, the RK4 and the mixer in their own files, and compiles
# in the gravity constant of sitl/airframe.py.
SOURCES = (dynamics.__file__, airframe_module.__file__, fast.__file__, mixer.__file__,
           attitude.__file__, __file__)  # fmt: skip
drop_stale([_advance_recording], SOURCES)


@numba.njit(cache=True, inline="always")
def _clip(v, lo, hi):
    return lo if v < lo else hi if v > hi else v


@numba.njit(cache=True)
def _shaper_update(s, j, target, dt, p, lim, v_ff):
    """shaping.AxisShaper.update on shaper j of state row s, under the limits at p[lim:]
    (vel_up, vel_dn, acc_max, k, w_f), toward ``target`` moving at ``v_ff``."""
    b = SHAPER + 5 * j
    d = target - s[b + 3]
    acc_max, k = p[lim + 2], p[lim + 3]
    linear = acc_max / (k * k)
    if abs(d) <= linear:
        v_t = k * d
    else:
        v_t = math.copysign(math.sqrt(2.0 * acc_max * (abs(d) - 0.5 * linear)), d)
    _shaper_advance(s, b, v_ff + v_t, dt, p, lim)


@numba.njit(cache=True)
def _shaper_advance(s, b, v_t, dt, p, lim):
    """shaping.AxisShaper._advance of the shaper at s[b:] (update_velocity's whole work)."""
    acc_max, w_f = p[lim + 2], p[lim + 4]
    v_t = min(max(v_t, -p[lim + 1]), p[lim])
    a_s = min(max((v_t - s[b + 4]) / dt, -acc_max), acc_max)
    s[b + 4] += a_s * dt
    s[b + 3] += s[b + 4] * dt
    a = w_f * w_f * (s[b + 3] - s[b + 0]) - 2.0 * w_f * s[b + 1]
    s[b + 2] = a
    s[b + 1] += a * dt
    s[b + 0] += s[b + 1] * dt


@numba.njit(cache=True)
def _shaper_reset(s, j, r, v, a, w):
    """shaping.AxisShaper.reset of shaper j, with the filter frequency ``w``."""
    b = SHAPER + 5 * j
    s[b], s[b + 1], s[b + 2] = r, v, a
    s[b + 3] = r + (a + 2.0 * w * v) / (w * w)
    s[b + 4] = v + 2.0 * a / w


@numba.njit(cache=True)
def _observe(s, p, j, v, u):
    """compensator.DisturbanceObserver.update of observer j; returns (q_hat, q_hat')."""
    o, c = OBS + 3 * j, COMP + N_COMP * j
    q = (v - s[o]) / p[c + 1] - u
    s[o] = v
    x1, x2 = s[o + 1], s[o + 2]
    s[o + 1] = p[c + 3] * x1 + p[c + 4] * x2 + p[c + 7] * q
    s[o + 2] = p[c + 5] * x1 + p[c + 6] * x2 + p[c + 8] * q
    return p[c + 2] * s[o + 1], p[c + 2] * s[o + 2]


@numba.njit(cache=True)
def _position(s, p, t):
    """cascade.Cascade.update_position."""
    x = s[X : X + 12]
    dt = t - s[T_POS] if s[HAS_T_POS] else 0.0
    cpsi, spsi = math.cos(x[5]), math.sin(x[5])
    a_x = G * (x[4] * cpsi + x[3] * spsi)  # position.hover_acceleration
    a_y = G * (x[4] * spsi - x[3] * cpsi)
    xy_kind, z_kind = p[REF_KINDS], p[REF_KINDS + 1]  # cascade.XY, cascade.Z
    rm = REF_MORE
    if p[SHAPING]:  # shaping
        if dt > 0.0:  # z first, as the reference does
            if z_kind == 0:
                _shaper_update(s, 2, p[REF + 2], dt, p, LIM_Z, p[rm + 4])
            elif z_kind == 1:
                _shaper_advance(s, SHAPER + 10, p[rm + 4], dt, p, LIM_Z)
            if xy_kind == 0:
                _shaper_update(s, 0, p[REF], dt, p, LIM_XY, p[rm + 2])
                _shaper_update(s, 1, p[REF + 1], dt, p, LIM_Y, p[rm + 3])
            elif xy_kind == 1:
                _shaper_advance(s, SHAPER, p[rm + 2], dt, p, LIM_XY)
                _shaper_advance(s, SHAPER + 5, p[rm + 3], dt, p, LIM_Y)
    else:
        for j in range(3):
            b = SHAPER + 5 * j
            s[b : b + 5] = 0.0
            s[b + 0] = p[REF + j]
            s[b + 3] = p[REF + j]
    g = p[GAINS : GAINS + 12]
    bx, by, bz = SHAPER, SHAPER + 5, SHAPER + 10
    leash = p[LEASH]
    if xy_kind != 2 and leash > 0.0:  # the leash (position.leash_scale, AxisShaper.shift)
        e_x, e_y = x[0] - s[bx], x[1] - s[by]
        de_x, de_y = x[6] - s[bx + 1], x[7] - s[by + 1]
        a_l, b_l = g[0] * e_x + g[1] * de_x, g[2] * e_y + g[3] * de_y
        n = math.sqrt(a_l * a_l + b_l * b_l)  # position.leash_scale
        if n > leash:
            f = 1.0 - leash / n
            w_f = p[LIM_XY + 4]
            for b, e, de in ((bx, e_x, de_x), (by, e_y, de_y)):
                s[b] += f * e
                s[b + 1] += f * de
                s[b + 3] += f * e + 2.0 * (f * de) / w_f
                s[b + 4] += f * de
    q_x = q_y = q_z = dq_x = dq_y = 0.0
    C = COMP
    if p[C] or p[C + 2 * N_COMP] or p[C + 3 * N_COMP]:  # Cascade.update_position's observers
        u_now = (  # compensator.position_inputs
            a_x / G,
            a_y / G,
            s[APPLIED] * math.cos(x[3]) * math.cos(x[4]) - p[NOMINAL + 0] * G,
        )
        u_mean = (
            0.5 * (s[U_THEN] + u_now[0]),
            0.5 * (s[U_THEN + 1] + u_now[1]),
            0.5 * (s[U_THEN + 2] + u_now[2]),
        )
        s[U_THEN : U_THEN + 3] = u_now
        if p[C]:
            q_x, dq_x = _observe(s, p, 0, x[6], u_mean[0])
            q_y, dq_y = _observe(s, p, 1, x[7], u_mean[1])
        if p[C + 2 * N_COMP]:
            q_z, _ = _observe(s, p, 2, x[8], u_mean[2])
    if xy_kind != 2:
        phi_r, theta_r, phid_r, thetad_r = _tilt_references(s, p, x, a_x, a_y, cpsi, spsi,
                                                            q_x, q_y, dq_x, dq_y)  # fmt: skip
    else:
        # Released: the attitude step; the horizontal shapers follow the vehicle (_follow).
        w = p[SHAPE_WF]
        _shaper_reset(s, 0, x[0], x[6], a_x, w)
        _shaper_reset(s, 1, x[1], x[7], a_y, w)
        m = ATTITUDE_REF_MAX
        phi_r, theta_r = min(max(p[rm], -m), m), min(max(p[rm + 1], -m), m)
        phid_r = thetad_r = 0.0
    if z_kind == 2:  # the pilot's collective; the vertical shaper follows the vehicle
        _shaper_reset(s, 2, x[2], x[8], 0.0, p[SHAPE_WF])
        u_z = p[rm + 5]
        if p[Z_TILT]:
            u_z /= max(math.cos(x[3]) * math.cos(x[4]), 0.5)
    else:  # position.collective_thrust
        u_z = -(g[4] * (x[2] - s[bz]) + g[5] * (x[8] - s[bz + 1])) - q_z
        if p[Z_FF]:
            u_z += p[NOMINAL + 0] * G
        if p[Z_TILT]:
            c = math.cos(x[3]) * math.cos(x[4])
            u_z /= max(c, 0.5)
    if p[REF_KINDS + 2] == 1:  # yaw RATE: the heading reference turns at psi_rate from where it is
        if not s[HAS_PSI_R]:
            s[PSI_R], s[HAS_PSI_R] = x[5], 1.0
        s[PSI_R] = (s[PSI_R] + p[rm + 6] * dt + math.pi) % TWO_PI - math.pi  # attitude.wrap_pi
        psi_r, psid_r = s[PSI_R], p[rm + 6]
    else:
        s[HAS_PSI_R] = 0.0
        psi_r, psid_r = p[REF + 3], 0.0
    # One by one: a tuple assigned to a slice is built as an array first.
    s[TARGET], s[TARGET + 1], s[TARGET + 2] = phi_r, theta_r, psi_r
    s[TARGET + 3], s[TARGET + 4], s[TARGET + 5] = phid_r, thetad_r, u_z
    s[TARGET + 6] = psid_r
    s[T_POS] = t
    s[HAS_T_POS] = 1.0


@numba.njit(cache=True, inline="always")
def _tilt_references(s, p, x, a_x, a_y, cpsi, spsi, q_x, q_y, dq_x, dq_y):
    """position.tilt_references (eq. 6) and position.limit_tilt: (phi_r, theta_r, phid_r,
    thetad_r)."""
    g = p[GAINS : GAINS + 12]
    bx, by = SHAPER, SHAPER + 5
    leash = p[LEASH]
    e_x, e_y = x[0] - s[bx], x[1] - s[by]
    de_x, de_y = x[6] - s[bx + 1], x[7] - s[by + 1]
    dde_x = a_x + G * q_x - s[bx + 2]
    dde_y = a_y + G * q_y - s[by + 2]
    a = -(g[0] * e_x + g[1] * de_x)
    b = g[2] * e_y + g[3] * de_y
    da = -(g[0] * de_x + g[1] * dde_x)
    db = g[2] * de_y + g[3] * dde_y
    if leash > 0.0:
        n2 = a * a + b * b
        outward = a * da + b * db
        if outward > 0.0 and n2 >= (leash * (1.0 - 1e-9)) ** 2:
            da -= outward / n2 * a
            db -= outward / n2 * b
    a, b, da, db = a - q_x, b + q_y, da - dq_x, db + dq_y
    theta_r = a * cpsi - b * spsi
    phi_r = a * spsi + b * cpsi
    thetad_r = da * cpsi - db * spsi - phi_r * x[11]
    phid_r = da * spsi + db * cpsi + theta_r * x[11]
    m = p[TILT_MAX]
    if p[SMOOTH_TILT]:  # position.limit_tilt
        t_th, t_ph = math.tanh(theta_r / m), math.tanh(phi_r / m)
        theta_r, thetad_r = m * t_th, (1.0 - t_th * t_th) * thetad_r
        phi_r, phid_r = m * t_ph, (1.0 - t_ph * t_ph) * phid_r
    else:
        if theta_r > m or theta_r < -m:
            theta_r, thetad_r = math.copysign(m, theta_r), 0.0
        if phi_r > m or phi_r < -m:
            phi_r, phid_r = math.copysign(m, phi_r), 0.0
    return phi_r, theta_r, phid_r, thetad_r


@numba.njit(cache=True, inline="always")
def _attitude(s, p, t):
    """cascade.Cascade.update_attitude: eq. (7) and the mixer; sets the rotor command."""
    x = s[X : X + 12]
    phi_r0, theta_r0, psi_r, phid_r, thetad_r, u_z = s[TARGET : TARGET + 6]
    dt = t - s[T_POS] if s[HAS_T_POS] else 0.0
    m = max(p[TILT_MAX], abs(phi_r0), abs(theta_r0))
    phi_r = min(max(phi_r0 + phid_r * dt, -m), m)
    theta_r = min(max(theta_r0 + thetad_r * dt, -m), m)
    if not p[ERR_RATE_D]:
        phid_r = thetad_r = 0.0
    g = p[GAINS : GAINS + 12]
    u_phi = -(g[6] * (x[3] - phi_r) + g[7] * (x[9] - phid_r))
    u_theta = -(g[8] * (x[4] - theta_r) + g[9] * (x[10] - thetad_r))
    e_psi = (x[5] - psi_r + math.pi) % TWO_PI - math.pi  # attitude.wrap_pi
    e_psi = min(max(e_psi, -YAW_ERROR_MAX), YAW_ERROR_MAX)  # attitude.YAW_ERROR_MAX
    u_psi = -(g[10] * e_psi + g[11] * (x[11] - s[TARGET + 6]))  # psid_r: yaw RATE's turn
    comp = p[COMP] or p[COMP + 2 * N_COMP] or p[COMP + 3 * N_COMP]
    if p[COMP + 3 * N_COMP]:
        q_phi, _ = _observe(s, p, 3, x[9], s[APPLIED + 1])
        q_theta, _ = _observe(s, p, 4, x[10], s[APPLIED + 2])
        q_psi, _ = _observe(s, p, 5, x[11], s[APPLIED + 3])
        u_phi, u_theta, u_psi = u_phi - q_phi, u_theta - q_theta, u_psi - q_psi
    # mixer.mix on the nominal airframe
    w1, w2, w3, w4 = _mix(u_z, u_phi, u_theta, u_psi, p[NOMINAL + 1], p[NOMINAL + 2],
                          p[NOMINAL + 3], p[THR_MIN], p[THR_MAX], p[MIX] != 0.0)  # fmt: skip
    s[U], s[U + 1], s[U + 2], s[U + 3] = u_z, u_phi, u_theta, u_psi
    s[COMMAND], s[COMMAND + 1], s[COMMAND + 2], s[COMMAND + 3] = w1, w2, w3, w4
    k_f, k_tau = p[NOMINAL + 1], p[NOMINAL + 2]
    if comp:  # what the mixer delivered, as sitl.dynamics.rotor_inputs computes it
        s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
        s[APPLIED] = k_f * (s1 + s2 + s3 + s4)
        s[APPLIED + 1] = k_f * (s2 - s4)
        s[APPLIED + 2] = k_f * (s1 - s3)
        s[APPLIED + 3] = k_tau * (s1 - s2 + s3 - s4)
    wp = p[PLANT + 8]  # the plant clips to its speed limit (plant.Plant.step)
    s[OMEGA + 0] = _clip(w1, 0.0, wp)
    s[OMEGA + 1] = _clip(w2, 0.0, wp)
    s[OMEGA + 2] = _clip(w3, 0.0, wp)
    s[OMEGA + 3] = _clip(w4, 0.0, wp)


# Inlined, element by element: called every tick with slice copies, it cost a tenth of the
# kernel (measured).
@numba.njit(cache=True, inline="always")
def _disturbance(p, d, t, q):
    """sitl.disturbance.Disturbance.value, into ``q``."""
    kind = p[DIST]
    t0, rate, freq = p[DIST + 7], p[DIST + 8], p[DIST + 9]
    if kind == 0 or t < t0:
        for j in range(6):
            q[j] = 0.0
    elif kind == 1:
        for j in range(6):
            q[j] = p[DIST + 1 + j]
    elif kind == 2:
        sn = math.sin(2.0 * math.pi * freq * (t - t0))
        for j in range(6):
            q[j] = p[DIST + 1 + j] * sn
    else:
        # the table holds samples DIST_ROW0.. (a vehicle's chunk keeps only those it flies)
        k0 = int(p[DIST_ROW0])
        k = min(math.floor((t - t0) * rate + 1e-9), k0 + d.shape[0] - 1) - k0
        k = max(k, 0)
        for j in range(6):
            q[j] = d[k, j]


# Inlined into the vehicle loops: called, it cost a fifth of the kernel (measured). Inlining the
# position and attitude updates too trips numba's parallel array analysis.
@numba.njit(cache=True, inline="always")
def _tick(s, p, d, q, x0, xs):
    """autopilot.simulation.Simulation.step, armed."""
    dt = p[RATES + 2]
    k = int(s[TICK])
    t = k * dt
    if p[ARMED]:
        if k % int(p[RATES + 0]) == 0:
            _position(s, p, t)
        if k % int(p[RATES + 1]) == 0:
            _attitude(s, p, t)
    else:  # Simulation.step: a disarmed vehicle's rotors are stopped
        for j in range(4):
            s[COMMAND + j] = 0.0
            s[OMEGA + j] = 0.0
    _disturbance(p, d, t, q)
    # plant.Plant.step: RK4 (sitl.fast's, in place: no tuple round trip) and the ground.
    x0[:] = s[X : X + 12]
    _rk4(x0, s[OMEGA : OMEGA + 4], q, p[PLANT : PLANT + 8], dt, xs, s[X : X + 12])
    if s[X + 2] < 0.0 or (s[X + 2] == 0.0 and s[X + 8] < 0.0):
        if s[X + 8] < -0.05:
            s[IMPACT] = -s[X + 8]  # plant.Plant.last_impact_speed
        psi = s[X + 5]
        s[X + 2 : X + 12] = 0.0
        s[X + 5] = psi
    s[TICK] = k + 1
