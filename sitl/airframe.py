"""Airframe records: the physical constants of one quadrotor.

The default is the airframe of Luukkonen (2011), "Modelling and control of quadcopter", Aalto
University, because the paper (Gilbert & Varghese) gives gains but no airframe. Another airframe
loads from a TOML file whose keys are the field names below (see ``sitl/airframes/``).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields, replace
from importlib import resources
from pathlib import Path

from quad_sitl.sitl.errors import InputError

G = 9.81  # m/s², gravity used by the model and the controllers


@dataclass(frozen=True)
class Airframe:
    """Physical constants of a plus-configuration quadrotor (SI units)."""

    name: str = "luukkonen2011"
    mass: float = 0.468  # kg
    arm_length: float = 0.225  # m, centre to rotor axis (L in eq. 1)
    Ixx: float = 4.856e-3  # kg·m², roll inertia
    Iyy: float = 4.856e-3  # kg·m², pitch inertia
    Izz: float = 8.801e-3  # kg·m², yaw inertia
    J_R: float = 3.357e-5  # kg·m², rotor + propeller inertia about its axis
    k_f: float = 2.980e-6  # N·s²/rad², thrust per rotor speed squared (eq. 2)
    k_tau: float = 1.140e-7  # N·m·s²/rad², drag torque per rotor speed squared (eq. 2)
    omega_max: float = 880.0  # rad/s, rotor speed limit: thrust-to-weight 2.01 on this airframe

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "name":
                continue
            value = getattr(self, f.name)
            # J_R may be zero (no gyroscopic term); everything else must be positive.
            ok = isinstance(value, int | float) and math.isfinite(value)
            if not ok or value < 0 or (value == 0 and f.name != "J_R"):
                raise ValueError(
                    f"airframe field {f.name} must be a positive finite number, got {value!r}"
                )

    @property
    def hover_thrust(self) -> float:
        """Total thrust that balances weight, N."""
        return self.mass * G

    @property
    def max_thrust(self) -> float:
        """Total thrust with all four rotors at ``omega_max``, N."""
        return 4.0 * self.k_f * self.omega_max**2

    @property
    def thrust_to_weight(self) -> float:
        return self.max_thrust / self.hover_thrust

    @property
    def hover_omega(self) -> float:
        """Rotor speed at hover, rad/s."""
        return math.sqrt(self.hover_thrust / (4.0 * self.k_f))

    def scaled(
        self,
        mass: float = 1.0,
        Ixx: float = 1.0,
        Iyy: float = 1.0,
        Izz: float = 1.0,
        arm_length: float = 1.0,
    ) -> Airframe:
        """A copy with mass, inertias and arm length multiplied by the given factors.

        This is the paper's parameter-variation uncertainty: the plant flies the scaled airframe
        while the controller keeps the nominal one.
        """
        return replace(
            self,
            mass=self.mass * mass,
            Ixx=self.Ixx * Ixx,
            Iyy=self.Iyy * Iyy,
            Izz=self.Izz * Izz,
            arm_length=self.arm_length * arm_length,
        )


def load_airframe(path: str | Path) -> Airframe:
    """Read an airframe from a TOML file; unknown keys and bad values raise ``InputError``."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"airframe file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"airframe file {path} is not valid TOML: {exc}") from None
    known = {f.name for f in fields(Airframe)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise InputError(f"airframe file {path}: unknown keys {', '.join(unknown)}")
    try:
        return Airframe(**data)
    except (TypeError, ValueError) as exc:
        raise InputError(f"airframe file {path}: {exc}") from None


def default_airframe() -> Airframe:
    """The packaged Luukkonen (2011) airframe (identical to ``Airframe()``)."""
    text = resources.files("quad_sitl.sitl").joinpath("airframes/luukkonen2011.toml").read_text()
    return Airframe(**tomllib.loads(text))
