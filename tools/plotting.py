"""Figures of step responses: reference against response, one panel per axis."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from quad_sitl.autopilot.experiment import POSITION_AXES, StepResult
from quad_sitl.sitl.errors import InputError

UNITS = {"x": "m", "y": "m", "z": "m", "roll": "rad", "pitch": "rad", "yaw": "rad"}


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise InputError("plots need matplotlib: pip install 'quad-sitl[plots]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_steps(results: Sequence[StepResult], path: str | Path, title: str) -> Path:
    """One panel per result: the step, the shaped reference (positions) and the response."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(results), 1, figsize=(7, 2.4 * len(results)), squeeze=False)
    for ax, r in zip(axes[:, 0], results, strict=True):
        tr = r.trajectory
        ax.plot(tr.t, [r.amplitude] * len(tr.t), "k--", lw=1, label="step reference")
        if r.axis in POSITION_AXES:
            i = POSITION_AXES.index(r.axis)
            shaped = tr.ref[:, 3 + i] - tr.ref[0, 3 + i]
            ax.plot(tr.t, shaped, color="0.6", lw=1, label="shaped reference")
        ax.plot(tr.t, r.response, lw=1.5, label="response")
        m = r.metrics
        ax.set_ylabel(f"{r.axis} [{UNITS[r.axis]}]")
        settle = "never" if math.isnan(m.settling_time_s) else f"{m.settling_time_s:.2f} s"
        ax.set_title(
            f"{r.axis}: error {m.percent_error:.2f} %, 2 % settling {settle}, "
            f"overshoot {m.overshoot_pct:.1f} %",
            fontsize=9,
        )
        ax.grid(True, alpha=0.3)
    return _finish(plt, fig, axes, title, path)


def plot_compare(
    pairs: Sequence[tuple[StepResult, StepResult]],
    labels: tuple[str, str],
    path: str | Path,
    title: str,
) -> Path:
    """One panel per axis, two responses overlaid (for instance PD against compensated)."""
    plt = _pyplot()
    fig, axes = plt.subplots(len(pairs), 1, figsize=(7, 2.4 * len(pairs)), squeeze=False)
    for ax, (a, b) in zip(axes[:, 0], pairs, strict=True):
        tr = a.trajectory
        ax.plot(tr.t, [a.amplitude] * len(tr.t), "k--", lw=1, label="step reference")
        parts = []
        for r, label in zip((a, b), labels, strict=True):
            ax.plot(r.trajectory.t, r.response, lw=1.3, label=label)
            parts.append(f"{label}: RMS 2nd half {r.metrics.steady_rms_error:.4f}")
        ax.set_ylabel(f"{a.axis} [{UNITS[a.axis]}]")
        ax.set_title(", ".join(parts), fontsize=9)
        ax.grid(True, alpha=0.3)
    return _finish(plt, fig, axes, title, path)


def _finish(plt, fig, axes, title: str, path: str | Path) -> Path:
    """Legend, time label and title; save and close."""
    axes[0, 0].legend(fontsize=8, loc="lower right")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
