"""Whether a sample's cloud can be used: one judgement for the sample, the sweeps and every benchmark.

A run that produced points is not yet a success.  A cloud counts as usable only when all of these hold:

- it covers at least ``MIN_BAR_COMPLETENESS`` (50 %) of the visible bar surface: quality's
  ``completeness_bars``, the share of what the cameras' exact depth saw of the bars with a point
  within 2 mm.  Under half, most spacings and diameters cannot be measured, and a network trained on
  it learns bars with holes in them.  A run with 0.0 % bar completeness (a cloud of ground only) is
  the case this rule is for;
- its cameras lie within ``MAX_CAMERA_RMSE_MM`` (1 mm RMS) of the true ones after alignment
  (photogrammetry's ``alignment.camera_rmse_mm``).  A pose error of a millimetre moves a bar by as
  much, the inspection's whole spacing budget (MAE <= 1 mm); SfM's own failure limit (20 mm) only
  rejects wrong models.  Modes on exact poses (``mesh``, ``depth``, ``--pose-source known``) count 0;
- every bar the cameras see is in the cloud.  A bar counts as seen when its visible surface (1 mm
  grid) holds at least ``MIN_SEEN_POINTS`` points: about a square centimetre, a D10's width over a
  centimetre of its length; less is a glimpse past another bar that no reconstruction is expected to
  keep.  It counts as present when at least ``MIN_BAR_POINTS`` points of the cloud carry its id.  A
  label reaches 5 mm off a bar (truth/labels.py), so points that float off a neighbour or the ground
  can carry the id of a bar that was lost: on the tests' small scene (4 x 4 bars, 8 walk views at
  320 x 240) sfm-mvs covered none of the bars, yet 8 points carried one bar's id.  Ten points is more
  than such strays and far less than a bar kept in part (22 points on the same scene's thinnest-kept
  bar at 12 views, thousands in depth mode).

``mesh`` samples every bar's true surface: every bar counts as seen and its bar completeness is 1.

The judgement is the ``usable`` block of a sample's metrics.json: ``{"ok": bool, "failures":
[reasons], ...}`` with the numbers it was judged on.
"""

from __future__ import annotations

import numpy as np

MIN_BAR_COMPLETENESS = 0.5
MAX_CAMERA_RMSE_MM = 1.0
MIN_SEEN_POINTS = 100  # visible-surface points on the 1 mm grid: about 1 cm^2 of the bar
MIN_BAR_POINTS = 10


def seen_bars(visible_bar: np.ndarray) -> list[int]:
    """The bars whose visible surface (bar id per point of pipeline/sample.py's visible_surface) is large enough to count."""
    ids, counts = np.unique(np.asarray(visible_bar)[np.asarray(visible_bar) > 0], return_counts=True)
    return sorted(int(i) for i, n in zip(ids, counts) if n >= MIN_SEEN_POINTS)


def present_bars(cloud_instance: np.ndarray) -> set[int]:
    """The bars with at least MIN_BAR_POINTS points of the cloud labelled with their id."""
    ids, counts = np.unique(np.asarray(cloud_instance)[np.asarray(cloud_instance) > 0], return_counts=True)
    return {int(i) for i, n in zip(ids, counts) if n >= MIN_BAR_POINTS}


def judge(completeness_bars: float | None, camera_rmse_mm: float | None, seen: list[int],
          cloud_instance: np.ndarray) -> dict:
    """The usable block of a cloud: its bar completeness, its cameras' error (0 for exact poses, None
    when unknown) and the bars the cameras see, against the labels of its points."""
    failures = []
    if completeness_bars is None:
        failures.append("the cameras saw no bar")
    elif completeness_bars < MIN_BAR_COMPLETENESS:
        failures.append(f"the cloud covers {completeness_bars:.1%} of the visible bar surface, "
                        f"under {MIN_BAR_COMPLETENESS:.0%}")
    if camera_rmse_mm is None:
        failures.append("the camera error is unknown")
    elif camera_rmse_mm >= MAX_CAMERA_RMSE_MM:
        failures.append(f"the cameras are {camera_rmse_mm:.2f} mm RMS from the true ones, "
                        f"not under {MAX_CAMERA_RMSE_MM:g} mm")
    present = present_bars(cloud_instance)
    missing = [bar for bar in seen if bar not in present]
    if missing:
        failures.append(f"{len(missing)} of the {len(seen)} bars the cameras see "
                        f"{'is' if len(missing) == 1 else 'are'} missing from the cloud (ids "
                        f"{', '.join(map(str, missing))})")
    return {"ok": not failures, "failures": failures, "completeness_bars": completeness_bars,
            "camera_rmse_mm": camera_rmse_mm, "bars_seen": len(seen), "bars_missing": missing}


def not_reconstructed(reason: str) -> dict:
    """The usable block of a run that made no cloud."""
    return {"ok": False, "failures": [reason], "completeness_bars": None, "camera_rmse_mm": None,
            "bars_seen": None, "bars_missing": None}


def usable_of(metrics: dict) -> dict:
    """A sample's usable block (metrics.json); a run from before the rule has none and counts as not judged."""
    return metrics.get("usable") or not_reconstructed("not judged: the sample predates the usable-output rule")
