"""Missions, fences and rally points as plain data: the items, their checks and their file.

An item is a MAVLink mission item as a ground station sends it (command, frame, params 1-4,
x = latitude or local north, y = longitude or local east, z = altitude), kept exactly as
received so that a download gives back what was uploaded. Item 0 of the mission is home, as
ArduPilot keeps it. The AUTO mode (``mode_auto.py``) flies the mission; the protocol that moves
the lists is ``mavlink_io/mission.py``; the fence logic is ``fence.py``.

Files: QGC WPL 110, the text MAVProxy's ``wp save`` writes and ``wp load`` reads, one item a
line: seq, current, frame, command, p1-p4, x, y, z, autocontinue, tab-separated. Each list is
stored like the parameters (temporary file, fsync, rename, the previous file kept as a backup).
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from quad_sitl.sitl.earth import Origin
from quad_sitl.sitl.errors import InputError

MISSION, FENCE, RALLY = 0, 1, 2  # MAV_MISSION_TYPE
CAPACITY = {MISSION: 1000, FENCE: 200, RALLY: 50}  # items each list holds (README: why)

# MAV_FRAME values an item may use; the terrain frames need a terrain model this has not.
GLOBAL_AMSL = {0, 5}  # GLOBAL, GLOBAL_INT: altitude above mean sea level
GLOBAL_RELATIVE = {3, 6}  # GLOBAL_RELATIVE_ALT(_INT): altitude above home
FRAME_MISSION = 2  # MAV_FRAME_MISSION: commands without a position
# What ArduPilot stores: a local frame (LOCAL_NED) is UNSUPPORTED_FRAME, as in its upload.
FRAMES = GLOBAL_AMSL | GLOBAL_RELATIVE | {FRAME_MISSION}

# MAV_CMD ids.
NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME = 16, 17, 18, 19
NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, NAV_DELAY = 20, 21, 22, 93
CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW = 112, 114, 115
DO_JUMP, DO_CHANGE_SPEED, DO_SET_HOME = 177, 178, 179
DO_SET_ROI_LOCATION, DO_SET_ROI_NONE, DO_SET_ROI = 195, 197, 201
FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION = 5000, 5001, 5002
FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION, RALLY_POINT = 5003, 5004, 5100
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_UNLIM, NAV_LOITER_TURNS, NAV_LOITER_TIME,
                NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, NAV_DELAY}  # fmt: skip
FLOWN = NAV_COMMANDS | {CONDITION_DELAY, CONDITION_DISTANCE, CONDITION_YAW, DO_JUMP,
                        DO_CHANGE_SPEED, DO_SET_HOME, DO_SET_ROI_LOCATION, DO_SET_ROI_NONE,
                        DO_SET_ROI}  # fmt: skip
# Commands ArduPilot stores in a mission but this vehicle cannot carry out (servos, cameras,
# grippers...): accepted on upload, skipped in flight with "Skipping invalid cmd #N".
STORED = {82, 92, 94, 176, 181, 183, 184, 189, 191, 200, 202, 203, 205, 206, 208, 211, 212,
          214, 215, 216, 217, 218, 222, 223, 3000, 42006}  # fmt: skip
FENCE_COMMANDS = {FENCE_RETURN_POINT, FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION,
                  FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION}  # fmt: skip
COMMANDS = {MISSION: FLOWN | STORED, FENCE: FENCE_COMMANDS, RALLY: {RALLY_POINT}}
# NaN means "as it is" in param4 (the yaw) of these, as ArduPilot reads it; elsewhere refused.
NAN_YAW = {NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF}


@dataclass(frozen=True)
class Item:
    """One mission, fence or rally item; x, y are degrees (a global frame); z is metres."""

    command: int
    frame: int = 3
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    autocontinue: int = 1

    @property
    def params(self) -> tuple[float, float, float, float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z)

    @property
    def has_position(self) -> bool:
        return self.frame != FRAME_MISSION


class ItemError(InputError):
    """An item that cannot be stored; ``field`` says which (ArduPilot's ack codes name it):
    "command", "frame", "param1".."param4", "x" (latitude), "y" (longitude), "z"."""

    def __init__(self, field: str, text: str) -> None:
        super().__init__(text)
        self.field = field


def check(item: Item, kind: int = MISSION) -> None:
    """Refuse an item as ArduPilot's upload does: unknown commands, frames it cannot use,
    inf anywhere, NaN outside the yaw of WAYPOINT, LAND and TAKEOFF, latitude, longitude or
    altitude out of range."""
    if item.command not in COMMANDS[kind]:
        raise ItemError("command", f"command {item.command} not supported")
    if item.frame not in FRAMES:
        raise ItemError("frame", f"frame {item.frame} not supported")
    names = ("param1", "param2", "param3", "param4", "x", "y", "z")
    for name, value in zip(names, item.params, strict=True):
        nan_ok = name == "param4" and item.command in NAN_YAW
        if math.isinf(value) or (math.isnan(value) and not nan_ok):
            raise ItemError(name, f"{name} is {value}")
    if item.frame in GLOBAL_AMSL | GLOBAL_RELATIVE and item.command != DO_JUMP:
        if not -90.0 <= item.x <= 90.0:
            raise ItemError("x", f"latitude {item.x:g} out of range")
        if not -180.0 <= item.y <= 180.0:
            raise ItemError("y", f"longitude {item.y:g} out of range")
    if not -1000.0 <= item.z <= 100_000.0 and item.frame != FRAME_MISSION:
        raise ItemError("z", f"altitude {item.z:g} m out of range")


def home_item(origin: Origin, home: tuple[float, float, float]) -> Item:
    """Item 0: home as a waypoint in MAV_FRAME_GLOBAL (altitude above mean sea level)."""
    lat, lon, alt = origin.to_global(*home)
    return Item(NAV_WAYPOINT, 0, x=lat, y=lon, z=alt)


def local_position(
    item: Item, origin: Origin, home: tuple[float, float, float], here
) -> tuple[float, float, float]:
    """An item's position in NWU metres from the origin. Latitude and longitude both 0 mean
    "here" (``here``: the vehicle's x, y), as ArduPilot reads them; a relative altitude is
    above home."""
    if item.x == 0.0 and item.y == 0.0:
        x, y = here[0], here[1]
    else:
        x, y, _ = origin.to_local(item.x, item.y, origin.alt)
    z = item.z - origin.alt if item.frame in GLOBAL_AMSL else home[2] + item.z
    return x, y, z


class Mission:
    """The stored lists and the mission's progress: what AUTO resumes."""

    def __init__(self) -> None:
        self.items: list[Item] = []  # from seq 1; seq 0 (home) is made on demand
        self.fence: list[Item] = []
        self.rally: list[Item] = []
        self.current = 1  # seq of the command AUTO runs (or resumes)
        self.jumps: dict[int, int] = {}  # DO_JUMP seq -> times jumped
        self.complete = False
        self.pointer_set = False  # the pointer was moved: AUTO starts there, as ArduPilot

    def lists(self) -> dict[int, list[Item]]:
        return {MISSION: self.items, FENCE: self.fence, RALLY: self.rally}

    def count(self, kind: int) -> int:
        """Items in a list as the protocol counts them: the mission's includes home."""
        return len(self.items) + 1 if kind == MISSION else len(self.lists()[kind])

    def replace(self, kind: int, items: list[Item]) -> None:
        """A whole list, uploaded and accepted, replaces the old one (never half of it)."""
        for it in items:
            check(it, kind)
        if kind == MISSION:
            self.items = list(items)
            self.restart()
        elif kind == FENCE:
            self.fence = list(items)
        else:
            self.rally = list(items)

    def write_partial(self, first: int, items: list[Item]) -> None:
        """MISSION_WRITE_PARTIAL_LIST: items ``first``.. (mission seq, >= 1) replaced."""
        for it in items:
            check(it, MISSION)
        lst = list(self.items)
        for i, it in enumerate(items):
            lst[first - 1 + i] = it
        self.items = lst

    def clear(self, kind: int) -> None:
        self.replace(kind, [])

    def restart(self) -> None:
        self.current = 1
        self.jumps = {}
        self.complete = False
        self.pointer_set = False

    def set_current(self, seq: int) -> bool:
        if not 1 <= seq <= len(self.items):
            return False
        self.current = seq
        self.complete = False
        self.pointer_set = True
        return True

    def item(self, seq: int) -> Item:
        return self.items[seq - 1]

    def rally_point_nearest(
        self, x: float, y: float, home: tuple[float, float, float], origin: Origin | None = None
    ) -> tuple[float, float, float | None]:
        """The return point of RTL: the rally point nearest (x, y) [m], with its altitude
        above home, if the list has any; else home (altitude None: RTL's own)."""
        origin = origin or self.origin
        best = (home[0], home[1], None)
        best_d = math.hypot(x - home[0], y - home[1]) if not self.rally else math.inf
        for it in self.rally:
            rx, ry, rz = local_position(it, origin, home, (x, y))
            d = math.hypot(x - rx, y - ry)
            if d < best_d:
                best, best_d = (rx, ry, rz), d
        return best

    origin = Origin()  # set by the vehicle to where it booted (the wire layer knows it)


# --- files ----------------------------------------------------------------------------------

WPL_HEADER = "QGC WPL 110"


def format_wpl(items: list[Item], home: Item | None = None) -> str:
    """QGC WPL 110 text: home (or a placeholder) as line 0, then the items."""
    lines = [WPL_HEADER]
    for seq, it in enumerate([home or Item(NAV_WAYPOINT, 0), *items]):
        fields = [seq, 1 if seq == 0 else 0, it.frame, it.command, *it.params, it.autocontinue]
        lines.append("\t".join(_text(v) for v in fields))
    return "\n".join(lines) + "\n"


def _text(v) -> str:
    if isinstance(v, int):
        return str(v)
    v = float(v)
    return repr(v) if math.isnan(v) or v != int(v) else f"{v:.6f}"


def parse_wpl(text: str, name: str = "mission", kind: int = MISSION) -> list[Item]:
    """The items of QGC WPL 110 ``text`` after line 0 (home), checked; raises InputError
    naming the line."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if not lines or not lines[0].startswith("QGC WPL"):
        raise InputError(f"{name}: not a QGC WPL file (first line {lines[0] if lines else ''!r})")
    if lines[0].split()[-1] != "110":
        raise InputError(f"{name}: QGC WPL version {lines[0].split()[-1]}, expected 110")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        f = line.split("\t") if "\t" in line else line.split()
        if len(f) != 12:
            raise InputError(f"{name}:{n}: expected 12 fields, got {len(f)}")
        try:
            seq, frame, command = int(f[0]), int(f[2]), int(f[3])
            p = [float(v) for v in f[4:11]]
            autocontinue = int(float(f[11]))
        except ValueError:
            raise InputError(f"{name}:{n}: not numbers: {line.strip()!r}") from None
        if seq == 0:
            continue  # home: the vehicle's own
        it = Item(command, frame, *p, autocontinue)
        try:
            check(it, kind)
        except ItemError as exc:
            raise InputError(f"{name}:{n}: {exc}") from None
        items.append(it)
    if len(items) > CAPACITY[kind]:
        raise InputError(f"{name}: {len(items)} items, more than the {CAPACITY[kind]} it holds")
    return items


class ListStore:
    """One list's file in the state directory, written atomically with a backup, as the
    parameter file is (``params.write_param_file``)."""

    def __init__(self, path: Path, kind: int) -> None:
        self.path = path
        self.kind = kind
        self.backup = path.with_name(path.name + ".bak")

    def load(self) -> tuple[list[Item], str | None]:
        """The stored items and a warning (None if the file was good or absent)."""
        if not self.path.exists():
            return [], None
        try:
            return parse_wpl(self.path.read_text(), str(self.path), self.kind), None
        except (InputError, OSError, UnicodeDecodeError) as exc:
            warning = f"{self.path} is unreadable ({exc})"
        if self.backup.exists():
            try:
                items = parse_wpl(self.backup.read_text(), str(self.backup), self.kind)
                return items, f"{warning}; using backup {self.backup}"
            except (InputError, OSError, UnicodeDecodeError):
                pass
        return [], f"{warning}; starting empty"

    def save(self, items: list[Item], home: Item | None = None) -> None:
        if self.path.exists():
            try:
                parse_wpl(self.path.read_text(), str(self.path), self.kind)
                shutil.copyfile(self.path, self.backup)
            except (InputError, OSError, UnicodeDecodeError):
                pass  # never back up a bad file over a good backup
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(format_wpl(items, home))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


class MissionFiles:
    """The three lists of one vehicle in its state directory: ``quad-sitl-sysN.mission``,
    ``.fence`` and ``.rally``, each a QGC WPL 110 file kept as ``ListStore`` keeps it."""

    SUFFIX: ClassVar[dict[int, str]] = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}

    def __init__(self, directory: Path, system_id: int) -> None:
        self.stores = {
            kind: ListStore(directory / f"quad-sitl-sys{system_id}.{suffix}", kind)
            for kind, suffix in self.SUFFIX.items()
        }

    def load_into(self, mission: Mission) -> list[str]:
        """Put the stored lists into ``mission``; returns the warnings (unreadable files)."""
        warnings = []
        for kind, store in self.stores.items():
            items, warning = store.load()
            if warning:
                warnings.append(warning)
            mission.replace(kind, items)
        return warnings

    def save(self, kind: int, items: list[Item], home: Item | None = None) -> None:
        self.stores[kind].save(items, home)
