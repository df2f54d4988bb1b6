"""Spacing between bars: straight centreline pieces grouped by direction, neighbours paired.

A spacing is the distance between two parallel centre lines where they overlap, measured
across their mean direction at stations along the overlap and averaged (a bowed bar's
spacing changes along it).  Neighbours are the pairs of a relative neighbourhood graph of the
pieces' offsets across the direction (no third piece nearer to both), no farther apart than
1.5 times either piece's nearest neighbour: a slab layer pairs each bar with the next, a column
perimeter pairs bars along a face, a stack of ties pairs each tie with the next one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PARALLEL_DEG = 10.0
MIN_OVERLAP_SHARE = 0.3  # of the shorter piece: two pieces that barely overlap are not neighbours
NEIGHBOUR_REACH = 1.5
STATION_M = 0.02


@dataclass(frozen=True)
class Piece:
    """A straight piece of centreline; ``owner`` is the bar (or line instance) it belongs to."""

    owner: int
    start: np.ndarray
    end: np.ndarray

    @property
    def direction(self) -> np.ndarray:
        d = self.end - self.start
        return d / np.linalg.norm(d)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))


def spacing(a: Piece, b: Piece) -> float | None:
    """Mean distance between the two centre lines over their overlap; None if not parallel or apart."""
    found = spacing_and_overlap(a, b)
    return None if found is None else found[0]


def spacing_and_overlap(a: Piece, b: Piece, towards: np.ndarray | None = None) -> tuple[float, float] | None:
    """(spacing, length of the overlap it was measured over), or None as for ``spacing``.
    ``towards``: the direction the designed neighbour lies in; pieces offset more than
    TOWARDS_DEG from it are not neighbours (a tie's side and the next tie's opposite side)."""
    found = _station_distances(a, b, towards)
    return None if found is None else (float(found[1].mean()), found[2])


def _station_distances(a: Piece, b: Piece,
                       towards: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(midpoints of the stations along the overlap, the distance across there, the overlap's
    length), or None as for ``spacing_and_overlap``."""
    if abs(a.direction @ b.direction) < np.cos(np.radians(PARALLEL_DEG)):
        return None
    mean = a.direction + np.sign(a.direction @ b.direction) * b.direction
    axis = mean / np.linalg.norm(mean)
    ta = sorted((a.start @ axis, a.end @ axis))
    tb = sorted((b.start @ axis, b.end @ axis))
    low, high = max(ta[0], tb[0]), min(ta[1], tb[1])
    if high - low < MIN_OVERLAP_SHARE * min(ta[1] - ta[0], tb[1] - tb[0]):
        return None
    stations = np.linspace(low, high, max(2, int((high - low) / STATION_M) + 1))
    on_a, on_b = _point_at(a, axis, stations), _point_at(b, axis, stations)
    offset = on_b - on_a
    across = offset - np.outer(offset @ axis, axis)
    if towards is not None and not _lies_towards(across.mean(0), towards, axis):
        return None
    return (on_a + on_b) / 2, np.linalg.norm(across, axis=1), float(high - low)


def overlap_share(a: Piece, b: Piece) -> float:
    """Of ``a``'s length, the share that ``b`` runs beside (0 where they are not parallel)."""
    if abs(a.direction @ b.direction) < np.cos(np.radians(PARALLEL_DEG)):
        return 0.0
    ta, tb = sorted((a.start @ a.direction, a.end @ a.direction)), sorted((b.start @ a.direction, b.end @ a.direction))
    return max(0.0, min(ta[1], tb[1]) - max(ta[0], tb[0])) / max(a.length, 1e-9)


TOWARDS_DEG = 45.0


def _lies_towards(across: np.ndarray, towards: np.ndarray, axis: np.ndarray) -> bool:
    wanted = towards - (towards @ axis) * axis
    if np.linalg.norm(wanted) < 1e-9 or np.linalg.norm(across) < 1e-9:
        return True
    cosine = abs(across @ wanted) / (np.linalg.norm(across) * np.linalg.norm(wanted))
    return cosine >= np.cos(np.radians(TOWARDS_DEG))


def _point_at(piece: Piece, axis: np.ndarray, t: np.ndarray) -> np.ndarray:
    d = piece.end - piece.start
    s = (t - piece.start @ axis) / (d @ axis)
    return piece.start + np.outer(s, d)


def neighbour_pairs(pieces: list[Piece]) -> list[tuple[int, int, float]]:
    """(index a, index b, spacing) of neighbouring parallel pieces of different owners."""
    out = []
    for group in _parallel_groups(pieces):
        out += _neighbours_in_group([pieces[i] for i in group], group)
    return out


def _parallel_groups(pieces: list[Piece]) -> list[list[int]]:
    cos = np.cos(np.radians(PARALLEL_DEG))
    left = list(range(len(pieces)))
    groups = []
    while left:
        seed = pieces[left[0]].direction
        members = [i for i in left if abs(pieces[i].direction @ seed) >= cos]
        groups.append(members)
        left = [i for i in left if i not in members]
    return groups


