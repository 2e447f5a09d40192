"""``quad-sitl plot LOG.tlog``: reference against response for each axis, from a .tlog.

References are what the vehicle says it tracks (POSITION_TARGET_LOCAL_NED, ATTITUDE_TARGET);
responses are LOCAL_POSITION_NED and ATTITUDE. All in MAVLink's NED frame.

When the log holds a mission or a fence (the items that went up or down the link), a second
PNG shows them: the planned waypoints and the fence against the flown north-east track, and
the altitude against time with the waypoints' heights.
"""

from __future__ import annotations

from pathlib import Path

from quad_sitl.mavlink_io.frames import Home, euler_from_quaternion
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


MISSION_TYPES = {0: "mission", 1: "fence"}
FENCE_POLYGONS = (5001, 5002)  # inclusion, exclusion: vertices
FENCE_CIRCLES = (5003, 5004)  # inclusion, exclusion: centre and radius (param1)
GLOBAL_FRAMES = (0, 3, 5, 6, 10, 11)


def read_mission(path: str | Path) -> dict:
    """The last mission and fence seen in the log (uploaded or downloaded), the flown track
    and altitudes: {"mission": [(seq, command, frame, p1, lat, lon, alt)], "fence": [...],
    "home": (lat, lon, alt), "track": [(t, north, east)], "alt": [(t, relative alt m)]}."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    lists: dict[str, dict[int, tuple]] = {"mission": {}, "fence": {}}
    counts: dict[str, int] = {}
    out = {"home": None, "track": [], "alt": []}
    kinds = ["MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_COUNT", "HOME_POSITION",
             "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"]  # fmt: skip
    while (m := conn.recv_match(type=kinds)) is not None:
        kind = m.get_type()
        if kind == "HOME_POSITION":
            out["home"] = (m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3)
        elif kind == "LOCAL_POSITION_NED":
            out["track"].append((m.time_boot_ms / 1000.0, m.x, m.y))
        elif kind == "GLOBAL_POSITION_INT":
            out["alt"].append((m.time_boot_ms / 1000.0, m.relative_alt / 1000.0))
        elif m.mission_type in MISSION_TYPES and getattr(m, "current", 0) not in (2, 3):
            name = MISSION_TYPES[m.mission_type]
            if kind == "MISSION_COUNT":
                counts[name] = m.count
                lists[name] = {k: v for k, v in lists[name].items() if k < m.count}
                continue
            scale = 1e-7 if kind == "MISSION_ITEM_INT" and m.frame in GLOBAL_FRAMES else 1.0
            lists[name][m.seq] = (m.seq, m.command, m.frame, m.param1, m.x * scale,
                                  m.y * scale, m.z)  # fmt: skip
    for name, items in lists.items():
        out[name] = [items[k] for k in sorted(items)]
    return out


def plot_mission(path: str | Path, out: str | Path | None = None) -> Path | None:
    """The mission/fence PNG (``LOG_mission.png``), or None when the log holds neither."""
    from quad_sitl.tools.plotting import _pyplot

    data = read_mission(path)
    if not (data["mission"] or data["fence"]):
        return None
    home = Home(*data["home"]) if data["home"] else Home()

    def ne(lat: float, lon: float) -> tuple[float, float]:
        n, e, _ = home.ned(lat, lon, home.alt)
        return n, e

    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 11), height_ratios=(3, 1))
    if data["track"]:
        _, n, e = zip(*data["track"], strict=True)
        top.plot(e, n, "-", lw=1.2, label="flown")
    wps = [(seq, *ne(lat, lon), alt) for seq, cmd, frame, _, lat, lon, alt in data["mission"]
           if seq > 0 and frame in GLOBAL_FRAMES and (lat or lon)]  # fmt: skip
    if wps:
        seqs, n, e, _ = zip(*wps, strict=True)
        top.plot(e, n, "k--o", ms=5, lw=0.8, label="planned")
        for s, y, x in zip(seqs, n, e, strict=True):
            top.annotate(str(s), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=8)
    top.plot([0], [0], "g^", ms=9, label="home")
    fence = data["fence"]
    i = 0
    while i < len(fence):
        _, cmd, _, p1, lat, lon, _ = fence[i]
        if cmd in FENCE_POLYGONS:
            count = max(int(p1), 1)
            pts = [ne(f[4], f[5]) for f in fence[i : i + count]]
            pts.append(pts[0])
            style = "r-" if cmd == FENCE_POLYGONS[0] else "m-"
            top.plot([p[1] for p in pts], [p[0] for p in pts], style, lw=1.5)
            i += count
            continue
        if cmd in FENCE_CIRCLES:
            cn, ce = ne(lat, lon)
            colour = "r" if cmd == FENCE_CIRCLES[0] else "m"
            top.add_patch(plt.Circle((ce, cn), p1, fill=False, color=colour, lw=1.5))
        i += 1
    top.set_xlabel("east [m]")
    top.set_ylabel("north [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(True, alpha=0.3)
    top.legend(fontsize=8)
    top.set_title("mission and fence (red: inclusion, magenta: exclusion) against the track",
                  fontsize=10)  # fmt: skip
    if data["alt"]:
        t, alt = zip(*data["alt"], strict=True)
        bottom.plot(t, alt, "-", lw=1.2, label="flown")
    for _, _, _, z in wps:
        bottom.axhline(z, color="k", ls=":", lw=0.8)
    bottom.set_xlabel("time since boot [s]")
    bottom.set_ylabel("altitude above home [m]")
    bottom.grid(True, alpha=0.3)
    fig.tight_layout()
    out = Path(out) if out else Path(path).with_name(Path(path).stem + "_mission.png")
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out
