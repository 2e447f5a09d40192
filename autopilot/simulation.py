"""The fixed-rate loop: plant, disturbance and cascade on one simulated clock.

Time is an integer tick count at the physics rate, so loop times never drift and the same
inputs give the same trajectory however fast the loop is run. Within a tick the order is:
position loop (every SIM_RATE_HZ/POS_RATE_HZ ticks), attitude loop and mixer (every
SIM_RATE_HZ/ATT_RATE_HZ ticks), then one RK4 step with the rotor commands and the
disturbance at the start of the step held over it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from autopilot.cascade import Cascade, Reference
from autopilot.gains import Gains, Limits
from autopilot.params import DISTURBANCE_KINDS, ParameterSet
from sitl.airframe import Airframe
from sitl.disturbance import Disturbance, DisturbanceConfig
from sitl.plant import Plant

MODEL_NAMES = ("nonlinear", "linear")
REF_NAMES = ("x", "y", "z", "x_s", "y_s", "z_s", "phi_r", "theta_r", "psi_r")
STOPPED = (0.0, 0.0, 0.0, 0.0)


def disturbance_config(p: ParameterSet) -> DisturbanceConfig:
    return DisturbanceConfig(
        kind=DISTURBANCE_KINDS[p["DIST_KIND"]],
        magnitude_mg=p["DIST_MAG"],
        attitude_magnitude=p["DIST_ATT_MAG"],
        rate_hz=p["DIST_RATE_HZ"],
        freq_hz=p["DIST_FREQ_HZ"],
        t0=p["DIST_T0"],
        seed=p["DIST_SEED"],
        axes=p["DIST_AXES"],
    )


def plant_airframe(p: ParameterSet, nominal: Airframe) -> Airframe:
    """The airframe the plant flies: the nominal one scaled by the SIM_*_SCALE factors."""
    return nominal.scaled(
        mass=p["SIM_MASS_SCALE"],
        Ixx=p["SIM_IXX_SCALE"],
        Iyy=p["SIM_IYY_SCALE"],
        Izz=p["SIM_IZZ_SCALE"],
        arm_length=p["SIM_ARM_SCALE"],
    )


@dataclass
class Trajectory:
    """Recorded signals; arrays share the time axis ``t`` [s]."""

    t: np.ndarray  # (n,)
    x: np.ndarray  # (n, 12) state, sitl.dynamics.STATE_NAMES order
    ref: np.ndarray  # (n, 9) REF_NAMES: commanded, shaped and attitude references
    omega: np.ndarray  # (n, 4) rotor speeds, rad/s
    wall_time_s: float = 0.0


class Simulation:
    """One vehicle: ``step()`` advances one physics tick; ``run()`` flies and records."""

    def __init__(
        self,
        params: ParameterSet | None = None,
        airframe: Airframe | None = None,
        state: Sequence[float] | None = None,
        armed: bool = True,
        backend: str = "python",
    ) -> None:
        self.params = params if params is not None else ParameterSet()
        self.nominal = airframe if airframe is not None else Airframe()
        self.reference = Reference()
        self.armed = armed
        self.backend = backend
        self.tick = 0
        self._t_base = 0.0
        self._tick_base = 0
        self.plant = Plant(
            plant_airframe(self.params, self.nominal),
            MODEL_NAMES[self.params["SIM_MODEL"]],
            self.params["SIM_RATE_HZ"],
            state,
            backend,
        )
        self.cascade = Cascade(
            Gains.from_params(self.params), Limits.from_params(self.params), self.nominal
        )
        self._omega = STOPPED
        x0 = self.plant.state
        self.reference = Reference(x=x0[0], y=x0[1], z=x0[2], psi=x0[5])
        self.cascade.start_from(x0)
        self._configure()

    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self._t_base + (self.tick - self._tick_base) * self.plant.dt

    @property
    def state(self) -> tuple[float, ...]:
        return self.plant.state

    def _configure(self) -> None:
        p = self.params
        self._version = p.version
        rate = p["SIM_RATE_HZ"]
        if rate != round(1.0 / self.plant.dt):
            # Re-base the clock so time stays continuous across a change of step.
            self._t_base, self._tick_base = self.t, self.tick
        self.plant = Plant(
            plant_airframe(p, self.nominal),
            MODEL_NAMES[p["SIM_MODEL"]],
            rate,
            self.plant.state,
            self.backend,
        )
        self.cascade.gains = Gains.from_params(p)
        self.cascade.limits = Limits.from_params(p)
        self._n_pos = rate // p["POS_RATE_HZ"]
        self._n_att = rate // p["ATT_RATE_HZ"]
        self.cascade.pos_dt = self._n_pos / rate
        self.cascade.att_dt = self._n_att / rate
        self.disturbance = Disturbance(disturbance_config(p), self.plant.airframe)

    def step(self) -> tuple[float, ...]:
        """One physics tick; parameter changes made since the last tick take effect here."""
        if self.params.version != self._version:
            self._configure()
        t = self.t
        x = self.plant.state
        k = self.tick - self._tick_base
        if self.armed:
            if k % self._n_pos == 0:
                self.cascade.update_position(t, x, self.reference)
            if k % self._n_att == 0:
                self._omega = self.cascade.update_attitude(t, x)
        else:
            self._omega = STOPPED
        x = self.plant.step(self._omega, self.disturbance.value(t), t)
        self.tick += 1
        return x

    def run(self, duration: float, record_every: int = 1) -> Trajectory:
        """Fly ``duration`` seconds with the current reference, recording every n-th tick."""
        n = round(duration / self.plant.dt)
        ts, xs, refs, ws = [], [], [], []
        ref = self.reference
        shapers = self.cascade.shapers
        wall0 = time.perf_counter()
        for i in range(n + 1):
            if i % record_every == 0:
                tg = self.cascade.target
                ts.append(self.t)
                xs.append(self.plant.state)
                refs.append(
                    (
                        ref.x,
                        ref.y,
                        ref.z,
                        shapers[0].r,
                        shapers[1].r,
                        shapers[2].r,
                        tg.phi_r,
                        tg.theta_r,
                        tg.psi_r,
                    )
                )
                ws.append(self._omega)
            if i < n:
                self.step()
        return Trajectory(
            np.array(ts),
            np.array(xs),
            np.array(refs),
            np.array(ws),
            wall_time_s=time.perf_counter() - wall0,
        )
