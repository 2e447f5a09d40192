"""In-memory MAVLink harness: a vehicle, a link without sockets, and a client encoder.

Client messages are packed to bytes and parsed back before the vehicle sees them, and the
vehicle's bytes are parsed as a client would: the protocol is exercised on the wire format.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.flight import FlightController
from quad_sitl.autopilot.mission import MissionFiles
from quad_sitl.autopilot.params import ParameterSet
from quad_sitl.mavlink_io.frames import Home
from quad_sitl.mavlink_io.links import end_datagram
from quad_sitl.mavlink_io.memory import MemoryLink
from quad_sitl.mavlink_io.params_proto import ParamStore
from quad_sitl.mavlink_io.vehicle import MavlinkVehicle

M = mavlink


class Harness:
    def __init__(
        self,
        params=None,
        store_path=None,
        system_id=1,
        client_sysid=255,
        wall_clock=None,
        signing=None,
        state_dir=None,
        backend="python",
        vehicle=None,
        autopilot="ardupilot",
    ):
        """``wall_clock`` defaults to simulated time: the harness runs at 1x by its own clock.
        With ``backend="compiled"`` ``run`` flies as the server does, several ticks a call.
        ``vehicle``: a ground station on this vehicle, made elsewhere (a fleet's), instead of
        a new one; its clock becomes the harness's."""
        clock = wall_clock or (lambda: self.fc.t)
        if vehicle is not None:
            self.fc, self.vehicle = vehicle.fc, vehicle
            vehicle.wall_clock = clock
            system_id = vehicle.system_id
        else:
            self.fc = FlightController(ParameterSet(params or {}), backend=backend)
            store = ParamStore(store_path) if store_path else None
            files = MissionFiles(state_dir, system_id) if state_dir is not None else None
            self.vehicle = MavlinkVehicle(
                self.fc, system_id, Home(), store, wall_clock=clock, signing=signing,
                mission_files=files, autopilot=autopilot,
            )  # fmt: skip
        self.vehicle.raise_errors = True
        self.link = MemoryLink(system_id)
        self.vehicle.add_link(self.link)
        self.client = M.MAVLink(None, srcSystem=client_sysid, srcComponent=190)
        self._to_vehicle = M.MAVLink(None)
        self._to_vehicle.robust_parsing = True
        self._to_client = M.MAVLink(None)
        self._to_client.robust_parsing = True

    @property
    def mav(self):
        """The client's encoder: ``h.send(h.mav.param_set_encode(...))``."""
        return self.client

    def send(self, msg) -> None:
        self.send_bytes(msg.pack(self.client))

    def send_bytes(self, data: bytes) -> None:
        """One datagram to the vehicle, parsed as ``UdpLink`` parses it."""
        msgs = self._to_vehicle.parse_buffer(data) or []
        end_datagram(self._to_vehicle)
        for m in msgs:
            self.vehicle.handle(self.link, ("memory", 0), m)

    def received(self, kind: str | None = None) -> list:
        msgs = self._to_client.parse_buffer(bytes(self.link.out)) or []
        self.link.out.clear()
        return [m for m in msgs if kind is None or m.get_type() == kind]

    def texts(self, msgs=None) -> list[str]:
        """STATUSTEXT texts, with MAVLink 2 chunks joined."""
        msgs = self.received() if msgs is None else msgs
        return join_statustexts(msgs)

    def run(self, seconds: float) -> list:
        n = round(seconds / self.fc.sim.plant.dt)
        while n > 0:
            n -= self.vehicle.advance(n)
        return self.received()

    def command(self, cmd: int, *params: float, confirmation: int = 0, target=(1, 1)):
        p = list(params) + [0.0] * (7 - len(params))
        self.send(self.mav.command_long_encode(*target, cmd, confirmation, *p))
        return self.received("COMMAND_ACK")

    def command_int(self, cmd: int, frame: int, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0):
        self.send(self.mav.command_int_encode(1, 1, frame, cmd, 0, 0, p1, p2, p3, p4, x, y, z))
        return self.received("COMMAND_ACK")

    def take_off(self, alt: float = 5.0, settle: float = 6.0) -> None:
        assert self.command(176, 1, 4)[0].result == 0
        assert self.command(400, 1)[0].result == 0
        assert self.command(22, 0, 0, 0, 0, 0, 0, alt)[0].result == 0
        self.run(settle)


def join_statustexts(msgs) -> list[str]:
    out, chunks = [], {}
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id == 0:
            out.append(m.text)
            continue
        chunks.setdefault(m.id, []).append(m.text)
        if len(m.text) < 50:
            out.append("".join(chunks.pop(m.id)))
    out.extend("".join(v) for v in chunks.values())
    return out
