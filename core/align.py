"""Bring an SfM model into the ground-truth frame, and say how well it fits.

``gt-align``: a similarity from the SfM camera centres to the true centres
(pycolmap's LO-RANSAC over projection centres).  Its residual is the check that
matters on rebar: a repetitive grid can register every image into a wrong
model, and only the camera-centre error shows it (shared reference: median
152 mm on a low-texture ground with 48 of 48 images registered).

``icp_refine`` optionally adjusts the aligned points rigidly against the true
surfaces; it is recorded separately so the SfM error stays visible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

RANSAC_MAX_ERROR_M = 0.02  # inlier camera centres; well above a good model's error, far below a wrong one's


@dataclass
class Alignment:
    matrix: np.ndarray  # 3x4 target_from_source similarity (scale * R | t)
    scale: float
    camera_errors_m: np.ndarray  # per registered image, after alignment

    @property
    def rmse_mm(self) -> float:
        return float(np.sqrt(np.mean(self.camera_errors_m ** 2)) * 1000) if len(self.camera_errors_m) else float("nan")

    def to_dict(self) -> dict:
        errors = self.camera_errors_m * 1000
        return {"scale": round(self.scale, 6), "camera_rmse_mm": round(self.rmse_mm, 3),
                "camera_median_mm": round(float(np.median(errors)), 3) if len(errors) else None,
                "camera_max_mm": round(float(errors.max()), 3) if len(errors) else None,
                "matrix": np.round(self.matrix, 9).tolist()}


def camera_centres(reconstruction) -> dict[str, np.ndarray]:
    return {image.name: np.asarray(image.projection_center()) for image in reconstruction.images.values()
            if image.has_pose}


def align_to_centres(reconstruction, true_centres: dict[str, np.ndarray]) -> Alignment | None:
    """Similarity that takes the model's camera centres onto the true ones; None when RANSAC finds none."""
    import pycolmap

    names = [name for name in camera_centres(reconstruction) if name in true_centres]
    if len(names) < 3:
        return None
    options = pycolmap.RANSACOptions()
    options.max_error = RANSAC_MAX_ERROR_M
    sim = pycolmap.align_reconstruction_to_locations(reconstruction, names, np.array([true_centres[n] for n in names]),
                                                     3, options)
    if sim is None:
        return None
    return _measured(np.asarray(sim.matrix()), reconstruction, true_centres)


def _measured(matrix: np.ndarray, reconstruction, true_centres: dict[str, np.ndarray]) -> Alignment:
    model = camera_centres(reconstruction)
    names = [name for name in model if name in true_centres]
    moved = transform_points(matrix, np.array([model[n] for n in names]))
    errors = np.linalg.norm(moved - np.array([true_centres[n] for n in names]), axis=1)
    return Alignment(matrix, float(np.cbrt(np.linalg.det(matrix[:, :3]))), errors)


def measured_alignment(matrix: np.ndarray, reconstruction, true_centres: dict[str, np.ndarray]) -> Alignment:
    """The camera-centre error of any similarity (for example one found from an AprilTag)."""
    return _measured(matrix, reconstruction, true_centres)


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ matrix[:, :3].T + matrix[:, 3]


def apply(reconstruction, matrix: np.ndarray) -> None:
    import pycolmap

    reconstruction.transform(pycolmap.Sim3d(matrix))


def icp_refine(points: np.ndarray, surface: np.ndarray, max_distance_m: float = 0.005,
               iterations: int = 20) -> tuple[np.ndarray, dict]:
    """Rigid point-to-point ICP of ``points`` onto samples of the true surface, using pairs within
    ``max_distance_m`` (outliers and unmodelled surroundings stay out).  Returns the 3x4 rigid
    transform and how far it moved the points."""
    tree = cKDTree(surface)
    total = np.hstack([np.eye(3), np.zeros((3, 1))])
    current = points
    for _ in range(iterations):
        distance, index = tree.query(current, distance_upper_bound=max_distance_m, workers=-1)
        paired = np.isfinite(distance)
        if paired.sum() < 10:
            break
        step = rigid_fit(current[paired], surface[index[paired]])
        current = transform_points(step, current)
        total = np.hstack([step[:, :3] @ total[:, :3], (step[:, :3] @ total[:, 3] + step[:, 3])[:, None]])
        if np.linalg.norm(step[:, 3]) < 1e-6 and np.allclose(step[:, :3], np.eye(3), atol=1e-7):
            break
    shift = np.linalg.norm(transform_points(total, points) - points, axis=1)
    angle = np.degrees(np.arccos(np.clip((np.trace(total[:, :3]) - 1) / 2, -1.0, 1.0)))
    return total, {"mean_shift_mm": round(float(shift.mean()) * 1000, 3), "rotation_deg": round(float(angle), 5),
                   "max_distance_mm": max_distance_m * 1000}


def rigid_fit(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Kabsch: the rotation and translation that best take source onto target."""
    source_mean, target_mean = source.mean(0), target.mean(0)
    u, _, vt = np.linalg.svd((source - source_mean).T @ (target - target_mean))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return np.hstack([rotation, (target_mean - rotation @ source_mean)[:, None]])
