"""The ``sfm-mvs`` reconstruction: the point cloud a user makes from the photographs.

SfM (recon/sfm.py) -> into the ground-truth frame (pose source) -> dense depth
maps and fusion (recon/dense.py) -> optional ICP.  The pose source decides how
the model reaches the true frame:
- ``gt-align``: a similarity from the SfM cameras to the true ones (centres, then orientations:
  recon/align.py);
- ``apriltag``: only what a site has — the tag placed in the scene, its
  corners triangulated with the SfM poses, scale = known size / reconstructed
  size (the inspection paper's calibration); the true cameras only measure it;
- ``known``: no pose estimation, the exact poses triangulate the features.

A reconstruction that does not work is a result: ``ReconstructionFailed``
carries the reason and what was measured up to then.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from . import align, dense, sfm
from ..capture import apriltag
from ..capture.cameras import Intrinsics, per_view
from ..common.errors import ReconstructionFailed, TagNotFound, UserError

POSE_SOURCES = ("gt-align", "apriltag", "known")
MAX_CAMERA_RMSE_MM = 20.0  # beyond, the model is wrong however many images it registered
MIN_DENSE_POINTS = 1000


@dataclass(frozen=True)
class PhotogrammetryOptions:
    pose_source: str = "gt-align"
    sfm: sfm.SfmOptions = field(default_factory=sfm.SfmOptions)
    min_registered: float = 0.5  # share of the images the largest model must hold to count as success
    dense_backend: str = "auto"
    icp: bool = False
    max_camera_rmse_mm: float = MAX_CAMERA_RMSE_MM

    def check(self) -> "PhotogrammetryOptions":
        self.sfm.check()
        if self.dense_backend not in dense.BACKENDS:
            raise UserError(f"{self.dense_backend!r} is not a dense backend; allowed: {', '.join(dense.BACKENDS)}",
                            field="--dense-backend")
        if self.dense_backend == "cuda":
            import pycolmap  # on use: the command line's parser imports this module and needs none of it

            if not pycolmap.has_cuda:
                raise UserError("this pycolmap has no CUDA (pip install pycolmap-cuda12 on a CUDA machine); "
                                "allowed here: auto, cpu", field="--dense-backend")
        return self


@dataclass
class Photogrammetry:
    points: np.ndarray
    colors: np.ndarray
    details: dict


def reconstruct(image_dir: Path, names: list[str], intrinsics: Intrinsics | list[Intrinsics], poses: list[np.ndarray],
                sampler: str, options: PhotogrammetryOptions, workdir: Path, marker: dict | None = None,
                true_surface: np.ndarray | None = None, progress: Callable[[str], None] | None = None,
                seed: int = 0) -> Photogrammetry:
    """Dense points in the ground-truth frame, or ReconstructionFailed with the reason.  ``intrinsics``: one
    camera model for every view, or one per view (each image at its own size; SfM gets one fixed camera
    per model).  Only the aligned sparse model stays (``workdir``/../sparse); the database and depth maps go."""
    try:
        return _reconstruct(image_dir, names, intrinsics, poses, sampler, options, workdir, marker, true_surface,
                            progress, seed)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)


def _reconstruct(image_dir, names, intrinsics, poses, sampler, options, workdir, marker, true_surface, progress,
                 seed) -> Photogrammetry:
    details: dict = {"pose_source": options.pose_source, "seconds": {}}
    seconds = details["seconds"]
    tell = progress or (lambda what: None)
    true_poses = dict(zip(names, poses))
    lenses = dict(zip(names, per_view(intrinsics, len(names))))
    cameras = sfm.CameraGroup.pinholes(names, [lenses[name] for name in names])
    sfm_options = sfm.SfmOptions(options.sfm.matcher, options.sfm.mapper, options.sfm.max_features, seed)
    tell("structure from motion")
    if options.pose_source == "known":
        result = sfm.triangulate_known(image_dir, names, cameras, poses, workdir / "sfm", sfm_options)
    else:
        result = sfm.run_sfm(image_dir, names, cameras, workdir / "sfm", sampler, sfm_options,
                             centres=np.array([true_poses[name][:3, 3] for name in names]))
    details["sfm"] = result.to_dict()
    seconds.update(result.seconds)
    _check_registration(result, options, details)
    start = time.perf_counter()
    matrix = _pose_source_alignment(result.reconstruction, options, true_poses, image_dir, lenses, marker,
                                    details)
    align.apply(result.reconstruction, matrix)
    seconds["alignment"] = round(time.perf_counter() - start, 3)
    tell("dense stereo")
    workspace = dense.make_workspace(result.reconstruction, image_dir, workdir / "dense")
    backend = dense.choose_backend(options.dense_backend)
    fused = dense.reconstruct(workspace, backend, progress=lambda k, n: tell(f"dense {k}/{n}"))
    details["dense"] = fused.to_dict()
    seconds.update({"dense": fused.seconds["depth_maps"], "fusion": fused.seconds["fusion"]})
    if len(fused.points) < MIN_DENSE_POINTS:
        raise ReconstructionFailed(f"dense fusion kept {len(fused.points)} points, fewer than {MIN_DENSE_POINTS}",
                                   details)
    points = fused.points
    if options.icp and true_surface is not None:
        start = time.perf_counter()
        rigid, details["icp"] = align.icp_refine(points, true_surface)
        points = align.transform_points(rigid, points)
        seconds["icp"] = round(time.perf_counter() - start, 3)
    _keep_sparse_model(result.reconstruction, workdir)
    return Photogrammetry(points, fused.colors, details)


def _check_registration(result: sfm.SfmResult, options: PhotogrammetryOptions, details: dict) -> None:
    total = len(result.registered) + len(result.failed)
    if result.reconstruction is None:
        raise ReconstructionFailed(f"SfM made no model from {total} images", details)
    if result.registration_ratio < options.min_registered:
        raise ReconstructionFailed(
            f"SfM registered {len(result.registered)} of {total} images ({result.registration_ratio:.0%}), "
            f"fewer than --min-registered {options.min_registered:g}", details)


def _pose_source_alignment(reconstruction, options, true_poses, image_dir, lenses, marker, details):
    if options.pose_source == "known":
        return np.hstack([np.eye(3), np.zeros((3, 1))])
    truth = align.align_to_cameras(reconstruction, true_poses)
    tag = _apriltag_alignment(reconstruction, image_dir, lenses, marker, truth, details) if marker else None
    if options.pose_source == "apriltag":
        if tag is None:
            reason = details.get("apriltag", {}).get("error", "needs an AprilTag in the spec (markers)")
            raise ReconstructionFailed(f"--pose-source apriltag: {reason}", details)
        matrix = tag
    elif truth is None:
        raise ReconstructionFailed("no similarity takes the SfM cameras onto the true ones", details)
    else:
        matrix = truth.matrix
    measured = align.measured_alignment(matrix, reconstruction, true_poses)
    details["alignment"] = measured.to_dict()
    if measured.rmse_mm > options.max_camera_rmse_mm:
        raise ReconstructionFailed(
            f"the aligned cameras are {measured.rmse_mm:.1f} mm RMS from the true ones (allowed "
            f"{options.max_camera_rmse_mm:g} mm): a wrong model", details)
    return matrix


def _apriltag_alignment(reconstruction, image_dir, lenses, marker, truth, details) -> np.ndarray | None:
    """The similarity the tag alone gives (None, with the reason recorded, when it cannot); with a
    camera-centre alignment at hand, the tag's scale error against it is recorded as well.  ``lenses``:
    each image's true camera model, by name."""
    views = dense.registered_views(reconstruction)
    try:
        calibration = apriltag.calibrate([image_dir / name for name, _, _ in views],
                                         [lenses[name].matrix for name, _, _ in views],
                                         [pose for _, _, pose in views], marker["id"], marker["size_m"])
    except TagNotFound as error:
        details["apriltag"] = {"error": str(error)}
        return None
    true_corners = apriltag.tag_corners_world(np.array(marker["center_m"]), marker["size_m"],
                                              np.radians(marker["yaw_deg"]), apriltag.marker_normal(marker))
    # The tag gives the scale; its four corners also place and orient the model, as a site's tag does.
    rigid = align.rigid_fit(calibration.scale * np.asarray(calibration.corners_model), true_corners)
    details["apriltag"] = calibration.to_dict()
    if truth is not None:
        details["apriltag"]["scale_error"] = round(calibration.scale / truth.scale - 1.0, 6)
    return np.hstack([rigid[:, :3] * calibration.scale, rigid[:, 3:]])


def _keep_sparse_model(reconstruction, workdir: Path) -> None:
    """The aligned sparse model is the part of the work a COLMAP user wants to open; the rest goes."""
    sparse = workdir.parent / "sparse"
    sparse.mkdir(exist_ok=True)
    reconstruction.write(sparse)
