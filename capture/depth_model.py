"""The `depth` reconstruction mode: what the cameras see, with an MVS-like error model.

Per view, the exact z-depth of every pixel centre (from the renderer's data
pass) is back-projected, then degraded the way multi-view stereo degrades it:
noise growing with the square of the depth (stereo triangulation), dropout at
grazing angles and at silhouettes, low-frequency holes, a few outliers.  The
views are merged on a voxel grid.  Every parameter is recorded in the sample's
metrics, and ``sigma(z)`` is what the noise test checks.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

import cv2
import numpy as np

from .cameras import Intrinsics


@dataclass(frozen=True)
class DepthErrorModel:
    sigma_floor_m: float = 2e-4
    sigma_at_1m: float = 1e-3  # grows as z^2: dz = z^2 / (f * baseline) * d(disparity)
    grazing_start_deg: float = 65.0  # incidence where dropout begins
    grazing_end_deg: float = 85.0  # incidence where nothing survives
    edge_jump: float = 0.03  # relative depth jump in a 3x3 neighbourhood that marks a silhouette
    edge_drop: float = 0.8  # share of silhouette pixels lost
    hole_fraction: float = 0.03
    hole_scale_px: float = 16.0
    outlier_fraction: float = 0.003
    stride: int = 1  # use every stride-th pixel in each direction

    def sigma(self, z: np.ndarray) -> np.ndarray:
        return self.sigma_floor_m + self.sigma_at_1m * np.asarray(z) ** 2

    def to_dict(self) -> dict:
        return asdict(self)


NOISELESS = DepthErrorModel(sigma_floor_m=0.0, sigma_at_1m=0.0, grazing_start_deg=90.0, grazing_end_deg=90.0,
                            edge_drop=0.0, hole_fraction=0.0, outlier_fraction=0.0)


@dataclass
class ViewPoints:
    points: np.ndarray  # (N, 3) world
    pixels: np.ndarray  # (N, 2) int (column, row)
    outlier: np.ndarray  # (N,) bool
    true_depth: np.ndarray  # (N,) depth before noise (0 for outliers)
    depth: np.ndarray  # (N,) depth after noise


def _rays(cols, rows, intrinsics: Intrinsics) -> np.ndarray:
    x = (cols + 0.5 - intrinsics.cx) / intrinsics.fx
    y = (rows + 0.5 - intrinsics.cy) / intrinsics.fy
    return np.stack([x, y, np.ones_like(x)], axis=1)


def view_points(depth: np.ndarray, cos_incidence: np.ndarray, intrinsics: Intrinsics, camera_to_world: np.ndarray,
                model: DepthErrorModel, rng: np.random.Generator) -> ViewPoints:
    valid = depth > 0
    keep = valid.copy()
    if model.stride > 1:
        grid = np.zeros_like(keep)
        grid[::model.stride, ::model.stride] = True
        keep &= grid
    incidence = np.degrees(np.arccos(np.clip(cos_incidence, 0.0, 1.0)))
    if model.grazing_end_deg > model.grazing_start_deg:
        survive = np.clip((model.grazing_end_deg - incidence) / (model.grazing_end_deg - model.grazing_start_deg), 0, 1)
        keep &= rng.uniform(size=depth.shape) < survive
    if model.edge_drop > 0:
        far = np.where(valid, depth, np.inf).astype(np.float32)
        near = np.where(valid, depth, 0.0).astype(np.float32)
        square = np.ones((3, 3), dtype=np.uint8)  # OpenCV: 9x faster than ndimage here
        jump = (cv2.dilate(near, square) - cv2.erode(far, square)) > model.edge_jump * np.maximum(depth, 1e-6)
        keep &= ~(jump & (rng.uniform(size=depth.shape) < model.edge_drop))
    if model.hole_fraction > 0:
        keep &= ~_holes(depth.shape, model, rng)
    rows, cols = np.nonzero(keep)
    z = depth[rows, cols].astype(float)
    noisy = z + rng.normal(0.0, 1.0, len(z)) * model.sigma(z)
    outlier = np.zeros(len(z), dtype=bool)
    n_out = int(round(model.outlier_fraction * len(z)))
    if n_out and len(z):
        rows_o = rng.integers(0, depth.shape[0], n_out)
        cols_o = rng.integers(0, depth.shape[1], n_out)
        noisy_o = rng.uniform(z.min(), z.max(), n_out)
        rows, cols = np.concatenate([rows, rows_o]), np.concatenate([cols, cols_o])
        z, noisy = np.concatenate([z, np.zeros(n_out)]), np.concatenate([noisy, noisy_o])
        outlier = np.concatenate([outlier, np.ones(n_out, dtype=bool)])
    camera = _rays(cols, rows, intrinsics) * noisy[:, None]
    world = camera @ camera_to_world[:3, :3].T + camera_to_world[:3, 3]
    return ViewPoints(world, np.stack([cols, rows], axis=1), outlier, z, noisy)


def _holes(shape, model: DepthErrorModel, rng) -> np.ndarray:
    """Blobs about hole_scale_px wide covering hole_fraction of the image: textureless patches MVS misses."""
    small = (max(2, int(shape[0] / model.hole_scale_px)), max(2, int(shape[1] / model.hole_scale_px)))
    field = cv2.resize(rng.uniform(size=small).astype(np.float32), (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
    return field < np.quantile(field, model.hole_fraction)


def voxel_keys(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One int64 per voxel (21 bits an axis: +-1 km at 1 mm), cheaper to sort than rows."""
    keys = np.floor(points / voxel_m).astype(np.int64) + (1 << 20)
    return (keys[:, 0] << 42) | (keys[:, 1] << 21) | keys[:, 2]


