"""The manual modes' tracking, measured through the in-memory MAVLink vehicle (the harness
of ``tests/``): what docs/guided.md reports. From the repository:
``python examples/pilot_modes.py``.
"""

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.mavlink_harness import Harness
from tests.test_pilot import hold


def flying(mode: int) -> Harness:
    h = Harness()
    h.take_off(10.0)
    h.command(176, 1, mode)
    hold(h, 1.0)
    return h


def main() -> None:
    h = Harness({"FLTMODE6": 0})  # STABILIZE from the mode switch, then a throttle takeoff
    hold(h, 0.2, ch5=1900, throttle=1000)
    h.command(400, 1)
    hold(h, 3.0, throttle=1700)
    hold(h, 2.0, throttle=1700, roll=2000)
    print(f"STABILIZE  full roll stick: {math.degrees(h.fc.state[3]):.2f} deg (ANGLE_MAX 30)")
    hold(h, 2.0, throttle=1700, roll=1750)
    print(f"STABILIZE  3/4 roll stick: {math.degrees(h.fc.state[3]):.2f} deg (15 less RC1_DZ)")
    h = flying(2)
    hold(h, 4.0, throttle=2000)
    print(f"ALT_HOLD   full throttle: climb {h.fc.state[8]:.4f} m/s (PILOT_SPEED_UP 2.5)")
    hold(h, 4.0, throttle=1000)
    print(f"ALT_HOLD   zero throttle: climb {h.fc.state[8]:.4f} m/s (-2.5)")
    z = h.fc.state[2]
    hold(h, 5.0, throttle=1500)
    print(f"ALT_HOLD   mid-stick: moved {h.fc.state[2] - z:+.3f} m in 5 s after the descent")
    h = flying(5)
    hold(h, 8.0, roll=2000)
    print(f"LOITER     full stick: {-h.fc.state[7]:.3f} m/s east (LOIT_SPEED 12.5)")
    hold(h, 10.0)
    x0 = h.fc.state[:2]
    hold(h, 3.0)
    print(f"LOITER     released and braked: drift {math.dist(x0, h.fc.state[:2]):.1e} m in 3 s")
    h = flying(16)
    hold(h, 2.0, pitch=1000)
    print(f"POSHOLD    full forward stick: pitch {math.degrees(h.fc.state[4]):.2f} deg (30)")
    hold(h, 12.0)
    x0 = h.fc.state[:3]
    hold(h, 3.0)
    print(f"POSHOLD    released: drift {math.dist(x0, h.fc.state[:3]):.3f} m in 3 s")


if __name__ == "__main__":
    main()
