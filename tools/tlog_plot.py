"""``quad-sitl plot LOG.tlog``: reference against response for each axis, from a .tlog.

References are what the vehicle says it tracks (POSITION_TARGET_LOCAL_NED, ATTITUDE_TARGET);
responses are LOCAL_POSITION_NED and ATTITUDE. All in MAVLink's NED frame.
"""

from __future__ import annotations

from pathlib import Path

from quad_sitl.mavlink_io.frames import euler_from_quaternion
from quad_sitl.sitl.errors import InputError

AXES = (
    ("north", "m"),
    ("east", "m"),
    ("down", "m"),
    ("roll", "rad"),
    ("pitch", "rad"),
    ("yaw", "rad"),
)


def read_tlog(path: str | Path) -> dict[str, list[tuple[float, float]]]:
    """Per signal name, (time s, value) pairs: '<axis>' responses and '<axis>_ref' references."""
    from pymavlink import mavutil

    path = Path(path)
    if not path.is_file():
        raise InputError(f"log file {path} does not exist")
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out: dict[str, list[tuple[float, float]]] = {}

    def add(name, t, v):
        out.setdefault(name, []).append((t, v))

    while True:
        m = conn.recv_match(
            type=["LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED", "ATTITUDE", "ATTITUDE_TARGET"]
        )
        if m is None:
            break
        t = m.time_boot_ms / 1000.0
        kind = m.get_type()
        if kind == "LOCAL_POSITION_NED":
            add("north", t, m.x), add("east", t, m.y), add("down", t, m.z)
        elif kind == "POSITION_TARGET_LOCAL_NED":
            add("north_ref", t, m.x), add("east_ref", t, m.y), add("down_ref", t, m.z)
            add("yaw_ref", t, m.yaw)
        elif kind == "ATTITUDE":
            add("roll", t, m.roll), add("pitch", t, m.pitch), add("yaw", t, m.yaw)
        elif kind == "ATTITUDE_TARGET":
            r, p, _ = euler_from_quaternion(m.q)
            add("roll_ref", t, r), add("pitch_ref", t, p)
    if not out:
        raise InputError(f"{path} holds no position or attitude messages")
    return out


def plot_tlog(path: str | Path, out: str | Path | None = None) -> Path:
    from quad_sitl.tools.plotting import _pyplot

    data = read_tlog(path)
    plt = _pyplot()
    fig, axes = plt.subplots(len(AXES), 1, figsize=(8, 12), sharex=True)
    for ax, (name, unit) in zip(axes, AXES, strict=True):
        for key, style, label in ((f"{name}_ref", "k--", "reference"), (name, "-", "response")):
            if key in data:
                t, v = zip(*data[key], strict=True)
                ax.plot(t, v, style, lw=1.2, label=label)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("time since boot [s]")
    fig.suptitle(f"{Path(path).name}: reference against response (NED)", fontsize=10)
    fig.tight_layout()
    out = Path(out) if out else Path(path).with_suffix(".png")
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
