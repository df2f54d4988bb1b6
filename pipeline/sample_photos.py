"""A sample's renders as a user's photographs, and how far a scan made from them lies from the truth.

``write_photos`` turns a sample's renders into JPEGs with the EXIF a phone writes (make, model,
focal length and its 35 mm equivalent, time), which ``reconstruct`` takes like any photographs.
``scan_errors`` is the measurement side, for tests and benchmarks only: it reads the sample's
cameras.json and spec.json, which nothing on the reconstruct and inspect path reads.
"""

from __future__ import annotations

import json
from datetime import datetime, timedelta
from pathlib import Path

import cv2
import numpy as np

from ..capture import camera_files
from ..capture.apriltag import marker_normal, site_frame, tag_frame
from ..formats import exif
from ..recon import align

PHOTO_START = datetime(2026, 3, 2, 9, 0)
SECONDS_BETWEEN_PHOTOS = 3


def photo_name(index: int) -> str:
    return f"IMG_{index:04d}.jpg"


def write_photos(renders: Path, folder: Path, focal_35mm: float | None, focal_mm: float | None = 4.2,
                 blur_px: float = 0.0, quality: int = 95) -> Path:
    """Each render of ``renders`` (a sample's images/ folder) as a phone JPEG in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    for k, render in enumerate(sorted(p for p in renders.iterdir() if p.suffix.lower() in (".png", ".jpg"))):
        bgr = cv2.imread(str(render), cv2.IMREAD_COLOR)
        if blur_px:
            bgr = cv2.GaussianBlur(bgr, (0, 0), blur_px)
        exif.write_jpeg(folder / photo_name(k), bgr[..., ::-1], focal_mm, focal_35mm, "Rebar Synth", "Render Phone",
                        PHOTO_START + timedelta(seconds=SECONDS_BETWEEN_PHOTOS * k), quality=quality)
    return folder


def scan_errors(truth: Path, scan: Path) -> dict:
    """The scan's cameras against the true ones (``truth``: a folder with the sample's cameras.json and
    spec.json): the scale error of the best similarity, and the camera position errors in the tag's frame
    as the scan has it (origin at the tag's centre, its axes as capture/apriltag.site_frame gives them)."""
    import pycolmap  # on use: only measurements read a model back

    _, poses, _ = camera_files.read_cameras_json(truth / "cameras.json")
    spec = json.loads((truth / "spec.json").read_text(encoding="utf-8"))
    tag = next(m for m in spec["markers"] if m["type"] == "apriltag")
    frame = apriltag_frame(tag)
    true = {photo_name(k): frame.T @ (pose[:3, 3] - np.array(tag["center_m"])) for k, pose in enumerate(poses)}
    centres = align.camera_centres(pycolmap.Reconstruction(scan / "sparse"))
    names = sorted(set(centres) & set(true))
    mine, expected = np.array([centres[n] for n in names]), np.array([true[n] for n in names])
    similarity = pycolmap.estimate_sim3d(mine, expected)
    errors = np.linalg.norm(mine - expected, axis=1) * 1000
    residuals = np.linalg.norm(similarity * mine - expected, axis=1) * 1000
    return {"scale_error_pct": round(100 * (similarity.scale - 1), 4), "camera_median_mm": round(float(np.median(errors)), 3),
            "camera_max_mm": round(float(errors.max()), 3), "cameras": len(names),
            **frame_errors(similarity.rotation.matrix(), similarity.translation),
            "camera_fitted_median_mm": round(float(np.median(residuals)), 3),
            "camera_fitted_max_mm": round(float(residuals.max()), 3)}


def frame_errors(rotation: np.ndarray, translation: np.ndarray) -> dict:
    """How far the scan's frame is off the true one, from the similarity that takes the scan's cameras onto the
    true ones: its tilt (the angle between the two up axes), its turn about up, and where the scan's origin
    lands.  Cameras strung along one line leave the turn about that line to their own errors (the tests'
    short walk): there the scan's ground plane says more about its tilt than this does."""
    rotation = np.asarray(rotation, float)
    tilt = np.degrees(np.arccos(np.clip(rotation[2, 2], -1.0, 1.0)))
    turn = np.degrees(np.arctan2(rotation[1, 0] - rotation[0, 1], rotation[0, 0] + rotation[1, 1]))
    return {"frame_tilt_deg": round(float(tilt), 4), "frame_turn_deg": round(float(turn), 4),
            "frame_origin_mm": round(float(np.linalg.norm(translation)) * 1000, 3)}


def apriltag_frame(tag: dict) -> np.ndarray:
    """The scan's axes in the world (columns): the tag's own for a tag lying flat, z up for one standing."""
    return site_frame(tag_frame(np.radians(tag.get("yaw_deg", 0.0)), marker_normal(tag)),
                      (0.0, 0.0, 1.0))
