"""A pilot's input over MAVLink: RC_CHANNELS_OVERRIDE and MANUAL_CONTROL, as ArduCopter takes them.

Both are taken only from the ground station SYSID_MYGCS names (255 by default) and count as
its heartbeat. RC_CHANNELS_OVERRIDE: channels 1-8 carry PWM, 65535 leaves a channel as it is
and 0 releases it; channels 9-18, 0 and 65535 leave it, 65534 releases it. MANUAL_CONTROL
(to this system): x, y, r in -1000..1000 and z in 0..1000 become the roll, pitch, throttle and
yaw channels as ``autopilot.pilot.PilotInput.manual`` maps them; INT16_MAX releases an axis,
and a frame with z < 0 is dropped, as ArduCopter drops it.

Time, on both clocks (as the GCS failsafe): an override not renewed within RC_OVERRIDE_TIME is
released; no pilot frame for RC_FS_TIMEOUT while flying runs the radio failsafe
(``FlightController.pilot_lost``), and a throttle below FS_THR_VALUE does at once. A clock
faster than real time does not make a ground station that sends on the wall clock look lost.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from quad_sitl.autopilot.pilot import N_CHANNELS

M = mavlink
PWM_RANGE = (800, 2200)  # µs: a held value outside this is refused
IGNORE_LOW, RELEASE_HIGH, IGNORE = 65535, 65534, 65535
AXIS_UNUSED = 32767  # INT16_MAX: MANUAL_CONTROL's "no value" for an axis


class PilotLink:
    """When pilot input last came, on both clocks, and what to do when it stops."""

    def __init__(self, vehicle) -> None:
        self.vehicle = vehicle
        self.last: tuple[float, float] | None = None  # (sim, wall) of the last pilot frame
        self.lost = False
        self.frames = 0  # pilot frames taken

    def _from_pilot(self, msg) -> bool:
        if self.vehicle.px4 is not None:
            return True  # PX4 takes manual control from any ground station (no SYSID_MYGCS)
        return msg.get_srcSystem() == self.vehicle.fc.params["SYSID_MYGCS"]

    def _taken(self) -> None:
        v = self.vehicle
        fc = v.fc
        self.frames += 1
        self.last = (fc.t, v.wall_clock())
        v.gcs_beat()  # ArduCopter counts pilot input from the ground station as its heartbeat
        pwm = fc.pilot.throttle_pwm(fc.params)
        if pwm is not None and pwm < fc.params["FS_THR_VALUE"]:
            # A throttle held below FS_THR_VALUE is a radio failsafe (a receiver's own signal).
            if not self.lost:
                self.lost = True
                fc.pilot_lost()
            return
        if self.lost:
            self.lost = False
            fc.pilot_regained()

    def _refuse(self, text: str) -> None:
        v = self.vehicle
        v.counters["rejected_pilot"] += 1
        v.statustext(text, "warning")

    def on_override(self, link, msg) -> None:
        if not self._from_pilot(msg):
            self._refuse(f"RC override from system {msg.get_srcSystem()} ignored: SYSID_MYGCS "
                         f"is {self.vehicle.fc.params['SYSID_MYGCS']}")  # fmt: skip
            return
        values: list[int | None] = []
        for i in range(1, 19):
            raw = getattr(msg, f"chan{i}_raw", 0)
            if i <= 8:
                v = None if raw == IGNORE else 0 if raw == 0 else raw
            else:
                v = None if raw in (0, IGNORE_LOW) else 0 if raw == RELEASE_HIGH else raw
            if v not in (None, 0) and not PWM_RANGE[0] <= v <= PWM_RANGE[1]:
                self._refuse(f"RC override refused: channel {i} PWM {v} outside "
                             f"{PWM_RANGE[0]}..{PWM_RANGE[1]}")  # fmt: skip
                return
            values.append(v)
        self.vehicle.fc.pilot.override(values[:N_CHANNELS])
        self._taken()

    def on_manual_control(self, link, msg) -> None:
        v = self.vehicle
        if msg.target != v.system_id:
            v.counters["ignored_target"] += 1
            return
        if not self._from_pilot(msg):
            self._refuse(f"MANUAL_CONTROL from system {msg.get_srcSystem()} ignored: SYSID_MYGCS"
                         f" is {v.fc.params['SYSID_MYGCS']}")  # fmt: skip
            return
        if msg.z < 0:
            self._refuse(f"MANUAL_CONTROL dropped: z {msg.z} < 0 (throttle is 0..1000)")
            return
        axes = {"x": msg.x, "y": msg.y, "z": msg.z, "r": msg.r}
        for name, value in axes.items():
            hi = 1000
            lo = 0 if name == "z" else -1000
            if value != AXIS_UNUSED and not lo <= value <= hi:
                self._refuse(f"MANUAL_CONTROL refused: {name} {value} outside {lo}..{hi}")
                return
        p = v.fc.params
        pilot = v.fc.pilot
        pilot.manual(*(0 if a == AXIS_UNUSED else a for a in (msg.x, msg.y, msg.z, msg.r)), p)
        release = [None] * N_CHANNELS
        mapped = {"y": p["RCMAP_ROLL"], "x": p["RCMAP_PITCH"], "z": p["RCMAP_THROTTLE"],
                  "r": p["RCMAP_YAW"]}  # fmt: skip
        for name, ch in mapped.items():
            if axes[name] == AXIS_UNUSED:
                release[ch - 1] = 0
        pilot.override(release)
        self._taken()

    def tick(self) -> None:
        """Release stale overrides; run the radio failsafe when input has stopped."""
        if self.last is None:
            return
        v = self.vehicle
        p = v.fc.params
        sim, wall = v.fc.t - self.last[0], v.wall_clock() - self.last[1]
        hold = p["RC_OVERRIDE_TIME"]
        if hold >= 0 and sim > hold and wall > hold and v.fc.pilot.active:
            v.fc.pilot.release()
        timeout = p["RC_FS_TIMEOUT"]
        if not self.lost and sim > timeout and wall > timeout:
            self.lost = True
            v.fc.pilot_lost()  # acts (once) if a mode the pilot flies is flying

    def rebooted(self) -> None:
        self.last = None
        self.lost = False
