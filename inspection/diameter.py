"""Diameter of a rebar line instance from its points (Chang et al. 2024, 2.4.1).

A line instance is sliced along its axis; each slice is projected onto the
plane across the axis and classified by a circular Hough transform run once
per candidate diameter: the candidate whose best circle holds the most
inliers wins the slice, and a majority vote over slices names the line.  A
robust least-squares circle per slice gives a measured diameter next to the
classified one, and the slice circle centres give the bar's centreline.

Photogrammetry sees only the camera-facing side of a bar (an arc of about
120-200 degrees), so the point centroid lies off the axis by up to two thirds
of a radius; the circle centres do not, which is why spacing must be measured
between these centrelines.

All lengths are metres except where a name says ``_mm``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Iterable, Sequence, Union

import numpy as np
from scipy import ndimage
from scipy.optimize import least_squares

from ..model import rebar_tables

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

# Neighbouring standard radii differ by 1.55 mm at the closest (D19/D22), so the band stays
# well inside half that gap.  On a partial arc a wrong radius can hold as many points as the
# right one: displaced by e towards or away from the arc, its radial gap to the arc runs
# roughly as e*sin(angle) - delta_r, so it holds a whole arc whose sine spans [s, 1] once
# (delta_r + band) / (delta_r - band) <= 1 / s.  On a 120-degree arc (s = 0.5) that happens
# for any band over delta_r / 3, about 0.52 mm.  A band that narrow avoids the tie but drops
# inliers under noise (at 1 mm noise on half arcs it classified 90 % right against 92 % at
# 0.6 mm), so the band is 0.6 mm and the tie-break in classify_hough settles the clean ties.
DEFAULT_BAND_M = 0.6e-3
DEFAULT_CELL_M = 0.5e-3  # coarse is enough: the peaks only seed an exact refinement
MIN_SLICE_POINTS = 15
_PEAKS_REFINED = 4  # accumulator peaks whose inliers are counted exactly
_LSQ_F_SCALE_M = 0.5e-3  # residual scale past which the robust loss stops trusting a point
_LSQ_INLIER_M = 1.5e-3  # three loss scales
_LSQ_REFITS = 2
# A slice's least-squares circle is trusted only near the Hough circle it started from: a fit on a
# short or cluttered arc can run away (diameters of 1e10 mm were seen on site-size depth clouds),
# and one such centre used to tip the whole bar's axis.  Beyond these bounds the Hough circle stands.
_RUNAWAY_RADIUS_SHARE = 0.5  # |r_lsq - r_hough| above this share of r_hough
_RUNAWAY_CENTRE_SHARE = 0.75  # |c_lsq - c_hough| above this share of r_hough
_AXIS_MIN_REACH_M = 1.0e-3  # slice centres within this of the axis always count as on it
_AXIS_MAX_TURN_DEG = 10.0  # a refitted axis turned further than this from the points' own is not believed
# A slice's circles are fitted to at most this many of its points, drawn evenly at random: a dense
# cloud's slices hold thousands, which pin a circle no better than the noise allows and cost in
# proportion (the vote and the fits scale with the points).
MAX_SECTION_POINTS = 1024
MAX_SLICES = 30  # a long bar is sliced into at most this many sections: enough for the vote and the axis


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
    station_m: float  # along the returned centreline, from its origin
    n_points: int
    hough: HoughResult
    lsq: CircleFit
    centre_3d: np.ndarray  # (3,) circle centre lifted back into 3D (LSQ's, or Hough's where LSQ ran away)
    runaway: bool = False  # the LSQ fit left the Hough circle's neighbourhood and was not used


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


def cross_sections(points: np.ndarray, origin: np.ndarray, direction: np.ndarray, u: np.ndarray,
                   v: np.ndarray, slice_length_m: float,
                   min_points: int = MIN_SLICE_POINTS) -> list[np.ndarray]:
    """Points of each slice along the axis, as (M, 2) coordinates in the (u, v) plane."""
    return [section for _, section in _stationed_sections(points, origin, direction, u, v,
                                                          slice_length_m, min_points)]


def _stationed_sections(points, origin, direction, u, v, slice_length_m,
                        min_points) -> list[tuple[float, np.ndarray]]:
    """(mean station, section) per slice; slices too sparse to hold a circle are dropped."""
    local = np.asarray(points, dtype=float).reshape(-1, 3) - origin
    if len(local) == 0:
        return []
    stations = local @ direction
    slice_index = np.floor((stations - stations.min()) / slice_length_m).astype(int)
    planar = np.column_stack([local @ u, local @ v])
    sections = []
    for i in range(int(slice_index.max()) + 1):
        members = slice_index == i
        if np.count_nonzero(members) >= min_points:
            sections.append((float(stations[members].mean()), planar[members]))
    return sections


# --- Hough ----------------------------------------------------------------------------------

@lru_cache(maxsize=64)
def _ring(radius_m: float, cell_m: float) -> np.ndarray:
    """(2, n) offsets around a circle, about a cell apart: the disk smoothing fills any gaps."""
    n = max(16, int(np.ceil(2 * np.pi * radius_m / cell_m)))
    angles = np.arange(n) * (2 * np.pi / n)
    return _read_only(radius_m * np.vstack([np.cos(angles), np.sin(angles)]))


@lru_cache(maxsize=16)
def _disk_kernel(radius_cells: float) -> np.ndarray:
    r = int(np.ceil(radius_cells))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    return _read_only((x * x + y * y <= radius_cells * radius_cells + 1e-9).astype(np.float32))


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False  # cached and shared between calls
    return array


def _accumulate(points2d: np.ndarray, radius_m: float, cell_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Thin-circle votes and the grid's corner.

    Neighbouring ring samples may drop the same point's vote into one cell twice; that only
    weights the approximate count, since the peaks are recounted exactly afterwards.
    """
    corner = points2d.min(axis=0) - radius_m - 2 * cell_m
    shape = np.ceil((points2d.max(axis=0) + radius_m + 2 * cell_m - corner) / cell_m).astype(int) + 1
    grid_points = (points2d - corner) / cell_m
    ring = _ring(float(radius_m), float(cell_m)) / cell_m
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


