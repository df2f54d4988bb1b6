"""Dense reconstruction: a COLMAP workspace, depth and normal maps from the best backend, fusion.

Backends: pycolmap's PatchMatch stereo where this pycolmap has CUDA (the
``pycolmap-cuda12`` package), else the CPU multi-view plane sweep of
recon/dense_cpu.py.  Either way the maps land in the workspace in COLMAP's
format and pycolmap's CPU stereo fusion merges them, checking every point
against its neighbours' depth, reprojection and normal.

Pixel convention: our depth at pixel (c, r) belongs to the ray through
(c + 0.5, r + 0.5) (cameras.py), while the fusion back-projects at (c, r).
Fusion therefore runs on cameras whose principal point is moved by -0.5 px,
which makes both say the same; without it every fused point is off by half
a pixel (about 0.6 mm at 0.7 m and 640 px).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from . import dense_cpu
from .align import camera_poses
from .sfm import cancellable, quiet_logs

BACKENDS = ("auto", "cuda", "cpu")


@dataclass(frozen=True)
class FusionOptions:
    # A fused point takes in every pixel of every view within ``max_reproj_error_px`` of its
    # projection, so that radius sets the cloud's spacing.  With COLMAP's 2 px the 7.9 M valid
    # pixels of the slab default (48 views, 640x480) fused into 136 k points, too far apart for a
    # 2 mm tolerance at 1.6 mm a pixel.  The same depth maps, 3 views a point (points,
    # completeness at 2 mm, of the bars, precision): 2 px 136 k, 42.6 %, 11.1 %, 0.945; 1 px 355 k,
    # 71.3 %, 20.8 %, 0.951; 0.5 px (about the pixel the projection falls in) 793 k, 80.1 %,
    # 27.0 %, 0.958; 0.35 px 1.03 M, 79.1 %, 26.4 %, 0.964.  At 0.5 px, 2 views a point:
    # 980 k, 83.6 %, 33.1 %, 0.953 (dense_cpu's windows, chosen with this fusion, then took the
    # bars to 44.8 %).  The thin bars are seen well by fewer views than the ground, so two views
    # that agree (each already confirmed by two neighbours in dense_cpu) make a point.
    min_num_pixels: int = 2  # COLMAP's 5 is for 50+ overlapping views at full resolution
    max_reproj_error_px: float = 0.5
    max_depth_error: float = 0.01
    # The CPU backend's normals are fits to its depth, so checking them repeats the depth check and
    # only drops points (12-view walk at 320x240, 2 px: 22 300 points with a 20 degree check,
    # 30 800 without, the same 0.85 within 2 mm); PatchMatch's own normals are worth checking.
    max_normal_error_deg: float | None = None  # None: off for the CPU backend, COLMAP's 10 for PatchMatch
    # COLMAP's parallel fusion lets threads race for the pixels they share, so the cloud changed from
    # run to run (colmap#1621: and it fuses fewer points); one thread makes a sample reproducible.
    num_threads: int = 1

    def pycolmap(self, backend: str):
        import pycolmap  # on use: the command line's parser imports this module and needs none of it

        options = pycolmap.StereoFusionOptions()
        options.min_num_pixels = self.min_num_pixels
        options.max_reproj_error = self.max_reproj_error_px
        options.max_depth_error = self.max_depth_error
        options.num_threads = self.num_threads
        options.max_normal_error = (self.max_normal_error_deg if self.max_normal_error_deg is not None
                                    else {"cuda": 10.0, "cpu": 180.0}[backend])
        return options


@dataclass
class DenseResult:
    points: np.ndarray  # N x 3, the frame of the sparse model given
    colors: np.ndarray  # N x 3 uint8
    backend: str
    seconds: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"backend": self.backend, "points": int(len(self.points)), "seconds": self.seconds}


def choose_backend(requested: str = "auto") -> str:
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    if requested == "auto":
        return "cuda" if pycolmap.has_cuda else "cpu"
    return requested


def make_workspace(reconstruction, image_dir: Path, workspace: Path) -> Path:
    """COLMAP's dense layout (images/, sparse/, stereo/) for the registered images."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    sparse = workspace.parent / f"{workspace.name}-sparse-input"
    sparse.mkdir(parents=True, exist_ok=True)
    reconstruction.write(sparse)
    cancellable(pycolmap.undistort_images, workspace, sparse, image_dir)
    return workspace


