"""The paper's study (Section IV): Figs. 3-6 and Table II, run on this project's plant.

Cases, all unit steps from hover on the nonlinear plant:

1. nominal: Table I gains, no disturbance; positions (Fig. 3) and attitudes (Fig. 4);
2. disturbed: Table I gains under the paper's random disturbance (Fig. 5);
3. retuned: gains retuned under the disturbance (Fig. 6, Table II). The paper found its gains
   by trial and error and printed only k^p = 30, 30, 35 legibly (Table II lost a column), so
   this study retunes by a small grid search of (k^p, k^d) per position axis, scored by the
   RMS tracking error over the second half of the flight (disturbance rejection, once the
   step is done; a response that has not reached the step scores badly too) on seeds other
   than the one it reports, so the reported run is held out. It also flies the paper's
   printed k^p with the best k^d found.
4. beyond the paper: the robust compensator of its conclusion (``autopilot/compensator.py``)
   on the loop being stepped (COMP_XY for x and y, COMP_Z for z), against the PD alone, under
   the paper's disturbance, on the nominal plant (``comp_disturbed``) and on a plant the
   controller is not told about, mass +30 % and inertia +20 % (``varied``, ``comp_varied``,
   Fig. 7); and under a disturbance of 50 mg, where the vehicle has the authority to cancel
   it, with the bandwidths raised (``MILD_BANDWIDTH``; ``mild``, ``comp_mild``).
5. the same target over 16 disturbance seeds (``seed_rows``, ``compensator_seeds.md``) on the
   batch stepper: one seed can mislead, and seed 0 flatters x and y. Beside it, on x and y,
   the least error any controller could reach (``bound_markdown``, autopilot/authority.py).
"""

from __future__ import annotations

import csv
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

from quad_sitl.autopilot.authority import PLANTS
from quad_sitl.autopilot.experiment import POSITION_AXES, StepResult, fly_step
from quad_sitl.autopilot.metrics import METRIC_NAMES
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.tools.progress import Progress

POSITION_DURATION = 10.0  # s
ATTITUDE_DURATION = 5.0  # s
PAPER_DISTURBANCE = {"DIST_KIND": 3}  # random, DIST_MAG 250 mg, DIST_RATE_HZ 10
GAIN_NAMES = {
    "x": ("POS_X_KP", "POS_X_KD"),
    "y": ("POS_Y_KP", "POS_Y_KD"),
    "z": ("POS_Z_KP", "POS_Z_KD"),
    "roll": ("ATT_ROLL_KP", "ATT_ROLL_KD"),
    "pitch": ("ATT_PITCH_KP", "ATT_PITCH_KD"),
    "yaw": ("ATT_YAW_KP", "ATT_YAW_KD"),
}
GRID = {
    "x": ([4.0, 8.0, 13.0, 20.0, 30.0], [1.0, 2.0, 3.0, 5.0, 8.0]),
    "y": ([4.0, 8.0, 13.0, 20.0, 30.0], [1.0, 2.5, 4.0, 6.0, 8.0]),
    "z": ([13.0, 20.0, 35.0, 50.0], [3.0, 5.0, 8.0, 12.0]),
}
SEARCH_SEEDS = (1, 2)
REPORT_SEED = 0
# Table II as printed: three numbers under four headings (k^p, k^d, percent error, settling).
PAPER_TABLE_II = {"x": (30, 5, 1), "y": (30, 1, 3), "z": (35, 2, 1)}
PAPER_KP = {"x": 30.0, "y": 30.0, "z": 35.0}
VARIED = PLANTS["mass +30 %, inertia +20 %"]
COMPENSATE = {"x": {"COMP_XY": 1}, "y": {"COMP_XY": 1}, "z": {"COMP_Z": 1}}
VARIED_LIGHT = PLANTS["mass +30 %, inertia -20 %"]
MILD = {"DIST_MAG": 50.0, **VARIED}
MILD_BANDWIDTH = {"COMP_XY_F": 80.0, "COMP_Z_F": 80.0}  # at 50 mg the rotors can follow
ATTITUDE_FIRST = {"MIX_PRIORITY": 1}
F15 = {"COMP_XY_F": 15.0}  # with ATTITUDE_FIRST, the best found for x and y at 250 mg
# The compensator's target over many disturbance seeds: (name, axes, what both loops fly, the
# compensator's settings beyond COMPENSATE). One seed can mislead: seed 0 flatters x and y
# (2x where the median is 1.2x).
SEED_CONDITIONS = [
    ("paper", POSITION_AXES, {}, {}),
    ("paper, mass +30 %, inertia +20 %", POSITION_AXES, VARIED, {}),
    ("paper, mass +30 %, inertia -20 %", POSITION_AXES, VARIED_LIGHT, {}),
    ("paper, attitude first, f 15", ("x", "y"), ATTITUDE_FIRST, F15),
    ("paper, mass +30 %, inertia +20 %, attitude first, f 15", ("x", "y"),
     {**VARIED, **ATTITUDE_FIRST}, F15),
    ("50 mg, mass +30 %, inertia +20 %, f 80", POSITION_AXES, MILD, MILD_BANDWIDTH),
]  # fmt: skip
SEEDS = 16


