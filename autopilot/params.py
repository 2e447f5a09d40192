"""The parameter table: every gain and setting, with one name used everywhere.

The same names are used on the command line (``--set NAME=VALUE``), in parameter files
(MAVProxy's ``NAME VALUE`` lines) and as MAVLink parameters. Names are upper case, at most 16
characters. Each has a type, default, unit and valid range; ``ParameterSet.set`` refuses a value
outside the range, NaN or inf with an error that names the parameter and its range, and leaves
the set unchanged.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import replace
from pathlib import Path

from quad_sitl.autopilot.param_spec import INT_ENCODABLE, ParameterError, ParamSpec, as_float32
from quad_sitl.autopilot.param_spec import p as _p
from quad_sitl.autopilot.params_copter import COPTER, INT8_NAMES, INT16_NAMES
from quad_sitl.autopilot.params_px4 import PX4

__all__ = ["ParameterError", "ParameterSet"]  # ParameterError is param_spec's, re-exported

# Table I of the paper, with the units the controllers give them (see autopilot/position.py
# and autopilot/attitude.py). x, y, z, phi, theta, psi of the paper.
_GAINS = [
    _p("POS_X_KP", 13.0, "rad/m", 0, 1000, "k_x^p: pitch reference per metre of x (north) error"),
    _p("POS_X_KD", 3.0, "rad·s/m", 0, 1000, "k_x^d: pitch reference per m/s of x velocity"),
    _p("POS_Y_KP", 8.0, "rad/m", 0, 1000, "k_y^p: roll reference per metre of y (east/west) error"),
    _p("POS_Y_KD", 2.5, "rad·s/m", 0, 1000, "k_y^d: roll reference per m/s of y velocity"),
    _p("POS_Z_KP", 13.0, "N/m", 0, 1000, "k_z^p: thrust per metre of height error"),
    _p("POS_Z_KD", 3.0, "N·s/m", 0, 1000, "k_z^d: thrust per m/s of climb rate"),
    _p("ATT_ROLL_KP", 7.5, "N/rad", 0, 1000, "K_phi^p: differential thrust per rad of roll error"),
    _p("ATT_ROLL_KD", 1.0, "N·s/rad", 0, 1000, "K_phi^d: per rad/s of roll error rate"),
    _p(
        "ATT_PITCH_KP",
        8.0,
        "N/rad",
        0,
        1000,
        "K_theta^p: differential thrust per rad of pitch error",
    ),
    _p("ATT_PITCH_KD", 2.5, "N·s/rad", 0, 1000, "K_theta^d: per rad/s of pitch error rate"),
    _p("ATT_YAW_KP", 13.0, "N·m/rad", 0, 1000, "K_psi^p: yaw torque per rad of yaw error"),
    _p("ATT_YAW_KD", 2.0, "N·m·s/rad", 0, 1000, "K_psi^d: yaw torque per rad/s of yaw rate"),
]

_SETTINGS = [
    # Scheduling. Rates must divide the physics rate so every loop ticks on a physics step.
    # They set the clock, so they take effect at the next reboot.
    _p("SIM_RATE_HZ", 1000, "Hz", 100, 20000, "physics (RK4) step rate", int, reboot=True),
    _p("ATT_RATE_HZ", 500, "Hz", 10, 20000, "attitude loop rate (eq. 7)", int, reboot=True),
    _p("POS_RATE_HZ", 250, "Hz", 1, 20000, "position loop rate (eq. 6)", int, reboot=True),
    # Additions a real vehicle needs (README, "Beyond the paper's equations").
    _p(
        "POS_Z_FF",
        1,
        "",
        0,
        1,
        "1: add hover thrust m·g to u_z (without it eq. 6 leaves m·g/k_z^p)",
        int,
    ),
    _p(
        "POS_Z_TILT",
        1,
        "",
        0,
        1,
        "1: divide u_z by cos(phi)cos(theta) to keep lift when tilted",
        int,
    ),
    _p("ATT_TILT_MAX", 0.5236, "rad", 0.01, 1.4, "limit on the position loop's tilt references"),
    _p(
        "ATT_TILT_SMOOTH",
        1,
        "",
        0,
        1,
        "tilt limit: 1 smooth, ATT_TILT_MAX·tanh(r/ATT_TILT_MAX), with its rate; 0 a clamp",
        int,
    ),
    _p(
        "POS_SHAPE",
        1,
        "",
        0,
        1,
        "1: shape position steps (autopilot/shaping.py); 0: raw steps",
        int,
    ),
    _p(
        "POS_ACC_MAX",
        3.0,
        "m/s²",
        0.05,
        50,
        "the shaped reference's acceleration, per axis (its speeds are WPNAV_SPEED, "
        "WPNAV_SPEED_UP and WPNAV_SPEED_DN); AUTO's legs take WPNAV_ACCEL if lower",
    ),
    _p(
        "POS_LEASH",
        6.0,
        "",
        0.0,
        9.0,
        "largest tilt demand of the position PD, in ATT_TILT_MAX: beyond it the shaped "
        "reference is pulled toward the vehicle (docs/recovery.md); 0 off",
    ),
    _p(
        "ATT_D_MODE",
        0,
        "",
        0,
        1,
        "attitude D term on: 0 error rate d(i - r_i)/dt, 1 measured rate only",
        int,
    ),
    _p("MIX_THR_MIN", 0.05, "", 0.0, 0.5, "collective thrust floor, fraction of maximum thrust"),
    _p("MIX_THR_MAX", 0.95, "", 0.3, 1.0, "collective thrust ceiling, fraction of maximum thrust"),
    _p(
        "MIX_PRIORITY",
        0,
        "",
        0,
        1,
        "mixer saturation: 0 thrust first, 1 roll and pitch first (ArduPilot, PX4)",
        int,
    ),
    # Robust compensator: disturbance observers (autopilot/compensator.py), per loop.
    _p("COMP_XY", 0, "", 0, 1, "1: compensate the x and y position loops", int),
    _p("COMP_XY_F", 10.0, "rad/s", 0.5, 200.0, "x, y observer bandwidth f"),
    _p("COMP_Z", 0, "", 0, 1, "1: compensate the altitude loop", int),
    _p("COMP_Z_F", 80.0, "rad/s", 0.5, 200.0, "z observer bandwidth f"),
    _p("COMP_ATT", 0, "", 0, 1, "1: compensate the roll, pitch and yaw loops", int),
    _p("COMP_ATT_F", 60.0, "rad/s", 0.5, 500.0, "attitude observer bandwidth f"),
    # The battery model beyond ArduPilot SITL's SIM_BATT_VOLTAGE and SIM_BATT_CAP_AH
    # (sitl/battery.py).
    _p("SIM_BATT_RES", 0.01, "Ω", 0.0, 1.0, "pack internal resistance: voltage sag under load"),
    _p(
        "SIM_BATT_EFF",
        0.7,
        "",
        0.1,
        1.0,
        "motor and ESC efficiency: electrical power = rotor mechanical power / this",
    ),
    _p(
        "SIM_BATT_THRUST",
        0,
        "",
        0,
        1,
        "1: the rotors' thrust ceiling falls with the pack voltage (off: the paper's study "
        "flies a full pack)",
        int,
    ),
    # Flight (autopilot/flight.py); the ArduCopter-named ones are in params_copter.py.
    _p("FS_CRASH_SPEED", 5.0, "m/s", 0.5, 100.0, "ground impact faster than this is a crash"),
    # Plant.
    _p("SIM_MODEL", 0, "", 0, 1, "plant model: 0 nonlinear eq. (1), 1 hover-linear eq. (3)", int),
    _p("SIM_MASS_SCALE", 1.0, "", 0.2, 5.0, "plant mass factor (controller not told)"),
    _p("SIM_IXX_SCALE", 1.0, "", 0.2, 5.0, "plant roll inertia factor (controller not told)"),
    _p("SIM_IYY_SCALE", 1.0, "", 0.2, 5.0, "plant pitch inertia factor (controller not told)"),
    _p("SIM_IZZ_SCALE", 1.0, "", 0.2, 5.0, "plant yaw inertia factor (controller not told)"),
    _p("SIM_ARM_SCALE", 1.0, "", 0.2, 5.0, "plant arm length factor (controller not told)"),
    # Equivalent disturbance q_i of eq. (4): see sitl/disturbance.py for the paper's reading.
    _p("DIST_KIND", 0, "", 0, 3, "disturbance: 0 none, 1 step, 2 sine, 3 random (paper)", int),
    _p("DIST_MAG", 250.0, "mg", 0, 10000, "peak equivalent acceleration on x, y, z channels"),
    _p("DIST_ATT_MAG", 0.0, "rad/s²", 0, 10000, "peak equivalent angular acceleration, attitude"),
    _p("DIST_RATE_HZ", 10.0, "Hz", 0.01, 1000, "random disturbance sample rate"),
    _p("DIST_FREQ_HZ", 1.0, "Hz", 0.0, 1000, "sine disturbance frequency"),
    _p("DIST_T0", 0.0, "s", 0.0, 1e6, "disturbance start time (step time of the step kind)"),
    _p("DIST_SEED", 0, "", 0, INT_ENCODABLE - 1, "random disturbance seed", int),
    _p(
        "DIST_AXES",
        7,
        "",
        0,
        63,
        "channels disturbed: bit 0 x, 1 y, 2 z, 3 roll, 4 pitch, 5 yaw",
        int,
    ),
]


def _ardupilot_width(s: ParamSpec) -> ParamSpec:
    """An integer ArduCopter declares narrower travels in its width."""
    bits = 8 if s.name in INT8_NAMES else 16 if s.name in INT16_NAMES else 32
    return replace(s, bits=bits) if s.kind is int and bits != s.bits else s


# PARAMS is the ArduCopter personality's table (its parameter list, in this order); PX4's
# names (params_px4.py) are held beside them and listed by the PX4 personality alone.
PARAMS: tuple[ParamSpec, ...] = tuple(map(_ardupilot_width, _GAINS + _SETTINGS + COPTER))
OWN_PARAMS: tuple[ParamSpec, ...] = tuple(_GAINS + _SETTINGS)  # the project's, in both
ALL_PARAMS: tuple[ParamSpec, ...] = PARAMS + PX4
GAIN_NAMES: tuple[str, ...] = tuple(p.name for p in _GAINS)
SPECS: Mapping[str, ParamSpec] = {p.name: p for p in ALL_PARAMS}
DISTURBANCE_KINDS = ("none", "step", "sine", "random")


def listed(autopilot: str = "ardupilot") -> tuple[str, ...]:
    """The parameters an identity lists, in its order: ArduCopter's table (``PARAMS``), or
    PX4's names and the project's own (the simulation's SIM_* too), alphabetically, as PX4
    lists its parameters. The
    flight code's ArduCopter names are not in PX4's list: PX4's drive them
    (``params_px4.derive``)."""
    if autopilot == "px4":
        sim = [s.name for s in COPTER if s.name.startswith("SIM_")]  # the simulated pack's
        return tuple(sorted([s.name for s in PX4] + [s.name for s in OWN_PARAMS] + sim))
    return tuple(s.name for s in PARAMS)


_NAME_RE = re.compile(r"^[A-Z][A-Z0-9_]{0,15}$")
assert all(_NAME_RE.match(p.name) for p in ALL_PARAMS)
assert len(SPECS) == len(ALL_PARAMS), "a PX4 name repeats an ArduCopter one"


def spec(name: str) -> ParamSpec:
    """The spec of ``name`` (case-insensitive); ``ParameterError`` if unknown."""
    key = name.strip().upper()
    try:
        return SPECS[key]
    except KeyError:
        raise ParameterError(f"unknown parameter {name.strip()!r}") from None


def coerce(name: str, value: object) -> float | int:
    """Validate one value for ``name``; returns it in the parameter's type or raises."""
    s = spec(name)
    if isinstance(value, str):
        try:
            value = float(value.strip())
        except ValueError:
            raise ParameterError(f"{s.name}: {value!r} is not a number") from None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{s.name}: {value!r} is not a number")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{s.name}: {value} is not finite; valid range {s.range_text()}")
    # A float parameter is held as a float32, so its bounds are compared as float32 too: a
    # ground station that sends the bound back as a float32 is in range.
    v, lo, hi = (
        (value, s.minimum, s.maximum)
        if s.kind is int
        else map(as_float32, (value, s.minimum, s.maximum))
    )
    if not lo <= v <= hi:
        raise ParameterError(f"{s.name}: {value:g} is outside the valid range {s.range_text()}")
    if s.kind is int:
        if value != round(value):
            raise ParameterError(
                f"{s.name}: {value:g} is not an integer; valid range {s.range_text()}"
            )
        return round(value)
    return as_float32(value)


