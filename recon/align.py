"""Bring an SfM model into the ground-truth frame, and say how well it fits.

``gt-align``: a similarity from the SfM cameras to the true ones.  pycolmap's
LO-RANSAC over projection centres finds the inliers and the scale; a
least-squares refinement over the inliers then fits their orientations too,
since centres alone leave the rotation about their line free: a walk's
centres lie near a line, and on a 12-view walk the centres-only fit turned
the model 3 degrees about it (camera centres 5 mm off, points 27 mm off).
The residual is the check that matters on rebar: a repetitive grid can
register every image into a wrong model, and only the camera error shows it
(shared reference: median 152 mm on a low-texture ground, 48 of 48 images
registered).

``icp_refine`` optionally adjusts the aligned points rigidly against the true
surfaces; it is recorded separately so the SfM error stays visible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

RANSAC_MAX_ERROR_M = 0.02  # inlier camera centres; well above a good model's error, far below a wrong one's


LEVER_M = 0.5  # orientation weight: a rotation error of a counts like a position error of a * LEVER_M


@dataclass
class Alignment:
    matrix: np.ndarray  # 3x4 target_from_source similarity (scale * R | t)
    scale: float
    camera_errors_m: np.ndarray  # per registered image, after alignment
    rotation_errors_deg: np.ndarray

    @property
    def rmse_mm(self) -> float:
        return float(np.sqrt(np.mean(self.camera_errors_m ** 2)) * 1000) if len(self.camera_errors_m) else float("nan")

    def to_dict(self) -> dict:
        errors = self.camera_errors_m * 1000
        return {"scale": round(self.scale, 6), "camera_rmse_mm": round(self.rmse_mm, 3),
                "camera_median_mm": round(float(np.median(errors)), 3) if len(errors) else None,
                "camera_max_mm": round(float(errors.max()), 3) if len(errors) else None,
                "rotation_median_deg": round(float(np.median(self.rotation_errors_deg)), 4) if len(errors) else None,
                "rotation_max_deg": round(float(self.rotation_errors_deg.max()), 4) if len(errors) else None,
                "matrix": np.round(self.matrix, 9).tolist()}


def camera_poses(reconstruction) -> dict[str, np.ndarray]:
    """camera_to_world (OpenCV, 4x4; the rotation part scaled by nothing) of each registered image."""
    poses = {}
    for image in reconstruction.images.values():
        if image.has_pose:
            world_to_camera = np.vstack([np.asarray(image.cam_from_world().matrix()), [0.0, 0.0, 0.0, 1.0]])
            poses[image.name] = np.linalg.inv(world_to_camera)
    return poses


def camera_centres(reconstruction) -> dict[str, np.ndarray]:
    return {name: pose[:3, 3] for name, pose in camera_poses(reconstruction).items()}


def align_to_cameras(reconstruction, true_poses: dict[str, np.ndarray]) -> Alignment | None:
    """Similarity that takes the model's cameras onto the true ones; None when RANSAC finds none."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    model = camera_poses(reconstruction)
    names = sorted(name for name in model if name in true_poses)
    if len(names) < 3:
        return None
    options = pycolmap.RANSACOptions()
    options.max_error = RANSAC_MAX_ERROR_M
    sim = pycolmap.align_reconstruction_to_locations(reconstruction, names,
                                                     np.array([true_poses[n][:3, 3] for n in names]), 3, options)
    if sim is None:
        return None
    first = np.asarray(sim.matrix())
    scale = float(np.cbrt(np.linalg.det(first[:, :3])))
    errors = np.linalg.norm(transform_points(first, np.array([model[n][:3, 3] for n in names]))
                            - np.array([true_poses[n][:3, 3] for n in names]), axis=1)
    inliers = [n for n, e in zip(names, errors) if e <= RANSAC_MAX_ERROR_M] or names
    source = np.concatenate([_pose_points(model[n], LEVER_M / scale) for n in inliers])
    target = np.concatenate([_pose_points(true_poses[n], LEVER_M) for n in inliers])
    refined = pycolmap.estimate_sim3d(source, target)
    return measured_alignment(np.asarray(refined.matrix()) if refined is not None else first, reconstruction,
                              true_poses)


