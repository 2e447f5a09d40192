"""One parameter's record: its name, type, default, unit, range and what it does.

The tables are ``autopilot/params.py`` (the project's own parameters) and
``autopilot/params_copter.py`` (ArduCopter's names, with ArduCopter's units and defaults).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from quad_sitl.sitl.errors import InputError


class ParameterError(InputError):
    """A refused parameter name or value; the message is meant for the user."""


INT_ENCODABLE = 2**24  # the largest range of integers a float32 carries exactly (C-cast)


def as_float32(value: float) -> float:
    """``value`` rounded to the nearest float32: what a REAL32 parameter can hold. Every
    float parameter is stored this way, so the value a ground station was shown, written
    back, is the same value and not a change."""
    return struct.unpack("<f", struct.pack("<f", value))[0]


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``kind`` is ``float`` or ``int``; values must lie in [minimum, maximum].

    ``reboot``: the parameter takes effect when the vehicle reboots, not at once (ArduPilot's
    reboot-required parameters); the loop rates are, because they set the clock.
    ``acts``: False for a parameter kept so that ground stations find what they read (a
    compass offset, a frame type) but that nothing in this simulation acts on; it is stored,
    range-checked and saved like any other, and says so in its description.
    """

    name: str
    default: float
    unit: str
    minimum: float
    maximum: float
    description: str
    kind: type = float
    reboot: bool = False
    acts: bool = True
    bits: int = 32  # an integer's width on the wire (ArduCopter's AP_Int8, AP_Int16, AP_Int32)

    def __post_init__(self) -> None:
        if self.kind is int and max(abs(self.minimum), abs(self.maximum)) > INT_ENCODABLE:
            raise ValueError(f"{self.name}: integer range beyond what PARAM_VALUE carries")
        limit = 2 ** (self.bits - 1)
        if self.kind is int and not (-limit <= self.minimum and self.maximum < limit):
            raise ValueError(f"{self.name}: range beyond what an INT{self.bits} carries")

    def range_text(self) -> str:
        fmt = "{:d}" if self.kind is int else "{:g}"
        lo, hi = (int(self.minimum), int(self.maximum)) if self.kind is int else (
            self.minimum, self.maximum)  # fmt: skip
        return f"[{fmt.format(lo)}, {fmt.format(hi)}]" + (f" {self.unit}" if self.unit else "")


STORED_ONLY = "stored only: nothing in this simulation acts on it"


def p(name, default, unit, lo, hi, description, kind=float, reboot=False, acts=True) -> ParamSpec:
    """A table row; float defaults are held as float32, as every float value is."""
    value = default if kind is int else as_float32(default)
    if not acts:
        description = f"{description} ({STORED_ONLY})"
    return ParamSpec(name, kind(value), unit, lo, hi, description, kind, reboot, acts)
