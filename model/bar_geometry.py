"""Analytic bar centrelines: a polyline whose interior vertices are filleted by true arcs.

A bar is the set of points within ``radius`` of its centreline, with flat end
caps.  The centreline is made of straight pieces and circular arcs that meet
tangentially (G1), so distances and surface samples can be exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MAX_TURN_DEG = 179.0  # a hairpin needs two bends: a 180 degree fillet has no tangent point


@dataclass(frozen=True)
class Line:
    start: np.ndarray  # (3,)
    direction: np.ndarray  # (3,) unit, kept even when length is 0
    length: float

    @property
    def end(self) -> np.ndarray:
        return self.start + self.direction * self.length


@dataclass(frozen=True)
class Arc:
    center: np.ndarray  # (3,)
    radius: float  # centreline radius = inside bend radius + bar radius
    e1: np.ndarray  # unit, centre -> start point
    e2: np.ndarray  # unit, travel direction at the start point
    angle: float  # radians swept

    def point(self, phi) -> np.ndarray:
        phi = np.asarray(phi, dtype=float)[..., None]
        return self.center + self.radius * (np.cos(phi) * self.e1 + np.sin(phi) * self.e2)

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.e1, self.e2)

    @property
    def length(self) -> float:
        return self.radius * self.angle


@dataclass(frozen=True)
class Fillet:
    """How one interior vertex is rounded: the turn angle and the straight length it uses."""

    turn: float  # radians
    tangent_length: float


def unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n == 0, 1.0, n)


def fillets(points: np.ndarray, centreline_radii: np.ndarray) -> list[Fillet]:
    """Turn angle and tangent length R*tan(turn/2) at each interior vertex."""
    d = unit(np.diff(points, axis=0))
    out = []
    for k in range(1, len(points) - 1):
        cos_turn = float(np.clip(np.dot(d[k - 1], d[k]), -1.0, 1.0))
        turn = float(np.arccos(cos_turn))
        out.append(Fillet(turn, float(centreline_radii[k - 1] * np.tan(turn / 2.0))))
    return out


def build_path(points: np.ndarray, centreline_radii: np.ndarray) -> list[Line | Arc]:
    """Lines and arcs of a filleted polyline, in travel order.

    ``centreline_radii`` has one entry per interior vertex.  The caller has
    checked (spec validation) that the fillets fit their segments.
    """
    points = np.asarray(points, dtype=float)
    dirs = unit(np.diff(points, axis=0))
    fl = fillets(points, centreline_radii)
    pieces: list[Line | Arc] = []
    cursor = points[0]
    for k in range(1, len(points) - 1):
        f = fl[k - 1]
        d_in, d_out = dirs[k - 1], dirs[k]
        if f.turn < 1e-9:
            continue
        t_in = points[k] - d_in * f.tangent_length
        pieces.append(Line(cursor, d_in, float(np.dot(t_in - cursor, d_in))))
        radius = float(centreline_radii[k - 1])
        center = points[k] + unit(d_out - d_in) * (radius / np.cos(f.turn / 2.0))
        pieces.append(Arc(center, radius, unit(t_in - center), d_in, f.turn))
        cursor = points[k] + d_out * f.tangent_length
    pieces.append(Line(cursor, dirs[-1], float(np.dot(points[-1] - cursor, dirs[-1]))))
    return pieces


def path_length(pieces: list[Line | Arc]) -> float:
    return float(sum(p.length for p in pieces))


def polyline(pieces: list[Line | Arc], max_chord_m: float, max_sagitta_m: float) -> np.ndarray:
    """Points along the centreline: chords no longer than max_chord_m, arcs within max_sagitta_m."""
    pts = [pieces[0].start if isinstance(pieces[0], Line) else pieces[0].point(0.0)]
    for p in pieces:
        if isinstance(p, Line):
            n = max(1, int(np.ceil(p.length / max_chord_m)))
            t = np.linspace(0.0, p.length, n + 1)[1:]
            pts.extend(p.start + p.direction * t[:, None])
        else:
            step = arc_step(p.radius, max_sagitta_m, max_chord_m)
            n = max(1, int(np.ceil(p.angle / step)))
            pts.extend(p.point(np.linspace(0.0, p.angle, n + 1)[1:]))
    return np.asarray(pts)


def arc_step(radius: float, max_sagitta_m: float, max_chord_m: float = np.inf) -> float:
    """Largest angle whose chord stays within max_sagitta_m of an arc of this radius."""
    ratio = 1.0 - min(max_sagitta_m / radius, 1.0)
    step = 2.0 * np.arccos(ratio)
    if np.isfinite(max_chord_m):
        step = min(step, 2.0 * np.arcsin(min(1.0, max_chord_m / (2.0 * radius))))
    return max(step, 1e-6)


def tube_bounds(pieces: list[Line | Arc], radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds of the tube with flat caps (arcs bounded by fine sampling)."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for p in pieces:
        if isinstance(p, Line):
            # A disc of radius r normal to u reaches r*sqrt(1-u_i^2) along axis i.
            reach = radius * np.sqrt(np.clip(1.0 - p.direction ** 2, 0.0, 1.0))
            ends = np.stack([p.start, p.end])
            lo = np.minimum(lo, ends.min(0) - reach)
            hi = np.maximum(hi, ends.max(0) + reach)
        else:
            phi = np.linspace(0.0, p.angle, 721)
            centre_pts = p.point(phi)
            tangents = -np.sin(phi)[:, None] * p.e1 + np.cos(phi)[:, None] * p.e2
            reach = radius * np.sqrt(np.clip(1.0 - tangents ** 2, 0.0, 1.0))
            lo = np.minimum(lo, (centre_pts - reach).min(0))
            hi = np.maximum(hi, (centre_pts + reach).max(0))
    return lo, hi
