"""Across views, the CPU dense stereo keeps only the depth its neighbours confirm; normals are
fitted to the depth that is left."""

from __future__ import annotations

import cv2
import numpy as np

from .stereo_geometry import per_view, pixel_rays, project, to_world


def geometric_filter(depths: list[np.ndarray], K: np.ndarray | list[np.ndarray], camera_to_world: list[np.ndarray],
                     neighbours: list[list[int]], max_relative_error: float = 0.01, min_consistent: int = 2,
                     max_reprojection_px: float = 1.5) -> list[np.ndarray]:
    """New depth maps keeping only the pixels that at least ``min_consistent`` neighbours confirm.

    A pixel's point is projected into a neighbour; the neighbour's depth at that pixel must agree
    within ``max_relative_error`` of the projected depth, and the neighbour's own point there,
    projected back, must land within ``max_reprojection_px`` of the pixel's centre.  ``K``: one
    intrinsic matrix for every view, or one per view (each view's depth map at its own size).
    """
    poses = [np.asarray(p, float) for p in camera_to_world]
    Ks = per_view(K, len(depths))
    rays = _rays_per_view(Ks, [depth.shape for depth in depths])
    filtered = []
    for view, depth in enumerate(depths):
        h, w = depth.shape
        columns, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        centres = np.stack([columns.ravel(), rows.ravel()], 1)
        flat = np.asarray(depth, np.float32).ravel()
        has = np.flatnonzero(flat > 0)
        world = to_world(rays[view][:, has] * flat[has], poses[view])
        votes = np.zeros(len(has), np.int32)
        for other in neighbours[view]:
            votes += _confirmed(world, centres[has], depths[other], (Ks[other], poses[other], rays[other]),
                                (Ks[view], poses[view]), max_relative_error, max_reprojection_px)
        kept = np.zeros_like(flat)
        confirmed = has[votes >= min_consistent]
        kept[confirmed] = flat[confirmed]
        filtered.append(kept.reshape(h, w))
    return filtered


def _rays_per_view(Ks: list[np.ndarray], shapes: list[tuple]) -> list[np.ndarray]:
    """Each view's 3 x (H W) pixel rays, one array shared by the views of one camera (they are large)."""
    shared: dict = {}
    for own_K, (h, w) in zip(Ks, shapes):
        key = (own_K.tobytes(), h, w)
        if key not in shared:
            shared[key] = pixel_rays(own_K, w, h).reshape(3, -1)
    return [shared[(own_K.tobytes(), h, w)] for own_K, (h, w) in zip(Ks, shapes)]


def _confirmed(world, pixel_centres, other_depth, other, own, max_relative_error, max_reprojection_px) -> np.ndarray:
    """Which of the world points the other view's depth map confirms (depth, then forward-backward).
    ``other``: that view's (K, camera_to_world, pixel rays); ``own``: the points' view's (K, camera_to_world)."""
    other_K, other_pose, other_rays = other
    own_K, own_pose = own
    h, w = other_depth.shape
    uv, z = project(world, other_K, other_pose)
    with np.errstate(invalid="ignore"):
        column, row = np.floor(uv[:, 0]), np.floor(uv[:, 1])
        inside = (z > 0) & (column >= 0) & (column < w) & (row >= 0) & (row < h)
    index = np.where(inside, row * w + column, 0).astype(np.int64)
    found = np.asarray(other_depth, np.float32).ravel()[index]
    agree = inside & (found > 0) & (np.abs(found - z) <= max_relative_error * np.abs(z))
    back, _ = project(to_world(other_rays[:, index] * found, other_pose), own_K, own_pose)
    with np.errstate(invalid="ignore"):
        agree &= np.hypot(*(back - pixel_centres).T) <= max_reprojection_px
    return agree


def normals_from_depth(depth: np.ndarray, K: np.ndarray, window: int = 9) -> np.ndarray:
    """Unit normals (camera frame, pointing at the camera) of planes fitted to the depth in a window.

    A plane n . X = d seen along ray r = K^-1 (u, v, 1) has inverse depth 1/z = (n / d) . r, linear in
    the ray, so a least-squares fit of 1/z over the window's valid pixels (box-filtered moments)
    gives n up to scale.  Pixels with under half their window valid get zeros.
    """
    h, w = depth.shape
    rays = pixel_rays(K, w, h)
    valid = (depth > 0).astype(np.float64)
    rho = np.where(depth > 0, 1.0 / np.where(depth > 0, depth, 1.0), 0.0)
    mx, my = rays[0].mean(), rays[1].mean()
    x, y = rays[0] - mx, rays[1] - my  # centred: better conditioned moments

    def box(a):
        return cv2.boxFilter(a, -1, (window, window), normalize=False, borderType=cv2.BORDER_CONSTANT)

    s1, sx, sy, sxx, sxy, syy = (box(valid * a) for a in (1.0, x, y, x * x, x * y, y * y))
    sr, sxr, syr = box(rho), box(rho * x), box(rho * y)
    # normal equations [[sxx sxy sx] [sxy syy sy] [sx sy s1]] (alpha beta gamma) = (sxr syr sr), solved by
    # the adjugate: the determinant (>= 0, the matrix is a Gram matrix) only scales the direction
    c11, c12, c13 = syy * s1 - sy * sy, sx * sy - sxy * s1, sxy * sy - syy * sx
    c22, c23, c33 = sxx * s1 - sx * sx, sxy * sx - sxx * sy, sxx * syy - sxy * sxy
    determinant = sxx * c11 + sxy * c12 + sx * c13
    alpha = c11 * sxr + c12 * syr + c13 * sr
    beta = c12 * sxr + c22 * syr + c23 * sr
    gamma = c13 * sxr + c23 * syr + c33 * sr
    # 1/z = alpha (x - mx) + beta (y - my) + gamma, and n . ray = -d / z < 0 points back at the camera
    normals = -np.stack([alpha, beta, gamma - alpha * mx - beta * my], -1)
    ok = (depth > 0) & (s1 >= 0.5 * window * window) & (determinant > 0)
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    ok &= length[..., 0] > 0
    return np.where(ok[..., None], normals / np.where(length > 0, length, 1), 0).astype(np.float32)


def refit_normals(depth, normals_before, K, window):
    """Normals refitted on the filtered depth; where too few pixels survived for a fit, the ones fitted
    before filtering (a thin bar whose surroundings were filtered away keeps its normals).  A pixel
    left without a normal is dropped: the fusion could not check it."""
    normals = normals_from_depth(depth, K, window)
    missing = (depth > 0) & ~normals.any(-1)
    normals[missing] = normals_before[missing]
    keep = (depth > 0) & normals.any(-1)
    return np.where(keep, depth, 0).astype(np.float32), np.where(keep[..., None], normals, 0).astype(np.float32)
