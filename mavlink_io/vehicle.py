"""The MAVLink vehicle: one autopilot component serving a flight controller over links.

Contract: the server calls ``tick()`` once per physics step and ``handle(link, addr, msg)`` for
every message received. Everything the vehicle says goes out through ``send`` (one link) or
``broadcast`` (all links). Links only need ``mav`` (an encoder), ``send(bytes)`` and
``addresses()``, so the protocol logic is tested through in-memory links without sockets
(``tests/test_mavlink_protocol.py``).
"""

from __future__ import annotations

import math
import struct
import time
import traceback
from collections.abc import Callable
from typing import ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.flight import MODE_PERIOD_TICKS, FlightController
from quad_sitl.autopilot.mission import MissionFiles
from quad_sitl.autopilot.params import SPECS
from quad_sitl.mavlink_io import commands, identity, packer, setpoints
from quad_sitl.mavlink_io.frames import Home
from quad_sitl.mavlink_io.mission import MissionProtocol
from quad_sitl.mavlink_io.params_proto import ParamServer, ParamStore, decode_id
from quad_sitl.mavlink_io.px4 import Px4
from quad_sitl.mavlink_io.rc_input import PilotLink
from quad_sitl.mavlink_io.signing import Signing
from quad_sitl.mavlink_io.telemetry import DEFAULT_RATES_HZ, MAX_RATE_HZ, STREAM_GROUPS, Telemetry
from quad_sitl.mavlink_io.wall_cap import WallCap

M = mavlink
AUTOPILOTS = ("ardupilot", "px4")  # the identities a vehicle can speak
SEVERITY = {
    "emergency": M.MAV_SEVERITY_EMERGENCY,
    "critical": M.MAV_SEVERITY_CRITICAL,
    "error": M.MAV_SEVERITY_ERROR,
    "warning": M.MAV_SEVERITY_WARNING,
    "notice": M.MAV_SEVERITY_NOTICE,
    "info": M.MAV_SEVERITY_INFO,
}
FTP_ACK, FTP_NAK = 128, 129
FTP_ERR_FILE_NOT_FOUND = 10
LOOP_VALUES = (
    (b"LOOP_MEAN", "period_mean_ms"),
    (b"LOOP_P99", "period_p99_ms"),
    (b"LOOP_MAX", "period_max_ms"),
    (b"OVERRUNS", "overruns"),
    (b"SPEEDUP", "speedup"),
    (b"CLOCK_ERR", "clock_err_ms"),
    (b"ON_TIME", "within_1ms_pct"),
)
GCS_CHECK_TICKS = 100  # failsafe check period, physics ticks
DUE_SLACK_S = 1e-9  # s: a stream is due at a tick this close to its time (sums of periods round)
STATUSTEXT_MAX = 200  # bytes; longer texts are cut
PREARM_REPORT_S = 30.0  # s between "PreArm:" reasons while disarmed, as ArduPilot
STATUSTEXT_REPEAT_S = 1.0  # wall s: the same refusal text at most once (20 Hz setpoints)


