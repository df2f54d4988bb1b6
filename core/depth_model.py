"""The `depth` reconstruction mode: what the cameras see, with an MVS-like error model.

Per view, the exact z-depth of every pixel centre (from the renderer's data
pass) is back-projected, then degraded the way multi-view stereo degrades it:
noise growing with the square of the depth (stereo triangulation), dropout at
grazing angles and at silhouettes, low-frequency holes, a few outliers.  The
views are merged on a voxel grid.  Every parameter is recorded in the sample's
metrics, and ``sigma(z)`` is what the noise test checks.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy import ndimage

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
        far = np.where(valid, depth, np.inf)
        near = np.where(valid, depth, 0.0)
        jump = (ndimage.maximum_filter(near, 3) - ndimage.minimum_filter(far, 3)) > model.edge_jump * np.maximum(depth, 1e-6)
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
    field = ndimage.zoom(rng.uniform(size=small), (shape[0] / small[0], shape[1] / small[1]), order=1)[:shape[0], :shape[1]]
    field = np.pad(field, ((0, shape[0] - field.shape[0]), (0, shape[1] - field.shape[1])), mode="edge")
    return field < np.quantile(field, model.hole_fraction)


def voxel_keys(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One int64 per voxel (21 bits an axis: +-1 km at 1 mm), cheaper to sort than rows."""
    keys = np.floor(points / voxel_m).astype(np.int64) + (1 << 20)
    return (keys[:, 0] << 42) | (keys[:, 1] << 21) | keys[:, 2]


def merge(points: np.ndarray, colors: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Fuse the views: one point per occupied voxel, the mean of what fell into it."""
    if voxel_m <= 0 or not len(points):
        return points, colors
    packed = voxel_keys(points, voxel_m)
    order = np.argsort(packed)
    packed = packed[order]
    starts = np.flatnonzero(np.r_[True, packed[1:] != packed[:-1]])
    counts = np.diff(np.r_[starts, len(packed)])[:, None]
    merged = np.add.reduceat(points[order], starts, axis=0) / counts
    rgb = np.add.reduceat(colors[order].astype(np.float32), starts, axis=0) / counts
    return merged, np.rint(rgb).astype(np.uint8)
