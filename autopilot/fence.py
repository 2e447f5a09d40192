"""The geofence: a ceiling, a circle around home, and uploaded polygons and circles.

FENCE_ENABLE turns it on; FENCE_TYPE's bits choose what counts: 1 the ceiling FENCE_ALT_MAX
above home, 2 the circle FENCE_RADIUS around home, 4 the fence list's shapes (inclusion
polygons and circles the vehicle must stay inside, exclusion ones it must stay out of). A
breach runs FENCE_ACTION once (``failsafe.Failsafes.check_fence``); a GUIDED target less
than FENCE_MARGIN inside the fence is refused, and so is arming outside it. As ArduCopter's
AC_Fence.
"""

from __future__ import annotations

import math

from quad_sitl.autopilot.mission import (
    FENCE_CIRCLE_EXCLUSION,
    FENCE_CIRCLE_INCLUSION,
    FENCE_POLYGON_EXCLUSION,
    FENCE_POLYGON_INCLUSION,
    FENCE_RETURN_POINT,
    Item,
)
from quad_sitl.sitl.earth import Origin

ALT_MAX, CIRCLE, POLYGON = 1, 2, 4  # FENCE_TYPE bits


def _inside_polygon(x: float, y: float, poly: list[tuple[float, float]]) -> bool:
    """Even-odd rule, on the plane."""
    inside = False
    n = len(poly)
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        if (y1 > y) != (y2 > y):
            at = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if x < at:
                inside = not inside
    return inside


def _edge_distance(x: float, y: float, poly: list[tuple[float, float]]) -> float:
    best = math.inf
    n = len(poly)
    for i in range(n):
        (x1, y1), (x2, y2) = poly[i], poly[(i + 1) % n]
        dx, dy = x2 - x1, y2 - y1
        L2 = dx * dx + dy * dy
        s = 0.0 if L2 == 0 else min(max(((x - x1) * dx + (y - y1) * dy) / L2, 0.0), 1.0)
        best = min(best, math.hypot(x - (x1 + s * dx), y - (y1 + s * dy)))
    return best


def fence_refusal(items: list[Item]) -> str | None:
    """Why a fence list cannot be stored, in ArduPilot's words (AC_PolyFence_loader's
    validation), or None: a polygon needs at least 3 vertices, each vertex carries the
    polygon's count (param1) and is of its kind, a polygon's vertices all come before the next
    shape, a circle's radius is positive, and there is at most one return point."""
    expecting, left, count = None, 0, 0
    return_points = 0
    for it in items:
        if it.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
            n = int(it.param1)
            if n < 3:
                return f"Invalid vertex count ({n})"
            if left == 0:
                expecting, left, count = it.command, n, n
            elif it.command != expecting:
                return f"Received incorrect vertex type (want={expecting} got={it.command})"
            elif n != count:
                return f"Unexpected vertex count want={count} got={n}"
            left -= 1
        elif left:
            return f"Received incorrect type (want={expecting} got={it.command})"
        elif it.command in (FENCE_CIRCLE_INCLUSION, FENCE_CIRCLE_EXCLUSION):
            if not it.param1 > 0.0:
                return "Non-positive circle radius"
        elif it.command == FENCE_RETURN_POINT:
            return_points += 1
            if return_points > 1:
                return "Multiple return points"
    if left:
        return "Incorrect item count"
    return None


