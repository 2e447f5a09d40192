"""MAVLink 2 frames for the vehicle's sends: the bytes of pymavlink's ``msg.pack(mav)``, made
faster, and each link's sequence number.

pymavlink frames a message in Python around one ``struct.pack`` call: a header object, a loop
that strips the payload's trailing zeros byte by byte, two CRC objects. At the vehicle's rates
(59 messages a simulated second on each link, a fleet's hundred vehicles at once) that was
half of a vehicle's time. Here the payload is packed by the message class's own precompiled
``struct.Struct`` from a field getter made once per class (``_getter``), the frame by one
``struct.pack`` and the CRC by ``fastcrc`` (pymavlink's own dependency, in C), and a payload
built for one link is reused for the others: only the sequence byte and the CRC differ.
``tests/test_packer.py`` holds every message the vehicle sends, and random ones, to
pymavlink's bytes.

A signing link is framed by pymavlink (``MAVLink.sign_packet``: the signature covers the
frame and advances the signing timestamp).

Each link counts its own sequence, as ArduPilot counts one per channel, wrapping at 256: a
ground station measures the link's loss from its gaps.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable

from fastcrc import crc16

_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def payload(msg) -> bytes:
    """``msg``'s MAVLink 2 payload, its trailing zeros stripped (one byte kept)."""
    cls = type(msg)
    body = cls.unpacker.pack(*_getter(cls)(msg))
    return body.rstrip(b"\0") or body[:1]


def frame(mav, msg, body: bytes | None = None) -> bytes:
    """``msg`` framed for the link whose encoder is ``mav`` (a ``pymavlink`` ``MAVLink``),
    with that link's next sequence number; ``body`` is ``payload(msg)`` where the caller has
    it already. The bytes ``msg.pack(mav)`` makes, and ``mav.seq`` advanced as
    ``MAVLink.send`` advances it."""
    if mav.signing.sign_outgoing:
        data = msg.pack(mav)
    else:
        if body is None:
            body = payload(msg)
        mid = msg._header.msgId
        head = _HEADER.pack(253, len(body), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                            mid & 0xFFFF, mid >> 16)  # fmt: skip
        crc = crc16.mcrf4xx(head[1:] + body, 0xFFFF)
        crc = crc16.mcrf4xx(bytes((msg.crc_extra,)), crc)
        data = head + body + _CRC.pack(crc)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(data)
    return data


@functools.cache  # one per message class, made at its first send
def _getter(cls) -> Callable[[object], tuple]:
    """A function returning the field values of a message of class ``cls`` in wire order,
    arrays spread (char arrays stay one ``bytes``), as its generated ``pack`` passes them to
    ``cls.unpacker.pack``. Made once per class from generated source, as pymavlink makes its
    own ``pack`` methods: a loop over the fields at each send would cost what it saves."""
    kinds = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    used = cls.pack.__code__.co_names  # the attributes its own pack reads
    parts = []
    for name, n in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
        if not name.isidentifier():
            raise ValueError(f"{cls.__name__}: field {name!r} is not a name")
        if n and kinds[name] != "char":
            parts += [f"m.{name}[{i}]" for i in range(n)]
        elif kinds[name] == "char" and f"_{name}_raw" in used:
            parts.append(f"m._{name}_raw")  # the bytes given, not the text decoded from them
        else:
            parts.append(f"m.{name}")
    namespace: dict[str, object] = {}
    exec(f"def fields(m):\n    return ({', '.join(parts)},)\n", namespace)
    return namespace["fields"]  # type: ignore[return-value]
