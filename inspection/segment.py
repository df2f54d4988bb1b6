"""Baseline rebar instance segmentation on the CPU, no training: the inspection paper's 3D clustering.

1. ground: the RANSAC plane, kept only where it is a filled surface (a layer of bars is a plane too);
2. axis direction per point: the direction the surface normals around it all lie across;
3. direction groups: the dominant directions, found greedily;
4. line instances: in each group DBSCAN on the offset across the direction separates parallel
   bars (again across a cluster's own axis where the group's leans, and tighter where that finds
   several bars), gaps along it separate collinear ones, and where a cross-section is twice a bar
   wide the bar's own circle takes its points and leaves the lap splice beside it; a later group
   leaves the points on earlier lines;
5. bends: line instances whose axes meet at an angle near their ends (within a dozen radii) are
   one bar (ties, chairs), and so are pieces overlapping along one axis;
6. the rest (contacts, crossings, bends) goes to the line whose fitted cylinder it lies on, or
   else takes its nearest labelled neighbour's instance; clusters too small to be a bar, and
   points far from every line, are outliers (instance 0).
Work is on one point per voxel; every point takes its voxel's label.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from sklearn.cluster import DBSCAN

from .diameter import fit_circle_lsq
from ..common.laps import Laps
from ..recon.planes import ransac_plane

SPLICE_BAND_M = 0.0015
SCORE_HALF_VOXELS = 200  # support at which an instance's score is half its tubularity: a 0.2 m D10 piece


@dataclass(frozen=True)
class SegmentOptions:
    voxel_m: float = 0.004
    normal_voxel_m: float = 0.002  # normals from about 12 neighbours, a patch of about 4 mm
    axis_ball_m: float = 0.015  # the normals in this ball give the axis: well inside 50 mm between crossings
    min_tubularity: float = 0.7  # measured on depth slabs: 0.8 leaves far, noisy thin bars out; 0.6 joins crossings
    group_angle_deg: float = 12.0
    offset_eps_m: float = 0.006  # DBSCAN radius across the direction: under the clearance of bars
    skip_found_lines: bool = True  # a later direction group leaves the points on earlier groups' lines
    # a cluster is split again at this tighter radius (0: never) where that gives several pieces of
    # at least apart_min_length_m: a bar and the chairs under it, joined at offset_eps_m by stray points
    apart_eps_m: float = 0.003
    apart_min_samples: int = 10  # twice DBSCAN's usual 5 at half the radius: stray points stay noise
    apart_min_length_m: float = 0.1  # a chair's top is about twice this
    own_axis_rounds: int = 2  # times a cluster is split again across its own axis (0: the group's axis only)
    along_gap_m: float = 0.10  # a hole this long along a line starts another bar
    min_points: int = 60  # voxels: a smaller cluster is an outlier
    ground_tolerance_m: float = 0.004
    ground_min_fill: float = 0.5  # share of the plane's footprint its inliers fill (a bar layer: ~0.1)
    splice_window_m: float = 0.05
    splice_width_ratio: float = 1.5  # cross-section this much wider than the narrowest ones: two bars
    splice_touch: float = 0.9  # a splice's centre lies at least this share of the two radii off the bar's
    join_angle_deg: float = 25.0
    join_axis_gap_m: float = 0.006  # crossing bars' axes are at least two radii apart; a bend's meet
    join_end_gap_m: float = 0.15  # from a line's end to where it meets the next: the bend's tangent length
    # ... and at most this many of the thinner line's radii (plus the axis ball, where a line's points
    # stop being tubular): a 135-degree hook bent at ACI's smallest tie diameter (4 d inside) meets its
    # leg 6 d = 12 radii from the corner, while a row of D10 chairs meets the next chair's leg 0.14 m on
    bend_reach_radii: float = 12.0
    collinear_angle_deg: float = 5.0
    cylinder_band_m: float = 0.002  # a left point within this of a line's fitted cylinder is that line's
    assign_radius_m: float = 0.006
    assign_reach_m: float = 0.04  # how far labels grow into what the lines left: past a crossing's ball
    seed: int = 0


@dataclass
class LineInstance:
    id: int
    voxels: np.ndarray  # indices into the voxel representatives
    origin: np.ndarray
    direction: np.ndarray
    extent: tuple[float, float]  # along the direction from the origin
    bar: int = 0

    @property
    def ends(self) -> np.ndarray:
        return self.origin + np.outer(self.extent, self.direction)


@dataclass
class Segmentation:
    instance: np.ndarray  # (N,) bar instance per point, 0 = not rebar
    line: np.ndarray  # (N,) line instance per point, 0 = none
    lines: list[LineInstance]
    scores: dict[int, float]  # per bar instance
    ground: np.ndarray  # (N,) bool
    seconds: dict[str, float] = field(default_factory=dict)


def segment(points: np.ndarray, options: SegmentOptions = SegmentOptions()) -> Segmentation:
    laps = Laps()

    points = np.asarray(points, dtype=float)
    first, voxel_of = voxels(points, options.voxel_m)
    rep = points[first]
    ground = _ground(rep, options)
    laps.lap("ground")
    candidates = np.nonzero(~ground)[0]
    directions, tubularity = _line_directions(rep[candidates], options)
    laps.lap("directions")
    line_like = tubularity >= options.min_tubularity
    lines, cylinders = _line_instances(rep, candidates[line_like], directions[line_like], options)
    laps.lap("lines")
    _join_lines(rep, lines, options, {c.line.id: c.radius for c in cylinders})
    laps.lap("bends")
    voxel_line = np.zeros(len(rep), np.int32)
    for line in lines:
        voxel_line[line.voxels] = line.id
    voxel_line = _claim_by_cylinder(rep, voxel_line, candidates, cylinders, options.cylinder_band_m)
    voxel_line = _assign_rest(rep, voxel_line, candidates, options.assign_radius_m, options.assign_reach_m)
    voxel_bar, renumbered = _drop_small(_bars_of(voxel_line, lines), options.min_points)
    voxel_line[voxel_bar == 0] = 0
    for line in lines:
        line.bar = int(renumbered[line.bar])
    laps.lap("assign")
    score_of = _scores(voxel_bar, candidates, tubularity)
    point_line = _refine_contacts(points, voxel_line[voxel_of], [c for c in cylinders if c.line.bar > 0])
    laps.lap("contacts")
    return Segmentation(instance=_bars_of(point_line, lines), line=point_line, lines=lines,
                        scores=score_of, ground=ground[voxel_of], seconds=laps.seconds)


def _bars_of(point_line: np.ndarray, lines: list[LineInstance]) -> np.ndarray:
    table = np.zeros(max([line.id for line in lines], default=0) + 1, np.int32)
    for line in lines:
        table[line.id] = line.bar
    return table[point_line]


def voxels(points: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """(index of one point per occupied voxel, voxel of every point)."""
    cells = np.floor(points / size).astype(np.int64)
    cells -= cells.min(0)
    span = cells.max(0) + 1
    keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


# ---------------------------------------------------------------- ground

def _ground(points: np.ndarray, options: SegmentOptions) -> np.ndarray:
    found = ransac_plane(points, options.ground_tolerance_m, iterations=400, seed=options.seed)
    none = np.zeros(len(points), bool)
    if found is None:
        return none
    normal, offset, inliers = found
    if inliers.mean() < 0.1 or _fill(points[inliers], normal) < options.ground_min_fill:
        return none
    height = points @ normal - offset
    if np.median(height[~inliers]) < 0:  # the bars are above the ground
        height = -height
    return height < options.ground_tolerance_m


def _fill(points: np.ndarray, normal: np.ndarray, cell: float = 0.01) -> float:
    """Share of the bounding rectangle's cells holding a point: high for a surface, low for bars."""
    u = np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    cells = np.floor(np.column_stack([points @ u, points @ v]) / cell).astype(np.int64)
    cells -= cells.min(0)
    occupied = len(np.unique(cells, axis=0))
    return occupied / float(np.prod(cells.max(0) + 1))


