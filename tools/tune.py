"""``quad-sitl tune``: PD gains for one position axis that meet a specification, robustly.

The paper found its gains by trial and error. This searches (k^p, k^d) for one axis with
``scipy.optimize`` (Nelder-Mead, in log space) on the simulated closed loop, over a set of
cases at once: disturbance seeds crossed with parameter variations the controller is not
told about (mass x1.0 and x1.3, inertia x0.8 and x1.2). Each candidate flies every case in one
call of the compiled batch stepper. The score of a candidate is its worst case:

    cost = (max(0, settling - S)/S)² + (max(0, overshoot - P)/P)² + 10·(steady RMS error)
           + 100 for a case that never settles, and 1e3 if the linear cascade is unstable.

It prints the gains as parameter lines ready for ``--params``, and the metrics achieved
beside the numbers the paper printed in Table II.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from quad_sitl.autopilot.cascade import Reference
from quad_sitl.autopilot.experiment import hover_state
from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.autopilot.linear import cascade_poles
from quad_sitl.autopilot.metrics import StepMetrics, step_metrics
from quad_sitl.autopilot.params import SPECS, ParameterSet, format_param_file
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.dynamics import MODEL_TILT_MAX
from quad_sitl.sitl.errors import InputError
from quad_sitl.tools.progress import Progress
from quad_sitl.tools.study import PAPER_TABLE_II

GAINS = {"x": ("POS_X_KP", "POS_X_KD"), "y": ("POS_Y_KP", "POS_Y_KD"),
         "z": ("POS_Z_KP", "POS_Z_KD")}  # fmt: skip
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
VARIATIONS = [
    {},
    {"SIM_MASS_SCALE": 1.3},
    {"SIM_IXX_SCALE": 0.8, "SIM_IYY_SCALE": 0.8, "SIM_IZZ_SCALE": 0.8},
    {"SIM_IXX_SCALE": 1.2, "SIM_IYY_SCALE": 1.2, "SIM_IZZ_SCALE": 1.2},
]
DURATION = 8.0  # s per case
RECORD_EVERY = 10  # ticks


@dataclass
class TuneResult:
    axis: str
    kp: float
    kd: float
    worst: StepMetrics
    cost: float
    evaluations: int
    cases: int
    met: bool  # every case settles within the time and overshoots no more than allowed


def _cases(axis: str, base: dict, seeds: int) -> list[dict]:
    disturbed = base.get("DIST_KIND", 0) != 0
    out = []
    for variation in VARIATIONS:
        for seed in range(seeds if disturbed else 1):
            out.append({**base, **variation, "DIST_SEED": seed})
    return out


def _fly(
    axis: str, cases: list[dict], kp: float, kd: float, airframe: Airframe
) -> list[StepMetrics | None]:
    """Metrics of every case for these gains on ``airframe``, or None for a case that
    diverged."""
    from quad_sitl.autopilot.batch import BatchSimulation, Case

    kp_name, kd_name = GAINS[axis]
    i = AXIS_INDEX[axis]
    ref = Reference(z=hover_state()[2])
    setattr(ref, axis, getattr(ref, axis) + 1.0)
    batch = BatchSimulation(
        [Case(ParameterSet({**c, kp_name: kp, kd_name: kd}), hover_state(), ref) for c in cases],
        DURATION,
        airframe,
    )
    rec = batch.run(DURATION, record_every=RECORD_EVERY)
    t = np.arange(rec.shape[0]) * RECORD_EVERY * batch.dt  # SIM_RATE_HZ sets the step
    out = []
    for j in range(len(cases)):
        y = rec[:, j, i]
        if not np.all(np.isfinite(rec[:, j])) or np.max(np.abs(rec[:, j, 3:5])) > MODEL_TILT_MAX:
            out.append(None)
        else:
            out.append(step_metrics(t, y, 1.0, y0=float(y[0])))
    return out


def _cost(metrics: list[StepMetrics | None], settling: float, overshoot: float) -> float:
    worst = 0.0
    for m in metrics:
        if m is None:
            return 1e4
        c = 10.0 * m.steady_rms_error
        c += 100.0 if math.isnan(m.settling_time_s) else (
            max(0.0, m.settling_time_s - settling) / settling) ** 2  # fmt: skip
        c += (max(0.0, m.overshoot_pct - overshoot) / max(overshoot, 0.1)) ** 2
        worst = max(worst, c)
    return worst


def _worst(metrics: list[StepMetrics]) -> StepMetrics:
    def key(m):
        return (math.inf if math.isnan(m.settling_time_s) else m.settling_time_s, m.overshoot_pct)

    return max(metrics, key=key)


def tune(
    axis: str,
    settling: float,
    overshoot: float,
    base: dict | None = None,
    seeds: int = 2,
    max_evaluations: int = 60,
    show_progress: bool = True,
    airframe: Airframe | None = None,
) -> TuneResult:
    from scipy.optimize import minimize

    if axis not in GAINS:
        raise InputError(f"tune works on the position axes {', '.join(GAINS)}, not {axis!r}")
    if not (math.isfinite(settling) and settling > 0 and math.isfinite(overshoot)
            and overshoot >= 0):  # fmt: skip
        raise InputError("--settling must be positive and --overshoot non-negative")
    base = dict(base or {})
    cases = _cases(axis, base, seeds)
    kp_name, kd_name = GAINS[axis]
    params = ParameterSet(base)
    start = np.log([float(params[kp_name]), float(params[kd_name])])
    lo = math.log(max(SPECS[kp_name].minimum, 0.05))
    hi = math.log(SPECS[kp_name].maximum)
    progress = Progress(max_evaluations, f"tune {axis}")
    progress.enabled = progress.enabled and show_progress
    evals = [0]
    nominal = airframe or Airframe()

    def objective(v):
        v = np.clip(v, lo, hi)
        kp, kd = float(np.exp(v[0])), float(np.exp(v[1]))
        evals[0] += 1
        progress.advance(f"kp={kp:.2f} kd={kd:.2f}")
        p = ParameterSet({**base, kp_name: kp, kd_name: kd})
        if not all(a.stable for a in cascade_poles(Gains.from_params(p), Limits.from_params(p),
                                                   nominal).values()):  # fmt: skip
            return 1e3
        return _cost(_fly(axis, cases, kp, kd, nominal), settling, overshoot)

    res = minimize(
        objective,
        start,
        method="Nelder-Mead",
        options={
            "maxfev": max_evaluations,
            "xatol": 1e-3,
            "fatol": 1e-4,
            "initial_simplex": [start, start + np.array([0.5, 0.0]), start + np.array([0.0, 0.5])],
        },
    )
    v = np.clip(res.x, lo, hi)
    kp, kd = float(np.exp(v[0])), float(np.exp(v[1]))
    metrics = _fly(axis, cases, kp, kd, nominal)
    finite = [m for m in metrics if m is not None]
    met = len(finite) == len(metrics) and all(_meets(m, settling, overshoot) for m in finite)
    return TuneResult(axis, kp, kd, _worst(finite) if finite else None, float(res.fun),
                      evals[0], len(cases), met)  # fmt: skip


def _meets(m: StepMetrics, settling: float, overshoot: float) -> bool:
    return m.settling_time_s <= settling and m.overshoot_pct <= overshoot  # NaN: never settles


def report(r: TuneResult, settling: float, overshoot: float, base: dict) -> str:
    kp_name, kd_name = GAINS[r.axis]
    w = r.worst
    lines = [
        f"tune {r.axis}: settling <= {settling:g} s, overshoot <= {overshoot:g} %, over "
        f"{r.cases} cases (disturbance seeds x mass 1.0/1.3 x inertia 0.8/1.2), "
        f"{r.evaluations} evaluations",
        "",
        format_param_file({kp_name: round(r.kp, 3), kd_name: round(r.kd, 3)},
                          header="load with --params FILE").rstrip(),
        "",
        f"worst case achieved: error {w.percent_error:.2f} %, settling "
        f"{'never' if math.isnan(w.settling_time_s) else f'{w.settling_time_s:.2f} s'}, "
        f"overshoot {w.overshoot_pct:.2f} %, steady RMS {w.steady_rms_error:.4f} m",
        f"paper Table II as printed for {r.axis}: {' '.join(map(str, PAPER_TABLE_II[r.axis]))} "
        "(k^p, k^d, percent error, settling time: one column lost in extraction)",
        f"specification met in every case: {'yes' if r.met else 'no'}",
    ]  # fmt: skip
    at_limit = [
        n
        for n, v in ((kp_name, r.kp), (kd_name, r.kd))
        if v >= 0.99 * SPECS[n].maximum or v <= 1.01 * max(SPECS[n].minimum, 0.05)
    ]
    if at_limit and r.met:
        lines.append(
            f"note: {', '.join(at_limit)} ended at the edge of its range: the specification "
            "is met, but the score still falls with more gain (the steady error of an "
            "unmodelled mass, Δm·g/k^p, shrinks). A real vehicle's sensor noise would not "
            "allow this much; the compensator (COMP_Z, COMP_XY) removes that error instead"
        )
    elif at_limit:
        lines.append(
            f"note: {', '.join(at_limit)} ended at the edge of its range: a PD alone "
            "cannot meet this in every case (an unmodelled mass leaves an offset of "
            "Δm·g/k^p); try the compensator (COMP_Z, COMP_XY) or a looser spec"
        )
    return "\n".join(lines)