def _seed_centres(points2d: np.ndarray, radius_m: float, cell_m: float, band_m: float) -> np.ndarray:
    """(K, 2) centres at the accumulator's top peaks.

    The thin-circle votes summed over a disk of the band's radius count each centre's inliers
    approximately: a point's vote circle passes within band of a centre exactly when the point
    lies within band of the circle around that centre.
    """
    votes, corner = _accumulate(points2d, radius_m, cell_m)
    smoothed = ndimage.correlate(votes.astype(np.float32), _disk_kernel(float(band_m / cell_m)), mode="constant")
    peaks = _peak_cells(smoothed, _PEAKS_REFINED, suppress_cells=2)
    return corner + (np.array(peaks, dtype=float).reshape(-1, 2) + 0.5) * cell_m


def _score(points2d: np.ndarray, centres: np.ndarray, radii: np.ndarray, band_m: float):
    """Per circle: offsets, distances, residuals, inlier mask, votes and mean |residual| of inliers."""
    offsets = points2d[None, :, :] - centres[:, None, :]
    dist = np.sqrt(np.einsum("bij,bij->bi", offsets, offsets))
    residual = dist - radii[:, None]
    inlier = (np.abs(residual) <= band_m) & (dist > 0)
    votes = np.count_nonzero(inlier, axis=1)
    spread = np.where(inlier, np.abs(residual), 0.0).sum(axis=1) / np.maximum(votes, 1)
    return offsets, dist, residual, inlier, votes, np.where(votes > 0, spread, np.inf)


def _better(votes, spread, best_votes, best_spread) -> np.ndarray:
    return (votes > best_votes) | ((votes == best_votes) & (spread < best_spread))