# ---------------------------------------------------------------- directions

def _line_directions(points: np.ndarray, options: "SegmentOptions") -> tuple[np.ndarray, np.ndarray]:
    """Axis direction and tubularity of each point's neighbourhood.

    On a bar the surface normals turn around the axis, so the axis is the direction they all
    lie across: the least eigenvector of the normals' scatter in a ball.  Tubularity
    1 - l3 / l2 is near 1 on one bar, low where two bars cross (normals in every direction);
    a plane (normals all alike, l2 near 0) is no tube.  Unlike the spread of the points
    themselves, this needs no ball wider than the bar, so one radius serves D10 to D32.
    """
    n = len(points)
    directions, tubularity = np.zeros((n, 3)), np.zeros(n)
    if n == 0:
        return directions, tubularity
    basis, normals = _normals(points, options.normal_voxel_m)
    scatter = (normals[:, :, None] * normals[:, None, :]).reshape(len(basis), 9)
    for start, adjacency in _ball_adjacency(points, basis, options.axis_ball_m):
        counts = np.asarray(adjacency.sum(1)).ravel()
        values, vectors = np.linalg.eigh((adjacency @ scatter / np.maximum(counts, 1)[:, None]).reshape(-1, 3, 3))
        stop = start + len(counts)
        directions[start:stop] = vectors[:, :, 0]
        curved = (values[:, 1] > MIN_NORMAL_SPREAD) & (counts >= 8)
        tubularity[start:stop] = np.where(curved, 1 - values[:, 0] / np.maximum(values[:, 1], 1e-12), 0.0)
    return directions, tubularity