class MavlinkVehicle:
    def __init__(
        self,
        fc: FlightController,
        system_id: int = 1,
        home: Home | None = None,
        store: ParamStore | None = None,
        recorder: Callable[[bytes], None] | None = None,
        wall_clock: Callable[[], float] = time.monotonic,
        signing: Signing | None = None,
        mission_files: MissionFiles | None = None,
        autopilot: str = "ardupilot",
    ) -> None:
        """``autopilot``: the identity spoken, "ardupilot" (ArduCopter) or "px4"
        (``mavlink_io/px4.py``)."""
        if not 1 <= system_id <= 255:
            raise ValueError(f"system id must be in 1..255, got {system_id}")
        if autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}")
        self.fc = fc
        self.system_id = system_id
        self.home = home or Home()
        self.recorder = recorder  # gets every packed message, sent or received (tlog)
        self.wall_clock = wall_clock  # for the wall-second telemetry cap and the GCS failsafe
        self.signing = signing
        self.mission_files = mission_files  # where accepted lists are stored (None: memory only)
        fc.mission.origin = self.home
        self.load_warnings: list[str] = []
        if mission_files is not None:
            self.load_warnings = mission_files.load_into(fc.mission)
            fc.fence.load(fc.mission.fence, self.home)
        self._builder = M.MAVLink(None, srcSystem=system_id, srcComponent=identity.COMPONENT_ID)
        self.telemetry = Telemetry(fc, self.home, self._builder)
        self.params = ParamServer(fc.params, store)
        self.links: list = []
        self._rates: dict[int, dict[int, float]] = {}  # link index -> msg id -> interval s
        self._due: dict[int, dict[int, float]] = {}  # link index -> msg id -> next sim time
        self.stream_phase = 0.0  # s: where each stream's schedule starts (set_stream_phase)
        self._due_key: tuple[float, float] | None = None  # (due time, dt) of _due_tick
        self._due_tick = 0  # the tick the next stream falls due on
        self._wall_caps: dict[int, dict[int, WallCap]] = {}  # link -> msg id -> flood guard
        self._next_due = 0.0
        self.counters = {
            "rejected_setpoints": 0,
            "refused_commands": 0,
            "ignored_target": 0,
            "bad_frames": 0,
            "telemetry_errors": 0,
            "log_errors": 0,
            "rejected_pilot": 0,
            "handler_errors": 0,
        }
        self.raise_errors = False  # True in tests: a handler's exception fails the test
        self.gcs_seen = False
        self._gcs_last: tuple[float, float] | None = None  # (sim, wall) of the last GCS beat
        self.command_cache: dict[tuple[int, int, int], tuple[tuple, int, float]] = {}
        self._last_text: dict[str, float] = {}
        self._text_id = 0
        self.missions = MissionProtocol(self, home_on_wire=autopilot == "ardupilot")
        self.pilot_link = PilotLink(self)
        self.px4: Px4 | None = None  # the PX4 personality, if it speaks PX4
        if autopilot == "px4":
            self.px4 = self.telemetry.px4 = Px4(self)
        self._shown: tuple = self._showing()  # what the last heartbeat said
        self._mission_shown: tuple | None = None  # what the last MISSION_CURRENT said
        self._prearm_said: tuple[float, float] | None = None  # (sim, wall) of the last PreArm

    # --- links and sending ----------------------------------------------------------------

    def add_link(self, link) -> None:
        i = len(self.links)
        self.links.append(link)
        if self.signing is not None:
            self.signing.setup_link(link.mav, i)
        self._rates[i] = {
            mid: (1.0 / hz if hz > 0 else 0.0) for mid, hz in DEFAULT_RATES_HZ.items()
        }
        self._due[i] = {mid: self._first_due(self._rates[i][mid]) for mid in DEFAULT_RATES_HZ}
        self._wall_caps[i] = {}
        self._next_due = self.fc.t

    def set_stream_phase(self, phase_s: float) -> None:
        """Offset every stream's schedule by ``phase_s`` [s] (modulo its period), from now: a
        fleet spreads its vehicles' streams over the mode periods of a second, so that their
        telemetry does not all leave in the same one. 0 (the default) starts each at once."""
        self.stream_phase = phase_s
        for i, rates in self._rates.items():
            self._due[i] = {mid: self._first_due(interval) for mid, interval in rates.items()}
        self._next_due = self.fc.t

    def _first_due(self, interval_s: float) -> float:
        """When a stream of period ``interval_s`` starting now first goes out [s]: at the next
        mode update (now, at boot), then its phase. On that grid a stream whose period is a
        whole number of mode periods (50, 25, 10, 5, 2, 1 Hz...) never ends a compiled chunk
        early; started at the instant of its request, each cut one in two every period
        (measured: a fifth of the chunks flat out)."""
        fc = self.fc
        k, g = fc.tick, MODE_PERIOD_TICKS
        start = -(-k // g) * g * fc.dt
        return start + self.stream_phase % interval_s if interval_s > 0 else start

    def send(self, link, msg, body: bytes | None = None) -> None:
        """``msg`` on ``link``, with its next sequence number; ``body`` is its payload where
        the caller packed it already (``packer.payload``: one message on several links)."""
        data = packer.frame(link.mav, msg, body)
        link.send(data)
        self._record(data)

    def flush_log(self) -> None:
        """Push the log to disk (once a wall second); a failure is treated as ``_record``'s."""
        if self.recorder is None or not hasattr(self.recorder, "flush"):
            return
        try:
            self.recorder.flush()
        except (OSError, ValueError) as exc:
            self._log_failed(exc)

    def _log_failed(self, exc: Exception) -> None:
        self.counters["log_errors"] += 1
        if self.recorder is not None:
            self.recorder = None  # stop trying; what was written stays readable
            self.statustext(f"Log not written: {exc}"[:60], "error")

    def _record(self, data: bytes) -> None:
        """Log a packed message. A log that cannot be written (a full disk) must not stop the
        vehicle: the failure is counted, shown in the status line, and said once."""
        if self.recorder is None:
            return
        try:
            self.recorder(data)
        except (OSError, ValueError) as exc:  # ValueError: a closed file
            self._log_failed(exc)

    def broadcast(self, msg) -> None:
        for link in self.links:
            self.send(link, msg)

    def statustext(
        self, text: str, severity: str = "info", link=None, repeat: bool = False
    ) -> None:
        """Say ``text`` to the pilot; an identical text within a wall second is not repeated
        (the pilot reads on the wall clock, whatever the speedup), unless ``repeat``: the
        flight controller's events (two battery stages both say "Battery Failsafe")."""
        now = self.wall_clock()
        last = self._last_text.get(text)
        if not repeat and last is not None and now - last < STATUSTEXT_REPEAT_S:
            return
        self._last_text[text] = now
        if len(self._last_text) > 200:
            self._last_text = {k: v for k, v in self._last_text.items() if now - v < 5}
        data = text.encode("ascii", "replace")[:STATUSTEXT_MAX]
        if len(data) <= 50:
            chunks, text_id = [data], 0
        else:  # MAVLink 2: chunks share a non-zero id; a chunk under 50 bytes ends the text
            self._text_id = self._text_id % 65535 + 1
            chunks, text_id = [data[i : i + 50] for i in range(0, len(data), 50)], self._text_id
            if len(chunks[-1]) == 50:
                chunks.append(b"")
        for seq, chunk in enumerate(chunks):
            msg = self._builder.statustext_encode(SEVERITY[severity], chunk, text_id, seq)
            if link is None and self.px4 is not None:
                self.px4.deliver(msg)  # PX4: to the links with a ground station only
            elif link is None:
                self.broadcast(msg)
            else:
                self.send(link, msg)

    # --- the loop -------------------------------------------------------------------------

    def tick(self) -> None:
        """One physics tick, and what is due after it."""
        self.fc.step()
        self._after_ticks()

    def advance(self, limit: int) -> int:
        """Up to ``limit`` physics ticks, as many calls of ``tick`` would fly them, stopping
        where anything is due after a tick (the mode logic, the telemetry, the link checks);
        returns how many. The compiled backend flies them in chunks, the others tick by tick
        inside ``FlightController.advance``, without the loop's bookkeeping between ticks."""
        n = self.stretch(limit)
        self.fc.advance(n)
        self._after_ticks()
        return n

    def stretch(self, limit: int) -> int:
        """How many ticks, at most ``limit``, ``advance`` flies next: up to where anything is
        due (the mode logic, the telemetry, the link checks; 1 while events wait)."""
        fc = self.fc
        if limit <= 1 or fc.events:
            return 1
        k = fc.tick
        return min(limit, fc.ticks_to_mode_update(), GCS_CHECK_TICKS - k % GCS_CHECK_TICKS,
                   self._ticks_until(self._next_due))  # fmt: skip

    def after_chunk(self) -> None:
        """What ``advance`` does after a stretch that a fleet's ``chunk.ChunkBatch`` flew as
        one chunk with other vehicles' (``Simulation.chunkable`` said it could)."""
        self.fc.sim.chunk_flown()
        self.fc.after_ticks()
        self._after_ticks()

    def _ticks_until(self, t_due: float) -> int:
        """The fewest ticks (at least 1) after which ``fc.t + DUE_SLACK_S >= t_due``, as
        ``_stream`` tests it (without the slack a due time a rounding above a tick's split the
        chunk one tick after it: a 1-tick and a 19-tick stretch for one 20). The tick it falls
        on is kept until the due time moves: most stretches ask for the same one again."""
        if t_due == math.inf:
            return GCS_CHECK_TICKS
        fc = self.fc
        k, dt = fc.tick, fc.dt
        if (t_due, dt) != self._due_key:
            self._due_key = (t_due, dt)
            t = t_due - DUE_SLACK_S
            due = math.ceil(t / dt)
            while (due - 1) * dt >= t:
                due -= 1
            while due * dt < t:
                due += 1
            self._due_tick = due
        return max(1, min(GCS_CHECK_TICKS, self._due_tick - k))

    def _after_ticks(self) -> None:
        fc = self.fc
        if fc.tick % GCS_CHECK_TICKS == 0:
            self._check_gcs()
            wall = self.wall_clock()
            self.missions.tick(wall, fc.t)
            self.pilot_link.tick()
            if self.px4 is not None:
                self.px4.update()
            if self.signing is not None:
                self.signing.tick(self.links)
            self.state_changed()
            self._prearm_report(wall)
        if fc.events:
            while fc.events:
                e = fc.events.popleft()
                said = (e.text, e.severity) if self.px4 is None else self.px4.say(e)
                if said is not None:
                    # each is one event of the flight controller's, said once: never thinned
                    self.statustext(*said, repeat=True)
            if self.px4 is not None:
                self.px4.update()
            self.state_changed()
        if fc.t + DUE_SLACK_S >= self._next_due:
            self._stream()

    def state_changed(self) -> None:
        """Say at once what clients wait for: a new mode or arming state (HEARTBEAT), an item
        reached (MISSION_ITEM_REACHED), a new current item (MISSION_CURRENT). Waiting for
        the 1 Hz streams would make a client that confirms a mode change slow by a second."""
        fc = self.fc
        shown = self._showing()
        if shown != self._shown:
            self._shown = shown
            self.broadcast(self.telemetry.heartbeat())
        reached = fc.auto.reached
        while reached:
            seq = self.missions.wire_seq(reached.popleft())
            self.broadcast(self._builder.mission_item_reached_encode(seq))
        self.mission_changed()

    def _showing(self) -> tuple:
        """What a heartbeat says that clients wait on: the mode and the arming state."""
        mode = self.fc.mode if self.px4 is None else self.px4.sync()
        return (mode, self.fc.armed)

    def _prearm_report(self, wall: float) -> None:
        """Disarmed with a failing check: its reason every PREARM_REPORT_S, as ArduPilot
        repeats its "PreArm:" texts (both clocks, so a fast simulation does not flood)."""
        fc = self.fc
        last = self._prearm_said
        if self.px4 is not None:
            return  # PX4 says a failing check when an arming is refused, not on a timer
        if fc.armed or (last is not None and (fc.t - last[0] < PREARM_REPORT_S
                                              or wall - last[1] < PREARM_REPORT_S)):  # fmt: skip
            return
        checks = fc.arm_checks()
        if checks:
            self._prearm_said = (fc.t, wall)
            self.statustext(checks[0], "critical")

    def mission_changed(self, force: bool = False) -> None:
        """MISSION_CURRENT to every link when the current item, the count or the state moved."""
        m = self.fc.mission
        shown = (m.current, len(m.items), self.fc.auto.mission_state())
        if force or shown != self._mission_shown:
            self._mission_shown = shown
            self.broadcast(self.telemetry.mission_current())

    def _stream(self) -> None:
        t = self.fc.t
        wall = self.wall_clock()
        next_due = math.inf
        builders = self.telemetry.builders
        built: dict[int, object] = {}  # a message due on several links is built once
        for i, link in enumerate(self.links):
            rates, due, caps = self._rates[i], self._due[i], self._wall_caps[i]
            for mid, interval in rates.items():
                if interval <= 0:
                    continue
                when = due[mid]
                if t + DUE_SLACK_S >= when:
                    # Rates are in simulated time; faster than real time the wall cap thins a
                    # stream so that a ground station is never flooded (mavlink_io/wall_cap.py).
                    cap = caps.get(mid)
                    if cap is None:
                        cap = caps[mid] = WallCap.start(wall)
                    if not cap.take(wall, interval):
                        due[mid] = max(when + interval, t)
                        next_due = min(next_due, due[mid])
                        continue
                    try:
                        made = built.get(mid)
                        if made is None:
                            msg = builders[mid]()
                            made = built[mid] = (msg, packer.payload(msg))
                        self.send(link, *made)  # framed per link: its sequence, its signing
                    except (ValueError, OverflowError, struct.error) as exc:
                        # A value out of a field's range must not stop the vehicle.
                        self.counters["telemetry_errors"] += 1
                        self.statustext(f"telemetry {mid} not sent: {exc}"[:50], "error")
                    # Keep the schedule on its grid, but never fall more than a period behind.
                    when = max(when + interval, t)
                    due[mid] = when
                next_due = min(next_due, when)
        self._next_due = next_due

    def rebooted(self) -> None:
        """The simulation restarted at t = 0: streams, the failsafe and caches start over."""
        for i in self._due:
            self._due[i] = {mid: self._first_due(self._rates[i][mid]) for mid in self._due[i]}
            self._wall_caps[i] = {}
        self._next_due = 0.0
        self._gcs_last = None
        self.command_cache.clear()
        self._last_text.clear()
        self.missions.upload = None
        self.pilot_link.rebooted()
        if self.px4 is not None:
            self.px4.rebooted()
        self._shown = self._showing()

    def loop_report(self, summary: dict[str, float]) -> None:
        """The loop statistics of the last wall second, as NAMED_VALUE_FLOAT to every link."""
        t_ms = self.telemetry.time_boot_ms
        for name, key in LOOP_VALUES:
            self.broadcast(self._builder.named_value_float_encode(t_ms, name, summary[key]))

    def link_index(self, link) -> int:
        return self.links.index(link)

    def set_interval(self, link, msg_id: int, interval_s: float) -> None:
        """Stream ``msg_id`` on ``link`` every ``interval_s`` (0 stops it; clamped to 200 Hz)."""
        i = self.link_index(link)
        if interval_s > 0:
            interval_s = max(interval_s, 1.0 / MAX_RATE_HZ)
        self._rates[i][msg_id] = interval_s
        self._due[i][msg_id] = self._first_due(interval_s)
        self._next_due = min(self._next_due, self.fc.t)

    def interval(self, link, msg_id: int) -> float:
        return self._rates[self.link_index(link)][msg_id]

    # --- receiving ------------------------------------------------------------------------

    def handle(self, link, addr, msg) -> None:
        self._record(msg.get_msgbuf())
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            self.counters["bad_frames"] += 1
            return
        if not self._for_me(msg):
            self.counters["ignored_target"] += 1
            return
        if self.signing is not None:
            why = self.signing.check(msg, self.link_index(link))
            if why is not None:
                self.statustext(f"{mtype} rejected: {why} (signing is on)", "warning", link)
                return
        handler = None if self.px4 is None else self.px4.HANDLERS.get(mtype)
        handler = handler or self._HANDLERS.get(mtype)
        if handler is None:
            return
        try:
            handler(self, link, msg)
        except Exception as exc:
            # A defect in one handler must not take the vehicle down with everything it has
            # acknowledged: counted, said, and printed for the bug report. Tests raise instead.
            if self.raise_errors:
                raise
            self.counters["handler_errors"] += 1
            traceback.print_exc()
            self.statustext(f"Internal error handling {mtype}: {exc!r}"[:100], "error")

    def _for_me(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, identity.COMPONENT_ID)

    def _on_heartbeat(self, link, msg) -> None:
        if msg.type == M.MAV_TYPE_GCS:
            self.gcs_beat()
            if self.px4 is not None:
                self.px4.gcs_heartbeat(link)

    def gcs_beat(self) -> None:
        """The ground station is there (its heartbeat, or pilot input from it)."""
        self.gcs_seen = True
        self._gcs_last = (self.fc.t, self.wall_clock())
        self.fc.gcs_regained()

    def _check_gcs(self) -> None:
        """GCS failsafe: lost after FS_GCS_TIMEOUT without a heartbeat in both simulated and
        wall time. At 1x the two agree; faster than real time a ground station heartbeating
        on the wall clock is not declared lost for being slower than the simulation."""
        if self._gcs_last is None:
            return
        timeout = self.fc.params["FS_GCS_TIMEOUT"]
        sim_last, wall_last = self._gcs_last
        if self.fc.t - sim_last > timeout and self.wall_clock() - wall_last > timeout:
            self.fc.gcs_lost()

    def _on_param_request_list(self, link, msg) -> None:
        for m in self.params.all_messages(self._builder):
            self.send(link, m)

    def _on_param_request_read(self, link, msg) -> None:
        reply, refusal = self.params.read(self._builder, msg)
        if reply is not None:
            self.send(link, reply)
            self._say_if_inert(reply, link)
        if refusal:
            self.statustext(refusal, "warning", link)

    def _say_if_inert(self, reply, link) -> None:
        """A parameter kept for ground stations that nothing here acts on says so when it is
        read or set one by one (not in the full list: a connect would drown in text)."""
        name = decode_id(reply.param_id).upper()
        spec = SPECS.get(name)
        if spec is not None and not spec.acts:
            self.statustext(f"{name}: stored only, nothing in this vehicle acts on it", "info",
                            link)  # fmt: skip

    def _on_param_set(self, link, msg) -> None:
        before = self.fc.params.version
        reply, refusal = self.params.set(self._builder, msg)
        if reply is not None:
            self.broadcast(reply)
            self._say_if_inert(reply, link)
        if refusal:
            self.statustext(refusal, "warning")
        elif self.fc.params.version != before:
            name = decode_id(msg.param_id).upper()
            if SPECS[name].reboot:
                self.statustext(f"{name} set: takes effect after reboot", "warning")
            for text in self.loop_warnings():
                self.statustext(f"Warning: {text}", "warning")

    def loop_warnings(self) -> list[str]:
        """Axes of the linear cascade that the current parameters make unstable or badly
        damped (``autopilot.linear.warnings_for``)."""
        from quad_sitl.autopilot.gains import Gains, Limits
        from quad_sitl.autopilot.linear import warnings_for

        p = self.fc.params
        return warnings_for(Gains.from_params(p), Limits.from_params(p), self.fc.plant_airframe)

    def _on_request_data_stream(self, link, msg) -> None:
        ids = STREAM_GROUPS.get(msg.req_stream_id)
        if ids is None:
            return
        rate = msg.req_message_rate
        interval = 1.0 / rate if (msg.start_stop and rate > 0) else 0.0
        for mid in ids:
            self.set_interval(link, mid, interval)

    def _on_ftp(self, link, msg) -> None:
        """No MAVLink FTP: answer at once, so clients fall back to the parameter protocol."""
        payload = bytes(msg.payload)
        if len(payload) < 12 or msg.target_system not in (0, self.system_id):
            return
        seq = int.from_bytes(payload[0:2], "little")
        session, opcode = payload[2], payload[3]
        if opcode in (1, 2):  # TerminateSession, ResetSessions: nothing to end
            reply_op, size, data = FTP_ACK, 0, b""
        else:
            reply_op, size, data = FTP_NAK, 1, bytes([FTP_ERR_FILE_NOT_FOUND])
        out = bytearray(251)
        out[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        out[2], out[3], out[4], out[5] = session, reply_op, size, opcode
        out[12 : 12 + len(data)] = data
        reply = self._builder.file_transfer_protocol_encode(
            0, msg.get_srcSystem(), msg.get_srcComponent(), out
        )
        self.send(link, reply)

    _HANDLERS: ClassVar[dict] = {
        "HEARTBEAT": _on_heartbeat,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "FILE_TRANSFER_PROTOCOL": _on_ftp,
        "COMMAND_LONG": commands.on_command_long,
        "COMMAND_INT": commands.on_command_int,
        "SET_MODE": commands.on_set_mode,
        "MISSION_REQUEST_LIST": lambda v, link, m: v.missions.on_request_list(link, m),
        "MISSION_REQUEST_INT": lambda v, link, m: v.missions.on_request(link, m),
        "MISSION_REQUEST": lambda v, link, m: v.missions.on_request(link, m),
        "MISSION_COUNT": lambda v, link, m: v.missions.on_count(link, m),
        "MISSION_ITEM_INT": lambda v, link, m: v.missions.on_item(link, m),
        "MISSION_ITEM": lambda v, link, m: v.missions.on_item(link, m),
        "MISSION_CLEAR_ALL": lambda v, link, m: v.missions.on_clear_all(link, m),
        "MISSION_SET_CURRENT": lambda v, link, m: v.missions.on_set_current(link, m),
        "MISSION_WRITE_PARTIAL_LIST": lambda v, link, m: v.missions.on_write_partial(link, m),
        "MISSION_ACK": lambda v, link, m: v.missions.on_ack(link, m),
        "RC_CHANNELS_OVERRIDE": lambda v, link, m: v.pilot_link.on_override(link, m),
        "MANUAL_CONTROL": lambda v, link, m: v.pilot_link.on_manual_control(link, m),
        "SET_POSITION_TARGET_LOCAL_NED": setpoints.on_local_ned,
        "SET_POSITION_TARGET_GLOBAL_INT": setpoints.on_global_int,
        "SET_ATTITUDE_TARGET": setpoints.on_attitude_target,
    }
