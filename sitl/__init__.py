"""The plant: airframe, equations of motion, disturbances and the integrated vehicle.

Imports nothing of ``autopilot`` or ``mavlink_io``.
"""

from quad_sitl.sitl.airframe import Airframe, G, default_airframe, load_airframe
from quad_sitl.sitl.disturbance import Disturbance, DisturbanceConfig
from quad_sitl.sitl.dynamics import STATE_NAMES, linear_dynamics, nonlinear_dynamics, rotor_inputs
from quad_sitl.sitl.plant import Plant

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
