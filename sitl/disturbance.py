"""Sources of the equivalent disturbance q_i of eq. (4).

The paper applies "a random disturbance of magnitude 250 and frequency 10 Hz" and gives neither
unit nor generator. This module's reading, and why:

- *Generator*: a zero-mean random value held for 1/rate seconds, drawn uniformly from
  [-magnitude, +magnitude], independently per channel. That is what a Simulink Uniform Random
  Number block with sample time 0.1 s produces, the likeliest source of a "10 Hz" random signal
  in a Simulink model.
- *Unit*: the one number must mean the same on all position channels of eq. (4), whose q_x, q_y
  are equivalent tilts (rad, so g·q is an acceleration) and q_z a force (so q_z/m is one). The
  unit they share is acceleration, so the magnitude is read in milli-g: 250 -> 0.25 g peak, i.e.
  q_x = q_y = 0.25 rad and q_z = 0.25·m·g N. In SI units 250 N on a 0.468 kg vehicle would be
  54 g, and 250 in the rad²/s² units of eq. (2) would be 0.02 % of hover thrust, neither of
  which fits a disturbance that visibly degrades the response but is handled by retuning
  (Table II reports 1-5 % errors).
- The paper shows the disturbed responses of the positions only (Fig. 5), so by default the
  disturbance acts on x, y, z. Attitude channels take their own magnitude in rad/s².

Everything is settable: magnitude, rate, channels, seed. Values are pure functions of simulated
time: the same seed and time give the same q whatever the order of queries.

*Cost.* The random kind draws its samples in blocks of ``BLOCK`` from one PCG64 stream per
seed, and any block is reached directly by advancing the stream (``PCG64.advance``), so the
value at 24 hours costs what it costs at 0 s and nothing is kept but the current block. The
value is cached for its 0.1 s interval: most physics ticks return it at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from quad_sitl.sitl.airframe import Airframe, G
from quad_sitl.sitl.dynamics import DISTURBANCE_CHANNELS, ZERO_DISTURBANCE

KINDS = ("none", "step", "sine", "random")
AXIS_BITS = {name: 1 << i for i, name in enumerate(DISTURBANCE_CHANNELS)}
POSITION_AXES = AXIS_BITS["x"] | AXIS_BITS["y"] | AXIS_BITS["z"]


@dataclass(frozen=True)
class DisturbanceConfig:
    """What disturbance to apply. ``kind`` is one of ``KINDS``."""

    kind: str = "none"
    magnitude_mg: float = 250.0  # milli-g, peak equivalent acceleration on x, y, z channels
    attitude_magnitude: float = (
        0.0  # rad/s², peak equivalent angular acceleration on phi, theta, psi
    )
    rate_hz: float = 10.0  # Hz, sample rate of the random kind (the paper's "frequency 10 Hz")
    freq_hz: float = 1.0  # Hz, frequency of the sine kind
    t0: float = 0.0  # s, start time: the disturbance is zero before it
    seed: int = 0  # seed of the random kind
    axes: int = POSITION_AXES  # bit mask over x, y, z, phi, theta, psi (bit 0 = x)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(
                f"disturbance kind must be one of {', '.join(KINDS)}, got {self.kind!r}"
            )


class Disturbance:
    """Equivalent disturbance ``q(t)`` in the units of eq. (4), for one airframe."""

    BLOCK = 256  # random samples drawn at a time (each a row of 6)

    def __init__(self, config: DisturbanceConfig, airframe: Airframe) -> None:
        self.config = config
        accel = config.magnitude_mg * 1e-3 * G  # m/s²
        alpha = config.attitude_magnitude  # rad/s²
        af = airframe
        # Peak q per channel, converted from acceleration to the units eq. (4) uses.
        peak = (
            accel / G,  # q_x, rad: x'' = g(theta + q_x)
            accel / G,  # q_y, rad
            accel * af.mass,  # q_z, N
            alpha * af.Ixx / af.arm_length,  # q_phi, N: phi'' = L/Ix (u_phi + q_phi)
            alpha * af.Iyy / af.arm_length,  # q_theta, N
            alpha * af.Izz,  # q_psi, N·m
        )
        self.peak = tuple(p if config.axes & (1 << i) else 0.0 for i, p in enumerate(peak))
        self._active = config.kind != "none" and any(self.peak)
        self._block_index = -1  # the block of samples held, and its rows
        self._block = np.empty((0, 6))
        self._k = -1  # the interval whose value is cached, and that value
        self._q = ZERO_DISTURBANCE

    def value(self, t: float) -> tuple[float, ...]:
        """q at simulated time ``t`` [s], a 6-tuple in the units of eq. (4)."""
        cfg = self.config
        if not self._active or t < cfg.t0:
            return ZERO_DISTURBANCE
        if cfg.kind == "step":
            return self.peak
        if cfg.kind == "sine":
            s = math.sin(2.0 * math.pi * cfg.freq_hz * (t - cfg.t0))
            return tuple(p * s for p in self.peak)
        # random: sample k covers [t0 + k/rate, t0 + (k+1)/rate); the epsilon keeps a time that
        # lands exactly on a boundary (up to rounding) in the new interval.
        k = math.floor((t - cfg.t0) * cfg.rate_hz + 1e-9)
        if k != self._k:
            row = self._row(k)
            self._k = k
            self._q = tuple(float(p * r) for p, r in zip(self.peak, row, strict=True))
        return self._q

    def table(self, n: int) -> np.ndarray:
        """The first ``n`` random samples as q values, shape (n, 6): what ``value`` returns
        in each 1/rate interval (for the compiled batch stepper)."""
        blocks = [self._draw(b) for b in range(-(-n // self.BLOCK))]
        rows = np.concatenate(blocks) if blocks else np.empty((0, 6))
        return rows[:n] * np.asarray(self.peak)

    def rows(self, first: int, n: int) -> np.ndarray:
        """Random samples ``first``..``first + n - 1`` as q values, shape (n, 6): the same
        numbers ``value`` and ``table`` give for them."""
        b0, b1 = first // self.BLOCK, (first + n - 1) // self.BLOCK
        raw = np.concatenate([self._draw(b) for b in range(b0, b1 + 1)])
        i = first - b0 * self.BLOCK
        return raw[i : i + n] * np.asarray(self.peak)

    def _row(self, k: int) -> np.ndarray:
        """Raw sample ``k``, in [-1, 1] (6,)."""
        b, i = divmod(k, self.BLOCK)
        if b != self._block_index:
            self._block, self._block_index = self._draw(b), b
        return self._block[i]

    def _draw(self, b: int) -> np.ndarray:
        """Block ``b`` of the seed's stream: the rows a generator seeded once would give
        after drawing ``b`` blocks (uniform takes one 64-bit draw a number)."""
        bits = np.random.PCG64(self.config.seed)  # what default_rng(seed) is built on
        bits.advance(b * self.BLOCK * 6)
        return np.random.Generator(bits).uniform(-1.0, 1.0, size=(self.BLOCK, 6))
