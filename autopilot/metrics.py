"""Step-response metrics, from a sampled response to a step of known amplitude."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

# The metrics reports and sweeps print, in their order (fields of StepMetrics).
METRIC_NAMES = (
    "percent_error",
    "settling_time_s",
    "overshoot_pct",
    "rise_time_s",
    "rms_error",
    "steady_rms_error",
)


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of ``y(t)`` for a step from ``y0`` to ``y0 + amplitude`` at ``t = 0``.

    ``settling_time_s`` is NaN when the response never stays inside the 2 % band, and
    ``rise_time_s`` NaN when it never reaches 90 %.
    """

    amplitude: float
    percent_error: float  # %, |final - reference| / |amplitude|
    settling_time_s: float  # s, last entry into the ±2 % band around the reference
    overshoot_pct: float  # %, peak beyond the reference, 0 if none
    rise_time_s: float  # s, 10 % to 90 % of the amplitude
    rms_error: float  # same unit as y, RMS of (reference - y) over the whole record
    steady_rms_error: float  # same unit as y, RMS of (reference - y) over the second half
    final_value: float  # same unit as y, mean over the last 5 % of the record, minus y0

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def step_metrics(
    t: np.ndarray, y: np.ndarray, amplitude: float, y0: float = 0.0, band: float = 0.02
) -> StepMetrics:
    """Metrics of the response ``y`` (same length as ``t``, t[0] = step time)."""
    t = np.asarray(t, dtype=float)
    e = np.asarray(y, dtype=float) - y0
    if amplitude == 0 or len(t) < 2:
        raise ValueError("step metrics need a non-zero amplitude and at least two samples")
    n_tail = max(1, len(e) // 20)
    final = float(np.mean(e[-n_tail:]))
    r = e / amplitude  # normalised response, 1 at the reference
    outside = np.nonzero(np.abs(r - 1.0) > band)[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] == len(r) - 1:
        settling = math.nan
    else:
        settling = float(t[outside[-1] + 1] - t[0])
    overshoot = max(0.0, float(np.max(r)) - 1.0) * 100.0
    i10 = np.argmax(r >= 0.1) if np.any(r >= 0.1) else None
    i90 = np.argmax(r >= 0.9) if np.any(r >= 0.9) else None
    rise = math.nan if i10 is None or i90 is None else float(t[i90] - t[i10])
    return StepMetrics(
        amplitude=float(amplitude),
        percent_error=abs(final - amplitude) / abs(amplitude) * 100.0,
        settling_time_s=settling,
        overshoot_pct=overshoot,
        rise_time_s=rise,
        rms_error=float(np.sqrt(np.mean((amplitude - e) ** 2))),
        steady_rms_error=float(np.sqrt(np.mean((amplitude - e[len(e) // 2 :]) ** 2))),
        final_value=final,
    )


def step_metrics_batch(
    t: np.ndarray, Y: np.ndarray, amplitude: float, y0: np.ndarray, band: float = 0.02
) -> dict[str, np.ndarray]:
    """``step_metrics`` of many responses at once: ``Y`` is (n_samples, N), ``y0`` (N,).

    Returns a dict of arrays of shape (N,), one per ``StepMetrics`` field, with the same
    definitions (``tests/test_metrics.py`` holds them equal).
    """
    t = np.asarray(t, dtype=float)
    E = np.asarray(Y, dtype=float) - np.asarray(y0, dtype=float)[None, :]
    n, N = E.shape
    if amplitude == 0 or n < 2:
        raise ValueError("step metrics need a non-zero amplitude and at least two samples")
    n_tail = max(1, n // 20)
    final = np.mean(E[-n_tail:], axis=0)
    R = E / amplitude
    outside = np.abs(R - 1.0) > band
    any_out = outside.any(axis=0)
    last_out = n - 1 - np.argmax(outside[::-1], axis=0)
    settling = np.where(
        ~any_out,
        0.0,
        np.where(last_out == n - 1, np.nan, t[np.minimum(last_out + 1, n - 1)] - t[0]),
    )
    overshoot = np.maximum(0.0, np.max(R, axis=0) - 1.0) * 100.0
    hit10, hit90 = R >= 0.1, R >= 0.9
    i10, i90 = np.argmax(hit10, axis=0), np.argmax(hit90, axis=0)
    rise = np.where(hit10.any(axis=0) & hit90.any(axis=0), t[i90] - t[i10], np.nan)
    return {
        "amplitude": np.full(N, float(amplitude)),
        "percent_error": np.abs(final - amplitude) / abs(amplitude) * 100.0,
        "settling_time_s": settling,
        "overshoot_pct": overshoot,
        "rise_time_s": rise,
        "rms_error": np.sqrt(np.mean((amplitude - E) ** 2, axis=0)),
        "steady_rms_error": np.sqrt(np.mean((amplitude - E[n // 2 :]) ** 2, axis=0)),
        "final_value": final,
    }