MIN_NORMAL_SPREAD = 0.03  # second eigenvalue of the normals' scatter: normals turning by about 20 degrees


def _normals(points: np.ndarray, voxel: float, k: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """The points thinned to ``voxel`` and their normals (least eigenvector of k neighbours)."""
    basis = points[voxels(points, voxel)[0]]
    k = min(k, len(basis))
    _, index = cKDTree(basis).query(basis, k, workers=-1)
    patch = basis[index] - basis[index].mean(1, keepdims=True)
    return basis, np.linalg.eigh(np.einsum("mki,mkj->mij", patch, patch))[1][:, :, 0]


def _ball_adjacency(points: np.ndarray, basis: np.ndarray, radius: float, chunk: int = 20_000):
    """(first row, sparse rows x basis matrix of ones) for the basis points within ``radius``
    of each point, a chunk at a time so memory stays bounded."""
    tree = cKDTree(basis)
    for start in range(0, len(points), chunk):
        pairs = cKDTree(points[start:start + chunk]).sparse_distance_matrix(tree, radius, output_type="coo_matrix")
        ones = np.ones(len(pairs.row))
        yield start, csr_matrix((ones, (pairs.row, pairs.col)), shape=(min(chunk, len(points) - start), len(basis)))


def _direction_groups(directions: np.ndarray, angle_deg: float, min_points: int, seed: int) -> list:
    """(direction, member mask) of the dominant directions, most supported first."""
    rng = np.random.default_rng(seed)
    cos = np.cos(np.radians(angle_deg))
    remaining = np.ones(len(directions), bool)
    groups = []
    while remaining.sum() >= min_points:
        pool = np.nonzero(remaining)[0]
        trial = directions[rng.choice(pool, min(len(pool), 200), replace=False)]
        support = (np.abs(directions[pool] @ trial.T) > cos).sum(0)
        best = trial[int(np.argmax(support))]
        members = remaining & (np.abs(directions @ best) > cos)
        best = np.linalg.eigh(directions[members].T @ directions[members])[1][:, -1]
        members = remaining & (np.abs(directions @ best) > cos)
        if members.sum() < min_points:
            break
        groups.append((best, members))
        remaining &= ~members
    return groups


# ---------------------------------------------------------------- line instances

def _line_instances(rep, voxels, directions, options: SegmentOptions) -> tuple[list[LineInstance], list["_Cylinder"]]:
    """Line instances of each direction group, most supported first, and their fitted cylinders.  A
    group's points that lie on a line an earlier group found are left to that line: on photogrammetric
    bars a share of the points' directions lean some 15 degrees off their bar's, and as a group of
    their own they strung pieces of several parallel bars into one oblique line."""
    lines: list[LineInstance] = []
    found: list[_Cylinder] = []
    for direction, members in _direction_groups(directions, options.group_angle_deg, options.min_points,
                                                options.seed):
        group = voxels[members]
        if options.skip_found_lines:
            group = group[~_on_cylinders(rep[group], found, options.cylinder_band_m)]
            if len(group) < options.min_points:
                continue
        first_new = len(lines)
        for across in _clusters_across(rep, group, direction, options.offset_eps_m):
            for cluster, own in _parallel_bars(rep, across, direction, options, options.own_axis_rounds):
                for piece in _split_along(rep, cluster, own, options.along_gap_m):
                    for part in _split_splice(rep, piece, own, options):
                        if len(part) >= options.min_points:
                            lines.append(_line(len(lines) + 1, rep, part))
        found += _cylinders(rep, lines[first_new:])
    return lines, found


def _clusters_across(rep, voxels, axis, eps: float, min_samples: int = 5) -> list[np.ndarray]:
    """The voxels' DBSCAN clusters on their offsets across ``axis`` (noise left out)."""
    u, v = _perpendicular_basis(axis)
    labels = DBSCAN(eps=eps, min_samples=min_samples).fit_predict(np.column_stack([rep[voxels] @ u, rep[voxels] @ v]))
    return [voxels[labels == label] for label in np.unique(labels[labels >= 0])]


def _on_cylinders(points: np.ndarray, cylinders: list["_Cylinder"], band: float) -> np.ndarray:
    """Which points lie on or inside one of the cylinders, within ``band`` of its surface."""
    on = np.zeros(len(points), bool)
    for cylinder in cylinders:
        low, high = cylinder.box(band)
        near = np.nonzero(np.all((points >= low) & (points <= high), axis=1))[0]
        if len(near):
            on[near[cylinder.depth(points[near]) > -band]] = True
    return on


def _parallel_bars(rep, cluster, direction, options: SegmentOptions, rounds: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(points, axis) of each bar in a cluster of parallel bars, split again across the cluster's own axis.

    A direction group's axis is the mean of the points' normal-based directions, and on a
    photogrammetric cloud those can lean together by a degree or more.  Projected along an axis a
    degree off, a 1.5 m bar smears some 26 mm across, and bars 50 mm apart run into one cluster.
    The axis of the cluster's own points (its longest spread) is the bars' common direction.
    """
    own = None if rounds <= 0 else _elongation_axis(rep[cluster], direction, options.group_angle_deg)
    if own is None:
        return [(cluster, direction)]
    parts = _clusters_across(rep, cluster, own, options.offset_eps_m)
    if len(parts) <= 1 and options.apart_eps_m > 0:
        parts = _apart(rep, cluster, own, options)
    if len(parts) <= 1:  # one bar: its group's axis, since a lap splice along a stretch of it tilts its own
        return [(cluster, direction)]
    return [bar for part in parts for bar in _parallel_bars(rep, part, own, options, rounds - 1)]


def _apart(rep, cluster, axis, options: SegmentOptions) -> list[np.ndarray]:
    """The cluster's bars where a tighter DBSCAN across ``axis`` finds several, each long enough to be
    a bar; else the cluster whole.  A row of chairs under a bar, a few millimetres below its fattened
    section, joins it at ``offset_eps_m``."""
    parts = _clusters_across(rep, cluster, axis, options.apart_eps_m, options.apart_min_samples)
    long_enough = [part for part in parts if len(part) >= options.min_points
                   and np.ptp(rep[part] @ axis) >= options.apart_min_length_m]
    return long_enough if len(long_enough) > 1 else [cluster]


ELONGATION = 4.0  # longest spread over the next: a cluster this elongated has an axis to trust


def _elongation_axis(points: np.ndarray, direction: np.ndarray, max_angle_deg: float) -> np.ndarray | None:
    """The points' longest principal axis, signed like ``direction``, where they are elongated along
    it and it lies within ``max_angle_deg`` of ``direction``; else None."""
    if len(points) < 10:
        return None
    values, vectors = np.linalg.eigh(np.cov((points - points.mean(0)).T))
    if values[-1] < ELONGATION ** 2 * max(values[-2], 1e-12):
        return None
    axis = vectors[:, -1] * np.sign(vectors[:, -1] @ direction or 1.0)
    return axis if axis @ direction >= np.cos(np.radians(max_angle_deg)) else None


def _perpendicular_basis(direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0, 0]) if abs(direction[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(direction, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(direction, u)


def _split_along(rep, cluster, direction, gap) -> list[np.ndarray]:
    t = rep[cluster] @ direction
    order = np.argsort(t)
    breaks = np.nonzero(np.diff(t[order]) > gap)[0] + 1
    return np.split(cluster[order], breaks)


def _split_splice(rep, piece, direction, options: SegmentOptions) -> list[np.ndarray]:
    """Two touching parallel bars (a lap splice beside its bar) make a cross-section about twice
    as wide as one bar over the lap.  The bar's circle is fitted where it is alone, the splice's
    on the points clearly off it, and each point of the wide stretch goes to the nearer circle.
    (k-means on the two touching circles put a fifth of the splice into the bar.)"""
    u, v = _perpendicular_basis(direction)
    across = np.column_stack([rep[piece] @ u, rep[piece] @ v])
    t = rep[piece] @ direction
    window = np.floor((t - t.min()) / options.splice_window_m).astype(int)
    widths = np.full(window.max() + 1, np.nan)
    for w in np.unique(window):
        sel = across[window == w]
        if len(sel) >= 20:
            widths[w] = _width(sel)
    if np.isfinite(widths).sum() < 3:
        return [piece]
    narrow = np.nanpercentile(widths, 20)
    wide_windows = np.nonzero(widths > options.splice_width_ratio * narrow)[0]
    single_windows = np.nonzero(widths <= options.splice_width_ratio * narrow)[0]
    if len(wide_windows) < 2 or len(single_windows) < 2:
        return [piece]
    wide = np.isin(window, wide_windows)
    bar = fit_circle_lsq(across[np.isin(window, single_windows)])
    off_bar = np.abs(np.linalg.norm(across - bar.centre, axis=1) - bar.radius_m)
    clearly_other = wide & (off_bar > SPLICE_BAND_M + 0.3 * bar.radius_m)
    if clearly_other.sum() < 10:
        return [piece]
    splice = fit_circle_lsq(across[clearly_other])
    if not _beside(bar, splice, options):
        return [piece]
    off_splice = np.abs(np.linalg.norm(across - splice.centre, axis=1) - splice.radius_m)
    is_splice = wide & (off_splice < off_bar)
    return [piece[~is_splice], piece[is_splice]]


def _beside(bar, splice, options: SegmentOptions) -> bool:
    """A lap splice is a second bar tied against the first, so their circles' centres lie the sum of the
    radii apart.  A fattened skirt or a noisy stretch of one photogrammetric bar also widens its section,
    but the circle fitted there overlaps the bar's."""
    return bool(np.linalg.norm(splice.centre - bar.centre) >= options.splice_touch * (bar.radius_m + splice.radius_m))


def _width(points2d: np.ndarray) -> float:
    centred = points2d - points2d.mean(0)
    axis = np.linalg.eigh(centred.T @ centred)[1][:, -1]
    spread = centred @ axis
    return float(np.percentile(spread, 98) - np.percentile(spread, 2))


def _line(line_id: int, rep, voxels) -> LineInstance:
    pts = rep[voxels]
    origin = pts.mean(0)
    direction = np.linalg.eigh(np.cov((pts - origin).T))[1][:, -1]
    t = (pts - origin) @ direction
    return LineInstance(line_id, voxels, origin, direction, (float(t.min()), float(t.max())))


# ---------------------------------------------------------------- bends

def _join_lines(rep, lines: list[LineInstance], options: SegmentOptions, radii: dict[int, float] | None = None) -> None:
    """Union of the line instances that are one bar; sets ``line.bar``.  Lines meet at an angle near
    their ends at a bend; pieces that overlap along one axis are one bar that a fattened skirt or a
    noisy stretch split across.  ``radii``: each line's fitted radius, which bounds how far from its
    end a bend can meet the next line (without them, ``join_end_gap_m``)."""
    n = len(lines)
    points = [rep[line.voxels] for line in lines]  # once, not once a pair

    def reach(a: LineInstance, b: LineInstance) -> float:
        if radii is None:
            return options.join_end_gap_m
        smaller = min(radii.get(a.id, np.inf), radii.get(b.id, np.inf))
        return min(options.join_end_gap_m, options.bend_reach_radii * smaller + options.axis_ball_m)

    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)
             if _bend(lines[i], lines[j], options, reach(lines[i], lines[j]))
             or _collinear((lines[i], points[i]), (lines[j], points[j]), options)]
    rows, cols = (list(side) for side in zip(*pairs)) if pairs else ([], [])
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    _, component = connected_components(graph, directed=False)
    for line, bar in zip(lines, component):
        line.bar = int(bar) + 1


