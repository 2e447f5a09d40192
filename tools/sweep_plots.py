"""Figures of a sweep: a histogram per metric, and a map of one metric over two inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from quad_sitl.tools.plotting import _pyplot
from quad_sitl.tools.sweep_config import SweepConfig

LABELS = {
    "percent_error": "final error [%]",
    "settling_time_s": "2 % settling time [s]",
    "overshoot_pct": "overshoot [%]",
    "rise_time_s": "10-90 % rise time [s]",
    "rms_error": "RMS error [m]",
    "steady_rms_error": "RMS error, second half [m]",
    "converge_time_s": "time to converge [s]",
    "bound_s": "convergence bound [s]",
    "converged": "converged [%]",
    "settled": "settled [%]",
    "settle_time_s": "time to come to rest [s]",
    "within_bound": "converged within its bound [%]",
    "max_error_m": "largest distance from the hold point [m]",
}
SHARES = ("converged", "settled", "within_bound")  # 0/1 per flight: maps show their mean as a share


def plot_histograms(config: SweepConfig, data: dict[str, np.ndarray], path: Path) -> Path:
    """One panel per metric, over the flights that did not diverge (log scale when the values
    span more than two decades)."""
    plt = _pyplot()
    ok = ~data["diverged"].astype(bool)
    fig, axes = plt.subplots(2 if len(config.metrics) <= 6 else 3, 3, figsize=(11, 6))
    for ax in axes.flat[len(config.metrics) :]:
        ax.set_visible(False)
    for ax, k in zip(axes.flat, config.metrics, strict=False):
        v = data[k][ok]
        v = v[np.isfinite(v)]
        ax.set_xlabel(LABELS[k])
        if len(v) == 0:
            ax.text(0.5, 0.5, "no finite values", ha="center", transform=ax.transAxes)
            continue
        pos = v[v > 0]
        if len(pos) == len(v) and pos.max() > 100 * pos.min():
            ax.hist(v, bins=np.geomspace(pos.min(), pos.max(), 40))
            ax.set_xscale("log")
        else:
            ax.hist(v, bins=40)
        never = np.isnan(data[k][ok]).mean() * 100 if k.endswith("time_s") else 0
        if never:
            ax.set_title(f"never: {never:.1f} %", fontsize=9)
    n, div = len(ok), (~ok).sum()
    what = "recover" if config.kind == "recover" else f"{config.step:g} m step on {config.axis}"
    fig.suptitle(f"{n} flights, {what}: diverged {div} ({100 * div / max(n, 1):.2f} %)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_map(
    config: SweepConfig,
    data: dict[str, np.ndarray],
    names: tuple[str, str],
    metric: str,
    path: Path,
    bins: int = 12,
) -> Path:
    """Median of ``metric`` (the share in %, for the 0/1 ``SHARES``) per cell of two inputs
    (grid points, or equal bins of random draws); cells where any flight diverged are marked
    with their divergence rate."""
    plt = _pyplot()
    a, b = data[names[0]], data[names[1]]
    ea, eb = _edges(a, bins), _edges(b, bins)
    ia = np.clip(np.searchsorted(ea, a, side="right") - 1, 0, len(ea) - 2)
    ib = np.clip(np.searchsorted(eb, b, side="right") - 1, 0, len(eb) - 2)
    med = np.full((len(eb) - 1, len(ea) - 1), np.nan)
    rate = np.zeros_like(med)
    div = data["diverged"].astype(bool)
    for j in range(len(eb) - 1):
        for i in range(len(ea) - 1):
            m = (ia == i) & (ib == j)
            if not m.any():
                continue
            rate[j, i] = div[m].mean()
            if metric in SHARES:
                med[j, i] = 100.0 * data[metric][m].mean()
                continue
            v = data[metric][m & ~div]
            v = v[np.isfinite(v)]
            if len(v):
                med[j, i] = np.median(v)
    fig, ax = plt.subplots(figsize=(7, 5.5))
    pos = med[np.isfinite(med) & (med > 0)]
    norm = None
    if metric not in SHARES and len(pos) and pos.max() > 30 * pos.min():
        from matplotlib.colors import LogNorm

        norm = LogNorm(pos.min(), pos.max())
    mesh = ax.pcolormesh(ea, eb, med, shading="flat", norm=norm, cmap="viridis")
    label = LABELS[metric] if metric in SHARES else f"median {LABELS[metric]}"
    fig.colorbar(mesh, ax=ax, label=label)
    for j in range(len(eb) - 1):
        for i in range(len(ea) - 1):
            if rate[j, i] > 0:
                x, y = (ea[i] + ea[i + 1]) / 2, (eb[j] + eb[j + 1]) / 2
                label = f"{100 * rate[j, i]:.0f}%"
                ax.text(x, y, label, ha="center", va="center", fontsize=7, color="red")
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.set_title(f"{metric} over {names[0]} x {names[1]} (red: % diverged)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def _edges(v: np.ndarray, bins: int) -> np.ndarray:
    """Cell edges: midpoints between grid values when there are few distinct values."""
    u = np.unique(v)
    if 1 < len(u) <= 60:
        mid = (u[1:] + u[:-1]) / 2
        return np.concatenate([[u[0] - (mid[0] - u[0])], mid, [u[-1] + (u[-1] - mid[-1])]])
    if len(u) == 1:
        return np.array([u[0] - 0.5, u[0] + 0.5])
    return np.linspace(v.min(), v.max(), bins + 1)
