"""The battery: a pack that the rotors drain, whose voltage follows its charge and sags under load.

Power: each rotor's drag torque is tau = k_tau·w² (eq. 2), so its mechanical power is
tau·w = k_tau·w³; the pack gives that over the motors' and ESCs' efficiency. The current is
that power over the terminal voltage, and the charge drawn is the current's integral.

Voltage: the resting voltage of a lithium-polymer cell at the pack's state of charge
(``CELL_CURVE``, which meets ArduPilot SITL's 4.173 V full, 3.742 V at 50 % and 3.091 V near
empty), times the cells, minus the current times the internal resistance, low-pass filtered
(``FILTER_S``) as a real monitor reads it.

Names as ArduPilot SITL's where it has them: SIM_BATT_VOLTAGE (full pack, sets the cells at
4.2 V each) and SIM_BATT_CAP_AH (0: the pack never drains, as in SITL). The rest are this
project's: SIM_BATT_RES, SIM_BATT_EFF.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

CELL_FULL_V = 4.2  # V a cell, charged: how SIM_BATT_VOLTAGE gives the cell count
# (state of charge, resting cell voltage [V]): a typical LiPo discharge curve.
CELL_CURVE = (
    (0.0, 3.0), (0.02, 3.091), (0.05, 3.3), (0.1, 3.5), (0.2, 3.62), (0.3, 3.68),
    (0.4, 3.71), (0.5, 3.742), (0.6, 3.79), (0.7, 3.86), (0.8, 3.95), (0.9, 4.06),
    (1.0, 4.173),
)  # fmt: skip
FILTER_S = 0.5  # s, time constant of the voltage the monitor reports


@dataclass(frozen=True)
class PackSpec:
    voltage: float = 12.6  # V, full (SIM_BATT_VOLTAGE)
    capacity_ah: float = 0.0  # Ah (SIM_BATT_CAP_AH); 0 never drains
    resistance: float = 0.01  # Ω, internal (SIM_BATT_RES)
    efficiency: float = 0.7  # electrical to rotor mechanical power (SIM_BATT_EFF)

    @property
    def cells(self) -> int:
        return max(1, round(self.voltage / CELL_FULL_V))


def cell_voltage(soc: float) -> float:
    """Resting voltage [V] of a cell at state of charge ``soc`` (0..1), interpolated."""
    soc = min(max(soc, 0.0), 1.0)
    for (s0, v0), (s1, v1) in itertools.pairwise(CELL_CURVE):
        if soc <= s1:
            return v0 + (v1 - v0) * (soc - s0) / (s1 - s0)
    return CELL_CURVE[-1][1]


def rotor_power(omega: Sequence[float], k_tau: float) -> float:
    """Mechanical power [W] of the rotors at speeds ``omega`` [rad/s]: sum of k_tau·w³."""
    return k_tau * sum(w * w * w for w in omega)


class Battery:
    """The pack's state: charge drawn, current, voltage. ``step`` advances it by ``dt``."""

    def __init__(self, spec: PackSpec) -> None:
        self.spec = spec
        self.used_ah = 0.0  # Ah drawn
        self.energy_j = 0.0  # J drawn
        self.current = 0.0  # A
        self.voltage = self.resting_voltage  # V, filtered terminal voltage

    @property
    def soc(self) -> float:
        """State of charge, 0..1 (1 for a pack that never drains)."""
        if self.spec.capacity_ah <= 0.0:
            return 1.0
        return max(0.0, 1.0 - self.used_ah / self.spec.capacity_ah)

    @property
    def resting_voltage(self) -> float:
        """Open-circuit voltage [V] at the state of charge; the full SIM_BATT_VOLTAGE when
        the pack never drains (SITL's behaviour)."""
        if self.spec.capacity_ah <= 0.0:
            return self.spec.voltage
        return self.spec.cells * cell_voltage(self.soc) * self.spec.voltage / (
            self.spec.cells * CELL_CURVE[-1][1])  # fmt: skip

    def step(self, omega: Sequence[float], k_tau: float, dt: float) -> None:
        """Draw the rotors' power at speeds ``omega`` [rad/s] for ``dt`` seconds."""
        power = rotor_power(omega, k_tau) / self.spec.efficiency  # W, electrical
        if not math.isfinite(power):
            power = 0.0  # a diverged plant (stopped at once by the fault check) draws nothing
        rest = self.resting_voltage
        # terminal V = rest - I·R and I = P/V: the root of R·I² - rest·I + P = 0
        r = self.spec.resistance
        if r > 0.0:
            disc = rest * rest - 4.0 * r * power
            current = (rest - math.sqrt(disc)) / (2.0 * r) if disc > 0 else rest / (2.0 * r)
        else:
            current = power / rest if rest > 0 else 0.0
        self.current = current
        terminal = rest - current * r
        self.voltage += (terminal - self.voltage) * min(1.0, dt / FILTER_S)
        self.energy_j += power * dt
        if self.spec.capacity_ah > 0.0:
            self.used_ah += current * dt / 3600.0

    @property
    def remaining_pct(self) -> int:
        return round(100.0 * self.soc)
