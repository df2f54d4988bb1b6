"""Site-size slabs and columns for checking the inspection without a render: a design, its as-built,
and the cloud a capture would give of it, cheaply.

A slab's as-built carries realistic deviations (bars shifted up to 8 mm, bowed up to 6 mm, turned up
to 0.15 degrees); a column's, each tie up to 10 mm up or down the column (its mains are tied into
the ties' corners and faces, so they keep their place in plan).  The cloud is the surfaces a capture
sees (a slab's upper side from above, a column's outer side from around it) sampled every
``spacing_m`` with 0.7 mm noise, stray points around the bars (one in thirty, 12 mm out) and a
ground, as a depth capture gives them.  It stands in for a capture, so what it measures is the
inspection, not the reconstruction.
"""

from __future__ import annotations

import copy

import numpy as np

from ..model import layouts
from ..model.spec import bar_models
from ..truth.ground_truth import sample_surface

AS_BUILT = {"jitter_m": 0.008, "bow_m": 0.006, "rotation_deg": 0.15}
AS_DESIGNED = {"jitter_m": 0.0, "bow_m": 0.0, "rotation_deg": 0.0}
SPACING_M = 0.15
NOISE_M = 0.0007
STRAY_SHARE, STRAY_M = 1 / 30, 0.012


def slab_params(side_m: float, designation: str = "D13") -> dict:
    bars = int(round(side_m / SPACING_M)) + 1
    return {"bars_x": bars, "bars_y": bars, "spacing_x_m": SPACING_M, "spacing_y_m": SPACING_M,
            "designation_x": designation, "designation_y": designation, "chairs": False, "overhang_m": 0.05}


def site_slab(side_m: float, seed: int) -> tuple[dict, dict]:
    """(design, as-built) of a square slab about ``side_m`` across, bars every 150 mm both ways."""
    params = slab_params(side_m)
    return (layouts.make_spec("slab", seed, params | AS_DESIGNED), layouts.make_spec("slab", seed, params | AS_BUILT))


COLUMN = {"shape": "rectangular", "width_m": 0.5, "depth_m": 0.5, "cover_m": 0.04, "main_designation": "D25",
          "bars_per_side": 3, "tie_designation": "D13", "tie_spacing_m": 0.15, "lap_splices": True}
COLUMN_TIE_SHIFT_M = 0.010


def site_column(height_m: float, seed: int) -> tuple[dict, dict]:
    """(design, as-built) of a 500 mm square column ``height_m`` tall: 8 D25 mains, D13 ties at 150 mm."""
    design = layouts.make_spec("column", seed, COLUMN | {"height_m": height_m})
    built = copy.deepcopy(design)
    rng = np.random.default_rng([seed, 1])
    for bar in (b for b in built["bars"] if b["role"] == "tie"):
        rise = rng.uniform(-COLUMN_TIE_SHIFT_M, COLUMN_TIE_SHIFT_M)
        bar["centerline_m"] = (np.asarray(bar["centerline_m"]) + [0.0, 0.0, rise]).tolist()
    return design, built


def cloud_from_above(spec: dict, seed: int, spacing_m: float = 0.006) -> np.ndarray:
    """A slab's cloud: the bars' upper side, as cameras above see it."""
    return _cloud(spec, seed, spacing_m, lambda points, normals: normals[:, 2] > -0.2)


def cloud_from_around(spec: dict, seed: int, spacing_m: float = 0.006) -> np.ndarray:
    """A column's cloud: the bars' side facing out of the cage, as cameras walking round it see it."""
    centre = np.mean([np.mean(b["centerline_m"], axis=0) for b in spec["bars"]], axis=0)

    def seen(points, normals):
        outward = points[:, :2] - centre[:2]
        return np.einsum("ij,ij->i", normals[:, :2], outward) > -0.2 * np.linalg.norm(outward, axis=1)

    return _cloud(spec, seed, spacing_m, seen)


def _cloud(spec: dict, seed: int, spacing_m: float, seen_from) -> np.ndarray:
    rng = np.random.default_rng(seed)
    surface = sample_surface(bar_models(spec), density_per_m2=1 / spacing_m ** 2, rng=rng)
    seen = seen_from(surface.points, surface.normals)
    bars = surface.points[seen] + rng.normal(0, NOISE_M, (seen.sum(), 3))
    strays = int(len(bars) * STRAY_SHARE)
    stray = bars[rng.choice(len(bars), strays)] + rng.normal(0, STRAY_M, (strays, 3))
    low, high = bars.min(0) - 0.2, bars.max(0) + 0.2
    count = int(np.prod(high[:2] - low[:2]) / (2 * spacing_m) ** 2)
    ground = np.c_[rng.uniform(low[:2], high[:2], (count, 2)), rng.normal(0, 0.001, count)]
    return np.vstack([bars, stray, ground])


def drifted(points: np.ndarray, shift_m=(0.045, -0.03, 0.01), turn_deg: float = 0.8) -> np.ndarray:
    """Off the design's frame, as a tag placed by hand leaves a scan."""
    angle = np.radians(turn_deg)
    turn = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    return points @ turn.T + np.asarray(shift_m)
