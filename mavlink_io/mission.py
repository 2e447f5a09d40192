"""The mission protocol: missions, fences and rally points up and down, as ArduPilot moves them.

The lists themselves, their checks and their files are the control layer's
(``autopilot/mission.py``); AUTO flies them (``autopilot/mode_auto.py``). This is the handshake:

- Upload: MISSION_COUNT, then the vehicle asks for each item with MISSION_REQUEST (the form
  every client answers: dronekit-style scripts only that one, MAVProxy, MAVSDK and
  QGroundControl with MISSION_ITEM_INT) and takes MISSION_ITEM or MISSION_ITEM_INT. A request
  is re-sent after ``REREQUEST_S`` without its item; ``TIMEOUT_S`` after the last item, in both
  the wall and the simulated clock, the upload ends with "Mission upload timeout" and
  OPERATION_CANCELLED. The last item is answered with ACCEPTED and "Flight plan received".
- Unlike ArduPilot, which truncates its stored mission when an upload starts, the list being
  replaced stays flying and stored until the whole new one has arrived and passed its checks:
  an upload abandoned half-way, refused, or killed with the process loses nothing. The new
  list is written to the state directory before the ACCEPTED ack goes out.
- Download: MISSION_REQUEST_LIST gives MISSION_COUNT (the mission's count includes home at
  item 0; under the PX4 identity it does not, and PX4's rules for items apply,
  ``mission_px4.py``); MISSION_REQUEST_INT and MISSION_REQUEST give the item, in any
  order, pipelined; the client's final ack is optional.
- MISSION_CLEAR_ALL (refused while AUTO flies the mission), MISSION_SET_CURRENT,
  MISSION_WRITE_PARTIAL_LIST (the mission only, as in ArduPilot).
- MISSION_ITEM with current = 2 is a GUIDED go-to, current = 3 a change of altitude
  (dronekit's simple_goto, QGroundControl's go-to): acked at once.

Ack codes, as ArduPilot's: a list type it does not hold UNSUPPORTED, more items than it holds
NO_SPACE, a second uploader DENIED, a wrong sequence INVALID_SEQUENCE (the upload goes on),
an unknown command UNSUPPORTED, a frame it cannot use UNSUPPORTED_FRAME, inf or NaN
INVALID_PARAM1..7, a bad latitude INVALID_PARAM5_X, longitude INVALID_PARAM6_Y, altitude
INVALID_PARAM7, an item outside an upload ERROR. Every reply goes to the link and component
that asked.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.fence import fence_refusal
from quad_sitl.autopilot.mission import (
    CAPACITY,
    FENCE,
    GLOBAL_AMSL,
    GLOBAL_RELATIVE,
    MISSION,
    RALLY,
    Item,
    ItemError,
    check,
    home_item,
    local_position,
)
from quad_sitl.autopilot.mode import Mode
from quad_sitl.mavlink_io import mission_px4

M = mavlink
ALL = M.MAV_MISSION_TYPE_ALL
LISTS = (MISSION, FENCE, RALLY)  # the mission types a vehicle holds; ALL only clears
NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}
REREQUEST_S = 1.0  # wall s without the item asked for: ask again
TIMEOUT_S = 8.0  # s after the last item, in both clocks: the upload is abandoned
GLOBAL_FRAMES = GLOBAL_AMSL | GLOBAL_RELATIVE
FIELD_ACK = {
    "command": M.MAV_MISSION_UNSUPPORTED,
    "frame": M.MAV_MISSION_UNSUPPORTED_FRAME,
    "param1": M.MAV_MISSION_INVALID_PARAM1,
    "param2": M.MAV_MISSION_INVALID_PARAM2,
    "param3": M.MAV_MISSION_INVALID_PARAM3,
    "param4": M.MAV_MISSION_INVALID_PARAM4,
    "x": M.MAV_MISSION_INVALID_PARAM5_X,
    "y": M.MAV_MISSION_INVALID_PARAM6_Y,
    "z": M.MAV_MISSION_INVALID_PARAM7,
}


@dataclass
class Upload:
    """One upload in progress: items ``first``..``last`` of list ``kind`` from ``peer``."""

    kind: int
    first: int
    last: int
    peer: tuple[int, int]  # (system, component) of the uploader
    link: object
    wall: float  # wall s of the last item (or of the start)
    sim: float  # simulated s of the same
    asked_wall: float = 0.0  # wall s of the last request
    partial: bool = False  # MISSION_WRITE_PARTIAL_LIST: items replace a part of the mission
    items: list[Item] = field(default_factory=list)

    @property
    def next_seq(self) -> int:
        return self.first + len(self.items)


class MissionProtocol:
    """The handshake's state for one vehicle (at most one upload at a time, as ArduPilot)."""

    def __init__(self, vehicle, home_on_wire: bool = True) -> None:
        self.vehicle = vehicle
        # ArduPilot's mission has home at item 0 on the wire; PX4's does not (wire item k
        # is the mission's item k + 1): ``wire_seq`` and ``mission_seq`` turn one to the other.
        self.home_on_wire = home_on_wire
        self.upload: Upload | None = None
        self.completed = 0  # uploads accepted, for tests and the status line

    def wire_seq(self, seq: int) -> int:
        """The mission's item ``seq`` (1 the first) as the wire numbers it."""
        return seq if self.home_on_wire else seq - 1

    def mission_seq(self, wire: int) -> int:
        return wire if self.home_on_wire else wire + 1

    def _home_in(self, kind: int) -> int:
        """1 where the wire's list of ``kind`` starts with home."""
        return 1 if kind == MISSION and self.home_on_wire else 0

    # --- timers ---------------------------------------------------------------------------

    def tick(self, wall: float, sim: float) -> None:
        """Re-request a missing item after REREQUEST_S of wall time; give up after TIMEOUT_S
        of both clocks (a fast simulation must not time out a client on the wall clock)."""
        up = self.upload
        if up is None:
            return
        if wall - up.wall >= TIMEOUT_S and sim - up.sim >= TIMEOUT_S:
            self.upload = None
            self._ack_to(up.link, up.peer, M.MAV_MISSION_OPERATION_CANCELLED, up.kind)
            self.vehicle.statustext("Mission upload timeout", "warning", up.link)
            return
        if wall - up.asked_wall >= REREQUEST_S:
            self._request(up, wall)

    # --- upload ---------------------------------------------------------------------------

    def on_count(self, link, msg) -> None:
        kind, count = msg.mission_type, msg.count
        if kind not in LISTS:
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, kind)
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.upload is not None and self.upload.peer != peer:
            self._ack(link, msg, M.MAV_MISSION_DENIED, kind)
            self.vehicle.statustext("Mission upload refused: another upload is running", "warning",
                                    link)  # fmt: skip
            return
        self.upload = None  # the same client starting again ends its own upload
        capacity = CAPACITY[kind] + self._home_in(kind)  # ArduPilot's mission count has home
        if count > capacity:
            self._ack(link, msg, M.MAV_MISSION_NO_SPACE, kind)
            self.vehicle.statustext(
                f"Mission upload refused: {count} items, {NAMES[kind]} holds {capacity}",
                "warning",
                link,
            )
            return
        if count == 0:
            refusal = self._running_refusal(kind)
            if refusal:
                self._ack(link, msg, M.MAV_MISSION_DENIED, kind)
                self.vehicle.statustext(refusal, "warning", link)
                return
            self._store(kind, [], link)
            self._ack(link, msg, M.MAV_MISSION_ACCEPTED, kind)
            return
        self._begin(Upload(kind, 0, count - 1, peer, link, *self._clocks()))

    def on_write_partial(self, link, msg) -> None:
        """MISSION_WRITE_PARTIAL_LIST: items start..end of the mission, replaced in place."""
        kind, start, end = msg.mission_type, msg.start_index, msg.end_index
        if kind != MISSION:
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, kind)
            return
        n = len(self.vehicle.fc.mission.items)
        if not self.home_on_wire:
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, kind)
            self.vehicle.statustext("Partial mission writes are not supported", "warning", link)
            return
        if end == -1:
            end = start
        if not 1 <= start <= end <= n:
            self._ack(link, msg, M.MAV_MISSION_ERROR, kind)
            self.vehicle.statustext(f"Partial write {start}..{end} outside the mission 1..{n}",
                                    "warning", link)  # fmt: skip
            return
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.upload is not None and self.upload.peer != peer:
            self._ack(link, msg, M.MAV_MISSION_DENIED, kind)
            return
        self._begin(Upload(kind, start, end, peer, link, *self._clocks(), partial=True))

    def on_item(self, link, msg) -> None:
        """MISSION_ITEM or MISSION_ITEM_INT: the next item of an upload, or a guided go-to."""
        as_int = msg.get_type() == "MISSION_ITEM_INT"
        kind = msg.mission_type
        if msg.current in (2, 3) and kind == MISSION:
            self._guided(link, msg, as_int)
            return
        up = self.upload
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if up is None or up.kind != kind:
            self._ack(link, msg, M.MAV_MISSION_ERROR, kind)
            return
        if up.peer != peer:
            self._ack(link, msg, M.MAV_MISSION_DENIED, kind)
            return
        if msg.seq != up.next_seq:
            self._ack(link, msg, M.MAV_MISSION_INVALID_SEQUENCE, kind)
            return
        item = item_from_message(msg, as_int)
        if not self.home_on_wire:  # PX4's reading of the item (mission_px4.py)
            item = mission_px4.unused_as_zero(item)
            refused = mission_px4.refusal(item, kind)
            if refused is not None:
                self.upload = None
                self._ack(link, msg, refused[0], kind)
                self.vehicle.statustext(f"Mission item {msg.seq} refused: {refused[1]}",
                                        "warning", link)  # fmt: skip
                return
        if not (self._home_in(kind) and msg.seq == 0):  # item 0 is home: replaced, not checked
            try:
                check(item, kind)
            except ItemError as exc:
                self.upload = None  # ArduPilot ends the upload at a bad item; nothing is kept
                self._ack(link, msg, FIELD_ACK[exc.field], kind)
                self.vehicle.statustext(f"Mission item {msg.seq} refused: {exc}", "warning", link)
                return
        up.items.append(item)
        up.wall, up.sim = self._clocks()
        if up.next_seq > up.last:
            self._finish(up, msg)
        else:
            self._request(up, up.wall)

    def _begin(self, up: Upload) -> None:
        self.upload = up
        self._request(up, up.wall)

    def _request(self, up: Upload, wall: float) -> None:
        up.asked_wall = wall
        v = self.vehicle
        # ArduPilot asks with MISSION_REQUEST (which every client answers), PX4 with
        # MISSION_REQUEST_INT (MAVSDK talking to PX4 answers no other)
        encode = (v._builder.mission_request_encode if self.home_on_wire
                  else v._builder.mission_request_int_encode)  # fmt: skip
        reply = encode(*up.peer, up.next_seq, up.kind)
        v.send(up.link, reply)

    def _finish(self, up: Upload, msg) -> None:
        self.upload = None
        fc = self.vehicle.fc
        if up.partial:
            items = list(fc.mission.items)
            items[up.first - 1 : up.last] = up.items
        else:
            items = up.items[self._home_in(up.kind) :]
        refusal = fence_refusal(items) if up.kind == FENCE else None
        if refusal is not None:
            # ArduPilot validates the shapes when the upload completes; the old fence stays.
            self._ack_to(up.link, up.peer, M.MAV_MISSION_ERROR, up.kind)
            self.vehicle.statustext(refusal, "warning", up.link)
            return
        try:
            self._store(up.kind, items, up.link, partial=up if up.partial else None)
        except OSError as exc:
            # Not stored, so not accepted: the previous list flies on and the client is told.
            self._ack_to(up.link, up.peer, M.MAV_MISSION_ERROR, up.kind)
            self.vehicle.statustext(f"Mission not stored: {exc}"[:100], "error", up.link)
            return
        self.completed += 1
        self._ack_to(up.link, up.peer, M.MAV_MISSION_ACCEPTED, up.kind)
        if up.kind == MISSION:
            self.vehicle.statustext("Flight plan received", "info", up.link)

    def _store(self, kind: int, items: list[Item], link, partial: Upload | None = None) -> None:
        """Save the list (when the vehicle has a state directory), then make it the one that
        flies: a list is never in use before it is on disk. A partial write replaces its
        items in place, as ArduPilot's: the place in the mission and the DO_JUMP counts stay,
        and the command flying is restarted only if it was one of those replaced."""
        v = self.vehicle
        fc = v.fc
        if v.mission_files is not None:
            home = home_item(fc.mission.origin, fc.home)
            v.mission_files.save(kind, items, home)
        running = fc.mode is Mode.AUTO and fc.armed and kind == MISSION
        seq = fc.mission.current
        if partial is not None:
            fc.mission.write_partial(partial.first, partial.items)
            if running and partial.first <= seq <= partial.last:
                fc.auto.goto_item(seq)
            v.mission_changed()
            return
        fc.mission.replace(kind, items)
        if kind == FENCE:
            fc.fence.load(items, fc.mission.origin)
        if running:
            fc.auto.mission_changed(seq)
        v.mission_changed()

    def replace_mission(self, items: list[Item]) -> None:
        """A mission from a file (``quad-sitl run --mission``): stored, then flown, as an
        accepted upload."""
        self._store(MISSION, items, None)

    # --- download -------------------------------------------------------------------------

    def on_request_list(self, link, msg) -> None:
        kind = msg.mission_type
        if kind not in LISTS:
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, kind)
            return
        count = self.vehicle.fc.mission.count(kind)
        if kind == MISSION and not self.home_on_wire:
            count -= 1
        reply = self.vehicle._builder.mission_count_encode(
            msg.get_srcSystem(), msg.get_srcComponent(), count, kind
        )
        self.vehicle.send(link, reply)

    def on_request(self, link, msg) -> None:
        """MISSION_REQUEST_INT gives MISSION_ITEM_INT; MISSION_REQUEST (deprecated, still
        sent by older clients) MISSION_ITEM. During our own upload a client's request is
        still a download: both can run at once."""
        as_int = msg.get_type() == "MISSION_REQUEST_INT"
        kind, seq = msg.mission_type, msg.seq
        fc = self.vehicle.fc
        if kind not in LISTS:
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, kind)
            return
        inner = self.mission_seq(seq) if kind == MISSION else seq
        if not 0 <= inner < fc.mission.count(kind) or (kind == MISSION and inner < 1
                                                        and not self.home_on_wire):  # fmt: skip
            self._ack(link, msg, M.MAV_MISSION_INVALID_SEQUENCE, kind)
            return
        if kind == MISSION:
            item = home_item(fc.mission.origin, fc.home) if inner == 0 else fc.mission.item(inner)
        else:
            item = fc.mission.lists()[kind][seq]
        current = 1 if kind == MISSION and inner == fc.mission.current else 0
        reply = item_message(self.vehicle._builder, msg, seq, item, current, kind, as_int)
        self.vehicle.send(link, reply)

    def on_ack(self, link, msg) -> None:
        """The client's ack at the end of a download, or of its abandoned upload."""
        up = self.upload
        mine = up is not None and up.peer == (msg.get_srcSystem(), msg.get_srcComponent())
        if mine and msg.type != M.MAV_MISSION_ACCEPTED and msg.mission_type == up.kind:
            self.upload = None  # the uploader gave up (MAVSDK's cancel): nothing changes

    # --- clear, current -------------------------------------------------------------------

    def on_clear_all(self, link, msg) -> None:
        kind = msg.mission_type
        if kind not in (*LISTS, ALL):
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED, kind)
            return
        kinds = LISTS if kind == ALL else (kind,)
        refusal = next((r for r in map(self._running_refusal, kinds) if r), None)
        if refusal:
            self._ack(link, msg, M.MAV_MISSION_DENIED, kind)
            self.vehicle.statustext(refusal, "warning", link)
            return
        try:
            for k in kinds:
                self._store(k, [], link)
        except OSError as exc:
            self._ack(link, msg, M.MAV_MISSION_ERROR, kind)
            self.vehicle.statustext(f"Mission not cleared: {exc}"[:100], "error", link)
            return
        self._ack(link, msg, M.MAV_MISSION_ACCEPTED, kind)

    def _running_refusal(self, kind: int) -> str | None:
        fc = self.vehicle.fc
        if kind == MISSION and fc.mode is Mode.AUTO and fc.armed and fc.flying:
            return "Mission clear refused: the mission is running (leave AUTO first)"
        return None

    def set_current(self, seq: int, reset: bool = False) -> str | None:
        """Move the mission's pointer to ``seq`` (and, in AUTO, fly it now); why not, or None."""
        fc = self.vehicle.fc
        if not 1 <= seq <= len(fc.mission.items):
            return f"Set current: item {seq} not in the mission 1..{len(fc.mission.items)}"
        if reset:
            fc.mission.jumps = {}
        fc.mission.set_current(seq)
        if fc.mode is Mode.AUTO and fc.armed:
            fc.auto.goto_item(seq)
        self.vehicle.mission_changed(force=True)
        return None

    def on_set_current(self, link, msg) -> None:
        """MISSION_SET_CURRENT: no ack in MAVLink; MISSION_CURRENT echoes the pointer."""
        refusal = self.set_current(self.mission_seq(msg.seq))
        if refusal:
            self.vehicle.statustext(refusal, "warning", link)
            self.vehicle.mission_changed(force=True)

    # --- guided go-to -----------------------------------------------------------------------

    def _guided(self, link, msg, as_int: bool) -> None:
        """current = 2: fly to the item's position; 3: change altitude only (GUIDED)."""
        v = self.vehicle
        fc = v.fc
        item = item_from_message(msg, as_int)
        try:
            check(item, MISSION)
        except ItemError as exc:
            self._ack(link, msg, FIELD_ACK[exc.field], MISSION)
            v.statustext(f"Guided target refused: {exc}", "warning", link)
            return
        if item.frame not in GLOBAL_FRAMES:
            self._ack(link, msg, M.MAV_MISSION_UNSUPPORTED_FRAME, MISSION)
            return
        x, y, z = local_position(item, fc.mission.origin, fc.home, fc.state)
        if msg.current == 3:
            ref = fc.ref
            x, y = (ref.x, ref.y) if ref.positional else fc.state[:2]
        ok, why = fc.goto(x, y, z)
        self._ack(link, msg, M.MAV_MISSION_ACCEPTED if ok else M.MAV_MISSION_ERROR, MISSION)
        if not ok:
            v.counters["rejected_setpoints"] += 1
            v.statustext(why, "warning", link)

    # --- replies --------------------------------------------------------------------------

    def _ack(self, link, msg, result: int, kind: int) -> None:
        self._ack_to(link, (msg.get_srcSystem(), msg.get_srcComponent()), result, kind)

    def _ack_to(self, link, peer: tuple[int, int], result: int, kind: int) -> None:
        v = self.vehicle
        kind = kind if kind in (*LISTS, ALL) else MISSION
        v.send(link, v._builder.mission_ack_encode(*peer, result, kind))

    def _clocks(self) -> tuple[float, float]:
        return self.vehicle.wall_clock(), self.vehicle.fc.t


