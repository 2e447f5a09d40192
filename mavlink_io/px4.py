"""The PX4 personality (``quad-sitl run --autopilot px4``): the same vehicle as PX4 v1.16
speaks it.

The flight controller is shared: PX4's modes fly on the modes of ``autopilot/``
(``identity_px4.Px4Mode`` says which), and what PX4 does differently is here, on the wire and
around the modes:

- **Identity**: HEARTBEAT with MAV_AUTOPILOT_PX4, PX4's custom mode (main mode in byte 2,
  sub-mode in byte 3), its base-mode flags and its system status (UNINIT until the pre-arm
  checks pass, STANDBY, ACTIVE armed, CRITICAL armed in a failsafe); AUTOPILOT_VERSION with
  PX4's capabilities less what this vehicle does not do (FTP, flight termination).
- **Modes**: the vehicle boots in Hold; NAV_TAKEOFF is AUTO.TAKEOFF to MIS_TAKEOFF_ALT (param7
  is AMSL; NaN the default), then Hold; a landing disarms and goes to Hold; Mission on the
  ground takes off first (PX4 inserts the takeoff); the pilot's modes need pilot input.
- **Offboard**: the setpoints drive GUIDED only in OFFBOARD, and OFFBOARD is refused while
  armed unless they have been streaming within COM_OF_LOSS_T; losing them for COM_OF_LOSS_T
  runs COM_OBL_RC_ACT. Follow-me flies FOLLOW_TARGET's target.
- **PX4's failsafes**: offboard loss, manual-control loss (NAV_RCL_ACT), the battery's
  stages (COM_LOW_BAT_ACT) and the geofence's action (GF_ACTION), with PX4's hold of
  COM_FAIL_ACT_T before a Return or Land the pilot could take over; the data link's is
  the shared GCS failsafe, from NAV_DLL_ACT.
- **Texts**: the flight controller's events in PX4's words (``Px4.say``), sent only to the
  links where a ground station is, as PX4's STATUSTEXT stream does.
- **Parameters**: PX4's names (``autopilot/params_px4.py``) and the project's own, INT32 and
  REAL32 only, integers encoded bytewise (PX4's PARAM_ENCODE_BYTEWISE), and the list opened
  by ``_HASH_CHECK``, PX4's hash of every value, which lets a ground station keep a cache.
- **Missions** have no home at item 0: wire item k is the mission's item k + 1.

``docs/px4.md`` has the tour, and ``docs/compatibility.md`` the differences from PX4's own
SITL, flown side by side.
"""

from __future__ import annotations

import math
import re
from collections import deque
from typing import ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.mode import Mode
from quad_sitl.autopilot.params_px4 import derive
from quad_sitl.mavlink_io import commands, setpoints
from quad_sitl.mavlink_io.identity_px4 import (
    BY_CUSTOM,
    CUSTOM,
    HEALTHY_ABSENT,
    SENSORS_PRESENT,
    SHOWN_AS,
    Px4Mode,
    mode_title,
)
from quad_sitl.mavlink_io.params_px4_proto import Px4Params

M = mavlink
ACCEPTED, TEMP_REJECTED, DENIED = commands.ACCEPTED, commands.TEMP_REJECTED, commands.DENIED
FAILED = commands.FAILED
RC_LOSS_ACTIONS = {1: Px4Mode.HOLD, 2: Px4Mode.RTL, 3: Px4Mode.LAND}  # NAV_RCL_ACT
BATTERY_TEXTS = {1: "Low battery", 2: "Critical battery", 3: "Emergency battery level"}
TARGET_LOST_S = 2.5  # s without FOLLOW_TARGET: the target is not followed
GCS_SEEN_S = 2.5  # s: a link has a ground station while its heartbeats are this recent
TEXT_KEEP_S = 5.0  # s: a text held for a link without one goes out if it comes back by then
TEXTS_HELD = 50  # per link

# The flight controller's texts PX4 does not say (its mode changes are silent, and AUTO's
# item-by-item texts are ArduPilot's).
SILENT = ("Mode ", "Takeoff to ", "Manual recovery started", "Mission: ", "Reached command #",
          "Fence breach cleared")  # fmt: skip
MISSION_RTL = re.compile(r"Mission: \d+ RTL$")
# GF_ACTION: 1 a warning (nothing more), 2 Hold, 3 Return, 5 Land.
FENCE_ACTIONS = {2: Px4Mode.HOLD, 3: Px4Mode.RTL, 5: Px4Mode.LAND}
# COM_OBL_RC_ACT: 0-2 the pilot's modes, shown while the vehicle lands without pilot input
# (as PX4 SITL flies them); 3 Return, 4 Land, 5 Hold, 6 Terminate (Land: none here), 7 Disarm.
OFFBOARD_LOSS_SHOWN = {0: Px4Mode.POSCTL, 1: Px4Mode.ALTCTL, 2: Px4Mode.MANUAL}
OFFBOARD_LOSS = {3: Px4Mode.RTL, 4: Px4Mode.LAND, 5: Px4Mode.HOLD, 6: Px4Mode.LAND}
TAKEOFF_MIN_M = 0.5  # m: a NAV_TAKEOFF lower than this above the vehicle is "already higher"


