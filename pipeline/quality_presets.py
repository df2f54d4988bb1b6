"""``--quality fast|balanced|faithful``: one word for the capture settings that trade speed for realism.

Each is a point of the trade-off front that ``bench --suite tradeoffs`` measures (BENCHMARKS.md has
its cost and accuracy); options given explicitly on the command line still win.
"""

from __future__ import annotations

from ..common.errors import UserError

QUALITIES = {
    # Simulated depth without beauty images: labelled points in seconds, for volume.
    "fast": {"mode": "depth", "views": 24, "resolution": "640x480", "preset": "auto", "images": False},
    # Simulated depth on every view with the renders and masks (COCO) a 2D network also trains on.
    "balanced": {"mode": "depth", "views": 48, "resolution": "640x480", "preset": "auto", "images": True},
    # Photogrammetry as users reconstruct: SfM + dense MVS on the renders, the cloud's real defects.
    "faithful": {"mode": "sfm-mvs", "views": 48, "resolution": "640x480", "preset": "auto", "images": True},
}
# Each quality is a point of the trade-off front, measured at its own view count; without one, the views
# are "auto": as many as the sampler takes to cover the bars (capture/cameras.py with_views_for).
DEFAULTS = {"mode": "sfm-mvs", "views": "auto", "resolution": "640x480", "preset": "auto", "images": None}


def resolve(quality: str | None, given: dict) -> dict:
    """The capture settings: what was given, else the quality's, else the defaults."""
    if quality is not None and quality not in QUALITIES:
        raise UserError(f"{quality!r} is not a quality; allowed: {', '.join(QUALITIES)}", field="--quality")
    base = QUALITIES[quality] if quality else DEFAULTS
    return {name: given[name] if given.get(name) is not None else base[name] for name in DEFAULTS}
