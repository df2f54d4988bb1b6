"""Level of detail: model no more than the cameras can resolve.

The ground sampling distance (GSD, meters per pixel at the nearest camera)
decides.  Ribs become geometry when the rib height spans RIB_MIN_PIXELS or
more (never under 1 px, never dropped at 3 px or more); the profile polygon
and the bend polylines keep their chord error under half a pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .bar_geometry import arc_step

RIB_MIN_PIXELS = 2.0
FULL_RIB_PIXELS = 6.0  # from here on the rib's own cross-section shows: model it finely


@dataclass(frozen=True)
class Detail:
    level: str  # plain | coarse | full, after resolving auto
    ribs: bool
    profile_segments: int
    bend_sagitta_m: float  # chord error allowed along bends
    rib_ring_segments: int
    rib_tube_segments: int


FIXED = {
    "plain": Detail("plain", False, 16, 2e-4, 0, 0),
    "coarse": Detail("coarse", True, 16, 2e-4, 12, 3),
    "full": Detail("full", True, 32, 5e-5, 24, 6),
}


def gsd_m(distance_m: float, focal_px: float) -> float:
    """Meters per pixel of a pinhole camera at this distance."""
    return distance_m / focal_px


def profile_segments(radius_m: float, gsd: float) -> int:
    """Fewest segments (a multiple of 4, 8..32) whose chord error stays under half a pixel."""
    tolerance = min(gsd / 2, radius_m)
    n = math.pi / math.acos(1.0 - tolerance / radius_m) if tolerance < radius_m else 4
    return int(min(32, max(8, 4 * math.ceil(n / 4))))


def resolve(level: str, gsd: float, radius_m: float, rib_height_m: float, rib_type: str) -> Detail:
    """The detail one bar gets at this level and GSD ('auto' decides from the GSD)."""
    if level != "auto":
        detail = FIXED[level]
        return detail if rib_type != "plain" or not detail.ribs else FIXED["plain"]
    rib_px = rib_height_m / gsd
    ribs = rib_type != "plain" and rib_px >= RIB_MIN_PIXELS
    segments = profile_segments(radius_m, gsd)
    if not ribs:
        return Detail("plain", False, segments, gsd / 2, 0, 0)
    full = rib_px >= FULL_RIB_PIXELS
    base = FIXED["full" if full else "coarse"]
    return Detail(base.level, True, max(segments, base.profile_segments), min(gsd / 2, base.bend_sagitta_m),
                  base.rib_ring_segments, base.rib_tube_segments)


def fillet_segments(turn_rad: float, centreline_radius_m: float, sagitta_m: float) -> int:
    """Segments for one bend so its chords stay within the sagitta."""
    if turn_rad < 1e-9:
        return 1
    return max(2, int(math.ceil(turn_rad / arc_step(centreline_radius_m, sagitta_m))))
