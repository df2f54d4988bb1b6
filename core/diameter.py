"""Diameter of a rebar line instance from its points (Chang et al. 2024, 2.4.1).

A line instance is sliced along its axis; each slice is projected onto the
plane across the axis and classified by a circular Hough transform run once
per candidate diameter: the candidate whose best circle holds the most
inliers wins the slice, and a majority vote over slices names the line.  A
robust least-squares circle per slice gives a measured diameter next to the
classified one, and the slice circle centres give the bar's centreline.

Photogrammetry sees only the camera-facing side of a bar (an arc of about
120-200 degrees), so the point centroid lies off the axis by roughly half a
radius; the circle centres do not, which is why spacing must be measured
between these centrelines.

All lengths are metres except where a name says ``_mm``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Iterable, Sequence, Union

import numpy as np
from scipy import ndimage
from scipy.optimize import least_squares

from . import rebar_tables

Candidate = tuple[str, float]  # (designation, diameter_mm)
CandidateSpec = Union[str, Iterable[Union[str, Candidate]]]

_CNS_NAMES = ("CNS D10", "CNS D13", "CNS D16", "CNS D19", "CNS D22", "CNS D25", "CNS D29", "CNS D32")
_ASTM_NAMES = ("#3", "#4", "#5", "#6", "#7", "#8", "#9", "#10", "#11")


def _candidates_from(designations: Iterable[str]) -> tuple[Candidate, ...]:
    resolved = []
    for name in designations:
        size = rebar_tables.bar_size(name)
        if size is None:
            raise ValueError(f"unknown bar designation {name!r}")
        resolved.append((size.designation, size.diameter_mm))
    return tuple(resolved)


CANDIDATE_SETS: dict[str, tuple[Candidate, ...]] = {
    "cns": _candidates_from(_CNS_NAMES),
    "astm": _candidates_from(_ASTM_NAMES),
}

# Neighbouring standard radii differ by 1.55 mm at the closest (D19/D22).  A
# wrong circle can hug a partial arc: displaced by e towards or away from
# the arc, its radial gap to the arc varies roughly as e*sin(angle) - delta_r,
# so on an arc whose sin spans [s, 1] it holds every point once
# (delta_r + band) / (delta_r - band) <= 1 / s.  A 120-degree arc has s = 0.5,
# so the band must stay below delta_r / 3 (0.52 mm) for the right circle to
# win clean 120-degree arcs outright; 0.45 mm keeps a margin and still holds
# about two thirds of the points at 0.5 mm noise.
DEFAULT_BAND_M = 0.45e-3
DEFAULT_CELL_M = 0.5e-3  # coarse is enough: the peaks only seed an exact refinement
MIN_SLICE_POINTS = 15
_PEAKS_REFINED = 4  # accumulator peaks whose inliers are counted exactly
_LSQ_F_SCALE_M = 0.5e-3  # residual scale past which soft_l1 stops trusting a point
_LSQ_INLIER_M = 1.5e-3


@dataclass
class HoughResult:
    designation: str
    diameter_mm: float
    votes_per_candidate: dict[str, int]
    centre: np.ndarray  # (2,) centre of the winning circle in the section plane


@dataclass
class CircleFit:
    centre: np.ndarray  # (2,)
    radius_m: float
    rms_m: float  # over inliers
    inliers: int  # points within _LSQ_INLIER_M of the circle

    @property
    def diameter_mm(self) -> float:
        return 2000.0 * self.radius_m


@dataclass
class SliceResult:
    station_m: float  # slice middle, along the axis from the frame origin
    n_points: int
    hough: HoughResult
    lsq: CircleFit
    centre_3d: np.ndarray  # (3,) LSQ circle centre lifted back into 3D


@dataclass
class LineDiameter:
    designation_hough: str | None
    vote_share: float  # fraction of slices that voted for designation_hough
    designation_lsq: str | None
    diameter_lsq_mm: float  # median of the slice LSQ diameters
    centreline_origin: np.ndarray  # (3,) a point on the fitted axis
    centreline_direction: np.ndarray  # (3,) unit
    slices: list[SliceResult] = field(default_factory=list)

    @property
    def agree(self) -> bool:
        return self.designation_hough is not None and self.designation_hough == self.designation_lsq


# --- candidates ------------------------------------------------------------------------------

def resolve_candidates(candidates: CandidateSpec) -> tuple[Candidate, ...]:
    """A set name ("cns", "astm"), designations, or (designation, diameter_mm) pairs."""
    if isinstance(candidates, str):
        return CANDIDATE_SETS[candidates.lower()]
    resolved = []
    for item in candidates:
        if isinstance(item, str):
            resolved.extend(_candidates_from([item]))
        else:
            name, diameter_mm = item
            resolved.append((str(name), float(diameter_mm)))
    if not resolved:
        raise ValueError("no candidate diameters")
    return tuple(resolved)


def nearest_designation(diameter_mm: float, candidates: CandidateSpec = CANDIDATE_SETS["cns"]) -> str | None:
    if not np.isfinite(diameter_mm):
        return None
    return min(resolve_candidates(candidates), key=lambda c: abs(c[1] - diameter_mm))[0]


# --- axis and sections ----------------------------------------------------------------------

def _perpendicular_basis(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Cross with the world axis least aligned with the bar, so the basis never degenerates.
    helper = np.eye(3)[np.argmin(np.abs(direction))]
    u = np.cross(direction, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(direction, u)


def _canonical_sign(direction: np.ndarray) -> np.ndarray:
    # SVD's sign is arbitrary; fixing it keeps stations and bases reproducible.
    return direction if direction[np.argmax(np.abs(direction))] > 0 else -direction


def axis_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(origin, direction, u, v): centroid, principal direction, and a right-handed cross basis."""
    points = np.asarray(points, dtype=float)
    origin = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - origin, full_matrices=False)
    direction = _canonical_sign(vt[0])
    u, v = _perpendicular_basis(direction)
    return origin, direction, u, v


