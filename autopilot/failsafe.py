"""Failsafe events, as ArduCopter's ``ArduCopter/events.cpp`` and ``fence.cpp`` run them.

One flag per kind: the radio (the pilot's input lost), the ground station lost, the battery
(low, then critical), the fence (which of its kinds are breached). Each flag is set on its
event, which says one text and takes one action, and is cleared on the event's end, which
says one text. Between the two nothing is repeated: a later failsafe takes its own action
and does not re-run an earlier one's, and a mode chosen by the pilot or the ground station
during a failsafe stands.

What the vehicle does on an event, in ArduCopter's order:

1. landed (the land detector; in STABILIZE also the throttle at zero): disarm;
2. landing, and the battery failsafe has asked for a landing or more: keep landing;
3. landing, and FS_OPTIONS bit 8: keep landing;
4. the FS_OPTIONS bit for the mode (1 radio in AUTO, 2 GCS in AUTO, 4 radio in GUIDED,
   16 GCS while the pilot flies): carry on;
5. otherwise the action FS_THR_ENABLE, FS_GCS_ENABLE or BATT_FS_*_ACT names.

A switch to the mode already flown does nothing (an RTL is not restarted, so its climb
target is not taken again). HEARTBEAT's CRITICAL comes from ``any``: the radio, the ground
station or the battery, as ArduCopter's ``any_failsafe_triggered`` (the fence is not in it).
The texts are ArduCopter's, word for word, so that scripts written against it match.

Deciding that the ground station or the pilot is gone belongs to the link side (it knows
both clocks); this module only acts on the change.
"""

from __future__ import annotations

import enum
from typing import TYPE_CHECKING

from quad_sitl.autopilot.fence import ALT_MAX, CIRCLE, POLYGON
from quad_sitl.autopilot.mode import Mode

if TYPE_CHECKING:
    from quad_sitl.autopilot.flight import FlightController


class Action(enum.IntEnum):
    """ArduCopter's FailsafeAction, the values of BATT_FS_LOW_ACT and BATT_FS_CRT_ACT."""

    NONE = 0
    LAND = 1
    RTL = 2
    SMARTRTL = 3
    SMARTRTL_LAND = 4
    TERMINATE = 5
    AUTO_DO_LAND_START = 6
    BRAKE_LAND = 7


# FS_THR_ENABLE and FS_GCS_ENABLE to the action (2, "continue the mission", is RTL since 4.0).
LINK_ACTIONS = {
    1: Action.RTL,
    2: Action.RTL,
    3: Action.SMARTRTL,
    4: Action.SMARTRTL_LAND,
    5: Action.LAND,
    6: Action.AUTO_DO_LAND_START,
    7: Action.BRAKE_LAND,
}
# The battery failsafe acts again only for an action of this priority or higher (lower index).
BATTERY_PRIORITY = (
    Action.TERMINATE,
    Action.LAND,
    Action.RTL,
    Action.SMARTRTL_LAND,
    Action.SMARTRTL,
    Action.NONE,
)
LAND_PRIORITY = BATTERY_PRIORITY.index(Action.LAND)
# FENCE_ACTION to the mode it flies (SmartRTL's fall back to RTL and to LAND, as ArduCopter's
# do when SmartRTL cannot start; this vehicle has no SmartRTL).
FENCE_MODES = {1: Mode.RTL, 2: Mode.LAND, 3: Mode.RTL, 4: Mode.BRAKE, 5: Mode.LAND}
FENCE_NAMES = ((ALT_MAX, "Max Alt"), (CIRCLE, "Circle"), (POLYGON, "Polygon"))
FENCE_GIVE_UP_M = 100.0  # m outside the fence: land where it is (AC_FENCE_GIVE_UP_DISTANCE)
FENCE_ALT_BACKUP_M = (
    20.0  # m above a ceiling breach, a new breach (AC_FENCE_ALT_MAX_BACKUP_DISTANCE)
)
FENCE_CIRCLE_BACKUP_M = 20.0  # m beyond a circle breach, likewise
FENCE_RECOVERY_S = 10.0  # s a mode change during a breach holds the fence off (manual recovery)
# Which FS_OPTIONS bit lets which mode carry on.
RC_CONTINUE_IF_AUTO, GCS_CONTINUE_IF_AUTO, RC_CONTINUE_IF_GUIDED = 1, 2, 4
CONTINUE_IF_LANDING, GCS_CONTINUE_IF_PILOT_CONTROL = 8, 16
AUTOPILOT_MODES = (Mode.AUTO, Mode.GUIDED, Mode.RTL, Mode.LAND)  # ArduCopter's is_autopilot()


def fence_names(kinds: int) -> str:
    """ "Max Alt fence", "Max Alt and Circle fences", "Max Alt, Circle and Polygon fences", as
    ArduCopter 4.6.2 says them."""
    names = [name for bit, name in FENCE_NAMES if kinds & bit]
    if len(names) == 1:
        return names[0] + " fence"
    return ", ".join(names[:-1]) + " and " + names[-1] + " fences"