class Fence:
    """The fence's shapes, in NWU metres, built from the fence list when it is replaced."""

    def __init__(self) -> None:
        self.inclusion: list[list[tuple[float, float]]] = []
        self.exclusion: list[list[tuple[float, float]]] = []
        self.circles_in: list[tuple[float, float, float]] = []  # x, y, radius
        self.circles_out: list[tuple[float, float, float]] = []

    def load(self, items: list[Item], origin: Origin) -> None:
        """Polygons from their vertices (param1 of each says how many), circles from their
        centre and radius (param1)."""
        self.inclusion, self.exclusion, self.circles_in, self.circles_out = [], [], [], []
        i = 0
        while i < len(items):
            it = items[i]
            x, y, _ = origin.to_local(it.x, it.y, origin.alt)
            if it.command in (FENCE_POLYGON_INCLUSION, FENCE_POLYGON_EXCLUSION):
                n = max(int(it.param1), 1)
                poly = [origin.to_local(v.x, v.y, origin.alt)[:2] for v in items[i : i + n]]
                (self.inclusion if it.command == FENCE_POLYGON_INCLUSION else self.exclusion
                 ).append(poly)  # fmt: skip
                i += n
                continue
            if it.command == FENCE_CIRCLE_INCLUSION:
                self.circles_in.append((x, y, it.param1))
            elif it.command == FENCE_CIRCLE_EXCLUSION:
                self.circles_out.append((x, y, it.param1))
            i += 1

    @staticmethod
    def enabled(p) -> bool:
        return bool(p["FENCE_ENABLE"])

    def breached(self, state, home, p, margin: float = 0.0) -> str | None:
        """What the position in ``state`` (NWU) breaches, or None; with ``margin`` [m] the
        fence is taken that much inside itself (GUIDED targets)."""
        kinds = p["FENCE_TYPE"]
        x, y, z = state[0], state[1], state[2]
        if kinds & ALT_MAX and z - home[2] > p["FENCE_ALT_MAX"] - margin:
            return f"altitude above {p['FENCE_ALT_MAX']:g} m"
        if kinds & CIRCLE and math.hypot(x - home[0], y - home[1]) > p["FENCE_RADIUS"] - margin:
            return f"more than {p['FENCE_RADIUS']:g} m from home"
        if kinds & POLYGON:
            for poly in self.inclusion:
                if not _inside_polygon(x, y, poly) or _edge_distance(x, y, poly) < margin:
                    return "outside an inclusion polygon"
            for poly in self.exclusion:
                if _inside_polygon(x, y, poly) or _edge_distance(x, y, poly) < margin:
                    return "inside an exclusion polygon"
            for cx, cy, r in self.circles_in:
                if math.hypot(x - cx, y - cy) > r - margin:
                    return "outside an inclusion circle"
            for cx, cy, r in self.circles_out:
                if math.hypot(x - cx, y - cy) < r + margin:
                    return "inside an exclusion circle"
        return None

    def breaches(self, state, home, p) -> tuple[int, float, float, float]:
        """(FENCE_TYPE bits breached, the largest distance beyond a breached fence [m], the
        height above home [m], the distance from home [m]) at the position in ``state``.
        The list's shapes all count as POLYGON, as in AC_Fence."""
        kinds_on = p["FENCE_TYPE"]
        x, y = state[0], state[1]
        height = state[2] - home[2]
        radius = math.hypot(x - home[0], y - home[1])
        kinds, beyond = 0, 0.0
        if kinds_on & ALT_MAX and height >= p["FENCE_ALT_MAX"]:
            kinds, beyond = kinds | ALT_MAX, max(beyond, height - p["FENCE_ALT_MAX"])
        if kinds_on & CIRCLE and radius >= p["FENCE_RADIUS"]:
            kinds, beyond = kinds | CIRCLE, max(beyond, radius - p["FENCE_RADIUS"])
        if kinds_on & POLYGON:
            for poly in self.inclusion:
                if not _inside_polygon(x, y, poly):
                    kinds, beyond = kinds | POLYGON, max(beyond, _edge_distance(x, y, poly))
            for poly in self.exclusion:
                if _inside_polygon(x, y, poly):
                    kinds, beyond = kinds | POLYGON, max(beyond, _edge_distance(x, y, poly))
            for cx, cy, r in self.circles_in:
                d = math.hypot(x - cx, y - cy)
                if d > r:
                    kinds, beyond = kinds | POLYGON, max(beyond, d - r)
            for cx, cy, r in self.circles_out:
                d = math.hypot(x - cx, y - cy)
                if d < r:
                    kinds, beyond = kinds | POLYGON, max(beyond, r - d)
        return kinds, beyond, height, radius

    def safe_ceiling(self, home, p) -> float | None:
        """The highest an automatic climb may go [m, z of the world]: FENCE_ALT_MAX less
        FENCE_MARGIN above home when the ceiling is on, else None (AC_Fence's
        get_safe_alt_max, which RTL keeps below)."""
        if not (self.enabled(p) and p["FENCE_TYPE"] & ALT_MAX):
            return None
        return home[2] + p["FENCE_ALT_MAX"] - p["FENCE_MARGIN"]

    def refuses(self, target, home, p) -> str | None:
        """Why a GUIDED target is refused (closer than FENCE_MARGIN to the fence), or None."""
        if not self.enabled(p):
            return None
        why = self.breached(target, home, p, p["FENCE_MARGIN"])
        return None if why is None else f"target {why} (fence)"