def _bend(a: LineInstance, b: LineInstance, options: SegmentOptions, end_gap: float) -> bool:
    if abs(a.direction @ b.direction) > np.cos(np.radians(options.join_angle_deg)):
        return False
    pa, pb = _closest_points(a, b)
    return bool(np.linalg.norm(pa - pb) < options.join_axis_gap_m
                and _near_end(a, pa, end_gap) and _near_end(b, pb, end_gap))


def _collinear(a: tuple[LineInstance, np.ndarray], b: tuple[LineInstance, np.ndarray],
               options: SegmentOptions) -> bool:
    """The shorter line's points lie about the longer one's axis, and the two overlap along it.  Pieces
    one after the other along an axis are left apart: a row of chairs is that too.  A lap splice lies
    two radii off its bar: apart.  ``a`` and ``b``: each line with its points."""
    if abs(a[0].direction @ b[0].direction) < np.cos(np.radians(options.collinear_angle_deg)):
        return False
    (_, short_points), (long, _) = sorted((a, b), key=lambda pair: np.ptp(pair[0].extent))
    offsets = short_points - long.origin
    along = offsets @ long.direction
    if max(along.min() - long.extent[1], long.extent[0] - along.max()) >= 0:  # no overlap along the axis
        return False
    across = np.linalg.norm(offsets - np.outer(along, long.direction), axis=1)
    return bool(np.median(across) < options.join_axis_gap_m)


