"""The MAVLink parameter protocol over the parameter table, and the parameter file.

- PARAM_REQUEST_LIST: every parameter, in table order, with param_count and param_index.
- PARAM_REQUEST_READ: by name, or by index when param_index >= 0.
- PARAM_SET: validated by the table; the new value takes effect at the controller's next
  tick, is saved (atomically) before it is acknowledged, and is echoed with PARAM_VALUE to
  every link. A refused set is answered with the unchanged value and a STATUSTEXT saying why.

Floats travel as REAL32, integers as INT32 with the value cast to float (ArduPilot's
encoding, advertised as PARAM_ENCODE_C_CAST).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.params import (
    PARAMS,
    SPECS,
    ParameterError,
    ParameterSet,
    read_param_file,
    write_param_file,
)

NAMES = tuple(p.name for p in PARAMS)
INDEX = {name: i for i, name in enumerate(NAMES)}


def wire_type(name: str) -> int:
    return (
        mavlink.MAV_PARAM_TYPE_INT32 if SPECS[name].kind is int else mavlink.MAV_PARAM_TYPE_REAL32
    )


def decode_id(param_id: str | bytes) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", errors="replace")
    return param_id.split("\x00", 1)[0].strip()


class ParamStore:
    """The parameter file: changed values in MAVProxy format, replaced atomically.

    The previous good file is kept as ``.bak`` so that a corrupt file at start falls back to it.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.backup = path.with_name(path.name + ".bak")

    def load(self) -> tuple[dict[str, float | int], str | None]:
        """Saved values and a warning (None if the file was good or absent)."""
        if not self.path.exists():
            return {}, None
        notes: list[str] = []
        try:
            values = read_param_file(self.path, notes)
            # An old file's units converted: said once, and the file is rewritten in the new
            # units at start (tools/run.py saves when values differ from the file's).
            return values, "; ".join(notes) if notes else None
        except ParameterError as exc:
            warning = f"parameter file {self.path} is unreadable ({exc})"
        if self.backup.exists():
            try:
                return read_param_file(self.backup), f"{warning}; using backup {self.backup}"
            except ParameterError:
                pass
        return {}, f"{warning}; starting from defaults"

    def save(self, values: dict[str, float | int]) -> None:
        if self.path.exists():
            try:
                read_param_file(self.path)
                shutil.copyfile(self.path, self.backup)
            except ParameterError:
                pass  # never back up a bad file over a good backup
        write_param_file(self.path, values, header="quad-sitl parameters that differ from defaults")


class ParamServer:
    def __init__(self, params: ParameterSet, store: ParamStore | None) -> None:
        self.params = params
        self.store = store
        self.refused = 0

    def value_message(self, mav: mavlink.MAVLink, name: str):
        return mav.param_value_encode(
            name.encode("ascii"),
            float(self.params[name]),
            wire_type(name),
            len(NAMES),
            INDEX[name],
        )

    def all_messages(self, mav: mavlink.MAVLink) -> list:
        return [self.value_message(mav, name) for name in NAMES]

    def read(self, mav: mavlink.MAVLink, msg) -> tuple[object | None, str | None]:
        """(PARAM_VALUE or None, refusal text or None) for a PARAM_REQUEST_READ."""
        if msg.param_index >= 0:
            if msg.param_index >= len(NAMES):
                return None, f"param index {msg.param_index} out of range 0..{len(NAMES) - 1}"
            return self.value_message(mav, NAMES[msg.param_index]), None
        name = decode_id(msg.param_id).upper()
        if name not in INDEX:
            return None, f"unknown parameter {name!r}"
        return self.value_message(mav, name), None

    def set(self, mav: mavlink.MAVLink, msg) -> tuple[object | None, str | None]:
        """(PARAM_VALUE echo, refusal text or None) for a PARAM_SET."""
        name = decode_id(msg.param_id).upper()
        if name not in INDEX:
            self.refused += 1
            return None, f"PARAM_SET refused: unknown parameter {name!r}"
        value = float(msg.param_value)
        old = self.params[name]
        version = self.params.version
        try:
            if not math.isfinite(value):
                raise ParameterError(
                    f"{name}: {value} is not finite; valid range {SPECS[name].range_text()}"
                )
            self.params.set(name, value)
        except ParameterError as exc:
            self.refused += 1
            return self.value_message(mav, name), f"PARAM_SET refused: {exc}"
        if self.store is not None and self.params.version != version:  # a change: save it
            try:
                self.store.save(self.params.changed())
            except OSError as exc:  # not saved, so not acknowledged: put the old value back
                self.params.set(name, old)
                self.refused += 1
                return self.value_message(mav, name), f"PARAM_SET refused: cannot save ({exc})"
        return self.value_message(mav, name), None