class ParameterSet:
    """Current values of every parameter, validated on every change.

    ``version`` grows on every accepted change, so a consumer (the controller) can pick up new
    values at its next tick without comparing them.
    """

    def __init__(self, values: Mapping[str, object] | None = None) -> None:
        self._values: dict[str, float | int] = {p.name: p.default for p in ALL_PARAMS}
        self.version = 0
        if values:
            self.update(values)

    def __getitem__(self, name: str) -> float | int:
        try:  # the exact name first: the mode logic reads ten a tick, each spelled right
            return self._values[name]
        except KeyError:
            return self._values[spec(name).name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def items(self) -> Iterable[tuple[str, float | int]]:
        return self._values.items()

    def as_dict(self) -> dict[str, float | int]:
        return dict(self._values)

    def set(self, name: str, value: object) -> float | int:
        """Validate and store one value; returns the stored value. Raises ``ParameterError``."""
        self.update({name: value})
        return self._values[spec(name).name]

    def update(self, values: Mapping[str, object]) -> None:
        """Validate all values, and the set they make together, then store them all or none."""
        new = dict(self._values)
        for name, value in values.items():
            new[spec(name).name] = coerce(name, value)
        check_consistency(new)
        if new != self._values:
            self._values = new
            self.version += 1

    def changed(self) -> dict[str, float | int]:
        """The values that differ from their defaults."""
        return {k: v for k, v in self._values.items() if v != SPECS[k].default}


def check_consistency(values: Mapping[str, float | int]) -> None:
    """Rules that span parameters; raises ``ParameterError`` naming them."""
    sim = values["SIM_RATE_HZ"]
    att = values["ATT_RATE_HZ"]
    pos = values["POS_RATE_HZ"]
    if sim % att:
        raise ParameterError(f"ATT_RATE_HZ {att} must divide SIM_RATE_HZ {sim}")
    if att % pos:
        raise ParameterError(f"POS_RATE_HZ {pos} must divide ATT_RATE_HZ {att}")
    if values["MIX_THR_MIN"] >= values["MIX_THR_MAX"]:
        raise ParameterError(
            f"MIX_THR_MIN {values['MIX_THR_MIN']:g} must be below MIX_THR_MAX "
            f"{values['MIX_THR_MAX']:g}"
        )


def parse_assignments(items: Iterable[str]) -> dict[str, float | int]:
    """``["NAME=VALUE", ...]`` from the command line, validated one by one."""
    out: dict[str, float | int] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ParameterError(f"--set expects NAME=VALUE, got {item!r}")
        out[spec(name).name] = coerce(name, value)
    return out


FORMAT_LINE = "quad-sitl parameter file, format 2: ArduPilot's names and units"
# Before format 2 the project had its own meanings for these: (new name, factor to the new unit).
RENAMED = {"THR_MIN": ("MIX_THR_MIN", 1.0), "THR_MAX": ("MIX_THR_MAX", 1.0),
           "POS_VEL_MAX": ("WPNAV_SPEED", 100.0)}  # m/s -> cm/s  # fmt: skip
RESCALED = {"LAND_SPEED": 100.0, "RTL_ALT": 100.0}  # m/s -> cm/s, m -> cm


def read_param_file(path: str | Path, warnings: list[str] | None = None) -> dict[str, float | int]:
    """Read MAVProxy's ``NAME VALUE`` format (``#`` comments, commas allowed as separators).

    Raises ``ParameterError`` with the file and line number of the first bad line. Names the
    project used before format 2 (``RENAMED``) are read under their new names and units, and
    so are LAND_SPEED and RTL_ALT (m/s and m then, cm/s and cm as ArduPilot's now) in a file
    quad-sitl wrote before format 2 (its header says so): each conversion is appended to
    ``warnings``. A file from anywhere else is read in ArduPilot's units.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ParameterError(f"parameter file {path} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"parameter file {path} cannot be read: {exc}") from None
    lines = text.splitlines()
    ours_before_2 = any(ln.startswith("# quad-sitl") for ln in lines[:3]) and not any(
        FORMAT_LINE in ln for ln in lines[:3]
    )
    out: dict[str, float | int] = {}
    notes = warnings if warnings is not None else []
    for lineno, raw in enumerate(lines, 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 2:
            raise ParameterError(f"{path}:{lineno}: expected 'NAME VALUE', got {raw.strip()!r}")
        name, value = parts[0].upper(), parts[1]
        factor = None
        if name in RENAMED:
            new, factor = RENAMED[name]
            notes.append(f"{path}:{lineno}: {name} is now {new}" + (
                f", in {SPECS[new].unit}" if factor != 1.0 else ""))  # fmt: skip
            name = new
        elif ours_before_2 and name in RESCALED:
            factor = RESCALED[name]
            notes.append(f"{path}:{lineno}: {name} {value} read in the old unit, written as "
                         f"{SPECS[name].unit} (ArduPilot's)")  # fmt: skip
        try:
            if factor is not None:
                value = _scaled(value, factor, SPECS[name])
            out[spec(name).name] = coerce(name, value)
        except ParameterError as exc:
            hint = ""
            if name in RESCALED and not ours_before_2:
                hint = f" ({name} is in {SPECS[name].unit}, as ArduPilot's, since format 2)"
            raise ParameterError(f"{path}:{lineno}: {exc}{hint}") from None
    check_consistency({**{p.name: p.default for p in ALL_PARAMS}, **out})
    return out


def _scaled(text: str, factor: float, s: ParamSpec) -> float:
    try:
        value = float(text) * factor
    except ValueError:
        raise ParameterError(f"{s.name}: {text!r} is not a number") from None
    return round(value) if s.kind is int else value


def format_param_file(values: Mapping[str, float | int], header: str = "") -> str:
    """MAVProxy ``NAME VALUE`` text, one line per parameter, with unit and range comments;
    the first line says the format, so that a later version reads the units right."""
    lines = [f"# {FORMAT_LINE}"]
    lines += [f"# {line}" for line in header.splitlines()] if header else []
    for name, value in values.items():
        s = SPECS[name]
        text = format_value(s, value)
        acts = "" if s.acts else "  [stored only]"
        lines.append(f"{name:<16} {text:<12} # {s.range_text()}{acts}  {s.description}")
    return "\n".join(lines) + "\n"


def format_value(s: ParamSpec, value: float | int) -> str:
    """The shortest text that reads back as ``value``: a float parameter's float32 in as few
    digits as it takes (0.5236, not 0.5235999822616577)."""
    if s.kind is int:
        return str(int(value))
    for digits in range(1, 10):
        text = f"{value:.{digits}g}"
        if as_float32(float(text)) == value:
            return repr(float(text))  # positional where repr is: 10.0, not 1e+01
    return repr(float(value))


def write_param_file(path: str | Path, values: Mapping[str, float | int], header: str = "") -> None:
    """Write atomically: a kill at any moment leaves the old file or the new one, never half."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(format_param_file(values, header))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
