"""One step experiment from hover: the unit of the paper's study (Figs. 3-6, Table II)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from quad_sitl.autopilot.cascade import XY
from quad_sitl.autopilot.metrics import StepMetrics, step_metrics
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.autopilot.simulation import Simulation, Trajectory
from quad_sitl.sitl.airframe import Airframe
from quad_sitl.sitl.errors import InputError

STEP_AXES = ("x", "y", "z", "roll", "pitch", "yaw")
POSITION_AXES = ("x", "y", "z")
STATE_INDEX = {"x": 0, "y": 1, "z": 2, "roll": 3, "pitch": 4, "yaw": 5}
HOVER_ALTITUDE = 10.0  # m: high enough that no step in the study reaches the ground


@dataclass
class StepResult:
    axis: str
    amplitude: float  # m for x, y, z; rad for roll, pitch, yaw
    metrics: StepMetrics
    trajectory: Trajectory
    sim_time_s: float
    wall_time_s: float

    def summary(self) -> dict[str, float | str]:
        """The JSON record of ``quad-sitl step --json``."""
        return {
            "axis": self.axis,
            **self.metrics.as_dict(),
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "realtime_factor": self.sim_time_s / self.wall_time_s if self.wall_time_s else math.inf,
        }

    @property
    def response(self) -> np.ndarray:
        """The stepped signal, relative to its value at the step."""
        y = self.trajectory.x[:, STATE_INDEX[self.axis]]
        return y - y[0]


def hover_state(altitude: float = HOVER_ALTITUDE) -> tuple[float, ...]:
    return (0.0, 0.0, altitude, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def fly_step(
    axis: str,
    amplitude: float,
    duration: float = 8.0,
    params: ParameterSet | None = None,
    airframe: Airframe | None = None,
    backend: str = "python",
    record_every: int = 5,
) -> StepResult:
    """Fly one step of ``amplitude`` on ``axis`` from hover, on the plant the params select.

    Position steps keep the other references; attitude steps (roll, pitch) release the
    horizontal position loop and hold altitude; a yaw step holds position.
    """
    if axis not in STEP_AXES:
        raise InputError(f"axis must be one of {', '.join(STEP_AXES)}, got {axis!r}")
    if not math.isfinite(amplitude) or amplitude == 0:
        raise InputError(f"amplitude must be a non-zero finite number, got {amplitude!r}")
    if not math.isfinite(duration) or not 0 < duration <= 3600:
        raise InputError(f"duration must be in (0, 3600] s, got {duration!r}")
    sim = Simulation(params, airframe, state=hover_state(), backend=backend)
    ref = sim.reference
    if axis in POSITION_AXES:
        setattr(ref, axis, getattr(ref, axis) + amplitude)
    elif axis == "yaw":
        ref.psi += amplitude
    else:
        ref.xy = XY.ATTITUDE
        if axis == "roll":
            ref.phi = amplitude
        else:
            ref.theta = amplitude
    traj = sim.run(duration, record_every=record_every)
    i = STATE_INDEX[axis]
    metrics = step_metrics(traj.t, traj.x[:, i], amplitude, y0=float(traj.x[0, i]))
    return StepResult(axis, amplitude, metrics, traj, duration, traj.wall_time_s)