@dataclass
class Row:
    case: str
    axis: str
    kp: float
    kd: float
    result: StepResult

    def record(self) -> dict[str, object]:
        m = self.result.metrics
        return {
            "case": self.case,
            "axis": self.axis,
            "kp": self.kp,
            "kd": self.kd,
            "percent_error": round(m.percent_error, 3),
            "settling_time_s": _r(m.settling_time_s),
            "overshoot_pct": round(m.overshoot_pct, 2),
            "rise_time_s": _r(m.rise_time_s),
            "rms_error": round(m.rms_error, 4),
            "steady_rms_error": round(m.steady_rms_error, 4),
            "paper_table_ii": " ".join(map(str, PAPER_TABLE_II[self.axis]))
            if self.axis in PAPER_TABLE_II and self.case != "nominal"
            else "",
        }


def _r(v: float) -> float | str:
    return "never" if math.isnan(v) else round(v, 3)


def _gains(axis: str, params: ParameterSet) -> tuple[float, float]:
    kp, kd = GAIN_NAMES[axis]
    return float(params[kp]), float(params[kd])


def _fly(
    axis: str, values: dict[str, float], duration: float, backend: str, airframe: Airframe
) -> StepResult:
    return fly_step(axis, 1.0, duration, ParameterSet(values), airframe, backend=backend)


def retune(
    axis: str, base: dict[str, float], backend: str, progress: Progress, airframe: Airframe
) -> tuple:
    """Best (k^p, k^d) of the grid by mean steady RMS error over the search seeds."""
    kp_name, kd_name = GAIN_NAMES[axis]
    best = None
    for kp, kd in itertools.product(*GRID[axis]):
        scores = []
        for seed in SEARCH_SEEDS:
            v = {**base, **PAPER_DISTURBANCE, "DIST_SEED": seed, kp_name: kp, kd_name: kd}
            r = _fly(axis, v, POSITION_DURATION, backend, airframe)
            scores.append(r.metrics.steady_rms_error)
        progress.advance(f"{axis} kp={kp:g} kd={kd:g}")
        score = sum(scores) / len(scores)
        if best is None or score < best[0]:
            best = (score, kp, kd)
    return best[1], best[2]


def run_study(
    base: dict[str, float] | None = None,
    backend: str = "python",
    show_progress: bool = True,
    airframe: Airframe | None = None,
) -> list[Row]:
    """The study's rows on ``airframe`` (default: Luukkonen 2011), the parameters ``base``
    over the defaults."""
    base = dict(base or {})
    af = airframe or Airframe()
    n_grid = sum(len(a) * len(b) for a, b in GRID.values())
    progress = Progress(6 + 3 + n_grid + 6 + 15, "reproduce")
    progress.enabled = progress.enabled and show_progress
    nominal = ParameterSet(base)
    rows: list[Row] = []
    for axis in ("x", "y", "z", "roll", "pitch", "yaw"):
        dur = POSITION_DURATION if axis in POSITION_AXES else ATTITUDE_DURATION
        r = _fly(axis, base, dur, backend, af)
        rows.append(Row("nominal", axis, *_gains(axis, nominal), r))
        progress.advance(f"nominal {axis}")
    disturbed = {**base, **PAPER_DISTURBANCE, "DIST_SEED": REPORT_SEED}
    for axis in POSITION_AXES:
        r = _fly(axis, disturbed, POSITION_DURATION, backend, af)
        rows.append(Row("disturbed", axis, *_gains(axis, nominal), r))
        progress.advance(f"disturbed {axis}")
    for axis in POSITION_AXES:
        kp, kd = retune(axis, base, backend, progress, af)
        kp_name, kd_name = GAIN_NAMES[axis]
        r = _fly(axis, {**disturbed, kp_name: kp, kd_name: kd}, POSITION_DURATION, backend, af)
        rows.append(Row("retuned", axis, kp, kd, r))
        progress.advance(f"retuned {axis}")
        pk = PAPER_KP[axis]
        r = _fly(axis, {**disturbed, kp_name: pk, kd_name: kd}, POSITION_DURATION, backend, af)
        rows.append(Row("paper_kp", axis, pk, kd, r))
        progress.advance(f"paper k^p {axis}")
    g = _gains
    for axis in POSITION_AXES:
        comp = COMPENSATE[axis]
        mild = {**disturbed, **MILD}
        for case, values in (
            ("comp_disturbed", {**disturbed, **comp}),
            ("varied", {**disturbed, **VARIED}),
            ("comp_varied", {**disturbed, **VARIED, **comp}),
            ("mild", mild),
            ("comp_mild", {**mild, **comp, **MILD_BANDWIDTH}),
        ):
            r = _fly(axis, values, POSITION_DURATION, backend, af)
            rows.append(Row(case, axis, *g(axis, nominal), r))
            progress.advance(f"{case} {axis}")
    return rows