def _stations(points: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    return (np.asarray(points, dtype=float) - origin) @ direction


def _slice_bins(stations: np.ndarray, slice_length_m: float) -> tuple[np.ndarray, int]:
    index = np.floor((stations - stations.min()) / slice_length_m).astype(int)
    return index, int(index.max()) + 1 if len(index) else 0


def cross_sections(points: np.ndarray, origin: np.ndarray, direction: np.ndarray, u: np.ndarray,
                   v: np.ndarray, slice_length_m: float,
                   min_points: int = MIN_SLICE_POINTS) -> list[np.ndarray]:
    """Points of each slice along the axis, as (M, 2) coordinates in the (u, v) plane."""
    return [section for _, section in _sections_with_stations(points, origin, direction, u, v,
                                                              slice_length_m, min_points)]


def _sections_with_stations(points, origin, direction, u, v, slice_length_m, min_points):
    points = np.asarray(points, dtype=float)
    if len(points) == 0:
        return []
    stations = _stations(points, origin, direction)
    index, n_slices = _slice_bins(stations, slice_length_m)
    local = points - origin
    planar = np.column_stack([local @ u, local @ v])
    out = []
    for i in range(n_slices):
        members = index == i
        if members.sum() >= min_points:
            out.append((float(stations[members].mean()), planar[members]))
    return out


# --- Hough ----------------------------------------------------------------------------------

def _ring(radius_m: float, cell_m: float) -> np.ndarray:
    """(2, n) offsets around a circle, about a cell apart: the disk smoothing fills any gaps."""
    n = max(16, int(np.ceil(2 * np.pi * radius_m / cell_m)))
    angles = np.arange(n) * (2 * np.pi / n)
    return radius_m * np.vstack([np.cos(angles), np.sin(angles)])


def _disk_kernel(radius_cells: float) -> np.ndarray:
    r = int(np.ceil(radius_cells))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return (x * x + y * y <= radius_cells * radius_cells + 1e-9).astype(np.float32)


def _accumulate(points2d: np.ndarray, radius_m: float, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Thin-circle votes and the grid's corner.

    Neighbouring ring samples may drop the same point's vote into one cell twice; that only
    weights the approximate count, since the peaks are recounted exactly afterwards.
    """
    corner = points2d.min(axis=0) - radius_m - 2 * cell_m
    shape = np.ceil((points2d.max(axis=0) + radius_m + 2 * cell_m - corner) / cell_m).astype(int) + 1
    grid_points = (points2d - corner) / cell_m
    ring = _ring(radius_m, cell_m) / cell_m
    # Per axis and in int32 rather than one (N, n, 2) int64 broadcast: several times faster.
    rows = (grid_points[:, 0, None] + ring[0]).astype(np.int32)
    cols = (grid_points[:, 1, None] + ring[1]).astype(np.int32)
    votes = np.bincount((rows * np.int32(shape[1]) + cols).ravel(), minlength=int(shape[0] * shape[1]))
    return votes.reshape(shape), corner


def _peak_cells(smoothed: np.ndarray, count: int, suppress_cells: int) -> list[tuple[int, int]]:
    """The highest cells, each at least suppress_cells from the others (greedy suppression)."""
    remaining = smoothed.copy()
    peaks = []
    for _ in range(count):
        row, col = np.unravel_index(int(np.argmax(remaining)), remaining.shape)
        if remaining[row, col] <= 0:
            break
        peaks.append((row, col))
        remaining[max(row - suppress_cells, 0):row + suppress_cells + 1,
                  max(col - suppress_cells, 0):col + suppress_cells + 1] = 0
    return peaks


def _radial_residuals(points2d: np.ndarray, centre: np.ndarray, radius_m: float) -> np.ndarray:
    return np.linalg.norm(points2d - centre, axis=1) - radius_m


def _circle_score(points2d: np.ndarray, centre: np.ndarray, radius_m: float,
                  band_m: float) -> tuple[int, float]:
    """(inliers, -mean |residual| of the inliers): more inliers first, then a tighter fit."""
    residual = np.abs(_radial_residuals(points2d, centre, radius_m))
    inlier = residual <= band_m
    votes = int(np.count_nonzero(inlier))
    return votes, -float(residual[inlier].mean()) if votes else -np.inf


def _refine_centre(points2d: np.ndarray, centre: np.ndarray, radius_m: float, band_m: float,
                   iterations: int = 4) -> tuple[tuple[int, float], np.ndarray]:
    """Gauss-Newton on the inliers with the radius held, keeping the best-scoring centre.

    The inlier count alone plateaus once every point is inside the band; ranking equal counts
    by the residual lets the centre keep converging, so a clean arc ends on its true centre.
    """
    best = (_circle_score(points2d, centre, radius_m, band_m), centre)
    for _ in range(iterations):
        offsets = points2d - centre
        dist = np.sqrt((offsets ** 2).sum(axis=1))
        inlier = (np.abs(dist - radius_m) <= band_m) & (dist > 0)
        if np.count_nonzero(inlier) < 3:
            break
        unit = offsets[inlier] / dist[inlier, None]
        (a, b), (_, c) = unit.T @ unit
        det = a * c - b * b
        if det <= 1e-9 * (a + c) ** 2:  # inliers along a line leave the centre undetermined
            break
        # residual d - r falls by unit . step when the centre moves by step
        gx, gy = unit.T @ (dist[inlier] - radius_m)
        centre = centre + np.array([c * gx - b * gy, a * gy - b * gx]) / det
        score = _circle_score(points2d, centre, radius_m, band_m)
        if score > best[0]:
            best = (score, centre)
    return best


def _best_circle(points2d: np.ndarray, radius_m: float, cell_m: float,
                 band_m: float) -> tuple[tuple[int, float], np.ndarray]:
    if len(points2d) == 0:
        return (0, -np.inf), np.full(2, np.nan)
    votes, corner = _accumulate(points2d, radius_m, cell_m)
    smoothed = ndimage.correlate(votes.astype(np.float32), _disk_kernel(band_m / cell_m), mode="constant")
    best = ((-1, -np.inf), np.full(2, np.nan))
    for row, col in _peak_cells(smoothed, _PEAKS_REFINED, suppress_cells=2):
        start = corner + (np.array([row, col]) + 0.5) * cell_m
        candidate = _refine_centre(points2d, start, radius_m, band_m)
        if candidate[0] > best[0]:
            best = candidate
    return best


def hough_circle(points2d: np.ndarray, radius_m: float, cell_m: float = DEFAULT_CELL_M,
                 band_m: float = DEFAULT_BAND_M) -> tuple[int, np.ndarray]:
    """(votes, centre) of the best circle of this radius: votes are the points within band of it.

    The thin-circle accumulator, summed over a disk of the band's radius, counts each centre's
    inliers approximately (a point's vote circle passes within band of a centre exactly when the
    point lies within band of the circle around it); the top peaks are then counted exactly.
    """
    (votes, _), centre = _best_circle(np.asarray(points2d, dtype=float), radius_m, cell_m, band_m)
    return votes, centre


def classify_hough(points2d: np.ndarray, candidates: CandidateSpec = CANDIDATE_SETS["cns"],
                   cell_m: float = DEFAULT_CELL_M, band_m: float = DEFAULT_BAND_M) -> HoughResult:
    """The candidate whose best circle holds most inliers.

    Ties go to the circle whose inliers sit closest to it (smallest mean absolute residual): a
    wrong radius that ties on a partial arc only touches it, so its inliers spread across the
    whole band, while the right one's cluster around zero.
    """
    points2d = np.asarray(points2d, dtype=float)
    scored = []
    for name, diameter_mm in resolve_candidates(candidates):
        score, centre = _best_circle(points2d, diameter_mm / 2000.0, cell_m, band_m)
        scored.append((score, name, diameter_mm, centre))
    _, name, diameter_mm, centre = max(scored, key=lambda s: s[0])
    return HoughResult(name, diameter_mm, {s[1]: s[0][0] for s in scored}, centre)


# --- least squares --------------------------------------------------------------------------

def _kasa(points2d: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic fit, linear and good enough to start from (it shrinks radii on short noisy arcs)."""
    design = np.column_stack([points2d, np.ones(len(points2d))])
    target = (points2d ** 2).sum(axis=1)
    (a, b, c), *_ = np.linalg.lstsq(design, target, rcond=None)
    centre = np.array([a, b]) / 2
    return centre, float(np.sqrt(max(c + centre @ centre, 0.0)))


def fit_circle_lsq(points2d: np.ndarray, f_scale_m: float = _LSQ_F_SCALE_M) -> CircleFit:
    """Kasa start, then geometric least squares with a soft_l1 loss against outliers."""
    points2d = np.asarray(points2d, dtype=float)
    if len(points2d) < 3:
        raise ValueError("a circle needs at least 3 points")
    # Work in millimetres about the centroid: residuals near 1 keep the solver's tolerances sensible.
    shift = points2d.mean(axis=0)
    local_mm = (points2d - shift) * 1000.0
    centre0, radius0 = _kasa(local_mm)

    def residuals(params):
        return np.linalg.norm(local_mm - params[:2], axis=1) - params[2]

    def jacobian(params):
        offsets = local_mm - params[:2]
        dist = np.maximum(np.linalg.norm(offsets, axis=1), 1e-12)
        return np.column_stack([-offsets / dist[:, None], -np.ones(len(dist))])

    solution = least_squares(residuals, np.array([*centre0, radius0]), jac=jacobian,
                             loss="soft_l1", f_scale=f_scale_m * 1000.0)
    centre_mm, radius_mm = solution.x[:2], abs(float(solution.x[2]))
    residual_mm = np.abs(residuals(solution.x))
    inlier = residual_mm <= _LSQ_INLIER_M * 1000.0
    rms_mm = float(np.sqrt(np.mean(residual_mm[inlier] ** 2))) if inlier.any() else float("nan")
    return CircleFit(shift + centre_mm / 1000.0, radius_mm / 1000.0, rms_mm / 1000.0, int(inlier.sum()))


# --- line instance --------------------------------------------------------------------------

def _fit_line_3d(centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    origin = centres.mean(axis=0)
    _, _, vt = np.linalg.svd(centres - origin, full_matrices=False)
    return origin, _canonical_sign(vt[0])


def _robust_line_3d(centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Line through the slice centres, refitted without slices far off it (a crossing bar, a bad arc)."""
    origin, direction = _fit_line_3d(centres)
    if len(centres) < 4:
        return origin, direction
    offsets = centres - origin
    distance = np.linalg.norm(offsets - np.outer(offsets @ direction, direction), axis=1)
    scale = 1.4826 * np.median(distance)
    keep = distance <= max(3 * scale, 0.2e-3)
    return _fit_line_3d(centres[keep]) if keep.sum() >= 2 else (origin, direction)


def _inspect_slices(points, origin, direction, u, v, candidates, slice_length_m) -> list[SliceResult]:
    results = []
    for station, section in _sections_with_stations(points, origin, direction, u, v,
                                                    slice_length_m, MIN_SLICE_POINTS):
        hough = classify_hough(section, candidates)
        lsq = fit_circle_lsq(section)
        centre_3d = origin + station * direction + lsq.centre[0] * u + lsq.centre[1] * v
        results.append(SliceResult(station, len(section), hough, lsq, centre_3d))
    return results


def _majority(labels: Sequence[str]) -> tuple[str | None, float]:
    if not labels:
        return None, 0.0
    # most_common keeps first-seen order among equal counts, so ties resolve by slice order.
    label, count = Counter(labels).most_common(1)[0]
    return label, count / len(labels)


def inspect_line(points: np.ndarray, candidates: CandidateSpec = CANDIDATE_SETS["cns"],
                 slice_length_m: float = 0.05, axis_iterations: int = 2) -> LineDiameter:
    """Classify one line instance's diameter and fit its centreline.

    The PCA axis of a half-seen, outlier-laden bar is slightly off, which skews every section
    into an ellipse; so the slices are cut again across the centreline they produced.

    The LSQ designation is the candidate nearest the median of the slice diameters rather than
    one fit over all slices pooled: pooling needs every slice's centre to be right first, and a
    slice spoiled by a crossing bar, a short arc or a bend then drags the whole estimate, while
    the median simply outvotes it, as the Hough vote does.
    """
    candidates = resolve_candidates(candidates)
    points = np.asarray(points, dtype=float)
    origin, direction, u, v = axis_frame(points)
    slices: list[SliceResult] = []
    for _ in range(max(1, axis_iterations)):
        slices = _inspect_slices(points, origin, direction, u, v, candidates, slice_length_m)
        if len(slices) < 2:
            break
        origin, direction = _robust_line_3d(np.array([s.centre_3d for s in slices]))
        u, v = _perpendicular_basis(direction)
    designation_hough, share = _majority([s.hough.designation for s in slices])
    diameter_mm = float(np.median([s.lsq.diameter_mm for s in slices])) if slices else float("nan")
    return LineDiameter(designation_hough, share, nearest_designation(diameter_mm, candidates), diameter_mm,
                        origin, direction, slices)
