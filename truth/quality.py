"""How good a reconstruction is against the known scene, as ETH3D reports it.

- accuracy: distance of each reconstructed point to the nearest true surface
  (a bar's nominal surface, or the ground plane), median and 95th percentile;
- completeness: the share of the *visible* true surface (what the cameras'
  exact depth saw: pipeline/sample.py ``visible_surface``) with a reconstructed
  point within the tolerance;
- F-score: the harmonic mean of the share of points within the tolerance
  (precision) and the completeness (recall).
Completeness is also given for the bars alone: they are what a network has
to find, and the ground outnumbers them.  Two measures say how well the bars'
edges hold (issue 15):
- fattening: of the points within ``NEAR_BAR_M`` of a bar, the share more than the tolerance
  from every true surface.  It is split by where those points lie: in the air beside the bar (a
  skirt: ground pixels next to a bar that took its depth) or inside the steel (bar pixels whose
  depth lies behind the surface: a window averaged across the curved bar, or a highlight's mirror
  image, which a convex bar places behind its surface);
- the median distance to their bar of the points the labels call rebar (within the label
  threshold): how tightly the rebar class hugs the steel.  ``bar_completeness`` computes that
share alone, from the distances the labels already hold, for the modes whose
full quality is not measured (depth): it is what truth/usability.py judges.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .ground_truth import BarDistance
from .labels import DEFAULT_THRESHOLD_M

TOLERANCE_M = 0.002
# Rendered bars stand off their nominal surface by their ribs and profile chords (under a millimetre
# at every level of detail): a point within the tolerance of a rendered bar is within this much more
# of the nominal one.
BAR_RELIEF_M = 0.002
NEAR_BAR_M = 0.010  # the band beside a bar where fattened points lie


def quality(points: np.ndarray, visible: np.ndarray, visible_bar: np.ndarray, bars: BarDistance,
            ground_z: float | None, tolerance_m: float = TOLERANCE_M, label_threshold_m: float = DEFAULT_THRESHOLD_M) -> dict:
    """Accuracy, completeness, F-score and the bar-edge measures of ``points`` against the ``visible``
    true surface, whose ``visible_bar`` (pipeline/sample.py visible_surface) is each visible point's
    bar id, 0 off the bars."""
    visible_on_bar = np.asarray(visible_bar) > 0
    if len(points) == 0:
        return {"points": 0, "tolerance_mm": tolerance_m * 1000, "accuracy_median_mm": None,
                "accuracy_p95_mm": None, "precision": 0.0, "completeness": 0.0, "completeness_bars": 0.0,
                "f_score": 0.0, "fattened_share": None, "rebar_median_mm": None,
                "fattened_in_air_share": None, "fattened_in_steel_share": None}
    _, signed = bars.query(points, signed=True, exact_within=0.05)
    to_bars = np.abs(signed)
    error = to_bars if ground_z is None else np.minimum(to_bars, np.abs(points[:, 2] - ground_z))
    precision = float((error <= tolerance_m).mean())
    covered = cKDTree(points).query(visible, distance_upper_bound=tolerance_m, workers=-1)[0] <= tolerance_m
    completeness = float(covered.mean()) if len(covered) else 0.0
    bars_covered = float(covered[visible_on_bar].mean()) if visible_on_bar.any() else None
    f_score = 2 * precision * completeness / (precision + completeness) if precision + completeness else 0.0
    return {"points": int(len(points)), "tolerance_mm": tolerance_m * 1000,
            "accuracy_median_mm": round(float(np.median(error)) * 1000, 4),
            "accuracy_p95_mm": round(float(np.percentile(error, 95)) * 1000, 4),
            "precision": round(precision, 4), "completeness": round(completeness, 4),
            "completeness_bars": None if bars_covered is None else round(bars_covered, 4),
            "f_score": round(f_score, 4), **bar_edges(to_bars, error, tolerance_m, label_threshold_m, signed < 0)}


def bar_edges(to_bars: np.ndarray, error: np.ndarray, tolerance_m: float = TOLERANCE_M,
              label_threshold_m: float = DEFAULT_THRESHOLD_M, in_steel: np.ndarray | None = None) -> dict:
    """Fattening and the rebar class's median distance to its bar (see the module docstring), from each
    point's distance to the bars and to the nearest true surface; None where no point is that near.
    ``in_steel`` (which points lie inside a bar) adds fattening's split into the air and the steel."""
    near = to_bars <= NEAR_BAR_M
    rebar = to_bars <= label_threshold_m
    fattened = near & (error > tolerance_m)
    edges = {"fattened_share": _share_of(fattened, near),
             "rebar_median_mm": round(float(np.median(to_bars[rebar])) * 1000, 3) if rebar.any() else None}
    if in_steel is not None:
        edges.update(fattened_in_air_share=_share_of(fattened & ~in_steel, near),
                     fattened_in_steel_share=_share_of(fattened & in_steel, near))
    return edges


def _share_of(part: np.ndarray, whole: np.ndarray) -> float | None:
    return round(float(part.sum() / whole.sum()), 4) if whole.any() else None


def bar_completeness(points: np.ndarray, to_bars: np.ndarray, visible: np.ndarray, visible_bar: np.ndarray,
                     tolerance_m: float = TOLERANCE_M) -> float | None:
    """Share of the visible bar surface with a point of ``points`` within the tolerance: quality's
    ``completeness_bars``, from each point's distance to the bars (``to_bars``, exact within a few
    millimetres, as the labels' distances are).  Only points near a bar can cover it, so the search
    runs over those alone; None when the cameras saw no bar."""
    on_bar = np.asarray(visible_bar) > 0
    if not on_bar.any():
        return None
    near = np.asarray(points)[np.asarray(to_bars) <= tolerance_m + BAR_RELIEF_M]
    if len(near) == 0:
        return 0.0
    gap = cKDTree(near).query(visible[on_bar], distance_upper_bound=tolerance_m, workers=-1)[0]
    return round(float((gap <= tolerance_m).mean()), 4)