def _pose_points(camera_to_world: np.ndarray, lever: float) -> np.ndarray:
    """A camera as four points: its centre and a lever's length along each of its axes."""
    rotation = camera_to_world[:3, :3] / np.cbrt(np.linalg.det(camera_to_world[:3, :3]))
    return camera_to_world[:3, 3] + np.vstack([np.zeros(3), lever * rotation.T])


def measured_alignment(matrix: np.ndarray, reconstruction, true_poses: dict[str, np.ndarray]) -> Alignment:
    """Camera position and orientation errors of any similarity (one from an AprilTag, say)."""
    model = camera_poses(reconstruction)
    names = sorted(name for name in model if name in true_poses)
    moved = transform_points(matrix, np.array([model[n][:3, 3] for n in names]))
    errors = np.linalg.norm(moved - np.array([true_poses[n][:3, 3] for n in names]), axis=1)
    scale = float(np.cbrt(np.linalg.det(matrix[:, :3])))
    rotation = matrix[:, :3] / scale
    angles = []
    for n in names:
        relative = (rotation @ model[n][:3, :3]).T @ true_poses[n][:3, :3]
        angles.append(np.degrees(np.arccos(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0))))
    return Alignment(matrix, scale, errors, np.array(angles))


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ matrix[:, :3].T + matrix[:, 3]


def apply(reconstruction, matrix: np.ndarray) -> None:
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    reconstruction.transform(pycolmap.Sim3d(matrix))


def icp_refine(points: np.ndarray, surface: np.ndarray, max_distance_m: float = 0.005,
               iterations: int = 20, tree: cKDTree | None = None, upright: bool = False) -> tuple[np.ndarray, dict]:
    """Rigid point-to-point ICP of ``points`` onto samples of the true surface, using pairs within
    ``max_distance_m`` (outliers and unmodelled surroundings stay out).  Returns the 3x4 rigid
    transform and how far it moved the points.  ``tree``: the surface's, built once by a caller
    that refines many starts.  ``upright``: turns about Z only (both clouds are Z-up)."""
    tree = tree if tree is not None else cKDTree(surface)
    total = np.hstack([np.eye(3), np.zeros((3, 1))])
    current = points
    for _ in range(iterations):
        # Threads cost more than they save on a few thousand points (34 ms a query on a busy machine).
        distance, index = tree.query(current, distance_upper_bound=max_distance_m,
                                     workers=-1 if len(current) > 50_000 else 1)
        paired = np.isfinite(distance)
        if paired.sum() < 10:
            break
        step = (upright_fit if upright else rigid_fit)(current[paired], surface[index[paired]])
        current = transform_points(step, current)
        total = np.hstack([step[:, :3] @ total[:, :3], (step[:, :3] @ total[:, 3] + step[:, 3])[:, None]])
        if np.linalg.norm(step[:, 3]) < 1e-6 and np.allclose(step[:, :3], np.eye(3), atol=1e-7):
            break
    shift = np.linalg.norm(transform_points(total, points) - points, axis=1)
    angle = np.degrees(np.arccos(np.clip((np.trace(total[:, :3]) - 1) / 2, -1.0, 1.0)))
    return total, {"mean_shift_mm": round(float(shift.mean()) * 1000, 3), "rotation_deg": round(float(angle), 5),
                   "max_distance_mm": max_distance_m * 1000}


def upright_fit(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The turn about Z and the translation that best take source onto target (2D Kabsch, mean height)."""
    source_mean, target_mean = source.mean(0), target.mean(0)
    a, b = source[:, :2] - source_mean[:2], target[:, :2] - target_mean[:2]
    angle = np.arctan2(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a * b))
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.hstack([rotation, (target_mean - rotation @ source_mean)[:, None]])


def rigid_fit(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Kabsch: the rotation and translation that best take source onto target."""
    source_mean, target_mean = source.mean(0), target.mean(0)
    u, _, vt = np.linalg.svd((source - source_mean).T @ (target - target_mean))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return np.hstack([rotation, (target_mean - rotation @ source_mean)[:, None]])