def _refine_centres(points2d: np.ndarray, centres: np.ndarray, radii: np.ndarray, band_m: float,
                    iterations: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Newton on each circle's inliers with its radius held, all circles at once.

    Returns the best (votes, spread, centre) seen per circle.  Votes alone plateau once every
    point is inside the band; ranking equal votes by the spread (mean |residual| of the
    inliers) lets a centre keep converging, so a clean arc ends on its true centre.
    """
    best_votes = np.full(len(centres), -1)
    best_spread = np.full(len(centres), np.inf)
    best_centres = centres.copy()
    for step_index in range(iterations + 1):
        offsets, dist, residual, inlier, votes, spread = _score(points2d, centres, radii, band_m)
        better = _better(votes, spread, best_votes, best_spread)
        best_votes[better], best_spread[better], best_centres[better] = votes[better], spread[better], centres[better]
        if step_index == iterations:
            break
        weight = inlier / np.where(dist > 0, dist, 1.0)
        ux, uy = offsets[..., 0] * weight, offsets[..., 1] * weight  # unit vectors, zero off the band
        a, b, c = (ux * ux).sum(1), (ux * uy).sum(1), (uy * uy).sum(1)
        gx, gy = (ux * residual).sum(1), (uy * residual).sum(1)
        det = a * c - b * b
        # Too few inliers, or all along a line, leave the centre undetermined: hold it.
        solvable = (votes >= 3) & (det > 1e-9 * (a + c) ** 2)
        det = np.where(solvable, det, 1.0)
        # residual d - r falls by unit . step when the centre moves by step
        step = np.column_stack([c * gx - b * gy, a * gy - b * gx]) / det[:, None]
        centres = centres + np.where(solvable[:, None], step, 0.0)
    return best_votes, best_spread, best_centres


def _best_circles(points2d: np.ndarray, radii: np.ndarray, cell_m: float,
                  band_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per radius: (votes, spread, centre) of its best circle."""
    if len(points2d) == 0:
        return np.zeros(len(radii), int), np.full(len(radii), np.inf), np.full((len(radii), 2), np.nan)
    seeds = [_seed_centres(points2d, r, cell_m, band_m) for r in radii]
    owner = np.repeat(np.arange(len(radii)), [len(s) for s in seeds])
    # Every seed of every radius refined in one batch: numpy's per-call cost dominates 200 points.
    votes, spread, centres = _refine_centres(points2d, np.vstack(seeds), radii[owner], band_m)
    # Sorted by radius, then most votes, then least spread: each radius's first row is its best.
    order = np.lexsort((spread, -votes, owner))
    _, first = np.unique(owner[order], return_index=True)
    best = order[first]
    return votes[best], spread[best], centres[best]


def hough_circle(points2d: np.ndarray, radius_m: float, cell_m: float = DEFAULT_CELL_M,
                 band_m: float = DEFAULT_BAND_M) -> tuple[int, np.ndarray]:
    """(votes, centre) of the best circle of this radius: votes are the points within band of it.

    Accumulator peaks seed the centres; each is refined and its inliers counted exactly.
    """
    votes, _, centres = _best_circles(np.asarray(points2d, dtype=float), np.array([radius_m]), cell_m, band_m)
    return int(votes[0]), centres[0]


def classify_hough(points2d: np.ndarray, candidates: CandidateSpec = CANDIDATE_SETS["cns"],
                   cell_m: float = DEFAULT_CELL_M, band_m: float = DEFAULT_BAND_M) -> HoughResult:
    """The candidate whose best circle holds most inliers.

    Ties go to the circle whose inliers sit closest to it (smallest mean |residual|): a wrong
    radius that holds every point of a short arc only grazes it, its inliers spread over the
    whole band, while the right circle's cluster within the noise.
    """
    resolved = resolve_candidates(candidates)
    radii = np.array([diameter_mm / 2000.0 for _, diameter_mm in resolved])
    votes, spread, centres = _best_circles(np.asarray(points2d, dtype=float), radii, cell_m, band_m)
    winner = max(range(len(resolved)), key=lambda i: (votes[i], -spread[i]))
    name, diameter_mm = resolved[winner]
    return HoughResult(name, diameter_mm, {n: int(v) for (n, _), v in zip(resolved, votes)}, centres[winner])


# --- least squares --------------------------------------------------------------------------

def _kasa(points2d: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic fit, linear and good enough to start from (it shrinks radii on short noisy arcs)."""
    design = np.column_stack([points2d, np.ones(len(points2d))])
    target = (points2d ** 2).sum(axis=1)
    (a, b, c), *_ = np.linalg.lstsq(design, target, rcond=None)
    centre = np.array([a, b]) / 2
    return centre, float(np.sqrt(max(c + centre @ centre, 0.0)))


def fit_circle_lsq(points2d: np.ndarray, f_scale_m: float = _LSQ_F_SCALE_M,
                   initial: tuple[np.ndarray, float] | None = None) -> CircleFit:
    """Robust geometric least-squares circle.

    It starts from ``initial`` (centre, radius_m) when given, else from the algebraic fit.  The
    loss is Cauchy rather than soft_l1 or Huber: those grow linearly far out, so outliers
    inside a partial arc keep pulling, and on 120-180 degree arcs with 5 % outliers within
    three radii soft_l1 missed the diameter by several millimetres one time in ten.  Two
    refits on the points within _LSQ_INLIER_M then drop the outliers' remaining pull.
    """
    points2d = np.asarray(points2d, dtype=float)
    if len(points2d) < 3:
        raise ValueError("a circle needs at least 3 points")
    # Work in millimetres about the centroid: residuals near 1 keep the solver's tolerances sensible.
    shift = points2d.mean(axis=0)
    local_mm = (points2d - shift) * 1000.0
    if initial is not None and np.all(np.isfinite(initial[0])):
        centre_mm, radius_mm = (np.asarray(initial[0], dtype=float) - shift) * 1000.0, initial[1] * 1000.0
    else:
        centre_mm, radius_mm = _kasa(local_mm)
    params = np.array([*centre_mm, radius_mm])
    used = np.ones(len(local_mm), dtype=bool)
    for _ in range(1 + _LSQ_REFITS):
        params = _geometric_fit(local_mm[used], params, f_scale_m * 1000.0)
        residual_mm = np.abs(np.linalg.norm(local_mm - params[:2], axis=1) - params[2])
        within = residual_mm <= _LSQ_INLIER_M * 1000.0
        # fewer than 3 inliers fit no circle; the same inliers again would only give the same circle
        if np.count_nonzero(within) < 3 or np.array_equal(within, used):
            break
        used = within
    rms_mm = float(np.sqrt(np.mean(residual_mm[within] ** 2))) if within.any() else float("nan")
    return CircleFit(shift + params[:2] / 1000.0, abs(float(params[2])) / 1000.0, rms_mm / 1000.0,
                     int(np.count_nonzero(within)))


def _geometric_fit(points_mm: np.ndarray, start: np.ndarray, f_scale_mm: float) -> np.ndarray:
    """(cx, cy, r) minimising the Cauchy loss of the radial residuals."""
    def residuals(params):
        return np.linalg.norm(points_mm - params[:2], axis=1) - params[2]

    def jacobian(params):
        offsets = points_mm - params[:2]
        dist = np.maximum(np.linalg.norm(offsets, axis=1), 1e-12)
        return np.column_stack([-offsets / dist[:, None], -np.ones(len(dist))])

    return least_squares(residuals, start, jac=jacobian, loss="cauchy", f_scale=f_scale_mm).x


# --- line instance --------------------------------------------------------------------------

def _fit_line_3d(centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    origin = centres.mean(axis=0)
    _, _, vt = np.linalg.svd(centres - origin, full_matrices=False)
    return origin, _canonical_sign(vt[0])


def _distance_to_line(points: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    offsets = points - origin
    return np.linalg.norm(offsets - np.outer(offsets @ direction, direction), axis=1)


def _robust_line_3d(centres: np.ndarray, prior_origin: np.ndarray,
                    prior_direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Line through the slice centres, without the slices far off it (a crossing bar, a bad arc).

    The outliers are judged against the axis the slices were cut across, not against a first fit
    through all centres: one centre metres away turns such a fit towards itself, and every other
    slice then looks like the outlier.  Twice: the second pass judges against the first fit."""
    origin, direction = prior_origin, prior_direction
    for _ in range(2):
        distance = _distance_to_line(centres, origin, direction)
        typical = np.median(distance)
        keep = distance <= typical + max(3 * 1.4826 * np.median(np.abs(distance - typical)), _AXIS_MIN_REACH_M)
        if keep.sum() < 2:
            break
        origin, direction = _fit_line_3d(centres[keep])
    if abs(direction @ prior_direction) < np.cos(np.radians(_AXIS_MAX_TURN_DEG)):
        return prior_origin, prior_direction
    return origin, direction


def _inspect_slices(points, origin, direction, u, v, candidates, slice_length_m) -> list[SliceResult]:
    results = []
    for station, section in _stationed_sections(points, origin, direction, u, v,
                                                slice_length_m, MIN_SLICE_POINTS):
        fitted = _thinned(section)
        hough = classify_hough(fitted, candidates)
        # The Hough circle ignores outliers, so starting there keeps LSQ in the bar's basin.
        lsq = fit_circle_lsq(fitted, initial=(hough.centre, hough.diameter_mm / 2000.0))
        runaway = _ran_away(lsq, hough)
        centre = hough.centre if runaway else lsq.centre
        centre_3d = origin + station * direction + centre[0] * u + centre[1] * v
        results.append(SliceResult(station, len(section), hough, lsq, centre_3d, runaway))
    return results


def _thinned(section: np.ndarray) -> np.ndarray:
    """At most MAX_SECTION_POINTS of the section, the same ones for the same section."""
    if len(section) <= MAX_SECTION_POINTS:
        return section
    keep = np.random.default_rng(len(section)).choice(len(section), MAX_SECTION_POINTS, replace=False)
    return section[np.sort(keep)]


def _ran_away(lsq: CircleFit, hough: HoughResult) -> bool:
    radius = hough.diameter_mm / 2000.0
    return not (np.all(np.isfinite(lsq.centre)) and np.isfinite(lsq.radius_m)
                and abs(lsq.radius_m - radius) <= _RUNAWAY_RADIUS_SHARE * radius
                and np.linalg.norm(lsq.centre - hough.centre) <= _RUNAWAY_CENTRE_SHARE * radius)


def _majority(slices: Sequence[SliceResult], diameter_lsq_mm: float) -> tuple[str | None, float]:
    """Most common slice designation and its share; a tied vote goes to the one nearest the LSQ diameter."""
    if not slices:
        return None, 0.0
    counts = Counter(s.hough.designation for s in slices)
    diameters = {s.hough.designation: s.hough.diameter_mm for s in slices}
    top = max(counts.values())
    tied = [name for name, count in counts.items() if count == top]
    winner = min(tied, key=lambda name: (abs(diameters[name] - diameter_lsq_mm), name))
    return winner, top / len(slices)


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
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(points) < MIN_SLICE_POINTS:
        raise ValueError(f"a line instance needs at least {MIN_SLICE_POINTS} points, got {len(points)}")
    origin, direction, u, v = axis_frame(points)
    extent = np.ptp((points - origin) @ direction)
    slice_length_m = max(slice_length_m, extent / MAX_SLICES)
    slices: list[SliceResult] = []
    for _ in range(max(1, axis_iterations)):
        slices = _inspect_slices(points, origin, direction, u, v, candidates, slice_length_m)
        if len(slices) < 2:
            break
        origin, direction = _robust_line_3d(np.array([s.centre_3d for s in slices]), origin, direction)
        u, v = _perpendicular_basis(direction)
    if len(slices) == 1:
        origin = slices[0].centre_3d  # one circle fixes a point of the axis, PCA its direction
    for s in slices:
        s.station_m = float((s.centre_3d - origin) @ direction)
    # Slices whose LSQ fit ran away measure nothing; where every one did, the Hough sizes stand in.
    trusted = [s.lsq.diameter_mm for s in slices if not s.runaway] or [s.hough.diameter_mm for s in slices]
    diameter_mm = float(np.median(trusted)) if slices else float("nan")
    designation_hough, share = _majority(slices, diameter_mm)
    return LineDiameter(designation_hough, share, nearest_designation(diameter_mm, candidates), diameter_mm,
                        origin, direction, slices)