def write_outputs(rows: list[Row], out: Path, seeds: str | None = None) -> list[Path]:
    """Figures as PNG, metrics as CSV and Markdown, and ``seeds`` (the Markdown of
    ``seed_markdown`` and ``bound_markdown``) as ``compensator_seeds.md`` when given; returns
    the paths written."""
    from quad_sitl.tools.plotting import plot_steps

    out.mkdir(parents=True, exist_ok=True)
    by = {(r.case, r.axis): r.result for r in rows}
    figs = [
        (
            "fig3_nominal_position.png",
            "nominal",
            POSITION_AXES,
            "Fig. 3: nominal position controller, no disturbance (Table I)",
        ),
        (
            "fig4_nominal_attitude.png",
            "nominal",
            ("roll", "pitch", "yaw"),
            "Fig. 4: nominal attitude controller, no disturbance (Table I)",
        ),
        (
            "fig5_disturbed.png",
            "disturbed",
            POSITION_AXES,
            "Fig. 5: Table I gains under the random disturbance (250 mg, 10 Hz)",
        ),
        (
            "fig6_retuned.png",
            "retuned",
            POSITION_AXES,
            "Fig. 6: retuned gains under the random disturbance",
        ),
    ]
    paths = []
    for name, case, axes, title in figs:
        paths.append(plot_steps([by[(case, a)] for a in axes], out / name, title))
    from quad_sitl.tools.plotting import plot_compare

    pairs = [(by[("varied", a)], by[("comp_varied", a)]) for a in POSITION_AXES]
    paths.append(
        plot_compare(
            pairs,
            ("PD", "compensated"),
            out / "fig7_compensator.png",
            "Fig. 7 (beyond the paper): random disturbance, mass +30 %, inertia +20 %",
        )
    )
    records = [r.record() for r in rows]
    csv_path = out / "metrics.csv"
    with csv_path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(records[0]))
        w.writeheader()
        w.writerows(records)
    md_path = out / "metrics.md"
    md_path.write_text(markdown_table(records))
    written = [*paths, csv_path, md_path]
    if seeds:
        seed_path = out / "compensator_seeds.md"
        seed_path.write_text(seeds)
        written.append(seed_path)
    return written


def seed_rows(
    seeds: int = SEEDS,
    conditions=SEED_CONDITIONS,
    axes=POSITION_AXES,
    base: dict[str, float] | None = None,
    airframe: Airframe | None = None,
) -> list[dict[str, object]]:
    """The compensator's target over ``seeds`` disturbance seeds (0 to seeds-1): per axis and
    condition, the PD's and the compensated loop's median RMS error over the second half, the
    least and the median of their ratio, and in how many seeds the compensated step settles
    later (or never, where the PD settles). Flown on the batch stepper."""
    import numpy as np
    from quad_sitl.autopilot.batch import fly_steps

    out = []
    for name, cond_axes, setup, extra in conditions:
        for axis in (a for a in axes if a in cond_axes):
            plain = [
                {**(base or {}), **PAPER_DISTURBANCE, **setup, "DIST_SEED": s} for s in range(seeds)
            ]
            comp = [{**p, **COMPENSATE[axis], **extra} for p in plain]
            a = fly_steps(axis, 1.0, POSITION_DURATION, plain, airframe)
            b = fly_steps(axis, 1.0, POSITION_DURATION, comp, airframe)
            ratio = a["steady_rms_error"] / b["steady_rms_error"]
            sa, sb = a["settling_time_s"], b["settling_time_s"]
            later = ~np.isnan(sa) & (np.isnan(sb) | (sb > sa))
            out.append({
                "condition": name,
                "axis": axis,
                "seeds": seeds,
                "pd_median": float(np.median(a["steady_rms_error"])),
                "comp_median": float(np.median(b["steady_rms_error"])),
                "ratio_min": float(ratio.min()),
                "ratio_median": float(np.median(ratio)),
                "settles_later": int(later.sum()),
            })  # fmt: skip
    return out


