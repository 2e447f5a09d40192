"""The plant: airframe, equations of motion, disturbances and the integrated vehicle.

Imports nothing of ``autopilot`` or ``mavlink_io``.
"""

from sitl.airframe import Airframe, G, default_airframe, load_airframe
from sitl.disturbance import Disturbance, DisturbanceConfig
from sitl.dynamics import STATE_NAMES, linear_dynamics, nonlinear_dynamics, rotor_inputs
from sitl.plant import Plant

__all__ = [
    "STATE_NAMES",
    "Airframe",
    "Disturbance",
    "DisturbanceConfig",
    "G",
    "Plant",
    "default_airframe",
    "linear_dynamics",
    "load_airframe",
    "nonlinear_dynamics",
    "rotor_inputs",
]