class Failsafes:
    """The flags, and what happens when one is set or cleared."""

    def __init__(self, fc: FlightController) -> None:
        self.fc = fc
        self.reset()

    def reset(self) -> None:
        """A boot: nothing has failed."""
        self.radio = False
        self.gcs = False
        self.battery = 0  # 0 none, 1 low, 2 critical: the stage acted on (it never clears)
        self._battery_priority = len(BATTERY_PRIORITY)  # of the last battery action taken
        self.fence = 0  # FENCE_TYPE bits breached now
        self._fence_alt_backup: float | None = None  # m above home: a new ceiling breach
        self._fence_circle_backup: float | None = None  # m from home: a new circle breach
        self._recovery_until: float | None = None  # s: fence breaches ignored until then

    @property
    def any(self) -> bool:
        """A failsafe is on: HEARTBEAT says CRITICAL (the fence is not counted, as in
        ArduCopter)."""
        return self.radio or self.gcs or self.battery > 0

    # --- the radio ----------------------------------------------------------------------

    def set_radio(self, lost: bool) -> None:
        """The pilot's input lost (True) or back (False); acts on a change only."""
        fc = self.fc
        p = fc.params
        if lost == self.radio or (lost and not p["FS_THR_ENABLE"]):
            return
        self.radio = lost
        if not lost:
            fc.event("warning", "Radio Failsafe Cleared")
            return
        action = LINK_ACTIONS.get(p["FS_THR_ENABLE"], Action.LAND)
        mode = fc.mode
        if self._should_disarm():
            self._announce("Radio", "Disarming")
            fc.disarm_by("Radio Failsafe")
            return
        if fc.current.landing_now and self._battery_landing():
            self._announce("Radio + Battery", "Continuing Landing")
            action = Action.LAND
        elif fc.current.landing_now and p["FS_OPTIONS"] & CONTINUE_IF_LANDING:
            self._announce("Radio", "Continuing Landing")
            action = Action.LAND
        elif mode is Mode.AUTO and p["FS_OPTIONS"] & RC_CONTINUE_IF_AUTO:
            self._announce("Radio", "Continuing Auto")
            return
        elif mode is Mode.GUIDED and p["FS_OPTIONS"] & RC_CONTINUE_IF_GUIDED:
            self._announce("Radio", "Continuing Guided Mode")
            return
        else:
            self._announce("Radio")
        self.act(action, "Radio Failsafe")

    # --- the ground station ---------------------------------------------------------------

    def set_gcs(self, lost: bool) -> None:
        """The ground station lost (True) or back (False); acts on a change only."""
        fc = self.fc
        p = fc.params
        if lost == self.gcs or (lost and not p["FS_GCS_ENABLE"]):
            return
        self.gcs = lost
        if not lost:
            fc.event("warning", "GCS Failsafe Cleared")
            return
        fc.pilot.release()  # ArduCopter clears the ground station's RC overrides
        action = LINK_ACTIONS.get(p["FS_GCS_ENABLE"], Action.RTL)
        options = p["FS_OPTIONS"]
        if not fc.armed:
            self._announce("GCS")
            return
        if self._should_disarm():
            self._announce("GCS", "Disarming")
            fc.disarm_by("GCS Failsafe")
            return
        if fc.current.landing_now and self._battery_landing():
            self._announce("GCS + Battery", "Continuing Landing")
            action = Action.LAND
        elif fc.current.landing_now and options & CONTINUE_IF_LANDING:
            self._announce("GCS", "Continuing Landing")
            action = Action.LAND
        elif fc.mode is Mode.AUTO and options & GCS_CONTINUE_IF_AUTO:
            self._announce("GCS", "Continuing Auto Mode")
            return
        elif options & GCS_CONTINUE_IF_PILOT_CONTROL and fc.mode not in AUTOPILOT_MODES:
            self._announce("GCS", "Continuing Pilot Control")
            return
        else:
            self._announce("GCS")
        self.act(action, "GCS Failsafe")

    # --- the battery ----------------------------------------------------------------------

    def set_battery(self, level: int, voltage: float, used_mah: float) -> None:
        """The monitor's stage now (0 fine, 1 low, 2 critical); acts when armed and the stage
        rises, as AP_BattMonitor's check_failsafes. The stage never falls back."""
        fc = self.fc
        if not fc.armed or level <= self.battery:
            return
        self.battery = level
        p = fc.params
        name, action = ("low", p["BATT_FS_LOW_ACT"]) if level == 1 else (
            "critical", p["BATT_FS_CRT_ACT"])  # fmt: skip
        fc.event("warning", f"Battery 1 is {name} {voltage:.2f}V used {used_mah:.0f} mAh")
        try:
            action = Action(action)
        except ValueError:
            action = Action.NONE
        priority = BATTERY_PRIORITY.index(action) if action in BATTERY_PRIORITY else 0
        if priority > self._battery_priority:
            return  # a stronger battery action was already taken
        self._battery_priority = priority
        if self._should_disarm():
            fc.disarm_by("Battery Failsafe")
            self._announce("Battery", "Disarming")
            return
        if fc.current.landing_now and p["FS_OPTIONS"] & CONTINUE_IF_LANDING and action:
            action = Action.LAND
            self._announce("Battery", "Continuing Landing")
        else:
            self._announce("Battery")
        self.act(action, "Battery Failsafe")

    @property
    def charge_state(self) -> str:
        """BATTERY_STATUS.charge_state's name, from the stage acted on."""
        return ("OK", "LOW", "CRITICAL")[self.battery]

    # --- the fence ------------------------------------------------------------------------

    def check_fence(self) -> None:
        """Each mode update: a new breach says which and runs FENCE_ACTION once; the breach
        ending says so. Breaching further (20 m above the ceiling, 20 m beyond the circle) is
        a new breach, as AC_Fence's backup fences."""
        fc = self.fc
        p = fc.params
        if not fc.fence.enabled(p):
            self.fence = 0
            return
        kinds, distance, height, radius = fc.fence.breaches(fc.state, fc.home, p)
        new = kinds & ~self.fence
        if kinds & ALT_MAX:
            if self._fence_alt_backup is not None and height >= self._fence_alt_backup:
                new |= ALT_MAX
            if new & ALT_MAX:
                self._fence_alt_backup = height + FENCE_ALT_BACKUP_M
        else:
            self._fence_alt_backup = None
        if kinds & CIRCLE:
            if self._fence_circle_backup is not None and radius >= self._fence_circle_backup:
                new |= CIRCLE
            if new & CIRCLE:
                self._fence_circle_backup = radius + FENCE_CIRCLE_BACKUP_M
        else:
            self._fence_circle_backup = None
        cleared = self.fence and not kinds
        self.fence = kinds
        if not fc.armed:
            return
        if self._recovery_until is not None:
            if fc.t < self._recovery_until:
                return
            self._recovery_until = None
        landed = fc.land.land_complete
        if cleared and not landed:
            fc.event("notice", "Fence breach cleared")
        if not new:
            return
        if not landed:
            fc.event("notice", f"{fence_names(new)} breached")
        action = p["FENCE_ACTION"]
        if action == 0:
            return
        throttle_zero = fc.throttle_zero and fc.current.manual_throttle
        if landed or (throttle_zero and not self.radio and not kinds & ALT_MAX):
            fc.disarm_by("Fence")
            return
        if distance > FENCE_GIVE_UP_M:
            fc.set_mode(Mode.LAND, "Fence breach")
            return
        mode = FENCE_MODES.get(action, Mode.RTL)
        ok, _ = fc.set_mode(mode, "Fence breach")
        if not ok:
            fc.set_mode(Mode.LAND, "Fence breach")

    def mode_changed(self) -> None:
        """A mode change during a breach is a pilot recovering (AC_Fence's manual recovery):
        the fence does not take over again for FENCE_RECOVERY_S."""
        if self.fence and self.fc.params["FENCE_ACTION"] != 0:
            self._recovery_until = self.fc.t + FENCE_RECOVERY_S
            self.fc.event("info", "Manual recovery started")

    # --- what the events share ------------------------------------------------------------

    def act(self, action: Action, reason: str) -> None:
        """ArduCopter's do_failsafe_action, with its fall-backs: a mode that cannot be
        entered gives way to LAND."""
        fc = self.fc
        if action is Action.NONE:
            return
        if action is Action.TERMINATE:
            fc.disarm_by(reason)
            return
        if action is Action.SMARTRTL:
            fc.event("warning", "SmartRTL Unavailable, Trying RTL Mode")
            action = Action.RTL
        elif action is Action.SMARTRTL_LAND:
            fc.event("warning", "SmartRTL Unavailable, Using Land Mode")
            action = Action.LAND
        elif action is Action.AUTO_DO_LAND_START:
            fc.event("warning", "Trying RTL Mode")
            action = Action.RTL
        mode = {Action.LAND: Mode.LAND, Action.RTL: Mode.RTL,
                Action.BRAKE_LAND: Mode.BRAKE}[action]  # fmt: skip
        ok, _ = fc.set_mode(mode, reason)
        if not ok and mode is not Mode.LAND:
            if mode is Mode.BRAKE:
                fc.event("warning", "Trying Land Mode")
            fc.set_mode(Mode.LAND, reason)

    def _announce(self, kind: str, doing: str | None = None) -> None:
        self.fc.event("warning", f"{kind} Failsafe" + (f" - {doing}" if doing else ""))

    def _should_disarm(self) -> bool:
        """ArduCopter's should_disarm_on_failsafe: landed, or in STABILIZE the throttle at
        zero."""
        fc = self.fc
        if fc.mode is Mode.STABILIZE and fc.throttle_zero:
            return True
        return fc.land.land_complete

    def _battery_landing(self) -> bool:
        """The battery failsafe has asked for a landing or for more."""
        return self.battery > 0 and self._battery_priority <= LAND_PRIORITY
