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
from quad_sitl.autopilot.cascade import Cascade, Reference
from quad_sitl.autopilot.gains import Gains, Limits
from quad_sitl.autopilot.params import DISTURBANCE_KINDS, ParameterSet
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.battery import Battery, PackSpec
from quad_sitl.sitl.compiled import SIM_BACKENDS, needs_numba, require_numba_installed
from quad_sitl.sitl.disturbance import Disturbance, DisturbanceConfig
from quad_sitl.sitl.plant import Plant

MODEL_NAMES = ("nonlinear", "linear")
BACKENDS = SIM_BACKENDS
REF_NAMES = ("x", "y", "z", "x_s", "y_s", "z_s", "phi_r", "theta_r", "psi_r")
STOPPED = (0.0, 0.0, 0.0, 0.0)
BATTERY_TICKS = 20  # the pack is stepped every 20 physics ticks (50 Hz at 1 kHz)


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


def pack_spec(p: ParameterSet) -> PackSpec:
    return PackSpec(p["SIM_BATT_VOLTAGE"], p["SIM_BATT_CAP_AH"], p["SIM_BATT_RES"],
                    p["SIM_BATT_EFF"])  # fmt: skip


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
    """One vehicle: ``step()`` advances one physics tick; ``run()`` flies and records.

    The loop rates (SIM_RATE_HZ, ATT_RATE_HZ, POS_RATE_HZ) are read once, when the simulation
    is built: they set the clock, and a clock that changed its step under a running vehicle
    would leave its pacing and loop statistics on the old one. A vehicle takes new rates when
    it reboots, as ArduPilot takes its reboot-required parameters. Every other parameter takes
    effect at the next tick.
    """

    def __init__(
        self,
        params: ParameterSet | None = None,
        airframe: Airframe | None = None,
        state: Sequence[float] | None = None,
        armed: bool = True,
        backend: str = "python",
        fallback: bool = False,
    ) -> None:
        """``fallback``: where numba turns out not to import (``warm_up``), fly the readable
        path instead of failing; for a backend the user did not ask for by name."""
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        self.params = params if params is not None else ParameterSet()
        self.nominal = airframe if airframe is not None else Airframe()
        self.armed = armed
        self.backend = backend
        self.fallback = fallback
        self.fell_back: str | None = None  # why warm_up fell back to the readable path
        self.tick = 0
        p = self.params
        self.rate_hz = p["SIM_RATE_HZ"]  # Hz, fixed for this simulation's life
        self.rates_at_boot = (p["SIM_RATE_HZ"], p["POS_RATE_HZ"], p["ATT_RATE_HZ"])
        self._chunk = None  # the compiled chunk, made by warm_up (or the first advance)
        if backend == "compiled":
            require_numba_installed("--backend compiled")
        self._n_pos = self.rate_hz // p["POS_RATE_HZ"]
        self._n_att = self.rate_hz // p["ATT_RATE_HZ"]
        self.plant = self._new_plant(state)
        self.cascade = Cascade(Gains.from_params(p), Limits.from_params(p), self.nominal)
        self.cascade.pos_dt = self._n_pos / self.rate_hz
        self.cascade.att_dt = self._n_att / self.rate_hz
        self._omega = STOPPED
        x0 = self.plant.state
        self.reference = Reference(x=x0[0], y=x0[1], z=x0[2], psi=x0[5])
        self.cascade.start_from(x0)
        self._disturbance_key = None
        self.battery = Battery(pack_spec(p))
        self._configure()

    @property
    def t(self) -> float:
        """Simulated time, s."""
        return self.tick * self.plant.dt

    @property
    def state(self) -> tuple[float, ...]:
        return self.plant.state

    def reset_state(self, state: Sequence[float]) -> None:
        """Put the plant in ``state`` (12, ``sitl.dynamics.STATE_NAMES``), at rest on its
        rotors; the controller's references are the caller's to set (a fault puts the
        vehicle back on the ground)."""
        self.plant = self._new_plant(state)
        self._omega = STOPPED

    @property
    def plant_backend(self) -> str:
        """The plant's backend: the compiled chunk's ticks between chunks are numba's."""
        return "numba" if self.backend == "compiled" else self.backend

    def _new_plant(self, state: Sequence[float] | None) -> Plant:
        p = self.params
        return Plant(
            plant_airframe(p, self.nominal), MODEL_NAMES[p["SIM_MODEL"]], self.rate_hz, state,
            self.plant_backend,
        )  # fmt: skip

    def _configure(self) -> None:
        """Pick up the parameters changed since the last tick (all but the rates)."""
        p = self.params
        self._version = p.version
        airframe = plant_airframe(p, self.nominal)
        model = MODEL_NAMES[p["SIM_MODEL"]]
        if airframe != self.plant.airframe or model != self.plant.model:
            self.plant = Plant(airframe, model, self.rate_hz, self.plant.state, self.plant_backend)
        self.cascade.gains = Gains.from_params(p)
        self.cascade.limits = Limits.from_params(p)
        spec = pack_spec(p)
        if spec != self.battery.spec:  # a new pack description, the charge drawn kept
            used, energy = self.battery.used_ah, self.battery.energy_j
            self.battery = Battery(spec)
            self.battery.used_ah, self.battery.energy_j = used, energy
        self._thrust_follows_pack = bool(p["SIM_BATT_THRUST"])
        if not self._thrust_follows_pack:
            self.plant.speed_limit = self.plant.airframe.omega_max
        # Rebuilt only when it changes: a random disturbance's table is its state.
        key = (disturbance_config(p), self.plant.airframe)
        if key != self._disturbance_key:
            self._disturbance_key = key
            self.disturbance = Disturbance(*key)

    def step(self) -> tuple[float, ...]:
        """One physics tick; parameter changes made since the last tick take effect here."""
        if self.params.version != self._version:
            self._configure()
        plant = self.plant
        k = self.tick
        t = k * plant.dt  # self.t, without the property's call: this runs every tick
        x = plant.state
        if self.armed:
            if k % self._n_pos == 0:
                self.cascade.update_position(t, x, self.reference)
            if k % self._n_att == 0:
                self._omega = self.cascade.update_attitude(t, x)
        else:
            self._omega = STOPPED
        x = plant.step(self._omega, self.disturbance.value(t), t)
        k += 1
        self.tick = k
        if k % BATTERY_TICKS == 0:
            self._step_battery(BATTERY_TICKS * plant.dt)
        return x

    @property
    def warm(self) -> bool:
        """Whether the compiled code this simulation flies is loaded (always, but for the
        compiled backend before ``warm_up``)."""
        return self.backend != "compiled" or self._chunk is not None

    def warm_up(self) -> float:
        """Import numba and compile, or load from numba's cache, what the compiled backend
        flies: the chunk, and the plant's step of each model for the ticks between chunks.
        Returns the seconds it took (a minute on a cold cache, under one warm)."""
        t0 = time.perf_counter()
        if self.backend in ("numba", "compiled"):
            try:
                from quad_sitl.autopilot.chunk import Chunk, warm_up
                from quad_sitl.sitl.fast import warm_up as warm_up_plant
            except ImportError as exc:
                if not self.fallback:
                    raise needs_numba(f"--backend {self.backend}", exc) from None
                self.fell_back = f"numba does not import here ({exc})"
                self.backend = "python"
                plant = self.plant
                self.plant = Plant(plant.airframe, plant.model, self.rate_hz, plant.state,
                                   "python")  # fmt: skip
                return time.perf_counter() - t0

            # The model flown: a cold cache compiles the other (SIM_MODEL) in 0.9 s more,
            # which the first run after an install would wait for and most never fly.
            warm_up_plant((MODEL_NAMES[self.params["SIM_MODEL"]],))
            if self.backend == "compiled":
                warm_up()
                self._chunk = Chunk()
        return time.perf_counter() - t0

    def advance(self, n: int) -> None:
        """``n`` physics ticks, as ``n`` calls of ``step``: with the compiled backend in one
        chunk where it can (``autopilot/chunk.py``), up to the next battery step. The
        reference and the parameters are held over them: the caller changes them between
        calls."""
        if not self.warm:
            self.warm_up()
        if self._chunk is None:  # the readable path, or numba's plant alone: tick by tick
            step = self.step
            for _ in range(n):
                step()
            return
        while n > 0:
            m = min(n, BATTERY_TICKS - self.tick % BATTERY_TICKS)
            if self.chunkable(m):
                self._chunk.fly(self, m)
                n -= m
                self.chunk_flown()
            else:
                self.step()
                n -= 1

    def chunkable(self, n: int) -> bool:
        """Whether the next ``n`` ticks can be flown as one compiled chunk, here or in a
        fleet's ``chunk.ChunkBatch``: the chunk is loaded, they stay short of the next battery
        step, and the chunk flies them as the Python ticks would (``Chunk.eligible``). One
        tick alone is cheaper in Python than copied into a chunk and back (measured)."""
        chunk = self._chunk
        if chunk is None or n <= 1 or n > BATTERY_TICKS - self.tick % BATTERY_TICKS:
            return False
        if self.params.version != self._version:
            self._configure()  # as step() would first: what is eligible may change
        return chunk.eligible(self)

    def chunk_flown(self) -> None:
        """What follows a chunk's ticks, which the chunk does not fly: the battery's step."""
        if self.tick % BATTERY_TICKS == 0:
            self._step_battery(BATTERY_TICKS * self.plant.dt)

    def _step_battery(self, dt: float) -> None:
        plant = self.plant
        self.battery.step(plant.omega, plant.airframe.k_tau, dt)
        if self._thrust_follows_pack:
            # A motor's top speed follows its voltage (speed constant Kv: w = Kv·V)
            sag = min(1.0, self.battery.voltage / self.battery.spec.voltage)
            plant.speed_limit = plant.airframe.omega_max * sag

    def run(self, duration: float, record_every: int = 1) -> Trajectory:
        """Fly ``duration`` seconds with the current reference, recording every n-th tick."""
        n = round(duration / self.plant.dt)
        ts, xs, refs, ws = [], [], [], []
        ref = self.reference
        shapers = self.cascade.shapers
        wall0 = time.perf_counter()
        i = 0
        while True:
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
            if i >= n:
                break
            # to the next record: in one chunk with the compiled backend (the reference and
            # the parameters are held over it)
            m = 1 if self._chunk is None else min(record_every - i % record_every, n - i)
            if m == 1:
                self.step()
            else:
                self.advance(m)
            i += m
        return Trajectory(
            np.array(ts),
            np.array(xs),
            np.array(refs),
            np.array(ws),
            wall_time_s=time.perf_counter() - wall0,
        )
