"""Exact ground truth from the analytic bars: surface samples and distances.

Surfaces are the nominal ones (no ribs): cylinders along straight pieces,
torus sections along bends, flat end caps.  ``rib_tolerance`` records how far
modelled ribs stand out of that surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .bar_geometry import Arc, Line, unit
from .spec import ROLES, BarModel

CHUNK_M = 0.1  # longest piece of centreline per KD-tree entry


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
    from . import lod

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

    The centrelines are cut into chunks of at most CHUNK_M; a KD-tree over
    chunk centres gives candidates, and a bound on what any other chunk could
    offer certifies the answer (uncertified points fall back to every chunk).
    """

    def __init__(self, bars: list[BarModel]):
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
        self.centre = np.array([r[9] for r in rows])
        self.half = np.array([r[10] for r in rows])
        self.radius = np.array([b.radius for b in bars])
        self.tree = cKDTree(self.centre)
        self._slack = self.half.max() + self.radius.max()

    def query(self, points: np.ndarray, k: int = 16, signed: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(bar id per point, distance to the nearest bar surface in meters; negative inside if ``signed``)."""
        points = np.asarray(points, dtype=float)
        k = min(k, len(self.kind))
        dist_c, idx = self.tree.query(points, k=k)
        dist_c, idx = dist_c.reshape(len(points), k), idx.reshape(len(points), k)
        key, rho, chunk = self._best(points, idx)
        uncertain = key > dist_c[:, -1] - self._slack
        if k < len(self.kind) and uncertain.any():
            everything = np.arange(len(self.kind))
            batch = max(1, 2_000_000 // len(everything))  # keeps the candidate arrays near 50 MB
            todo = np.nonzero(uncertain)[0]
            for start in range(0, len(todo), batch):
                sel = todo[start:start + batch]
                cand = np.broadcast_to(everything, (len(sel), len(everything)))
                key[sel], rho[sel], chunk[sel] = self._best(points[sel], cand)
        bar_index = self.bar[chunk]
        distance = np.abs(key)
        inside = key < 0
        if inside.any():
            distance[inside] = self._inside_distance(points[inside], bar_index[inside], rho[inside])
            if signed:
                distance[inside] *= -1
        ids = np.array([b.id for b in self.bars], dtype=np.int32)
        return ids[bar_index], distance

    def _best(self, points, cand):
        key, rho = self._keys(points[:, None, :], cand)
        col = np.argmin(key, axis=1)
        row = np.arange(len(points))
        return key[row, col], rho[row, col], cand[row, col]

    def _keys(self, p, c):
        """Signed surface distance per candidate: negative inside the steel (then r - rho)."""
        w = p - self.origin[c]
        a1, a2, ext = self.axis1[c], self.axis2[c], self.extent[c]
        # Lines: axis1 is the direction.
        s = np.einsum("...j,...j->...", w, a1)
        t = np.clip(s, 0.0, ext)
        line_rho = np.linalg.norm(w - t[..., None] * a1, axis=-1)
        over = np.where(self.free_start[c], np.maximum(-s, 0.0), 0.0) + \
            np.where(self.free_end[c], np.maximum(s - ext, 0.0), 0.0)
        # Arcs: axis1 = e1, axis2 = e2, origin = centre.
        x = s
        y = np.einsum("...j,...j->...", w, a2)
        alpha = np.mod(np.arctan2(y, x), 2 * np.pi)
        beyond = alpha > ext
        nearer_end = np.where(alpha - ext < 2 * np.pi - alpha, ext, 0.0)
        beta = np.where(beyond, nearer_end, alpha)
        R = self.arc_radius[c]
        q = (np.cos(beta)[..., None] * a1 + np.sin(beta)[..., None] * a2) * R[..., None]
        arc_rho = np.linalg.norm(w - q, axis=-1)
        is_line = self.kind[c] == 0
        rho = np.where(is_line, line_rho, arc_rho)
        over = np.where(is_line, over, 0.0)
        r = self.radius[self.bar[c]]
        radial = np.sqrt(np.maximum(rho ** 2 - over ** 2, 0.0))
        capped = np.sqrt(np.maximum(radial - r, 0.0) ** 2 + over ** 2)
        key = np.where(over > 0, capped, rho - r)
        return key, rho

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
                         first and k == 0, last and k == n - 1,
                         start + piece.direction * step / 2, step / 2))
    else:
        n = max(1, int(np.ceil(piece.angle * piece.radius / CHUNK_M)))
        step = piece.angle / n
        for k in range(n):
            phi = k * step
            e1 = np.cos(phi) * piece.e1 + np.sin(phi) * piece.e2
            e2 = -np.sin(phi) * piece.e1 + np.cos(phi) * piece.e2
            a, b = piece.point(phi), piece.point(phi + step)
            mid = piece.point(phi + step / 2)
            half = max(np.linalg.norm(a - mid), np.linalg.norm(b - mid))
            rows.append((1, index, piece.center, e1, e2, step, piece.radius, False, False, mid, half))
    return rows
