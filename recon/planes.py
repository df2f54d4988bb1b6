"""RANSAC planes: the ground under the bars, for the dense sweep and for segmentation."""

from __future__ import annotations

import numpy as np


def ransac_plane(points: np.ndarray, tolerance: float, iterations: int = 300, seed: int = 0,
                 sample_size: int = 5000) -> tuple[np.ndarray, float, np.ndarray] | None:
    """(unit normal, offset, inlier mask) of the plane n . x = offset with most points within
    ``tolerance``, refined by least squares on its inliers; None when no three points span a plane.

    Hypotheses are scored on a random subset, so the cost stays flat in the number of points."""
    points = np.asarray(points, float)
    if len(points) < 3:
        return None
    rng = np.random.default_rng(seed)
    triples = points[rng.integers(0, len(points), (iterations, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    length = np.linalg.norm(normals, axis=1)
    usable = length > 1e-12
    if not usable.any():
        return None
    normals, triples = normals[usable] / length[usable, None], triples[usable]
    offsets = np.einsum("ij,ij->i", normals, triples[:, 0])
    sample = points[rng.choice(len(points), min(len(points), sample_size), replace=False)]
    best = int(np.argmax((np.abs(sample @ normals.T - offsets) < tolerance).sum(0)))
    inliers = np.abs(points @ normals[best] - offsets[best]) < tolerance
    centre = points[inliers].mean(0)
    normal = np.linalg.svd(points[inliers] - centre, full_matrices=False)[2][-1]
    offset = float(centre @ normal)
    return normal, offset, np.abs(points @ normal - offset) < tolerance