def _neighbours_in_group(group: list[Piece], index: list[int]) -> list[tuple[int, int, float]]:
    n = len(group)
    if n < 2:
        return []
    distance = np.full((n, n), np.inf)
    for i in range(n):
        for j in range(i + 1, n):
            if group[i].owner != group[j].owner:
                value = spacing(group[i], group[j])
                if value is not None:
                    distance[i, j] = distance[j, i] = value
    nearest = distance.min(1)
    pairs = []
    for i in range(n):
        for j in range(i + 1, n):
            d = distance[i, j]
            if not np.isfinite(d) or d > NEIGHBOUR_REACH * min(nearest[i], nearest[j]):
                continue
            blocked = np.maximum(distance[i], distance[j]) < d
            blocked[[i, j]] = False
            if not blocked.any():
                pairs.append((index[i], index[j], float(d)))
    return pairs


def bar_spacings(pieces: list[Piece]) -> dict[tuple[int, int], float]:
    """Spacing per pair of owners (smaller id first), the median over their neighbouring pieces
    (a tie's four sides each measure the spacing to the next tie; the median leaves out the
    side where a tie's two ends lie on each other, one bar diameter apart)."""
    values: dict[tuple[int, int], list[float]] = {}
    for i, j, d in neighbour_pairs(pieces):
        key = tuple(sorted((pieces[i].owner, pieces[j].owner)))
        values.setdefault(key, []).append(d)
    return {key: float(np.median(v)) for key, v in sorted(values.items())}


COUNTERPART_OVERLAP_SHARE = 0.5  # of the longest overlap: shorter overlaps are not a piece's counterpart


def mean_spacing(pieces_a: list[Piece], pieces_b: list[Piece]) -> float | None:
    """The spacing of two bars from their pieces (measured lines), or None where none overlap."""
    found = measured_spacing(pieces_a, pieces_b)
    return None if found is None else found[0]


def measured_spacing(pieces_a: list[Piece], pieces_b: list[Piece],
                     towards: np.ndarray | None = None) -> tuple[float, float] | None:
    """(spacing, overlap length it rests on) of two bars from their pieces (measured lines).

    Each piece is paired with its counterpart on the other bar, both ways: the nearest parallel
    piece among those overlapping it over at least half the longest overlap (a bar's long line, not
    a short stray line beside it, which the plain nearest piece let win by 3-6 mm).  ``towards``:
    where the designed neighbour lies (spacing_and_overlap), which leaves out a tie's side paired
    with the next tie's opposite side.  Along each direction the spacing is the mean over stations
    of the distance across there (the median of the pairs covering a station), as the design's own
    spacing is the mean over its overlap: bars turned against each other taper along a 6 m slab,
    and one pair's value (the median over pairs) sat at one end, up to 20 mm off.  Over directions
    (a tie's sides, and the short pieces where its hooked ends lie on each other, 30 mm off), the
    median weighted by length."""
    pairs = {(i, j) for i, a in enumerate(pieces_a) if (j := _counterpart(a, pieces_b, towards)[0]) is not None}
    pairs |= {(i, j) for j, b in enumerate(pieces_b) if (i := _counterpart(b, pieces_a, towards)[0]) is not None}
    found = [(pieces_a[i].direction, f) for i, j in sorted(pairs)
             if (f := _station_distances(pieces_a[i], pieces_b[j], towards)) is not None]
    if not found:
        return None
    groups = _parallel_groups([Piece(0, np.zeros(3), direction) for direction, _ in found])
    means = [_mean_over_stations([found[k][1] for k in group], found[group[0]][0]) for group in groups]
    values, lengths = np.array([m for m, _ in means]), np.array([length for _, length in means])
    return _weighted_median(values, lengths), float(lengths.sum())


def _mean_over_stations(samples: list[tuple], axis: np.ndarray) -> tuple[float, float]:
    """(mean over STATION_M stations along ``axis`` of the median distance there, length covered)
    from ``_station_distances`` samples of parallel pairs."""
    station = np.concatenate([np.round(midpoints @ axis / STATION_M) for midpoints, _, _ in samples]).astype(np.int64)
    distance = np.concatenate([d for _, d, _ in samples])
    order = np.argsort(station, kind="stable")
    station, distance = station[order], distance[order]
    starts = np.flatnonzero(np.r_[True, station[1:] != station[:-1]])
    return float(np.mean([np.median(d) for d in np.split(distance, starts[1:])])), len(starts) * STATION_M


def _counterpart(piece: Piece, others: list[Piece],
                 towards: np.ndarray | None) -> tuple[int | None, tuple[float, float] | None]:
    """(index, (spacing, overlap)) of ``piece``'s counterpart among ``others``, or (None, None)."""
    found = [(k, f) for k, other in enumerate(others) if (f := spacing_and_overlap(piece, other, towards)) is not None]
    if not found:
        return None, None
    longest = max(overlap for _, (_, overlap) in found)
    return min((item for item in found if item[1][1] >= COUNTERPART_OVERLAP_SHARE * longest),
               key=lambda item: item[1][0])


def _weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cumulative, 0.5 * cumulative[-1])])
