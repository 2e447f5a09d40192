"""PX4's parameter protocol, for the PX4 personality (``mavlink_io/px4.py``).

- PARAM_REQUEST_LIST: ``_HASH_CHECK`` first (UINT32, param_index 65535 as PX4 sends -1), a
  CRC-32 of every name and value, which lets a ground station keep the list cached; then
  every parameter of ``params.listed("px4")`` in order, alphabetical as PX4's.
- Types are INT32 and REAL32 only; an INT32 travels as its bytes in the float (PX4's
  PARAM_ENCODE_BYTEWISE), and a PARAM_SET of any integer type is read so.
- PARAM_SET is validated by the table and carried into the flight code's parameters at once
  (``params_px4.derive``), in one update, saved before its echo; a PARAM_SET of
  ``_HASH_CHECK`` is a ground station saying it has the list cached (PX4 stops sending it),
  and not an error.
"""

from __future__ import annotations

import math
import struct
import zlib

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.params import SPECS, ParameterError, coerce, listed
from quad_sitl.autopilot.params_px4 import derive
from quad_sitl.mavlink_io.params_proto import decode_id

M = mavlink
HASH_NAME = "_HASH_CHECK"
HASH_INDEX = 65535  # PARAM_VALUE's param_index -1, as PX4 sends it
SIGNED = (M.MAV_PARAM_TYPE_INT8, M.MAV_PARAM_TYPE_INT16, M.MAV_PARAM_TYPE_INT32)
UNSIGNED = (M.MAV_PARAM_TYPE_UINT8, M.MAV_PARAM_TYPE_UINT16, M.MAV_PARAM_TYPE_UINT32)


def wire_value(name: str, value: float | int) -> tuple[float, int]:
    """(param_value, param_type): an INT32 is its bytes in the float (PX4's bytewise
    encoding), a float a REAL32."""
    if SPECS[name].kind is int:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0], M.MAV_PARAM_TYPE_INT32
    return float(value), M.MAV_PARAM_TYPE_REAL32


def from_wire(name: str, value: float, param_type: int) -> float:
    """A PARAM_SET's value as a number: an INT32 (or any integer type) sent bytewise is read
    from the float's bytes; a REAL32 is itself."""
    if param_type in SIGNED or param_type in UNSIGNED:
        raw = struct.pack("<f", value)
        return float(struct.unpack("<i" if param_type in SIGNED else "<I", raw)[0])
    return float(value)


class Px4Params:
    """The parameter protocol of one PX4-speaking ``MavlinkVehicle``."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle
        self.names = listed("px4")
        self.index = {n: i for i, n in enumerate(self.names)}

    def saved(self) -> dict[str, float | int]:
        """What the parameter file keeps: the listed values that differ from the defaults
        (the flight code's are derived again at every start)."""
        return {k: v for k, v in self.v.fc.params.changed().items() if k in self.index}

    def hash_check(self) -> int:
        """A CRC-32 of every parameter's name and value: equal hashes, equal lists."""
        crc = 0
        p = self.v.fc.params
        for name in self.names:
            value, _ = wire_value(name, p[name])
            crc = zlib.crc32(name.encode() + struct.pack("<f", value), crc)
        return crc

    def hash_message(self):
        value = struct.unpack("<f", struct.pack("<I", self.hash_check()))[0]
        return self.v._builder.param_value_encode(HASH_NAME.encode(), value,
                                                  M.MAV_PARAM_TYPE_UINT32, len(self.names),
                                                  HASH_INDEX)  # fmt: skip

    def value_message(self, name: str):
        value, ptype = wire_value(name, self.v.fc.params[name])
        return self.v._builder.param_value_encode(name.encode(), value, ptype, len(self.names),
                                                  self.index[name])  # fmt: skip

    def on_param_request_list(self, link, msg) -> None:
        v = self.v
        v.send(link, self.hash_message())
        for name in self.names:
            v.send(link, self.value_message(name))

    def on_param_request_read(self, link, msg) -> None:
        v = self.v
        if msg.param_index >= 0:
            if msg.param_index >= len(self.names):
                v.statustext(f"param index {msg.param_index} out of range", "warning", link)
                return
            v.send(link, self.value_message(self.names[msg.param_index]))
            return
        name = decode_id(msg.param_id).upper()
        if name == HASH_NAME:
            v.send(link, self.hash_message())
        elif name in self.index:
            v.send(link, self.value_message(name))
        else:
            v.statustext(f"unknown parameter {name[:40]!r}", "warning", link)

    def on_param_set(self, link, msg) -> None:
        """Validated by the table; PX4's own are carried into the flight code's at once
        (``derive``), in one update: a value the flight code refuses changes nothing."""
        v = self.v
        name = decode_id(msg.param_id).upper()
        if name == HASH_NAME:
            return  # PX4: the ground station has the list cached; stop sending it
        if name not in self.index:
            v.params.refused += 1
            v.statustext(f"PARAM_SET refused: unknown parameter {name[:40]!r}", "warning")
            return
        p = v.fc.params
        before = p.as_dict()
        version = p.version
        try:
            value = from_wire(name, float(msg.param_value), msg.param_type)
            if not math.isfinite(value):
                raise ParameterError(f"{name}: {value} is not finite; valid range "
                                     f"{SPECS[name].range_text()}")  # fmt: skip
            new = {**before, name: coerce(name, value)}
            capacity = 1000.0 * v.fc.sim.battery.spec.capacity_ah
            p.update({name: value, **derive(new, capacity)})
        except ParameterError as exc:
            v.params.refused += 1
            v.broadcast(self.value_message(name))
            v.statustext(f"PARAM_SET refused: {exc}", "warning")
            return
        store = v.params.store
        if store is not None and p.version != version:
            try:
                store.save(self.saved())
            except OSError as exc:
                p.update(before)
                v.params.refused += 1
                v.broadcast(self.value_message(name))
                v.statustext(f"PARAM_SET refused: cannot save ({exc})", "warning")
                return
        v.broadcast(self.value_message(name))
        if p.version != version and SPECS[name].reboot:
            v.statustext(f"{name} set: takes effect after reboot", "warning")
