"""Exact ground truth from the analytic bars: surface samples and distances.

Surfaces are the nominal ones (no ribs): cylinders along straight pieces,
torus sections along bends, flat end caps.  ``rib_tolerance`` records how far
modelled ribs stand out of that surface.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from ..model import lod
from ..model.bar_geometry import Arc, Line, unit
from ..model.spec import ROLES, BarModel

CHUNK_M = 0.1  # longest piece of centreline one exact distance covers
GRID_REACH_M = 0.5  # the fast query's coarse grid ends this far past the steel; beyond, chunk centres decide


@dataclass
class SurfaceSamples:
    points: np.ndarray  # (N, 3) float64, meters
    normals: np.ndarray  # (N, 3) outward unit normals
    bar_id: np.ndarray  # (N,) int32
    role: np.ndarray  # (N,) int32, index into spec.ROLES


def rib_tolerance(bars: list[BarModel], level: str | None = None, gsd: float | None = None) -> float:
    """How far ribs stand out of the nominal surface (m): the largest rib height present.

    With a level of detail (and GSD), only ribs that level models as geometry count.
    """
    def modelled(bar: BarModel) -> bool:
        if bar.rib_type == "plain":
            return False
        return level is None or lod.resolve(level, gsd or 1.0, bar.radius, bar.rib_height, bar.rib_type).ribs

    return max((b.rib_height for b in bars if modelled(b)), default=0.0)


def _frame(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    n1 = unit(np.cross(u, helper))
    return n1, np.cross(u, n1)


def _primitives(bars: list[BarModel]):
    """(kind, bar index, piece or cap, area) for every surface patch."""
    prims = []
    for index, bar in enumerate(bars):
        r = bar.radius
        for piece in bar.pieces:
            if isinstance(piece, Line):
                prims.append(("cylinder", index, piece, 2 * np.pi * r * piece.length))
            else:  # Pappus: a torus section's area is its tube circumference times the swept centre length
                prims.append(("torus", index, piece, 2 * np.pi * r * piece.radius * piece.angle))
        first, last = bar.pieces[0], bar.pieces[-1]
        prims.append(("cap", index, (first.start, -first.direction), np.pi * r * r))
        prims.append(("cap", index, (last.end, last.direction), np.pi * r * r))
    return prims


def sample_surface(bars: list[BarModel], count: int | None = None, *, density_per_m2: float | None = None,
                   rng: np.random.Generator) -> SurfaceSamples:
    """Points uniform by area over every bar surface, bends and end caps included."""
    prims = _primitives(bars)
    areas = np.array([p[3] for p in prims])
    if count is None:
        if density_per_m2 is None:
            raise ValueError("give count or density_per_m2")
        count = int(round(areas.sum() * density_per_m2))
    per_prim = rng.multinomial(count, areas / areas.sum())
    pts, nrm, ids, roles = [], [], [], []
    role_index = {name: i for i, name in enumerate(ROLES)}
    for (kind, index, geom, _), n in zip(prims, per_prim):
        if n == 0:
            continue
        bar = bars[index]
        p, normal = _SAMPLERS[kind](geom, bar.radius, int(n), rng)
        pts.append(p)
        nrm.append(normal)
        ids.append(np.full(n, bar.id, dtype=np.int32))
        roles.append(np.full(n, role_index[bar.role], dtype=np.int32))
    return SurfaceSamples(np.concatenate(pts), np.concatenate(nrm), np.concatenate(ids), np.concatenate(roles))


def _sample_cylinder(line: Line, r: float, n: int, rng):
    n1, n2 = _frame(line.direction)
    t = rng.uniform(0.0, line.length, n)[:, None]
    phi = rng.uniform(0.0, 2 * np.pi, n)[:, None]
    normal = np.cos(phi) * n1 + np.sin(phi) * n2
    return line.start + t * line.direction + r * normal, normal


def _sample_torus(arc: Arc, r: float, n: int, rng):
    """Rejection on the area element (R + r cos v): the outside of a bend has more area than the inside."""
    axis = arc.normal
    phis, vs = [], []
    while sum(len(p) for p in phis) < n:
        m = 2 * (n - sum(len(p) for p in phis)) + 16
        phi = rng.uniform(0.0, arc.angle, m)
        v = rng.uniform(0.0, 2 * np.pi, m)
        keep = rng.uniform(0.0, arc.radius + r, m) < arc.radius + r * np.cos(v)
        phis.append(phi[keep])
        vs.append(v[keep])
    phi = np.concatenate(phis)[:n, None]
    v = np.concatenate(vs)[:n, None]
    outward = np.cos(phi) * arc.e1 + np.sin(phi) * arc.e2
    normal = np.cos(v) * outward + np.sin(v) * axis
    return arc.center + arc.radius * outward + r * normal, normal


def _sample_cap(cap, r: float, n: int, rng):
    centre, normal = cap
    n1, n2 = _frame(normal)
    rho = r * np.sqrt(rng.uniform(0.0, 1.0, n))[:, None]
    phi = rng.uniform(0.0, 2 * np.pi, n)[:, None]
    return centre + rho * (np.cos(phi) * n1 + np.sin(phi) * n2), np.tile(normal, (n, 1))


_SAMPLERS = {"cylinder": _sample_cylinder, "torus": _sample_torus, "cap": _sample_cap}


# ---------------------------------------------------------------- distances

class BarDistance:
    """Nearest bar and distance to its nominal surface for many query points.

    The centrelines are cut into chunks (lines, arcs) of at most CHUNK_M and
    sampled every ``spacing``; a KD-tree over the samples names the candidate
    chunks of each point and exact distances decide among them.  Any chunk
    not named has all samples beyond the K-th neighbour, so it is at least
    that far minus half the spacing: points whose answer beats that bound are
    certified, the rest are checked against every chunk.
    """

    STAGES = (6, 32)  # neighbours asked for; points left uncertain move to the next stage

    def __init__(self, bars: list[BarModel]):
        # scipy.spatial takes about 0.3 s to import: deferred so that Blender's register, which imports
        # the camera samplers (and so this module), stays fast
        from scipy.spatial import cKDTree

        self.bars = bars
        rows = []
        for index, bar in enumerate(bars):
            pieces = bar.pieces
            for k, piece in enumerate(pieces):
                rows.extend(_chunks(piece, index, k == 0, k == len(pieces) - 1))
        self.kind = np.array([r[0] for r in rows], dtype=np.int8)  # 0 line, 1 arc
        self.bar = np.array([r[1] for r in rows])
        self.origin = np.array([r[2] for r in rows])
        self.axis1 = np.array([r[3] for r in rows])
        self.axis2 = np.array([r[4] for r in rows])
        self.extent = np.array([r[5] for r in rows])  # line length or arc angle
        self.arc_radius = np.array([r[6] for r in rows])
        self.free_start = np.array([r[7] for r in rows])
        self.free_end = np.array([r[8] for r in rows])
        self.centre_tree = cKDTree(np.array([r[9] for r in rows]))
        self._chunk_reach = max(r[10] for r in rows)
        self.radius = np.array([b.radius for b in bars])
        self.ids = np.array([b.id for b in bars], dtype=np.int32)
        self.spacing = min(0.002, float(self.radius.min()))
        arcs = self.kind == 1
        self._sagitta = float(self.spacing ** 2 / (8 * self.arc_radius[arcs].min())) if arcs.any() else 0.0
        self._largest_radius = float(self.radius.max())
        samples, owner = self._centreline_samples()
        self.tree = cKDTree(samples)
        self.sample_chunk = owner

    def _centreline_samples(self):
        pts, owner = [], []
        for c in range(len(self.kind)):
            if self.kind[c] == 0:
                n = max(1, int(np.ceil(self.extent[c] / self.spacing)))
                t = np.linspace(0.0, self.extent[c], n + 1)
                pts.append(self.origin[c] + t[:, None] * self.axis1[c])
            else:
                n = max(1, int(np.ceil(self.extent[c] * self.arc_radius[c] / self.spacing)))
                phi = np.linspace(0.0, self.extent[c], n + 1)[:, None]
                pts.append(self.origin[c] + self.arc_radius[c] * (np.cos(phi) * self.axis1[c] + np.sin(phi) * self.axis2[c]))
            owner.append(np.full(len(pts[-1]), c))
        return np.concatenate(pts), np.concatenate(owner)

    BLOCK = 200_000  # points per block: numpy's temporaries stay small, and blocks run side by side

    def query(self, points: np.ndarray, signed: bool = False, workers: int = -1,
              exact_within: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(bar id per point, distance to the nearest bar surface in meters; negative inside if ``signed``).

        Exact everywhere by default.  With ``exact_within``, points farther than that from every
        bar get the distance to the chunk a coarse grid finds nearest (beyond the grid: the nearer
        of the chunks with the two nearest centres) instead: a little too far at worst, possibly
        naming a neighbouring bar, and much faster (labels need exactness only near their threshold).
        Large queries run in blocks on ``workers`` threads (-1: one per core): numpy's array
        arithmetic releases the GIL, so the blocks really do run in parallel.
        """
        points = np.asarray(points, dtype=float)
        grid = None
        if exact_within is not None and len(points):  # one grid over the query, shared by the threads
            grid = self._coarse_grid(self._largest_radius + exact_within + self.spacing, points)
        threads = (os.cpu_count() or 1) if workers == -1 else max(1, workers)
        if len(points) <= self.BLOCK or threads == 1:
            return self._query_block(points, signed, workers, grid)
        blocks = [points[start:start + self.BLOCK] for start in range(0, len(points), self.BLOCK)]
        with ThreadPoolExecutor(threads) as pool:
            answers = list(pool.map(lambda block: self._query_block(block, signed, 1, grid), blocks))
        return np.concatenate([a[0] for a in answers]), np.concatenate([a[1] for a in answers])

    def _query_block(self, points, signed, workers, grid):
        key, rho, chunk = np.full(len(points), np.inf), np.empty(len(points)), np.zeros(len(points), dtype=np.int64)
        todo = np.arange(len(points))
        if grid is not None:
            near, guess = self._near_and_far_guess(points, grid)
            far = np.nonzero(~near & (guess >= 0))[0]
            if len(far):
                chunk[far] = guess[far]
                key[far], rho[far] = self._keys(points[far], guess[far])
            beyond = np.nonzero(guess < 0)[0]
            if len(beyond):  # outside the grid: the nearer of the chunks with the two nearest centres
                k = min(2, len(self.kind))
                _, idx = self.centre_tree.query(points[beyond], k=k, workers=workers)
                key[beyond], rho[beyond], chunk[beyond] = self._best_of_pairs(
                    points[beyond], np.repeat(np.arange(len(beyond)), k), idx.reshape(len(beyond), k).ravel(),
                    len(beyond))
            todo = np.nonzero(near)[0]
        for k in self.STAGES:
            if not len(todo):
                break
            k = min(k, len(self.sample_chunk))
            key[todo], rho[todo], chunk[todo], certain = self._nearest_candidates(points[todo], k, workers)
            todo = todo[~certain]
            if not len(todo) or k == len(self.sample_chunk):
                break
        if len(todo):  # far from every bar: chunk centres bound the rest more tightly than samples do
            key[todo], rho[todo], chunk[todo], certain = self._nearest_chunks(points[todo], workers)
            todo = todo[~certain]
        if len(todo):
            key[todo], rho[todo], chunk[todo] = self._against_every_chunk(points[todo])
        return self._finish(points, key, rho, chunk, signed)

    @staticmethod
    def _near_and_far_guess(points, grid):
        """Which points are within the grid's radius of a centreline sample (a few beyond too), and
        for the others the chunk of the nearest sample-holding cell.

        One array lookup per point, where a KD-tree query would chase the many points far from
        steel across the tree; the guessed chunk is off by at most a cell diagonal.
        """
        low, cell, near_grid, owner_of_nearest = grid
        shape = np.array(near_grid.shape)
        cells = np.floor((points - low) / cell).astype(np.int64)
        inside = np.all((cells >= 0) & (cells < shape), axis=1)
        index = tuple(np.clip(cells, 0, shape - 1).T)
        near = np.zeros(len(points), dtype=bool)
        near[inside] = near_grid[index][inside]
        guess = owner_of_nearest[index]
        guess[~inside] = -1  # beyond the grid: no guess
        return near, guess

    def _coarse_grid(self, radius: float, points: np.ndarray):
        """(origin, cell size, cells within ``radius`` of a sample, chunk of each cell's nearest sample cell),
        over the samples and the points, but not more than GRID_REACH_M past the samples.

        Cells of half the radius: the distance transform over them costs a few hundredths of a second.
        """
        from scipy import ndimage  # heavy to import: deferred, like cKDTree above, for Blender's register

        cell = max(radius / 2, 0.004)
        grow = int(np.ceil(radius / cell)) + 1  # a gap of (grow - 1) cells is at least radius
        samples = self.tree.data
        low = samples.min(0) - (grow + 1) * cell
        high = samples.max(0) + (grow + 1) * cell
        low = np.maximum(np.minimum(low, points.min(0)), low - GRID_REACH_M)
        high = np.minimum(np.maximum(high, points.max(0)), high + GRID_REACH_M)
        shape = np.floor((high - low) / cell).astype(int) + 1
        occupied = np.zeros(shape, dtype=bool)
        owner = np.zeros(shape, dtype=np.int32)
        sample_cells = tuple(np.floor((samples - low) / cell).astype(int).T)
        occupied[sample_cells] = True
        owner[sample_cells] = self.sample_chunk
        near_grid = ndimage.binary_dilation(occupied, structure=np.ones((3, 3, 3), dtype=bool), iterations=grow)
        nearest_cell = ndimage.distance_transform_edt(~occupied, return_distances=False, return_indices=True)
        return low, cell, near_grid, owner[tuple(nearest_cell)]

    def _nearest_chunks(self, points, workers, k: int = 16):
        n, k = len(points), min(k, len(self.kind))
        dist_k, idx = self.centre_tree.query(points, k=k, workers=workers)
        dist_k, idx = dist_k.reshape(n, k), idx.reshape(n, k)
        key, rho, chunk = self._best_of_pairs(points, np.repeat(np.arange(n), k), idx.ravel(), n)
        certain = key <= dist_k[:, -1] - self._chunk_reach - self._largest_radius
        return key, rho, chunk, certain | (k == len(self.kind))

    def _nearest_candidates(self, points, k, workers):
        """Best of the chunks owning the k nearest samples, and whether no other chunk can beat it.

        A chunk without one of those samples keeps its centreline beyond the bound below, so
        its signed key is at least that minus the largest bar radius.
        """
        n = len(points)
        dist_k, idx = self.tree.query(points, k=k, workers=workers)
        dist_k, idx = dist_k.reshape(n, k), idx.reshape(n, k)
        cand = np.sort(self.sample_chunk[idx], axis=1)
        keep = np.ones_like(cand, dtype=bool)
        keep[:, 1:] = cand[:, 1:] != cand[:, :-1]
        key, rho, chunk = self._best_of_pairs(points, np.nonzero(keep)[0], cand[keep], n)
        # Every sample of an unnamed chunk is at least d_k away, so each piece between two of its
        # samples (s apart) is at least sqrt(d_k^2 - s^2/4) away, less the sagitta of an arc.
        bound = np.sqrt(np.maximum(dist_k[:, -1] ** 2 - self.spacing ** 2 / 4, 0.0)) - self._sagitta
        certain = key <= bound - self._largest_radius
        return key, rho, chunk, certain

    def query_exhaustive(self, points: np.ndarray, signed: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The same answer from every chunk: the brute-force reference of ``query``."""
        points = np.asarray(points, dtype=float)
        return self._finish(points, *self._against_every_chunk(points), signed)

    def _against_every_chunk(self, points):
        everything = np.arange(len(self.kind))
        key, rho, chunk = np.empty(len(points)), np.empty(len(points)), np.empty(len(points), dtype=np.int64)
        batch = max(1, 2_000_000 // len(everything))
        for start in range(0, len(points), batch):
            sel = slice(start, start + batch)
            m = len(points[sel])
            pair_rows = np.repeat(np.arange(m), len(everything))
            key[sel], rho[sel], chunk[sel] = self._best_of_pairs(points[sel], pair_rows, np.tile(everything, m), m)
        return key, rho, chunk

    def _finish(self, points, key, rho, chunk, signed):
        bar_index = self.bar[chunk]
        distance = np.abs(key)
        inside = key < 0
        if inside.any():
            distance[inside] = self._inside_distance(points[inside], bar_index[inside], rho[inside])
            if signed:
                distance[inside] *= -1
        return self.ids[bar_index], distance

    def _best_of_pairs(self, points, rows, chunks, n):
        """Per point, the candidate chunk with the smallest signed key (``rows`` ascending, every row present)."""
        if n == 0:
            return np.empty(0), np.empty(0), np.empty(0, dtype=np.int64)
        key, rho = self._keys(points[rows], chunks)
        starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
        row_min = np.minimum.reduceat(key, starts)
        minimal = np.flatnonzero(key == np.repeat(row_min, np.diff(np.r_[starts, len(key)])))
        best = minimal[np.r_[True, rows[minimal][1:] != rows[minimal][:-1]]]
        return key[best], rho[best], chunks[best]

    def _keys(self, p, c):
        """Signed surface distance per (point, chunk) pair: negative inside the steel (then r - rho)."""
        key, rho = np.empty(len(c)), np.empty(len(c))
        lines = self.kind[c] == 0
        for mask, fn in ((lines, self._line_rho), (~lines, self._arc_rho)):
            if mask.any():
                rho[mask], over = fn(p[mask], c[mask])
                r = self.radius[self.bar[c[mask]]]
                radial = np.sqrt(np.maximum(rho[mask] ** 2 - over ** 2, 0.0))
                capped = np.sqrt(np.maximum(radial - r, 0.0) ** 2 + over ** 2)
                key[mask] = np.where(over > 0, capped, rho[mask] - r)
        return key, rho

    def _line_rho(self, p, c):
        w = p - self.origin[c]
        a1, ext = self.axis1[c], self.extent[c]
        s = np.einsum("ij,ij->i", w, a1)
        t = np.clip(s, 0.0, ext)
        rho = np.linalg.norm(w - t[:, None] * a1, axis=1)
        over = np.where(self.free_start[c], np.maximum(-s, 0.0), 0.0) + \
            np.where(self.free_end[c], np.maximum(s - ext, 0.0), 0.0)
        return rho, over

    def _arc_rho(self, p, c):
        w = p - self.origin[c]
        a1, a2, ext = self.axis1[c], self.axis2[c], self.extent[c]
        alpha = np.mod(np.arctan2(np.einsum("ij,ij->i", w, a2), np.einsum("ij,ij->i", w, a1)), 2 * np.pi)
        nearer_end = np.where(alpha - ext < 2 * np.pi - alpha, ext, 0.0)
        beta = np.where(alpha > ext, nearer_end, alpha)
        q = (np.cos(beta)[:, None] * a1 + np.sin(beta)[:, None] * a2) * self.arc_radius[c][:, None]
        return np.linalg.norm(w - q, axis=1), np.zeros(len(c))

    def _inside_distance(self, points, bar_index, rho):
        """Inside the steel: nearer of the side wall (r - rho) and the end caps."""
        out = self.radius[bar_index] - rho
        for i in np.unique(bar_index):
            sel = np.nonzero(bar_index == i)[0]
            bar = self.bars[i]
            first, last = bar.pieces[0], bar.pieces[-1]
            for end, inward in ((first.start, first.direction), (last.end, -last.direction)):
                w = points[sel] - end
                depth = w @ inward
                radial = np.linalg.norm(w - depth[:, None] * inward, axis=1)
                hit = (depth >= -1e-12) & (radial <= bar.radius + 1e-12)
                out[sel] = np.where(hit, np.minimum(out[sel], depth), out[sel])
        return out


def _chunks(piece, index: int, first: bool, last: bool):
    rows = []
    if isinstance(piece, Line):
        n = max(1, int(np.ceil(piece.length / CHUNK_M)))
        step = piece.length / n
        for k in range(n):
            start = piece.start + piece.direction * (k * step)
            rows.append((0, index, start, piece.direction, np.zeros(3), step, 0.0,
                         first and k == 0, last and k == n - 1, start + piece.direction * step / 2, step / 2))
    else:
        n = max(1, int(np.ceil(piece.angle * piece.radius / CHUNK_M)))
        step = piece.angle / n
        for k in range(n):
            phi = k * step
            e1 = np.cos(phi) * piece.e1 + np.sin(phi) * piece.e2
            e2 = -np.sin(phi) * piece.e1 + np.cos(phi) * piece.e2
            mid = piece.point(phi + step / 2)
            half = float(np.linalg.norm(piece.point(phi) - mid))  # the chord to an end bounds the sub-arc
            rows.append((1, index, piece.center, e1, e2, step, piece.radius, False, False, mid, half))
    return rows
