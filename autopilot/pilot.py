"""A pilot's sticks: RC channels (from RC_CHANNELS_OVERRIDE or MANUAL_CONTROL) to stick positions,
as ArduCopter maps them.

Channels carry PWM [µs]. RCMAP_ROLL, _PITCH, _THROTTLE and _YAW say which channel is which,
RCn_MIN, _MAX, _TRIM, _REVERSED and _DZ calibrate each, and FLTMODE_CH is the mode switch,
whose PWM bands pick FLTMODE1..6. MANUAL_CONTROL becomes channel values the way ArduCopter
turns it into an override: y to roll, x to pitch with forward stick as low PWM (nose down), z
(0..1000) to throttle, r to yaw.

Sticks are in ArduCopter's ``control_in`` sense: roll +1 rolls right, pitch +1 pulls back
(nose up), throttle 0..1, yaw +1 turns clockwise seen from above. ``mode_*`` turn them into
references in the paper's frame (nose up is -theta, a clockwise turn is -psi').

Nothing here reads a clock: the wire layer, which knows when frames arrived, says when input
is released or lost.
"""

from __future__ import annotations

from dataclasses import dataclass

N_CHANNELS = 16
MODE_BANDS = (1230, 1360, 1490, 1620, 1749)  # PWM: FLTMODE1 at or below the first, ...


@dataclass(frozen=True)
class Sticks:
    roll: float = 0.0  # -1..1, +1 rolls right
    pitch: float = 0.0  # -1..1, +1 pulls back (nose up)
    throttle: float = 0.0  # 0..1
    yaw: float = 0.0  # -1..1, +1 turns clockwise from above

    @property
    def centred(self) -> bool:
        """No roll, pitch or yaw asked (the throttle aside)."""
        return self.roll == 0.0 and self.pitch == 0.0 and self.yaw == 0.0


class PilotInput:
    """The channels a pilot holds now: PWM per channel (1-based), None where released."""

    def __init__(self) -> None:
        self.channels: list[int | None] = [None] * N_CHANNELS

    @property
    def active(self) -> bool:
        return any(c is not None for c in self.channels)

    def override(self, values: list[int | None]) -> None:
        """Hold ``values`` (PWM per channel from 1; None leaves a channel as it is, 0
        releases it), as RC_CHANNELS_OVERRIDE does once its ignore and release values are
        read (the wire layer's job)."""
        for i, v in enumerate(values[:N_CHANNELS]):
            if v is None:
                continue
            self.channels[i] = None if v == 0 else v

    def manual(self, x: float, y: float, z: float, r: float, p) -> None:
        """A MANUAL_CONTROL frame (x, y, r in -1000..1000, z in 0..1000) as the override it
        stands for, on the channels ``p``'s RCMAP names."""

        def pwm(ch: int, v: float) -> int:
            trim, lo, hi = (p[f"RC{ch}_TRIM"], p[f"RC{ch}_MIN"], p[f"RC{ch}_MAX"]) if ch <= 8 else (
                1500, 1000, 2000)  # fmt: skip
            return round(trim + v / 1000.0 * ((hi - trim) if v >= 0 else (trim - lo)))

        values: list[int | None] = [None] * N_CHANNELS
        roll, pitch = p["RCMAP_ROLL"], p["RCMAP_PITCH"]
        throttle, yaw = p["RCMAP_THROTTLE"], p["RCMAP_YAW"]
        values[roll - 1] = pwm(roll, y)
        values[pitch - 1] = pwm(pitch, -x)  # forward stick: low PWM, nose down
        values[yaw - 1] = pwm(yaw, r)
        lo, hi = (p[f"RC{throttle}_MIN"], p[f"RC{throttle}_MAX"]) if throttle <= 8 else (1000, 2000)
        values[throttle - 1] = round(lo + z / 1000.0 * (hi - lo))
        self.override(values)

    def release(self) -> None:
        self.channels = [None] * N_CHANNELS

    def sticks(self, p) -> Sticks | None:
        """The sticks under the calibration in ``p``, or None when none of the four main
        channels is held. A main channel not held rests where ArduPilot SITL's simulated
        radio rests it, centred; the throttle, which SITL rests at its minimum, rests here at
        mid-stick (hold height in ALT_HOLD), so that MAVProxy's ``rc 1 1600`` alone does not
        drop the vehicle."""
        roll, pitch = p["RCMAP_ROLL"], p["RCMAP_PITCH"]
        throttle, yaw = p["RCMAP_THROTTLE"], p["RCMAP_YAW"]
        if all(self.channels[c - 1] is None for c in (roll, pitch, throttle, yaw)):
            return None
        return Sticks(
            roll=self._centred(roll, p),
            pitch=self._centred(pitch, p),
            throttle=0.5 if self.channels[throttle - 1] is None else self._range(throttle, p),
            yaw=self._centred(yaw, p),
        )

    def throttle_pwm(self, p) -> int | None:
        return self.channels[p["RCMAP_THROTTLE"] - 1]

    def mode_slot(self, p) -> int | None:
        """FLTMODE1..6's index (1-6) the mode switch is at, or None without one."""
        ch = p["FLTMODE_CH"]
        if not ch or self.channels[ch - 1] is None:
            return None
        pwm = self.channels[ch - 1]
        return 1 + sum(1 for band in MODE_BANDS if pwm > band)

    def _calibration(self, ch: int, p) -> tuple[float, float, float, bool, float]:
        if ch > 8:  # channels 9-16 carry no calibration parameters here
            return 1000.0, 2000.0, 1500.0, False, 0.0
        return (p[f"RC{ch}_MIN"], p[f"RC{ch}_MAX"], p[f"RC{ch}_TRIM"], bool(p[f"RC{ch}_REVERSED"]),
                p[f"RC{ch}_DZ"])  # fmt: skip

    def _centred(self, ch: int, p) -> float:
        """-1..1 around the trim, with the dead zone (ArduPilot's pwm_to_angle)."""
        lo, hi, trim, reversed_, dz = self._calibration(ch, p)
        pwm = self.channels[ch - 1]
        if pwm is None:
            return 0.0
        if pwm > trim + dz:
            v = (pwm - trim - dz) / max(hi - trim - dz, 1.0)
        elif pwm < trim - dz:
            v = (pwm - trim + dz) / max(trim - dz - lo, 1.0)
        else:
            v = 0.0
        v = min(max(v, -1.0), 1.0)
        return -v if reversed_ else v

    def _range(self, ch: int, p) -> float:
        """0..1 from the minimum (ArduPilot's pwm_to_range, the throttle)."""
        lo, hi, _, reversed_, _ = self._calibration(ch, p)
        v = min(max((self.channels[ch - 1] - lo) / max(hi - lo, 1.0), 0.0), 1.0)
        return 1.0 - v if reversed_ else v
