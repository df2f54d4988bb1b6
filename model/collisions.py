"""Steel through steel: find bars (or parts of one bar) that overlap.

Crossing bars in contact are normal (their axes are r1 + r2 apart); a smaller
distance means interpenetration.  Each centreline is cut into short chords
(arcs within 0.01 mm), candidate chord pairs come from a KD-tree, and the
exact segment-to-segment distance decides.
"""

from __future__ import annotations

import numpy as np

from .bar_geometry import polyline

CONTACT_TOLERANCE_M = 1e-4  # overlap below 0.1 mm counts as touching
CHORD_M = 0.02
SAGITTA_M = 1e-5


def interpenetrations(bars, limit: int = 5) -> list[str]:
    """Messages for overlapping bar pairs (at most ``limit``), naming both bars."""
    # scipy.spatial takes about 0.3 s to import: deferred so that Blender's register, which imports
    # the spec (and so this module), stays fast
    from scipy.spatial import cKDTree

    starts, ends, owner, arclen = [], [], [], []
    for index, bar in enumerate(bars):
        pts = polyline(list(bar.pieces), CHORD_M, SAGITTA_M)
        seg_len = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        keep = seg_len > 1e-9
        starts.append(pts[:-1][keep])
        ends.append(pts[1:][keep])
        owner.append(np.full(keep.sum(), index))
        arclen.append((np.concatenate([[0.0], np.cumsum(seg_len)[:-1]]) + seg_len / 2)[keep])
    a, b = np.concatenate(starts), np.concatenate(ends)
    owner, arclen = np.concatenate(owner), np.concatenate(arclen)
    radius = np.array([bar.radius for bar in bars])
    half = np.linalg.norm(b - a, axis=1).max() / 2
    reach = 2 * half + 2 * radius.max()
    pairs = cKDTree((a + b) / 2).query_pairs(reach, output_type="ndarray")
    if not len(pairs):
        return []
    i, j = pairs[:, 0], pairs[:, 1]
    same = owner[i] == owner[j]
    # Within one bar, neighbouring chords always touch: only far-apart parts can overlap.
    far_enough = np.abs(arclen[i] - arclen[j]) > 4 * radius[owner[i]] + 2 * half
    keep = ~same | far_enough
    i, j = i[keep], j[keep]
    dist, where = segment_distances(a[i], b[i], a[j], b[j])
    allowed = radius[owner[i]] + radius[owner[j]] - CONTACT_TOLERANCE_M
    bad = np.nonzero(dist < allowed)[0]
    messages = []
    reported = set()
    for k in bad[np.argsort(dist[bad] - allowed[bad])]:
        key = (owner[i[k]], owner[j[k]])
        if key in reported:
            continue
        reported.add(key)
        depth_mm = (allowed[k] + CONTACT_TOLERANCE_M - dist[k]) * 1000
        p = np.round(where[k], 4).tolist()
        bi, bj = bars[key[0]], bars[key[1]]
        if key[0] == key[1]:
            messages.append(f"bars[{key[0]}] (id {bi.id}): the bar passes through itself by {depth_mm:.1f} mm "
                            f"near {p}; steel may not overlap steel")
        else:
            messages.append(f"bars[{key[0]}] (id {bi.id}) and bars[{key[1]}] (id {bj.id}) interpenetrate by "
                            f"{depth_mm:.1f} mm near {p}; crossing bars may touch but not overlap")
        if len(messages) >= limit:
            break
    return messages


def segment_distances(p1, q1, p2, q2):
    """Closest distance between segment pairs (vectorised Ericson 5.1.9) and the midpoint of the closest pair."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    denom = a * e - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(denom > 1e-18, np.clip((b * f - c * e) / denom, 0.0, 1.0), 0.0)
        t = (b * s + f) / e
        low, high = t < 0, t > 1
        t = np.clip(t, 0.0, 1.0)
        s = np.where(low, np.clip(-c / a, 0.0, 1.0), s)
        s = np.where(high, np.clip((b - c) / a, 0.0, 1.0), s)
    c1 = p1 + d1 * s[:, None]
    c2 = p2 + d2 * t[:, None]
    return np.linalg.norm(c1 - c2, axis=1), (c1 + c2) / 2
