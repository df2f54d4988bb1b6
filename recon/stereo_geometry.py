"""Camera geometry of the CPU dense stereo: pixel rays, relative poses, projection.

Pixel convention: pixel (i, j) covers [i, i + 1] x [j, j + 1]; depth (i, j) is the z-depth of the
ray through its centre (i + 0.5, j + 0.5), as in capture/cameras.py.  Poses are camera-to-world
matrices in the OpenCV convention (x right, y down, z forward).
"""

from __future__ import annotations

import numpy as np


def pixel_rays(K: np.ndarray, width: int, height: int) -> np.ndarray:
    """3 x H x W camera rays K^-1 (i + 0.5, j + 0.5, 1) through the pixel centres (z = 1)."""
    i, j = np.meshgrid(np.arange(width, dtype=np.float64) + 0.5, np.arange(height, dtype=np.float64) + 0.5)
    return np.einsum("ab,bhw->ahw", np.linalg.inv(K), np.stack([i, j, np.ones_like(i)]))


def per_view(K, count: int) -> list[np.ndarray]:
    """One 3 x 3 intrinsic matrix per view: ``K`` is one for every view, or a sequence of one per view
    (views of several cameras, each with its own lens and image size)."""
    matrices = np.asarray(K, float)
    if matrices.ndim == 2:
        return [matrices] * count
    if len(matrices) != count:
        raise ValueError(f"{len(matrices)} intrinsic matrices for {count} views")
    return list(matrices)


def relative_pose(ref_to_world: np.ndarray, src_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t with X_src = R X_ref + t (camera frames)."""
    T = np.linalg.inv(src_to_world) @ ref_to_world
    return T[:3, :3], T[:3, 3]


def project(points: np.ndarray, K: np.ndarray, camera_to_world: np.ndarray):
    """Continuous pixel coordinates (centres at +0.5) and z-depth of N x 3 world points."""
    cam = (points - camera_to_world[:3, 3]) @ camera_to_world[:3, :3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (cam @ K.T)[:, :2] / z[:, None]
    return uv, z


def to_world(camera_points: np.ndarray, camera_to_world: np.ndarray) -> np.ndarray:
    """N x 3 world points from 3 x N camera-frame points."""
    return (camera_to_world[:3, :3] @ camera_points).T + camera_to_world[:3, 3]
