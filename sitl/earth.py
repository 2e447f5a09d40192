"""Where the simulated world sits on the Earth: a flat earth around an origin.

The plant flies in metres (the paper's NWU frame) from the origin, where the vehicle boots;
latitude, longitude and altitude come from a flat earth around it (WGS-84's equatorial
radius), exact to millimetres over a few kilometres. Missions, fences and rally points are
given in latitude and longitude; the control layer turns them into metres here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS = 6378137.0  # m, WGS-84 equatorial


@dataclass(frozen=True)
class Origin:
    lat: float = -35.363262  # deg (ArduPilot SITL's default home, CMAC)
    lon: float = 149.165237  # deg
    alt: float = 584.0  # m above mean sea level

    def to_local(self, lat: float, lon: float, alt: float) -> tuple[float, float, float]:
        """NWU metres (x north, y west, z up) of (lat deg, lon deg, alt m AMSL)."""
        north = math.radians(lat - self.lat) * EARTH_RADIUS
        east = math.radians(lon - self.lon) * EARTH_RADIUS * math.cos(math.radians(self.lat))
        return north, -east, alt - self.alt

    def to_global(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) of NWU metres."""
        lat = self.lat + math.degrees(x / EARTH_RADIUS)
        lon = self.lon + math.degrees(-y / (EARTH_RADIUS * math.cos(math.radians(self.lat))))
        return lat, lon, self.alt + z