def _closest_points(a: LineInstance, b: LineInstance) -> tuple[np.ndarray, np.ndarray]:
    w = a.origin - b.origin
    d = a.direction @ b.direction
    denom = 1 - d * d
    s = (d * (b.direction @ w) - (a.direction @ w)) / denom
    t = ((b.direction @ w) - d * (a.direction @ w)) / denom
    return a.origin + s * a.direction, b.origin + t * b.direction


def _near_end(line: LineInstance, point: np.ndarray, gap: float) -> bool:
    """The meeting point lies past an end of the line, or inside it by at most ``gap``."""
    t = (point - line.origin) @ line.direction
    low, high = line.extent
    return bool(low - gap <= t <= low + gap or high - gap <= t <= high + gap)


# ---------------------------------------------------------------- the rest

@dataclass(frozen=True)
class _Cylinder:
    line: LineInstance
    u: np.ndarray
    v: np.ndarray
    centre: np.ndarray  # in (u, v) from the line's origin
    radius: float

    def _along_and_radial(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        offset = points - self.line.origin
        radial = np.linalg.norm(np.column_stack([offset @ self.u, offset @ self.v]) - self.centre, axis=1)
        return offset @ self.line.direction, radial

    def residual(self, points: np.ndarray) -> np.ndarray:
        """Distance to the cylinder's surface; inf beyond the line's ends."""
        t, radial = self._along_and_radial(points)
        within = (t > self.line.extent[0] - 0.002) & (t < self.line.extent[1] + 0.002)
        return np.where(within, np.abs(radial - self.radius), np.inf)

    def depth(self, points: np.ndarray) -> np.ndarray:
        """How far inside the cylinder each point lies (negative outside it, -inf beyond its ends)."""
        t, radial = self._along_and_radial(points)
        within = (t > self.line.extent[0]) & (t < self.line.extent[1])
        return np.where(within, self.radius - radial, -np.inf)

    def box(self, margin: float) -> tuple[np.ndarray, np.ndarray]:
        ends = self.line.ends
        reach = self.radius + np.linalg.norm(self.centre) + margin
        return ends.min(0) - reach, ends.max(0) + reach


def _cylinders(rep, lines: list[LineInstance]) -> list[_Cylinder]:
    out = []
    for line in lines:
        u, v = _perpendicular_basis(line.direction)
        own = rep[line.voxels[:: max(1, len(line.voxels) // 2000)]] - line.origin
        circle = fit_circle_lsq(np.column_stack([own @ u, own @ v]))
        out.append(_Cylinder(line, u, v, circle.centre, circle.radius_m))
    return out


def _claim_by_cylinder(rep, voxel_line, candidates, cylinders: list[_Cylinder], band: float) -> np.ndarray:
    """Points a line left where another bar touches it (a lap splice, a crossing) lie on its
    cylinder: each goes to the line whose fitted cylinder it is nearest, within ``band``.
    Growing labels from neighbours instead hands the contact zone to whichever bar is nearer."""
    out = voxel_line.copy()
    rest = candidates[out[candidates] == 0]
    best = np.full(len(rest), band)
    for cylinder in cylinders:
        residual = cylinder.residual(rep[rest])
        nearer = residual < best
        out[rest[nearer]] = cylinder.line.id
        best[nearer] = residual[nearer]
    return out


def _refine_contacts(points, point_line, cylinders: list[_Cylinder], margin: float = 0.005) -> np.ndarray:
    """Per point, not per voxel: where two bars touch, a voxel holds both; each of its points goes
    to the line whose cylinder it lies nearer."""
    out = point_line.copy()
    best = np.full(len(points), np.inf)
    for cylinder in cylinders:
        own = np.nonzero(point_line == cylinder.line.id)[0]
        best[own] = cylinder.residual(points[own])
    for cylinder in cylinders:
        low, high = cylinder.box(margin)
        near = np.nonzero((point_line > 0) & (point_line != cylinder.line.id)
                          & np.all((points >= low) & (points <= high), axis=1))[0]
        residual = cylinder.residual(points[near])
        nearer = residual < best[near]
        out[near[nearer]] = cylinder.line.id
        best[near[nearer]] = residual[nearer]
    return out


def _assign_rest(rep, voxel_line, candidates, radius, reach) -> np.ndarray:
    """Grow the line instances over the points they left (crossings, bends), one ring of
    ``radius`` at a time up to ``reach``: each bar's own surface carries its label into the
    gap, so the fronts of two crossing bars meet where their surfaces do."""
    out = voxel_line.copy()
    for _ in range(int(np.ceil(reach / radius))):
        labelled = np.nonzero(out > 0)[0]
        rest = candidates[out[candidates] == 0]
        if not len(labelled) or not len(rest):
            break
        dist, nearest = cKDTree(rep[labelled]).query(rep[rest], distance_upper_bound=radius, workers=-1)
        found = np.isfinite(dist)
        if not found.any():
            break
        out[rest[found]] = out[labelled[nearest[found]]]
    return out


def _drop_small(voxel_bar: np.ndarray, min_points: int) -> tuple[np.ndarray, np.ndarray]:
    """Outliers out, and bar ids renumbered 1..K by size, largest first (with the old-to-new table)."""
    ids, counts = np.unique(voxel_bar[voxel_bar > 0], return_counts=True)
    keep = ids[counts >= min_points][np.argsort(-counts[counts >= min_points], kind="stable")]
    table = np.zeros(voxel_bar.max() + 1 if len(voxel_bar) else 1, np.int32)
    table[keep] = np.arange(1, len(keep) + 1)
    return table[voxel_bar], table


def _scores(voxel_bar, candidates, tubularity) -> dict[int, float]:
    """Confidence per bar instance, which AP ranks by: the mean tubularity of its points, times
    its support n / (n + SCORE_HALF_VOXELS), so a fragment of a half-seen bar ranks below whole bars
    (measured on a 24-view depth slab: AP50 83.6 by tubularity alone, 91.7 with the support)."""
    per_voxel = np.zeros(len(voxel_bar))
    per_voxel[candidates] = tubularity
    out = {}
    for b in np.unique(voxel_bar[voxel_bar > 0]):
        mine = voxel_bar == b
        support = mine.sum() / (mine.sum() + SCORE_HALF_VOXELS)
        out[int(b)] = round(float(per_voxel[mine].mean() * support), 4)
    return out