def seed_markdown(rows: list[dict[str, object]]) -> str:
    lines = [
        "| condition | axis | PD median RMS m | compensated median RMS m | ratio least | "
        "ratio median | seeds settling later |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['condition']} | {r['axis']} | {r['pd_median']:.4f} | "
            f"{r['comp_median']:.4f} | {r['ratio_min']:.2f} | {r['ratio_median']:.2f} | "
            f"{r['settles_later']}/{r['seeds']} |"
        )
    note = (
        "\nThe compensator's target over disturbance seeds 0 to "
        f"{rows[0]['seeds'] - 1 if rows else 0}: RMS error over the second half of a 10 s unit "
        "step, PD (Table I) against the compensator on the stepped loop; the target is a "
        "ratio of at least 5 with no seed settling later. `attitude first, f 15`: "
        "MIX_PRIORITY 1 and COMP_XY_F 15.\n"
    )
    return "\n".join(lines) + "\n" + note


def bound_markdown(
    rows: list[dict[str, object]],
    base: dict[str, float] | None = None,
    conditions=SEED_CONDITIONS,
    airframe: Airframe | None = None,
) -> str:
    """What any controller could do on x and y (``autopilot.authority.long_run_bound``) beside
    what the compensator's 5x target asks of it, a fifth of the PD's median RMS, for each
    ``seed_rows``
    row flown at the paper's disturbance. The plant, the disturbance and the mixer's reading
    of the collective come from the row's condition in ``conditions`` over ``base``."""
    from quad_sitl.autopilot.authority import long_run_bound, tilt_limit
    from quad_sitl.autopilot.simulation import plant_airframe

    setups = {name: setup for name, _, setup, _ in conditions}
    lines = [
        "| condition | axis | PD median RMS mm | 5x asks for mm | collective | "
        "least possible mm | 5x |",
        "|---|---|---|---|---|---|---|",
    ]
    least: dict[tuple[float, float, float], float] = {}  # x and y share a bound here
    for r in rows:
        setup = setups.get(str(r["condition"]))
        if setup is None or "DIST_MAG" in setup or r["axis"] == "z":
            continue
        p = ParameterSet({**(base or {}), **PAPER_DISTURBANCE, **setup})
        reading = "full range" if p["MIX_PRIORITY"] else "z first"
        peak = p["DIST_MAG"] * 1e-3  # mg -> rad of equivalent tilt (sitl/disturbance.py)
        alpha = tilt_limit(plant_airframe(p, airframe or Airframe()), str(r["axis"]), reading, peak)
        key = (alpha, peak, p["DIST_RATE_HZ"])
        if key not in least:
            least[key] = long_run_bound(alpha, peak, p["DIST_RATE_HZ"], dt=2e-3)
        asks = 0.2 * float(r["pd_median"])
        lines.append(
            f"| {r['condition']} | {r['axis']} | {1000 * r['pd_median']:.1f} | "
            f"{1000 * asks:.3f} | {reading} | {1000 * least[key]:.3f} | "
            f"{'out of reach' if least[key] > asks else 'not excluded'} |"
        )
    note = (
        "\nLeast possible: the long-run RMS no controller gets below on the model of eq. (4), "
        "even one told each jump of q the instant it happens (autopilot/authority.py), with "
        "the room its mixer leaves the tilt. Thrust first (the default), z first: the "
        "collective cancels z's disturbance, as z's own target needs, and the tilt gets what "
        "is left. Attitude first, full range: the collective moves wherever the tilt needs "
        "it. The bound is on the mean square over seeds, and one seed can be luckier than "
        "the mean: `out of reach` is for a typical seed.\n"
    )
    return "\n".join(lines) + "\n" + note


def markdown_table(records: list[dict[str, object]]) -> str:
    head = ["case", "axis", "kp", "kd", *METRIC_NAMES, "paper_table_ii"]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in records:
        lines.append("| " + " | ".join(str(r[h]) for h in head) + " |")
    note = (
        "\n`paper_table_ii` is Table II as printed: three numbers under four headings "
        "(k^p, k^d, percent error, settling time); one column was lost in extraction, so "
        "which is missing is not known. `never`: the response does not stay inside ±2 %.\n"
        "`comp_*`: the robust compensator on the stepped loop; `varied`: mass +30 %, "
        "inertia +20 %, not told to the controller; `mild`: the same at 50 mg, with the "
        "compensator's bandwidths at 80 rad/s.\n"
    )
    return "\n".join(lines) + "\n" + note
