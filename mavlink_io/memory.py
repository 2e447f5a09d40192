"""A link without a socket: what the vehicle sends is collected in memory.

It stands where ``links.UdpLink`` stands (``send``, ``addresses``, its own encoder), so the
whole receive path, from the datagram's bytes to every handler, runs without the network:
the in-memory test harness and the fuzzer (``tools/fuzz.py``) use it.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

ADDRESS = ("memory", 0)  # the one peer's address


class MemoryLink:
    """One peer, no socket. ``out`` holds the bytes sent, until the owner clears it."""

    def __init__(self, system_id: int, keep: bool = True) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self.keep = keep  # False: what is sent is dropped (a fuzzer does not read it)
        self.out = bytearray()

    def send(self, data: bytes) -> None:
        if self.keep:
            self.out += data

    def addresses(self) -> list[tuple[str, int]]:
        return [ADDRESS]