class Px4:
    """The personality of one ``MavlinkVehicle``: its PX4 mode, the offboard signal and the
    texts. The vehicle calls ``update`` every GCS check (0.1 s) and after the flight
    controller's events."""

    def __init__(self, vehicle) -> None:
        self.v = vehicle
        self.params = Px4Params(vehicle)
        self.mode = Px4Mode.HOLD
        self._flies = Mode.GUIDED  # the flight controller's mode when ``mode`` was set
        self._signal: tuple[float, float] | None = None  # (sim, wall) of the last setpoint
        self._flying = False
        self._rtl_phase = ""
        self._pending_mission = False  # Mission on the ground: taking off to its first item
        self._armed = False
        self._gcs_lost = False  # COM_DL_LOSS_T without a ground station's heartbeat
        self._links: dict[int, tuple[float, float]] = {}  # link -> (sim, wall) of a GCS beat
        self._held: dict[int, deque] = {}  # link -> texts said while it had no GCS
        # a failsafe of PX4's own (offboard, manual control, battery, geofence) is flying its
        # action: HEARTBEAT says CRITICAL, and a mode asked for ends it
        self.failsafe = False
        self._intent = Px4Mode.HOLD  # the mode asked for before that failsafe
        self._delayed: tuple[Px4Mode, float] | None = None  # (action, sim s) after a Hold
        self._action: Px4Mode | None = None  # the failsafe's action, flying or held for
        self._after_landing = Px4Mode.HOLD  # the mode a landing's disarm ends in
        self.battery_stage = 0  # 0 fine, 1 low, 2 critical, 3 emergency (BAT_*_THR)
        self._rc_lost = False  # manual control lost (the pilot link's timeout)
        self._offboard_lost = False  # the offboard-loss failsafe ran for this silence
        self._target: tuple | None = None  # FOLLOW_TARGET: (north, east, (vn, ve), sim, wall)
        self._target_heading: float | None = None  # rad, NED: the way the target goes
        self.apply_params()
        self.boot()

    # --- state --------------------------------------------------------------------------

    def boot(self) -> None:
        """At start and after a reboot: Hold, on the ground."""
        fc = self.v.fc
        fc.set_mode(Mode.GUIDED)
        fc.events.clear()
        self._set(Px4Mode.HOLD)
        self._flying = False

    def apply_params(self) -> None:
        """The flight code's parameters from PX4's (``params_px4.derive``)."""
        fc = self.v.fc
        fc.params.update(derive(fc.params, 1000.0 * fc.sim.battery.spec.capacity_ah))

    def say_event(self, text: str, severity: str = "info") -> None:
        """One of PX4's event texts (a failsafe, a mode's stage, the land detector): each
        said, never thinned as a repeated refusal is (two failsafes in a wall second are
        both said)."""
        self.v.statustext(text, severity, repeat=True)

    def _set(self, mode: Px4Mode) -> None:
        self.mode = mode
        self._flies = self.v.fc.mode

    def sync(self) -> Px4Mode:
        """The PX4 mode now: the one asked for, unless the flight controller has since
        switched by itself (a failsafe, a landing), which shows as its PX4 equivalent."""
        fc = self.v.fc
        if fc.mode is not self._flies:
            self._set(SHOWN_AS[fc.mode])
        return self.mode

    def heartbeat_fields(self, booting: bool, snapshot) -> tuple[int, int, int]:
        """(base_mode, custom_mode, system_status) as PX4's HEARTBEAT stream makes them."""
        mode = self.sync()
        if booting:
            status = M.MAV_STATE_BOOT
        elif snapshot.armed:
            critical = snapshot.failsafe or self.failsafe
            status = M.MAV_STATE_CRITICAL if critical else M.MAV_STATE_ACTIVE
        else:
            ready = self.arm_refusal() is None
            status = M.MAV_STATE_STANDBY if ready else M.MAV_STATE_UNINIT
        return mode.base_mode(snapshot.armed), mode.custom_mode, status

    def arm_refusal(self) -> str | None:
        """Why PX4 would not arm in the mode now, or None: its canArm for the mode, which
        HEARTBEAT's STANDBY, SYS_STATUS's pre-arm bit and the arm command all read. Armed,
        it is still asked (PX4's pre-arm bit stays healthy in flight)."""
        mode = self.sync()
        # PX4's battery check: a critical pack or worse blocks every mode
        if (mode is Px4Mode.OFFBOARD and not self.offboard_signal()) or self.battery_stage >= 2:
            return "Resolve system health failures first"
        if mode.pilot and not self.v.fc.pilot.active:
            return "manual control lost"
        checks = self.v.fc.arm_checks()
        return checks[0].removeprefix("PreArm: ") if checks else None

    def pilot_input(self) -> bool:
        """Pilot input (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) arriving within COM_RC_LOSS_T."""
        pilot = self.v.pilot_link
        return pilot.last is not None and not pilot.lost

    def sensor_words(self) -> tuple[int, int, int]:
        """SYS_STATUS's (present, enabled, health) as PX4's stream fills them: the pilot's
        input present while it arrives and unhealthy when it does not (PX4's "No manual
        control input"), so always enabled; the battery unhealthy from its low stage on
        (PX4's warnings); the pre-arm bit healthy when ``arm_refusal`` is None."""
        present = SENSORS_PRESENT
        health = SENSORS_PRESENT | HEALTHY_ABSENT
        if self.pilot_input():
            present |= M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
            health |= M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        battery = M.MAV_SYS_STATUS_SENSOR_BATTERY
        if self.v.fc.params["BATT_MONITOR"]:
            present |= battery
        if self.battery_stage == 0:
            health |= battery
        if self.arm_refusal() is None:
            health |= M.MAV_SYS_STATUS_PREARM_CHECK
        enabled = present | M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        return present, enabled, health

    def update(self) -> None:
        """What PX4 does between messages: the data-link texts, the land detector's, the
        battery stages, manual-control loss, a failsafe's delayed action, the takeoff ending
        in Hold, Mission's inserted takeoff, Hold after a landing, Return's stage texts,
        follow-me, the offboard loss."""
        v = self.v
        fc = v.fc
        self._check_link()
        self._land_detector()
        self._battery()
        self._manual_control()
        self._delayed_action()
        mode = self.sync()
        flying = fc.flying
        if mode is Px4Mode.TAKEOFF and flying and fc.landed_state.value != "takeoff":
            self._set(Px4Mode.HOLD)
        if self._pending_mission:
            if mode is not Px4Mode.MISSION or fc.mode is not Mode.GUIDED or not fc.armed:
                self._pending_mission = False
            elif flying and fc.landed_state.value != "takeoff":
                self._pending_mission = False
                fc.mission.restart()
                if not self._enter(Px4Mode.MISSION):
                    self._set(Px4Mode.HOLD)
        disarmed_now, self._armed = self._armed and not fc.armed, fc.armed
        if not fc.armed and self.failsafe:
            self.failsafe = False  # disarmed: the failsafe is over, the mode asked for is back
            self._enter(self._intent)
            return
        if disarmed_now and mode in (Px4Mode.LAND, Px4Mode.RTL):
            # PX4 goes to Hold after a landing disarms; after a mission's RTL, to Mission
            self._enter(self._after_landing)
            self._after_landing = Px4Mode.HOLD
            return
        if mode is Px4Mode.RTL:
            phase = fc.current.phase
            if phase == "land" and self._rtl_phase != "land":
                self.say_event("RTL: land at destination", "info")
            self._rtl_phase = phase
        else:
            self._rtl_phase = ""
        if mode is Px4Mode.FOLLOW:
            self._follow()
        wants_offboard = mode is Px4Mode.OFFBOARD or (self.failsafe and
                                                      self._intent is Px4Mode.OFFBOARD)  # fmt: skip
        if wants_offboard and fc.armed and not self._offboard_lost and not self.offboard_signal():
            if self.failsafe and self._action in (Px4Mode.RTL, Px4Mode.LAND):
                self._offboard_lost = True  # a lesser action than the one flying: nothing new
            else:
                self._offboard_loss()

    def on_follow_target(self, link, msg) -> None:
        """FOLLOW_TARGET: where the target is (lat, lon, AMSL alt) and goes (NED m/s)."""
        if not (msg.est_capabilities & 1) or not all(
                math.isfinite(x) for x in (msg.lat, msg.lon)):  # fmt: skip
            return
        v = self.v
        north, east, _ = v.home.ned(msg.lat * 1e-7, msg.lon * 1e-7, v.home.alt)
        vel = tuple(float(x) if math.isfinite(x) else 0.0 for x in msg.vel[:2])
        if not msg.est_capabilities & 2:
            vel = (0.0, 0.0)
        self._target = (north, east, vel, v.fc.t, v.wall_clock())

    def _follow(self) -> None:
        """AUTO.FOLLOW_TARGET: FLW_TGT_DST from the target at FLW_TGT_FA from its heading
        (the direction it moves; held while it stands), FLW_TGT_HT above home, facing it,
        at its velocity. A target silent for TARGET_LOST_S is not followed: the vehicle
        stops where it is (GUIDED's timeout)."""
        fc = self.v.fc
        if self._target is None or not fc.flying:
            return
        north, east, (vn, ve), sim, wall = self._target
        age = fc.t - sim
        if age > TARGET_LOST_S and self.v.wall_clock() - wall > TARGET_LOST_S:
            return
        p = fc.params
        north, east = north + vn * age, east + ve * age  # where it is now, at its speed
        x = fc.state
        if math.hypot(vn, ve) > 0.3:
            self._target_heading = math.atan2(ve, vn)
        elif self._target_heading is None:
            self._target_heading = math.atan2(east - (-x[1]), north - x[0])
        angle = self._target_heading + math.radians(p["FLW_TGT_FA"])
        n = north + p["FLW_TGT_DST"] * math.cos(angle)
        e = east + p["FLW_TGT_DST"] * math.sin(angle)
        face = math.atan2(east - (-x[1]), north - x[0])  # NED yaw toward the target
        position = (n, -e, fc.home[2] + p["FLW_TGT_HT"])
        fc.guided.set_target(position, (vn, -ve, 0.0), None, -face)

    def _offboard_loss(self) -> None:
        """COM_OBL_RC_ACT, as PX4 runs it without pilot input: Position, Altitude and Manual
        show as those modes, CRITICAL, while the vehicle descends and lands (PX4 SITL does
        so); Return, Land and Hold fly those; Disarm disarms."""
        v, fc = self.v, self.v.fc
        self.say_event("Failsafe activated", "critical")
        if not self.failsafe:
            self._intent = self.sync()
        self.failsafe, self._offboard_lost, self._delayed = True, True, None
        action = fc.params["COM_OBL_RC_ACT"]
        if action == 7:
            fc.disarm_by("Offboard loss")
        elif action in OFFBOARD_LOSS_SHOWN:
            ok, _ = fc.set_mode(Mode.LAND, "Offboard loss")
            if ok:
                self.mode, self._flies = OFFBOARD_LOSS_SHOWN[action], Mode.LAND
                v.state_changed()
        else:
            self._act(OFFBOARD_LOSS[action])

    # --- the ground station -----------------------------------------------------------

    def gcs_heartbeat(self, link) -> None:
        """A ground station's heartbeat on ``link``: the texts held for it while it had none,
        if under TEXT_KEEP_S old (simulated), go out first (as PX4's STATUSTEXT stream
        delivers its log queue to a ground station that comes back)."""
        i = self.v.link_index(link)
        was = self._connected(i)
        fc, wall = self.v.fc, self.v.wall_clock()
        self._links[i] = (fc.t, wall)
        held = self._held.pop(i, None)
        if not was and held:
            for sim, _, msg in held:
                if fc.t - sim <= TEXT_KEEP_S:  # by the vehicle's clock, as PX4's log queue
                    self.v.send(link, msg)

    def _connected(self, i: int) -> bool:
        """A ground station heartbeat on link ``i`` within GCS_SEEN_S, on either clock."""
        last = self._links.get(i)
        if last is None:
            return False
        return (self.v.fc.t - last[0] <= GCS_SEEN_S
                or self.v.wall_clock() - last[1] <= GCS_SEEN_S)  # fmt: skip

    def deliver(self, msg) -> None:
        """A STATUSTEXT for every link: sent where a ground station is, held elsewhere."""
        v = self.v
        for i, link in enumerate(v.links):
            if self._connected(i):
                v.send(link, msg)
            else:
                self._held.setdefault(i, deque(maxlen=TEXTS_HELD)).append(
                    (v.fc.t, v.wall_clock(), msg)
                )

    def _check_link(self) -> None:
        """PX4's data-link texts: lost after COM_DL_LOSS_T without a ground station's
        heartbeat (both clocks, as the GCS failsafe counts it), and regained."""
        v = self.v
        last = v._gcs_last
        if last is None:
            return
        timeout = v.fc.params["COM_DL_LOSS_T"]
        lost = v.fc.t - last[0] > timeout and v.wall_clock() - last[1] > timeout
        if lost != self._gcs_lost:
            self._gcs_lost = lost
            self.say_event("Connection to ground station lost" if lost else
                         "GCS connection regained", "info")  # fmt: skip

    def _land_detector(self) -> None:
        """PX4's texts of the land detector's changes."""
        flying = self.v.fc.flying
        if flying != self._flying:
            self._flying = flying
            self.say_event("Takeoff detected" if flying else "Landing detected", "info")

    def offboard_signal(self) -> bool:
        """Setpoints within COM_OF_LOSS_T, on both clocks (at --speedup 10 a client
        streaming at 10 Hz of the wall is not late by the simulation's)."""
        if self._signal is None:
            return False
        timeout = self.v.fc.params["COM_OF_LOSS_T"]
        sim, wall = self._signal
        return self.v.fc.t - sim <= timeout or self.v.wall_clock() - wall <= timeout

    def rebooted(self) -> None:
        self._signal = None
        self._pending_mission = False
        self.boot()

    # --- texts --------------------------------------------------------------------------

    def say(self, event) -> tuple[str, str] | None:
        """The flight controller's event as PX4 says it (text, severity), or None where PX4
        says nothing (its mode changes are silent)."""
        text, fc = event.text, self.v.fc
        if MISSION_RTL.match(text):  # PX4 flies a mission's RTL item in Return, its end
            fc.mission.complete = True
            self.rtl()
            self._after_landing = Px4Mode.MISSION  # and shows Mission again once landed
            return None
        if text.startswith(SILENT) or text.endswith(" Cleared"):
            return None
        if text == "Mission complete":
            return ("Mission finished, " + ("loitering" if fc.flying else "landed"), "info")
        if text == "Arming motors":
            return "Armed by external command", "info"
        if text == "Disarming motors":
            self._land_detector()  # PX4 detects the landing, then disarms
            why = fc.last_disarm
            reason = {"landed": "landing", "DISARM_DELAY": "auto preflight disarming",
                      "command": "external command"}.get(why, "failsafe")  # fmt: skip
            return f"Disarmed by {reason}", "info"
        if "Failsafe" in text or text.startswith("Trying ") or "Unavailable" in text:
            return ("Failsafe activated", "critical") if "Disarming" not in text else None
        if text.endswith("breached"):
            if text.startswith("Max Alt"):
                said = "Geofence: exceeding maximum altitude above Home"
            elif text.startswith("Circle"):
                said = "Geofence: exceeding maximum distance to Home"
            else:
                said = "Geofence: approaching or outside geofence"
            self.say_event(said, "critical")
            self._fence_breached()
            return None
        return text, event.severity

    # --- PX4's own failsafes -----------------------------------------------------------

    def _fence_breached(self) -> None:
        """GF_ACTION on a new breach, as PX4's failsafe framework runs it: a warning says
        nothing more; Hold holds at once; Return and Land first hold for COM_FAIL_ACT_T, in
        which a mode asked for takes over, then fly."""
        fc = self.v.fc
        action = FENCE_ACTIONS.get(fc.params["GF_ACTION"])
        if action is None or not fc.armed or not fc.flying:
            return
        if not self.failsafe:
            self._intent = self.sync()
        self.failsafe = True
        self._delayed_failsafe(action)

    def _delayed_failsafe(self, action: Px4Mode) -> None:
        """A failsafe's action as PX4's framework takes it where the user may take over:
        Hold at once, or first Hold for COM_FAIL_ACT_T and then the action."""
        fc = self.v.fc
        delay = fc.params["COM_FAIL_ACT_T"]
        if action is Px4Mode.HOLD or delay <= 0.1:
            self.say_event("Failsafe activated", "critical")
            self._act(action)
            return
        self.say_event(f"Failsafe activated: entering Hold for {round(delay)} seconds",
                          "critical")  # fmt: skip
        self._enter(Px4Mode.HOLD)
        self._delayed = (action, fc.t + delay)
        self._action = action  # what it flies once the hold is over

    def _battery(self) -> None:
        """PX4's battery stages, on the fraction of the pack left: below BAT_LOW_THR "Low
        battery" (a warning), BAT_CRIT_THR "Critical battery" and COM_LOW_BAT_ACT (2 Land,
        3 Return; each held COM_FAIL_ACT_T first), BAT_EMERGEN_THR "Emergency battery level"
        and Land at once (action 2 and 3). Each stage is said once: the pack does not
        recharge on the ground (PX4 SITL's simulated one refills at the disarm)."""
        fc = self.v.fc
        if not fc.armed:
            return
        p = fc.params
        left = self.battery_left()
        stage = next((i for i, name in ((3, "BAT_EMERGEN_THR"), (2, "BAT_CRIT_THR"),
                                        (1, "BAT_LOW_THR")) if left < p[name]), 0)  # fmt: skip
        if stage <= self.battery_stage:
            return
        self.battery_stage = stage
        action = p["COM_LOW_BAT_ACT"]
        self.say_event(BATTERY_TEXTS[stage], "emergency" if stage > 1 else "warning")
        if stage == 1 or action == 0 or not fc.flying:
            self.say_event("Failsafe activated", "critical")  # PX4 says a warning so too
            return
        if not self.failsafe:
            self._intent = self.sync()
        self.failsafe = True
        if stage == 3:  # emergency: land now, whatever was held
            self._delayed = None
            self.say_event("Failsafe activated", "critical")
            self._act(Px4Mode.LAND)
            return
        self._delayed_failsafe(Px4Mode.RTL if action in (1, 3) else Px4Mode.LAND)

    def _manual_control(self) -> None:
        """Manual control (MANUAL_CONTROL or RC_CHANNELS_OVERRIDE, PX4's joystick) silent for
        COM_RC_LOSS_T: NAV_RCL_ACT as PX4's framework takes it, in any mode (COM_RCL_EXCEPT
        0): Hold at once, Return or Land after COM_FAIL_ACT_T in Hold."""
        lost = self.v.pilot_link.lost
        if lost == self._rc_lost:
            return
        self._rc_lost = lost
        fc = self.v.fc
        action = RC_LOSS_ACTIONS.get(fc.params["NAV_RCL_ACT"])
        if not lost or action is None or not (fc.armed and fc.flying):
            return
        if not self.failsafe:
            self._intent = self.sync()
        self.failsafe = True
        self._delayed_failsafe(action)

    def battery_left(self) -> float:
        """The fraction of the pack left: of BAT1_CAPACITY, or of the simulated pack's."""
        fc = self.v.fc
        capacity = fc.params["BAT1_CAPACITY"]
        b = fc.sim.battery
        if capacity <= 0:
            capacity = 1000.0 * b.spec.capacity_ah
        return 1.0 - 1000.0 * b.used_ah / capacity if capacity > 0 else 1.0

    def charge_state(self) -> int:
        """BATTERY_STATUS.charge_state from the stage: OK, LOW, CRITICAL, EMERGENCY."""
        return (M.MAV_BATTERY_CHARGE_STATE_OK, M.MAV_BATTERY_CHARGE_STATE_LOW,
                M.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                M.MAV_BATTERY_CHARGE_STATE_EMERGENCY)[self.battery_stage]  # fmt: skip

    def _act(self, mode: Px4Mode) -> None:
        self._action = mode
        if mode is Px4Mode.RTL:
            self.rtl(said=False)
        elif mode is Px4Mode.LAND:
            self._enter(Px4Mode.LAND)
        else:
            self._enter(mode)

    def _delayed_action(self) -> None:
        """The action of a failsafe held in Hold for COM_FAIL_ACT_T, when its time comes."""
        if self._delayed is None:
            return
        action, when = self._delayed
        if not self.failsafe or not self.v.fc.armed:
            self._delayed = None
        elif self.v.fc.t >= when:
            self._delayed = None
            self.say_event("Failsafe activated", "critical")
            self._act(action)

    # --- modes --------------------------------------------------------------------------

    def _enter(self, mode: Px4Mode) -> bool:
        """Fly ``mode``; False if its flight-controller mode refused."""
        fc = self.v.fc
        if fc.mode is mode.flies:
            if mode in (Px4Mode.HOLD, Px4Mode.READY, Px4Mode.OFFBOARD) and fc.mode is Mode.GUIDED:
                fc.current.hold_or_idle()
            ok = True
        else:
            ok, _ = fc.set_mode(mode.flies)
            if ok and mode in (Px4Mode.HOLD, Px4Mode.READY):
                fc.current.hold_or_idle()
        if ok:
            self._set(mode)
            self.v.state_changed()
        return ok

    def set_mode(self, base_mode: int, custom_mode: int) -> tuple[int, str | None]:
        """SET_MODE and DO_SET_MODE as PX4 reads them: the custom mode's main and sub-mode."""
        if not base_mode & CUSTOM:
            return DENIED, "Only custom (PX4) modes are supported"
        mode = BY_CUSTOM.get(custom_mode)
        if mode is None:
            return DENIED, f"Switching to {mode_title(custom_mode)} is not supported here"
        return self.request(mode)

    def request(self, mode: Px4Mode) -> tuple[int, str | None]:
        """A mode asked for by a ground station: PX4's requirements, then the switch."""
        fc = self.v.fc
        self.failsafe = False  # a mode asked for ends PX4's failsafe
        self._after_landing = Px4Mode.HOLD
        if mode is self.sync() and mode not in (Px4Mode.TAKEOFF,):
            return ACCEPTED, None
        if mode.pilot and not fc.pilot.active:
            return self._refused(mode)
        if mode is Px4Mode.FOLLOW and not (fc.armed and fc.flying):
            return self._refused(mode)
        if mode is Px4Mode.FOLLOW:
            self._target_heading = None
        if mode is Px4Mode.OFFBOARD and fc.armed and not self.offboard_signal():
            return self._refused(mode)
        if mode is Px4Mode.MISSION:
            if not fc.mission.items:
                return self._refused(mode)
            return self.start_mission()
        if mode is Px4Mode.TAKEOFF:
            return self.takeoff(math.nan)
        if mode is Px4Mode.RTL:
            return self.rtl()
        if mode is Px4Mode.LAND:
            return self.land()
        return (ACCEPTED, None) if self._enter(mode) else self._refused(mode)

    def _refused(self, mode: Px4Mode) -> tuple[int, None]:
        """PX4's refusal of a mode whose requirements are not met: said as critical."""
        self.v.statustext(f"Switching to {mode.title} is currently not available", "critical")
        return TEMP_REJECTED, None

    def start_mission(self) -> tuple[int, str | None]:
        """Mission: flown from its current item; on the ground and armed, a takeoff first,
        to MIS_TAKEOFF_ALT or the first item's height if higher, as PX4 inserts one."""
        fc = self.v.fc
        if fc.armed and not fc.flying:
            first = fc.mission.item(1) if fc.mission.items else None
            if first is not None and first.command != M.MAV_CMD_NAV_TAKEOFF:
                altitude = max(fc.params["MIS_TAKEOFF_ALT"], _item_height(self.v, first))
                if not self._enter(Px4Mode.TAKEOFF):
                    return self._refused(Px4Mode.MISSION)
                ok, why = fc.guided.takeoff(altitude)
                if not ok:
                    return TEMP_REJECTED, why
                self.say_event("Executing Mission", "info")
                self.say_event(f"Climb to {altitude:.1f} meters above home", "info")
                self._set(Px4Mode.MISSION)
                self._pending_mission = True
                self.v.state_changed()
                return ACCEPTED, None
        if not self._enter(Px4Mode.MISSION):
            return self._refused(Px4Mode.MISSION)
        self.say_event("Executing Mission", "info")
        return ACCEPTED, None

    def takeoff(self, altitude_amsl: float) -> tuple[int, str | None]:
        """AUTO.TAKEOFF: to ``altitude_amsl`` [m] (NaN: MIS_TAKEOFF_ALT above home)."""
        v, fc = self.v, self.v.fc
        if math.isnan(altitude_amsl):
            rel = fc.params["MIS_TAKEOFF_ALT"]
            self.say_event(f"Using default takeoff altitude: {rel:.1f} m", "info")
        else:
            rel = altitude_amsl - (v.home.alt + fc.home[2])
        if not self._enter(Px4Mode.TAKEOFF):
            return self._refused(Px4Mode.TAKEOFF)
        if not fc.armed or fc.flying:
            return ACCEPTED, None  # taken off when armed, or held where it flies
        if rel - fc.state[2] < TAKEOFF_MIN_M:
            v.statustext("Already higher than takeoff altitude", "critical")
            return ACCEPTED, None
        ok, why = fc.guided.takeoff(max(rel, 0.5))
        return (ACCEPTED, None) if ok else (TEMP_REJECTED, why)

    def land(self) -> tuple[int, str | None]:
        fc = self.v.fc
        if not self._enter(Px4Mode.LAND):
            return self._refused(Px4Mode.LAND)
        if fc.flying:
            self.say_event("Landing at current position", "info")
        return ACCEPTED, None

    def rtl(self, said: bool = True) -> tuple[int, str | None]:
        """Return; ``said``: "Returning to launch", as PX4's commander says for a command
        (a failsafe's Return says only the failsafe)."""
        v, fc = self.v, self.v.fc
        if not self._enter(Px4Mode.RTL):
            return self._refused(Px4Mode.RTL)
        if said:
            self.say_event("Returning to launch", "info")
        if fc.flying and fc.mode is Mode.RTL:
            x = fc.state
            d = math.hypot(x[0] - fc.home[0], x[1] - fc.home[1])
            fc.current.return_at(fc.home[2] + return_height(d, x[2] - fc.home[2], fc.params))
        if fc.flying:
            top = fc.ref.z - fc.home[2]
            self.say_event(f"RTL: start return at {v.home.alt + fc.home[2] + top:.0f} m "
                         f"({top:.0f} m above destination)", "info")  # fmt: skip
        return ACCEPTED, None

    def armed_now(self) -> None:
        """After an arm: AUTO.TAKEOFF or Mission waiting on the ground go."""
        fc = self.v.fc
        if self.mode is Px4Mode.TAKEOFF and not fc.flying:
            fc.guided.takeoff(max(fc.params["MIS_TAKEOFF_ALT"], 0.5))

    # --- commands and setpoints ---------------------------------------------------------

    def on_command(self, cmd) -> tuple[int, str | None] | None:
        """PX4's reading of ``cmd`` where it differs from ArduCopter's; None: the shared one."""
        v, fc = self.v, self.v.fc
        c = cmd.command
        if not cmd.is_int:
            cmd.frame = M.MAV_FRAME_GLOBAL  # PX4 reads COMMAND_LONG's altitudes as AMSL
        if c == M.MAV_CMD_DO_SET_MODE:
            if not math.isfinite(cmd.p[0]) or not math.isfinite(cmd.p[1]):
                return DENIED, "Mode: base and custom mode must be numbers"
            sub = int(cmd.p[2]) if math.isfinite(cmd.p[2]) else 0
            return self.set_mode(int(cmd.p[0]), (int(cmd.p[1]) << 16) | (sub << 24))
        if c == M.MAV_CMD_NAV_TAKEOFF:
            alt = cmd.p[6]
            if cmd.is_int and cmd.frame in commands.GLOBAL_FRAMES_RELATIVE and math.isfinite(alt):
                alt += v.home.alt + fc.home[2]
            return self.takeoff(alt)
        if c == M.MAV_CMD_NAV_LAND:
            return self.land()
        if c == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.rtl()
        if c == M.MAV_CMD_MISSION_START:
            if not fc.mission.items:
                return self._refused(Px4Mode.MISSION)
            return self.start_mission()
        if c == M.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(cmd)
        if c == M.MAV_CMD_DO_REPOSITION and fc.flying:
            return self._reposition(cmd)
        return None

    def _reposition(self, cmd) -> tuple[int, str | None] | None:
        """PX4 flies a reposition in Hold, from any mode, unless its target is outside the
        geofence: then it says so and stays (the command was accepted)."""
        v, fc = self.v, self.v.fc
        lat, lon, alt = cmd.p[4], cmd.p[5], cmd.p[6]
        if all(math.isfinite(x) for x in (lat, lon, alt)) and fc.fence.enabled(fc.params):
            if cmd.is_int and cmd.frame in commands.GLOBAL_FRAMES_RELATIVE:
                alt += v.home.alt + fc.home[2]
            target = v.home.to_local(lat, lon, alt) if (lat, lon) != (0.0, 0.0) else None
            if target is not None and fc.fence.breached(target, fc.home, fc.params):
                v.statustext("Reposition is outside geofence", "critical")
                return ACCEPTED, None
        if self.mode is not Px4Mode.HOLD:
            self._enter(Px4Mode.HOLD)
        return None  # flown by the shared handler, in Hold's GUIDED

    def _arm_disarm(self, cmd) -> tuple[int, str | None]:
        fc = self.v.fc
        arm, code = cmd.p[0], cmd.p[1]
        if not math.isfinite(arm) or arm not in (0.0, 1.0):
            return DENIED, "Arm: param1 must be 1 (arm) or 0 (disarm)"
        force = math.isfinite(code) and round(code) == commands.FORCE_CODE  # MAVSDK sends NaN
        if arm == 1.0:
            if fc.armed:
                return ACCEPTED, None
            why = None if force else self.arm_refusal()
            if why is None and not force and not fc.on_ground:
                why = "vehicle is not on the ground"
            if why is None:
                ok, why = fc.arm(True)
                why = None if ok else why
            if why is not None:
                self.v.statustext(f"Arming denied: {why}", "critical")
                return FAILED, None
            self.armed_now()
            return ACCEPTED, None
        if not fc.armed:
            return ACCEPTED, None
        fc.last_disarm = "command"
        ok, why = fc.disarm(force)
        if not ok:
            return TEMP_REJECTED, "Disarming denied: not landed"
        return ACCEPTED, None

    def setpoint(self, handler, link, msg) -> None:
        """A setpoint: the offboard signal (PX4 counts it in any mode), flown in OFFBOARD.
        A SET_POSITION_TARGET_* is read first as PX4's receiver reads it: one that ignores
        position, velocity and acceleration alike is "invalid", no signal; a force
        setpoint, or a local one in a frame other than LOCAL_NED and BODY_NED, is refused in
        PX4's words (the shared rules, ``setpoints.pattern``, then fly the rest)."""
        if msg.get_type() != "SET_ATTITUDE_TARGET":
            mask = msg.type_mask
            kind = msg.get_type()
            if mask & setpoints.POS_IGNORE and mask & setpoints.VEL_IGNORE and (
                    mask & setpoints.ACC_IGNORE):  # fmt: skip
                self.v.counters["rejected_setpoints"] += 1
                self.v.statustext(f"{kind} invalid", "critical")  # once a wall second
                return
            if not mask & setpoints.ACC_IGNORE and mask & setpoints.FORCE:
                self.v.statustext(f"{kind} force not supported", "critical")
                return
            if kind == "SET_POSITION_TARGET_LOCAL_NED" and msg.coordinate_frame not in (
                    M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED):  # fmt: skip
                self.v.statustext(f"{kind} coordinate frame {msg.coordinate_frame} unsupported",
                                  "critical")  # fmt: skip
                return
        self._signal = (self.v.fc.t, self.v.wall_clock())
        self._offboard_lost = False
        if self.sync() is Px4Mode.OFFBOARD:
            handler(self.v, link, msg)

    # The messages PX4 handles its own way (the vehicle's own handlers take the rest).
    HANDLERS: ClassVar[dict] = {
        "PARAM_REQUEST_LIST": lambda v, link, m: v.px4.params.on_param_request_list(link, m),
        "PARAM_REQUEST_READ": lambda v, link, m: v.px4.params.on_param_request_read(link, m),
        "PARAM_SET": lambda v, link, m: v.px4.params.on_param_set(link, m),
        "SET_POSITION_TARGET_LOCAL_NED":
            lambda v, link, m: v.px4.setpoint(setpoints.on_local_ned, link, m),
        "SET_POSITION_TARGET_GLOBAL_INT":
            lambda v, link, m: v.px4.setpoint(setpoints.on_global_int, link, m),
        "FOLLOW_TARGET": lambda v, link, m: v.px4.on_follow_target(link, m),
        "SET_ATTITUDE_TARGET":
            lambda v, link, m: v.px4.setpoint(setpoints.on_attitude_target, link, m),
    }  # fmt: skip


def return_height(distance: float, height: float, p) -> float:
    """The height above home [m] Return flies back at, ``distance`` [m] from home at
    ``height`` [m] (PX4's rule for a multicopter): RTL_RETURN_ALT, but within RTL_MIN_DIST of
    home only as high as the cone of RTL_CONE_ANG needs (and twice NAV_ACC_RAD at least, or
    twice the distance inside NAV_ACC_RAD); never a descent, never above RTL_RETURN_ALT
    unless already higher."""
    top, acc = p["RTL_RETURN_ALT"], p["NAV_ACC_RAD"]
    if p["RTL_CONE_ANG"] <= 0:
        return max(height, top)
    if distance <= acc:
        want = 2.0 * distance
    else:
        want = top
        if distance <= p["RTL_MIN_DIST"]:
            cone = math.radians(min(max(p["RTL_CONE_ANG"], 1), 89))
            want = min(distance / math.tan(cone), top)
        want = max(want, 2.0 * acc)
    return height if want < height else min(want, top)


def _item_height(vehicle, item) -> float:
    """A mission item's height above home [m], from its frame."""
    if item.frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
        return item.z - vehicle.home.alt
    return item.z