def item_from_message(msg, as_int: bool) -> Item:
    """The item a MISSION_ITEM or MISSION_ITEM_INT carries, x and y in degrees in the global
    frames, as the item record keeps them (another frame is refused by ``check``)."""
    x, y = float(msg.x), float(msg.y)
    if as_int and msg.frame in GLOBAL_FRAMES:
        x, y = msg.x * 1e-7, msg.y * 1e-7
    return Item(msg.command, msg.frame, msg.param1, msg.param2, msg.param3, msg.param4, x, y,
                float(msg.z), msg.autocontinue)  # fmt: skip


def item_message(mav, request, seq: int, it: Item, current: int, kind: int, as_int: bool):
    """The item as MISSION_ITEM_INT (``as_int``) or MISSION_ITEM, to whoever asked."""
    target = (request.get_srcSystem(), request.get_srcComponent())
    x, y = it.x, it.y
    if as_int:
        if it.frame in GLOBAL_FRAMES:
            x, y = round(it.x * 1e7), round(it.y * 1e7)
        else:
            x, y = round(it.x), round(it.y)
        encode = mav.mission_item_int_encode
    else:
        encode = mav.mission_item_encode
    return encode(*target, seq, it.frame, it.command, current, it.autocontinue, it.param1,
                  it.param2, it.param3, it.param4, x, y, it.z, kind)  # fmt: skip
