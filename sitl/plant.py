"""The simulated vehicle: integrates a model of ``sitl.dynamics`` and adds the ground.

Contract: ``Plant.step(omega, q)`` takes four rotor speed commands [rad/s] and the equivalent
disturbance q (6, units of eq. 4), advances the state by one fixed step ``dt`` and returns it.
Rotor speeds are clipped to ``[0, omega_max]``, so thrust saturates. Nothing here reads a clock.
Backend ``python`` is the readable reference; ``numba`` runs the same equations compiled.
"""

from __future__ import annotations

from collections.abc import Sequence

from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.compiled import needs_numba, require_numba_installed
from quad_sitl.sitl.dynamics import MODELS, N_STATES, VIRTUAL_MODELS, rotor_inputs
from quad_sitl.sitl.integrator import rk4_step

LANDED_STATE = (0.0,) * N_STATES
STOPPED = (0.0, 0.0, 0.0, 0.0)  # rad/s: rotor speeds of a disarmed vehicle
BACKENDS = ("python", "numba")


class Plant:
    """Fixed-step RK4 integration of the quadrotor model, starting landed at the origin.

    The ground is the plane z = 0 (z up). When a step ends below it or moving into it, the
    vehicle is put back on it at rest, level, keeping its position and heading: it cannot sink,
    and it stays down while thrust is below weight.
    """

    def __init__(
        self,
        airframe: Airframe,
        model: str = "nonlinear",
        rate_hz: float = 1000.0,
        state: Sequence[float] | None = None,
        backend: str = "python",
    ) -> None:
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        if not rate_hz > 0:
            raise ValueError(f"plant rate must be positive, got {rate_hz!r}")
        self.airframe = airframe
        self.model = model
        self.dt = 1.0 / rate_hz
        self._f = VIRTUAL_MODELS[model]
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
        self.backend = backend
        self._compiled = None  # the numba step, made at the first step (importing numba)
        if backend == "numba":
            require_numba_installed("--backend numba")
        self.state: tuple[float, ...] = (
            tuple(float(v) for v in state) if state is not None else LANDED_STATE
        )
        if len(self.state) != N_STATES:
            raise ValueError(f"state must have {N_STATES} entries, got {len(self.state)}")
        self.omega: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)  # rad/s, after clipping
        # rad/s: the rotors' speed limit now: omega_max, less when a sagging pack limits the
        # motors (SIM_BATT_THRUST)
        self.speed_limit = airframe.omega_max
        self._command: Sequence[float] | None = None
        self._limit_used = self.speed_limit
        self._inputs = rotor_inputs(self.omega, airframe)
        self.last_impact_speed = 0.0  # m/s, vertical speed at the last touchdown

    @property
    def on_ground(self) -> bool:
        return self.state[2] <= 0.0

    def step(self, omega: Sequence[float], q: Sequence[float], t: float = 0.0) -> tuple[float, ...]:
        """Advance one step of ``dt`` from time ``t`` with rotor speeds and disturbance held."""
        if omega != self._command or self.speed_limit != self._limit_used:
            # a new command: clip it once, not every step
            w_max = self._limit_used = self.speed_limit
            self._command = tuple(omega)  # a copy: a list changed in place is a new command
            self.omega = tuple(
                0.0 if wi < 0.0 else w_max if wi > w_max else float(wi) for wi in omega
            )
            self._inputs = rotor_inputs(self.omega, self.airframe)  # eq. (2), held over steps
        if self.omega == STOPPED and self._resting() and not any(q):
            # Rotors stopped, no disturbance, at rest on the ground: the step would fall
            # below the ground and ground_contact would put back this very state (RK4 moves
            # only z and its rate, by g·dt, short of an impact), so it is not computed. A
            # fleet's idle vehicles cost their ticks nothing here (tests/test_plant.py).
            return self.state
        if self._compiled is not None:
            x = self._compiled(self.state, self.omega, q)
        elif self.backend == "numba":
            x = self.compiled_step()(self.state, self.omega, q)
        else:
            x = rk4_step(self._f, t, self.state, self.dt, self._inputs, q, self.airframe)
        if x[2] < 0.0 or (x[2] == 0.0 and x[8] < 0.0):
            if x[8] < -0.05:
                self.last_impact_speed = -x[8]
            x = ground_contact(x)
        self.state = x
        return x

    def compiled_step(self):
        """The numba step of this plant, made (numba imported, the step compiled or loaded from
        its cache) on the first call."""
        if self._compiled is None:
            try:
                from quad_sitl.sitl.fast import CompiledStep  # imports numba: about a second
            except ImportError as exc:
                raise needs_numba("--backend numba", exc) from None
            self._compiled = CompiledStep(self.model, self.airframe, self.dt)
        return self._compiled

    def _resting(self) -> bool:
        x = self.state
        return x[2] == 0.0 and x[3] == 0.0 and x[4] == 0.0 and not any(x[6:])


def ground_contact(x: Sequence[float]) -> tuple[float, ...]:
    """The state put back on the ground: z = 0, level, at rest, same x, y and heading."""
    return (x[0], x[1], 0.0, 0.0, 0.0, x[5], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