def reconstruct(workspace: Path, backend: str, stereo_options=None, fusion: FusionOptions = FusionOptions(),
                progress: Callable[[int, int], None] | None = None) -> DenseResult:
    """Depth maps by ``backend``, then fusion; returns the fused points with their colours."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    quiet_logs()
    seconds = {}
    start = time.perf_counter()
    reconstruction = pycolmap.Reconstruction(workspace / "sparse")
    if backend == "cuda":
        _shift_principal_points(workspace, reconstruction)
        cancellable(pycolmap.patch_match_stereo, workspace)
    else:
        _cpu_depth_maps(workspace, reconstruction, stereo_options, progress)
        _shift_principal_points(workspace, reconstruction)
    seconds["depth_maps"] = round(time.perf_counter() - start, 3)
    start = time.perf_counter()
    fused = cancellable(pycolmap.stereo_fusion, workspace / "fused.ply", workspace, input_type="geometric",
                        options=fusion.pycolmap(backend), output_type="ply")
    seconds["fusion"] = round(time.perf_counter() - start, 3)
    points, colors = _fused_arrays(fused)
    return DenseResult(points, colors, backend, seconds)


def _fused_arrays(fused) -> tuple[np.ndarray, np.ndarray]:
    if fused is None or fused.num_points3D() == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.uint8)
    points = fused.points3D.values()
    return (np.array([point.xyz for point in points]), np.array([point.color for point in points], dtype=np.uint8))


def _shift_principal_points(workspace: Path, reconstruction) -> None:
    for camera in reconstruction.cameras.values():
        fx, fy, cx, cy = camera.params
        camera.params = [fx, fy, cx - 0.5, cy - 0.5]
    reconstruction.write(workspace / "sparse")


def registered_views(reconstruction) -> list:
    """(name, K, camera_to_world) of each registered image, by name."""
    poses = camera_poses(reconstruction)
    return [(name, reconstruction.cameras[reconstruction.find_image_with_name(name).camera_id].calibration_matrix(),
             poses[name]) for name in sorted(poses)]


# The sweep's depth and height ranges end at the last few sparse points (bars give SfM few), so a few
# mistriangulated ones can stretch them: on a small mat twelve two-view points 1.85 px off (the rest
# a median 0.15 px) put the top 0.38 m over a 0.07 m mat, and the sweep spent its planes on the air.
MAX_RANGING_ERROR_PX = 1.0


def ranging_points(reconstruction) -> np.ndarray:
    """The sparse points that bound the sweep: those that reproject within ``MAX_RANGING_ERROR_PX``."""
    points = [point.xyz for point in reconstruction.points3D.values() if point.error <= MAX_RANGING_ERROR_PX]
    return np.array(points).reshape(-1, 3)


def _cpu_depth_maps(workspace: Path, reconstruction, stereo_options, progress) -> None:
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    views = registered_views(reconstruction)
    images = [cv2.imread(str(workspace / "images" / name), cv2.IMREAD_COLOR)[..., ::-1] for name, _, _ in views]
    sparse_points = ranging_points(reconstruction)
    # each image with its own camera: the undistorted workspace holds one per camera model
    maps = dense_cpu.dense_depth_maps(images, [K for _, K, _ in views], [pose for _, _, pose in views], sparse_points,
                                      stereo_options or dense_cpu.StereoOptions(), progress=progress)
    stereo = workspace / "stereo"
    for (name, _, _), (depth, normal) in zip(views, maps):
        valid = depth[depth > 0]
        low, high = (float(valid.min()), float(valid.max())) if len(valid) else (0.0, 1.0)
        pycolmap.DepthMap.from_array(depth.astype(np.float32), low, high).write(
            stereo / "depth_maps" / f"{name}.geometric.bin")
        pycolmap.NormalMap.from_array(normal.astype(np.float32)).write(
            stereo / "normal_maps" / f"{name}.geometric.bin")
