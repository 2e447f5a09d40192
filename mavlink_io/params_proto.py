"""The MAVLink parameter protocol over the parameter table, and the parameter file.

- PARAM_REQUEST_LIST: every parameter, in table order, with param_count and param_index.
- PARAM_REQUEST_READ: by name, or by index when param_index >= 0.
- PARAM_SET: validated by the table; the new value takes effect at the controller's next
  tick, is saved (atomically) before it is acknowledged, and is echoed with PARAM_VALUE to
  every link. A refused set is answered with the unchanged value and a STATUSTEXT saying why.

Floats travel as REAL32, integers as INT8, INT16 or INT32 as ArduCopter declares each
(``ParamSpec.bits``), with the value cast to float (ArduPilot's encoding, advertised as
PARAM_ENCODE_C_CAST).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.params import (
    PARAMS,
    SPECS,
    ParameterError,
    ParameterSet,
    format_param_file,
    read_param_file,
)

NAMES = tuple(p.name for p in PARAMS)
INDEX = {name: i for i, name in enumerate(NAMES)}


INT_TYPES = {8: mavlink.MAV_PARAM_TYPE_INT8, 16: mavlink.MAV_PARAM_TYPE_INT16,
             32: mavlink.MAV_PARAM_TYPE_INT32}  # fmt: skip


def wire_type(name: str) -> int:
    """REAL32, or the integer's width as ArduCopter sends it (INT8, INT16, INT32)."""
    spec = SPECS[name]
    return INT_TYPES[spec.bits] if spec.kind is int else mavlink.MAV_PARAM_TYPE_REAL32


def decode_id(param_id: str | bytes) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", errors="replace")
    return param_id.split("\x00", 1)[0].strip()


class ParamStore:
    """The parameter file: changed values in MAVProxy format, replaced atomically.

    The previous good file is kept as ``.bak`` so that a corrupt file at start falls back to it.
    A save costs what durability costs and little more: the new text is written and fsynced to
    a temporary file, the file now on disk becomes the backup by a hard link (no copy), and
    the temporary file replaces it (``bench`` item 6 measures it against a bare write). The
    file on disk is known good when it is the one this store read or wrote (its stat is
    unchanged); any other is parsed first, so a bad file never replaces a good backup.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.backup = path.with_name(path.name + ".bak")
        self._known: tuple | None = None  # stat of the good file this store read or wrote

    def load(self) -> tuple[dict[str, float | int], str | None]:
        """Saved values and a warning (None if the file was good or absent)."""
        if not self.path.exists():
            return {}, None
        notes: list[str] = []
        try:
            values = read_param_file(self.path, notes)
            self._known = _identity(self.path)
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
        text = format_param_file(values, "quad-sitl parameters that differ from defaults")
        fd, tmp = tempfile.mkstemp(
            dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".tmp"
        )
        try:
            with os.fdopen(fd, "w") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
            if self.path.exists():
                self._back_up()
            os.replace(tmp, self.path)  # a kill at any moment leaves the old file or the new
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        self._known = _identity(self.path)

    def _back_up(self) -> None:
        if self._known != _identity(self.path):  # not ours: parse it before trusting it
            try:
                read_param_file(self.path)
            except ParameterError:
                return  # never back up a bad file over a good backup
        link = self.backup.with_name(self.backup.name + ".tmp")
        try:
            link.unlink(missing_ok=True)
            os.link(self.path, link)  # the old file's inode, not a copy of its bytes
            os.replace(link, self.backup)
        except OSError:  # a file system without hard links
            shutil.copyfile(self.path, self.backup)


def _identity(path: Path) -> tuple:
    st = path.stat()
    return st.st_ino, st.st_size, st.st_mtime_ns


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