MERGE_BLOCK = 1_000_000  # fewer points merge in one piece
SLAB_POINTS = 2_000_000  # about this many points a slab at most, but two slabs a thread at least


def merge(points, colors, voxel_m: float, workers: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """Fuse the views: one point per occupied voxel, the mean of what fell into it, in voxel-key order.

    ``points`` and ``colors`` are arrays, or lists of them (one per view: nothing is concatenated
    twice).  Many points are cut into slabs of whole voxel columns along x (the keys' major axis,
    so the slabs' results concatenate in key order) and merged on ``workers`` threads (-1: every core).
    """
    point_parts = [points] if isinstance(points, np.ndarray) else list(points)
    color_parts = [colors] if isinstance(colors, np.ndarray) else list(colors)
    total = sum(len(part) for part in point_parts)
    if voxel_m <= 0 or not total:
        return np.concatenate(point_parts), np.concatenate(color_parts)
    threads = (os.cpu_count() or 1) if workers == -1 else max(1, workers)
    if total <= MERGE_BLOCK or threads == 1:
        return _merge_slab(np.concatenate(point_parts), np.concatenate(color_parts), voxel_m)
    with ThreadPoolExecutor(threads) as pool:
        columns = list(pool.map(lambda part: np.floor(part[:, 0] / voxel_m).astype(np.int64), point_parts))
        every = np.concatenate([column[::101] for column in columns])
        slabs = max(2 * threads, total // SLAB_POINTS)
        cuts = np.unique(np.quantile(every, np.linspace(0, 1, slabs + 1)[1:-1]).astype(np.int64))
        edges = [np.iinfo(np.int64).min, *cuts, np.iinfo(np.int64).max]

        def slab(k):
            inside = [(column >= edges[k]) & (column < edges[k + 1]) for column in columns]
            return _merge_slab(np.concatenate([part[sel] for part, sel in zip(point_parts, inside)]),
                               np.concatenate([part[sel] for part, sel in zip(color_parts, inside)]), voxel_m)

        slabs = list(pool.map(slab, range(len(edges) - 1)))
    return np.concatenate([s[0] for s in slabs]), np.concatenate([s[1] for s in slabs])


def _merge_slab(points, colors, voxel_m):
    packed = voxel_keys(points, voxel_m)
    order = np.argsort(packed, kind="stable")  # the views' runs of near keys make merging sorts fast
    packed = packed[order]
    starts = np.flatnonzero(np.r_[True, packed[1:] != packed[:-1]])
    counts = np.diff(np.r_[starts, len(packed)])
    merged = np.add.reduceat(np.take(points, order, axis=0), starts, axis=0) / counts[:, None]
    # The three channels summed as one integer, 21 bits each: no voxel holds 8,000 points.
    rgb = colors.astype(np.int64)
    sums = np.add.reduceat(np.take((rgb[:, 0] << 42) | (rgb[:, 1] << 21) | rgb[:, 2], order), starts)
    channels = np.stack([sums >> 42, (sums >> 21) & 0x1FFFFF, sums & 0x1FFFFF], axis=1)
    return merged, np.rint(channels / counts[:, None]).astype(np.uint8)
