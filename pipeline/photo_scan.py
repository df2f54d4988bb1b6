"""A folder of a user's photographs -> a metric scan: points.ply, the sparse model, reconstruction.json.

Nothing of a synthetic sample is read here: the cameras come from EXIF (or ``--camera``) and are
refined by SfM, the scale from AprilTags of known size (or a known distance between two sparse
points), up from the dominant ground plane of the sparse points, the origin at the tag.

Stages: photographs (EXIF, sharpness) -> SfM (recon/sfm.py) -> scale and frame -> dense stereo
and fusion (recon/dense.py) -> files.  A reconstruction that cannot be made is a result:
``PhotoScanFailed`` (exit 3) with the reason on one line, and SCAN/reconstruction.json says what
was found up to then.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from ..capture import apriltag
from ..common.errors import ReconstructionFailed, UserError
from ..formats import exif, ply
from ..formats.staged import staged_folder
from ..recon import align, dense, sfm

CAMERA_MODELS = ("SIMPLE_RADIAL", "OPENCV")
MIN_IMAGES = 3
# Sharpness: variance of the Laplacian at SHARPNESS_SIDE px.  A photograph is blurred below an absolute
# floor, or below a share of the set's median (one shaken frame among sharp ones).
SHARPNESS_SIDE = 640
BLUR_FLOOR = 8.0
BLUR_SHARE = 0.25
TAG_CONSISTENCY_PCT = 1.0  # several tags: scales further apart than this are reported as inconsistent
PLANE_INLIER_M = 0.01


@dataclass(frozen=True)
class PhotoScanOptions:
    apriltag_mm: dict = field(default_factory=dict)  # tag id (or None: any id) -> black square in mm
    # (sparse point id, sparse point id, distance in mm), or two points clicked in photographs:
    # {"distance_mm": mm, "points": [{image name: (x, y), ...}, {...}]}
    scale_points: tuple | dict | None = None
    camera: tuple | None = None  # (focal_mm, sensor_width_mm) or (focal_px,): overrides EXIF
    camera_model: str = "SIMPLE_RADIAL"
    sfm: sfm.SfmOptions = field(default_factory=sfm.SfmOptions)
    max_image_size: int = 1600
    min_registered: float = 0.5
    dense_backend: str = "auto"

    def check(self) -> "PhotoScanOptions":
        self.sfm.check()
        if self.camera_model not in CAMERA_MODELS:
            raise UserError(f"{self.camera_model!r} is not allowed; allowed: {', '.join(CAMERA_MODELS)}",
                            field="--camera-model")
        if not self.apriltag_mm and self.scale_points is None:
            raise UserError("nothing gives the scale; allowed: --apriltag-mm (a 36h11 tag in view) or "
                            "--scale-points ID,ID,MM", field="--apriltag-mm")
        if any(not 5 <= mm <= 5000 for mm in self.apriltag_mm.values()):
            raise UserError(f"{list(self.apriltag_mm.values())} is not allowed; allowed: 5 to 5000 mm",
                            field="--apriltag-mm")
        if not 100 <= self.max_image_size <= 20000:
            raise UserError(f"{self.max_image_size} is not allowed; allowed: 100 to 20000 px",
                            field="--max-image-size")
        if not 0 < self.min_registered <= 1:
            raise UserError(f"{self.min_registered:g} is not allowed; allowed: 0 < share <= 1", field="--min-registered")
        return self


class PhotoScanFailed(ReconstructionFailed):
    """No usable scan from these photographs; ``details`` is what reconstruction.json records."""


def reconstruct_photos(images: Path, out: Path, options: PhotoScanOptions,
                       progress: Callable[[str], None] | None = None) -> dict:
    """Write SCAN (``out``) from the photographs in ``images``; returns reconstruction.json's content.
    On failure SCAN holds only reconstruction.json, and PhotoScanFailed is raised after it is written."""
    options = options.check()
    tell = progress or (lambda what: None)
    details: dict = {"status": "ok", "images_folder": str(images), "seconds": {}}
    failure = None
    with staged_folder(out) as staging, tempfile.TemporaryDirectory(prefix="rebar_synth_photos_") as work:
        try:
            _reconstruct(images, staging, Path(work), options, details, tell)
        except PhotoScanFailed as error:
            failure = error
            details.update(status="failed", reason=error.reason)
        (staging / "reconstruction.json").write_text(json.dumps(details, indent=1) + "\n", encoding="utf-8")
    if failure is not None:
        # An earlier run's scan in the same folder is not this one's: only the record of what was found stays.
        shutil.rmtree(out / "sparse", ignore_errors=True)
        (out / "points.ply").unlink(missing_ok=True)
        raise failure
    return details


def _reconstruct(images: Path, staging: Path, work: Path, options: PhotoScanOptions, details: dict, tell) -> None:
    seconds = details["seconds"]
    start = time.perf_counter()
    tell("reading photographs")
    images = _readable_by_colmap(images, work / "photos")
    photos = _photos(images, details)
    groups = _camera_groups(photos, options, details)
    seconds["photographs"] = round(time.perf_counter() - start, 3)
    names = [p.name for p in photos if details["images"][p.name]["status"] == "used"]
    tell(f"structure from motion ({len(names)} images)")
    ordered = all(p.time for p in photos)
    # Keypoints placed well enough for the focal length that SfM refines from EXIF's start
    sfm_options = dataclasses.replace(options.sfm, accurate_features=True)
    result = sfm.run_sfm(images, names, [g for g in groups if g.names], work / "sfm",
                         "time" if ordered else "unordered", sfm_options)
    seconds.update(result.seconds)
    details["sfm"] = result.to_dict()
    _check_registration(result, names, options, details)
    rec = result.reconstruction
    start = time.perf_counter()
    tell("scale and frame")
    matrix = _metric_frame(rec, images, options, details)
    align.apply(rec, matrix)
    seconds["scale_and_frame"] = round(time.perf_counter() - start, 3)
    details["cameras"] = _refined_cameras(rec)
    details["reprojection_error_px"] = round(float(rec.compute_mean_reprojection_error()), 4)
    tell("dense stereo")
    points, colors = _dense(rec, images, work, options, details, tell)
    start = time.perf_counter()
    _write_points(staging / "points.ply", points, colors)
    (staging / "sparse").mkdir()
    rec.write(staging / "sparse")
    seconds["write"] = round(time.perf_counter() - start, 3)
    details["points"] = len(points)


# ---------------------------------------------------------------- photographs and cameras

def _photos(images: Path, details: dict) -> list[exif.Photo]:
    paths = exif.list_photos(images)
    photos = [exif.read_photo(path, images) for path in paths]
    photos.sort(key=lambda p: (p.time or "", p.name))  # EXIF time order: neighbours in time see alike
    sharpness = {p.name: _sharpness(images / p.name) for p in photos}
    median = float(np.median(list(sharpness.values())))
    limit = max(BLUR_FLOOR, BLUR_SHARE * median)
    details["images"] = {}
    for p in photos:
        blurred = sharpness[p.name] < limit
        details["images"][p.name] = {
            "status": "blurred" if blurred else "used", "sharpness": round(sharpness[p.name], 2),
            "exif": {k: v for k, v in p.to_dict().items() if k != "name"}}
        if blurred:
            details["images"][p.name]["reason"] = (f"blurred: sharpness {sharpness[p.name]:.1f} below "
                                                   f"{limit:.1f} (Laplacian variance)")
    used = sum(entry["status"] == "used" for entry in details["images"].values())
    details["blur_limit"] = round(limit, 2)
    if used < MIN_IMAGES:
        blurred = len(photos) - used
        raise PhotoScanFailed(f"{blurred} of {len(photos)} images are blurred (sharpness below {limit:.1f}); "
                              f"{used} sharp ones are too few (need {MIN_IMAGES})", details)
    return photos


def _readable_by_colmap(images: Path, folder: Path) -> Path:
    """``images``, or where it holds HEIC photographs (which COLMAP neither reads nor writes) a copy in
    ``folder`` with each HEIC as a JPEG named after it (IMG_0001.heic -> IMG_0001.heic.jpg), EXIF kept."""
    paths = exif.list_photos(images)
    if not any(p.suffix.lower() in (".heic", ".heif") for p in paths):
        return images
    from PIL import Image  # Pillow: only for HEIC photographs

    for path in paths:
        target = folder / path.relative_to(images)
        target.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix.lower() in (".heic", ".heif"):
            exif.read_photo(path, images)  # registers the HEIC opener, or says it is missing
            with Image.open(path) as opened:
                opened.convert("RGB").save(target.with_name(target.name + ".jpg"), "JPEG", quality=95,
                                           exif=opened.getexif())
        else:
            shutil.copy2(path, target)
    return folder


def _sharpness(path: Path) -> float:
    gray = _gray(path)
    scale = SHARPNESS_SIDE / max(gray.shape)
    if scale < 1:
        gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    return float(cv2.Laplacian(gray, cv2.CV_64F).var())


def _gray(path: Path) -> np.ndarray:
    """The stored pixels (EXIF orientation ignored, as COLMAP reads them)."""
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION)
    if image is None:
        raise UserError(f"'{path}' is not a readable image", field="--images")
    return image


def _camera_groups(photos: list[exif.Photo], options: PhotoScanOptions, details: dict) -> list[sfm.CameraGroup]:
    """One group per camera (EXIF make, model, size, focal length), its focal length from ``--camera`` or EXIF."""
    by_camera: dict[tuple, list[exif.Photo]] = {}
    for p in photos:
        by_camera.setdefault(p.camera_key, []).append(p)
    groups, described, without_focal = [], [], []
    for members in by_camera.values():
        first = members[0]
        found = _focal_px(first, options.camera)
        if found is None:
            without_focal += [p.name for p in members]
            continue
        focal, source = found
        cx, cy = first.width / 2.0, first.height / 2.0
        params = (focal, cx, cy, 0.0) if options.camera_model == "SIMPLE_RADIAL" else \
            (focal, focal, cx, cy, 0.0, 0.0, 0.0, 0.0)
        used = tuple(p.name for p in members if details["images"][p.name]["status"] == "used")
        groups.append(sfm.CameraGroup(used, options.camera_model, params, refine=True))
        described.append({"make": first.make, "model": first.model, "width": first.width, "height": first.height,
                          "images": len(members), "focal_px_prior": round(focal, 3), "focal_source": source,
                          "camera_model": options.camera_model})
    details["camera_groups"] = described
    if without_focal:
        for name in without_focal:
            details["images"][name].update(status="failed", reason="EXIF has no focal length")
        raise PhotoScanFailed(f"{len(without_focal)} of {len(photos)} images ({without_focal[0]}"
                              f"{' and others' if len(without_focal) > 1 else ''}) have no EXIF focal length "
                              "nor 35 mm equivalent; give --camera FOCAL_MM,SENSOR_WIDTH_MM or --camera FOCAL_PX",
                              details)
    return groups


def _focal_px(photo: exif.Photo, camera: tuple | None) -> tuple[float, str] | None:
    if camera is None:
        return photo.focal_px()
    if len(camera) == 1:
        return float(camera[0]), "--camera (pixels)"
    focal_mm, sensor_mm = camera
    return focal_mm / sensor_mm * max(photo.width, photo.height), "--camera (focal length and sensor width)"


def _check_registration(result: sfm.SfmResult, names: list[str], options: PhotoScanOptions, details: dict) -> None:
    registered = set(result.registered)
    for name in names:
        if name not in registered:
            details["images"][name].update(status="failed", reason="not registered by SfM (too few matches "
                                                                   "with the model's images)")
    if result.reconstruction is None or result.registration_ratio < options.min_registered:
        raise PhotoScanFailed(f"SfM registered {len(registered)} of {len(names)} images "
                              f"({result.registration_ratio:.0%}; need {options.min_registered:.0%}): the views "
                              "overlap too little or the scene has too little texture", details)
    for name in registered:
        details["images"][name]["status"] = "registered"


def _refined_cameras(rec) -> list[dict]:
    return [{"camera_id": camera.camera_id, "model": camera.model_name, "width": camera.width,
             "height": camera.height, "params": np.round(np.asarray(camera.params), 6).tolist()}
            for camera in rec.cameras.values()]


# ---------------------------------------------------------------- scale and frame

def _metric_frame(rec, images: Path, options: PhotoScanOptions, details: dict) -> np.ndarray:
    """3x4 similarity into metres: the tag's frame (origin at its centre, Z its normal) or, with
    --scale-points, the ground plane's (Z up from it, towards the cameras)."""
    if options.apriltag_mm:
        return _tag_frame(rec, images, options.apriltag_mm, details)
    return _scale_points_frame(rec, options.scale_points, details)


def _tag_frame(rec, images: Path, sizes_mm: dict, details: dict) -> np.ndarray:
    observations, widest = _tag_observations(rec, images)
    registered = sum(1 for image in rec.images.values() if image.has_pose)
    wanted = {tag_id: views for tag_id, views in observations.items() if tag_id in sizes_mm or None in sizes_mm}
    details["apriltag"] = {"family": apriltag.FAMILY, "widest_candidate_px": round(widest, 1),
                           "seen": {str(k): [view[0] for view in v] for k, v in observations.items()}}
    if not wanted:
        asked = "" if None in sizes_mm else f" id {', '.join(map(str, sorted(sizes_mm)))}"
        others = f" (ids seen: {', '.join(map(str, sorted(observations)))})" if observations else \
            f"; seen at most {widest:.0f} px wide"
        raise PhotoScanFailed(f"tag {apriltag.FAMILY}{asked} not detected in any of {registered} images{others}",
                              details)
    calibrations = {}
    for tag_id, views in sorted(wanted.items()):
        size_m = sizes_mm.get(tag_id, sizes_mm.get(None)) / 1000.0
        if len(views) < 2:
            details["apriltag"].setdefault("single_view", []).append(tag_id)
            continue
        K = views[0][1]
        calibrations[tag_id] = apriltag.calibrate_observations(
            [(pose, corners) for _, _, pose, corners in _in_common_pixels(views, K)],
            list(range(len(views))), registered, K, tag_id, size_m)
    if not calibrations:
        tag_id, views = next(iter(sorted(wanted.items())))
        raise PhotoScanFailed(f"tag {apriltag.FAMILY} id {tag_id} seen in only one of {registered} images "
                              f"({views[0][0]}); at least 2 views are needed to triangulate it", details)
    return _levelled(_frame_from_tags(calibrations, details), rec, details)


def _levelled(matrix: np.ndarray, rec, details: dict) -> np.ndarray:
    """The tag's frame turned level on the dominant ground plane of the sparse points: z up from that
    plane, x the tag's image-right laid level, the origin still at the tag (capture/apriltag.level_axes).

    A tag lying on the ground (within FLAT_TAG_DEG of the plane) gives up from four corners a few pixels
    apart; the plane is fitted to thousands of points, so its normal is the steadier up.  A standing tag
    (taped to a column) gives no up at all.  Without sparse points the tag's own frame stays.
    """
    if rec.num_points3D() < 3:
        details["up"] = {"source": "apriltag normal"}
        return matrix
    xyz = np.array([p.xyz for p in rec.points3D.values()]) @ matrix[:, :3].T + matrix[:, 3]
    centres = np.array([c[:3, 3] for c in align.camera_poses(rec).values()]) @ matrix[:, :3].T + matrix[:, 3]
    normal, _, share = _ground_plane(xyz, centres)
    tilt = float(np.degrees(np.arccos(np.clip(normal[2], -1.0, 1.0))))
    lies = "lies on it" if tilt <= apriltag.FLAT_TAG_DEG else "stands"
    details["up"] = {"source": f"dominant ground plane (the tag {lies})", "tag_tilt_deg": round(tilt, 3),
                     "inlier_share": round(share, 4)}
    return apriltag.level_axes(np.eye(3), normal).T @ matrix


def _tag_observations(rec, images: Path) -> tuple[dict, float]:
    """tag id -> [(image name, K, camera_to_world, corners in that image's undistorted pixels)]."""
    poses = align.camera_poses(rec)
    found: dict[int, list] = {}
    widest = 0.0
    for name in sorted(poses):
        image = rec.find_image_with_name(name)
        camera = rec.cameras[image.camera_id]
        tags, width = apriltag.detect_with_sizes(_gray(images / name))
        widest = max(widest, width)
        for tag_id, corners in tags.items():
            found.setdefault(tag_id, []).append((name, _pinhole(camera), poses[name], _undistort(camera, corners)))
    return found, widest


def _pinhole(camera) -> np.ndarray:
    f = camera.mean_focal_length()
    return np.array([[f, 0.0, camera.principal_point_x], [0.0, f, camera.principal_point_y], [0.0, 0.0, 1.0]])


def _undistort(camera, corners: np.ndarray) -> np.ndarray:
    """Detected corners (distorted pixels) as an ideal pinhole camera (``_pinhole``) would see them."""
    normalised = np.asarray(camera.cam_from_img(np.asarray(corners, dtype=float)))
    return np.c_[normalised[:, :2], np.ones(len(normalised))] @ _pinhole(camera).T[:, :2]


def _in_common_pixels(views: list, K: np.ndarray) -> list:
    """Views of several cameras expressed in the first one's pinhole pixels (triangulation takes one K)."""
    return [(name, K, pose, apriltag.in_pixels_of(K, own, corners)) for name, own, pose, corners in views]


def _frame_from_tags(calibrations: dict, details: dict) -> np.ndarray:
    def best(ids):  # the frame tag: the most views, then the largest
        return max(ids, key=lambda k: (calibrations[k].views, calibrations[k].size_m))

    scales = {tag_id: c.scale for tag_id, c in calibrations.items()}
    scale, off_pct, left_out = _agreed_scale(scales, best(calibrations))
    reference_id = best((set(calibrations) - left_out) or set(calibrations))
    reference = calibrations[reference_id]
    spread_pct = 100.0 * (max(scales.values()) - min(scales.values())) / float(np.median(list(scales.values())))
    corners = scale * np.asarray(reference.corners_model)
    rigid = align.rigid_fit(corners, apriltag.tag_corners_world(np.zeros(3), reference.size_m))
    details["apriltag"].update(
        tags={str(k): {"size_mm": round(c.size_m * 1000, 3), "views": c.views, "scale": round(c.scale, 8),
                       "off_agreed_scale_pct": round(off_pct[k], 4), "consistent": k not in left_out,
                       "reprojection_px": round(c.reprojection_px, 4), "edge_spread_pct": round(c.edge_spread_pct, 4)}
              for k, c in calibrations.items()},
        scale=round(scale, 8), scale_spread_between_tags_pct=round(spread_pct, 4), frame_tag=reference_id)
    details["scale"] = {"source": "apriltag", "value": round(scale, 8),
                        "edge_spread_pct": round(max(c.edge_spread_pct for c in calibrations.values()), 4),
                        "spread_between_tags_pct": round(spread_pct, 4) if len(calibrations) > 1 else None}
    for tag_id in sorted(left_out):
        pct, declared = off_pct[tag_id], calibrations[tag_id].size_m * 1000
        details.setdefault("warnings", []).append(
            f"tag {tag_id} is inconsistent: declared {declared:g} mm, it measures {declared / (1 + pct / 100):.1f} mm "
            f"by the other tags' scale ({pct:+.2f} %, over {TAG_CONSISTENCY_PCT:g} %); the scale leaves it out: check "
            "its size")
    return np.hstack([rigid[:, :3] * scale, rigid[:, 3:]])


def _agreed_scale(scales: dict, reference_id: int) -> tuple[float, dict, set]:
    """The tags' scale and each tag's departure from it (%).  The centre is the median scale, or with two tags
    the frame tag's (two that disagree cannot say which is wrong); tags more than TAG_CONSISTENCY_PCT off
    the centre are left out of the scale, which is the median of the rest."""
    centre = scales[reference_id] if len(scales) == 2 else float(np.median(list(scales.values())))
    left_out = {tag_id for tag_id, s in scales.items() if abs(100.0 * (s / centre - 1)) > TAG_CONSISTENCY_PCT}
    scale = float(np.median([s for tag_id, s in scales.items() if tag_id not in left_out] or [centre]))
    return scale, {tag_id: 100.0 * (s / scale - 1) for tag_id, s in scales.items()}, left_out


def _scale_points_frame(rec, scale_points, details: dict) -> np.ndarray:
    """``scale_points``: (sparse point id, sparse point id, mm), or {"distance_mm", "points": two
    {image name: (x, y)}}, each point clicked in two or more photographs and triangulated here."""
    if isinstance(scale_points, dict):
        ends = [_point_from_pixels(rec, pixels, details) for pixels in scale_points["points"]]
        distance_mm, used = scale_points["distance_mm"], {"pixels": scale_points["points"]}
    else:
        first, second, distance_mm = scale_points
        for point_id in (first, second):
            if not rec.exists_point3D(point_id):
                raise UserError(f"sparse point {point_id} is not in the model (it has {rec.num_points3D()} points; "
                                "read the ids in COLMAP's GUI from a first run's SCAN/sparse)", field="--scale-points")
        ends, used = [rec.point3D(first).xyz, rec.point3D(second).xyz], {"points": [first, second]}
    length = float(np.linalg.norm(np.asarray(ends[0]) - np.asarray(ends[1])))
    scale = distance_mm / 1000.0 / length
    xyz = scale * np.array([p.xyz for p in rec.points3D.values()])
    centres = scale * np.array([c[:3, 3] for c in align.camera_poses(rec).values()])
    normal, origin, share = _ground_plane(xyz, centres)
    rotation = _rotation_onto_z(normal)
    details["scale"] = {"source": "scale points", "value": round(scale, 8), **used, "distance_mm": distance_mm}
    details["up"] = {"source": "dominant ground plane", "inlier_share": round(share, 4)}
    return np.hstack([rotation * scale, (-rotation @ origin)[:, None]])


def _point_from_pixels(rec, pixels: dict, details: dict) -> np.ndarray:
    """One point seen at ``pixels`` (image name -> x, y in its stored pixels), triangulated with SfM's cameras."""
    poses = align.camera_poses(rec)
    unknown = sorted(name for name in pixels if name not in details["images"])
    if unknown:
        raise UserError(f"'{unknown[0]}' is not one of the photographs; allowed: names as in --images "
                        f"({next(iter(details['images']))}, ...)", field="--scale-points")
    unregistered = sorted(name for name in pixels if name not in poses)
    if len(pixels) - len(unregistered) < 2:
        raise PhotoScanFailed(f"--scale-points: a point is clicked in {len(pixels) - len(unregistered)} registered "
                              f"images ({', '.join(unregistered)} not registered); at least 2 are needed", details)
    projections, undistorted = [], []
    for name, xy in pixels.items():
        if name in poses:
            camera = rec.cameras[rec.find_image_with_name(name).camera_id]
            projections.append(apriltag.projection_matrix(_pinhole(camera), poses[name]))
            undistorted.append(_undistort(camera, np.array([xy], dtype=float))[0])
    return apriltag.dlt_point(projections, undistorted)


def _ground_plane(xyz: np.ndarray, centres: np.ndarray, trials: int = 500) -> tuple[np.ndarray, np.ndarray, float]:
    """RANSAC plane with the most sparse points; its normal towards the cameras, its point under them."""
    rng = np.random.default_rng(0)
    best, best_count = None, -1
    for _ in range(trials):
        a, b, c = xyz[rng.choice(len(xyz), 3, replace=False)]
        normal = np.cross(b - a, c - a)
        if np.linalg.norm(normal) < 1e-12:
            continue
        normal /= np.linalg.norm(normal)
        count = int((np.abs((xyz - a) @ normal) < PLANE_INLIER_M).sum())
        if count > best_count:
            best, best_count = (normal, a), count
    normal, point = best
    inliers = xyz[np.abs((xyz - point) @ normal) < PLANE_INLIER_M]
    origin = inliers.mean(0)
    # refit to every inlier: the best three points alone tilt the plane by up to the inlier band over their span
    normal = np.linalg.svd(inliers - origin, full_matrices=False)[2][2]
    if (centres.mean(0) - origin) @ normal < 0:
        normal = -normal
    return normal, origin, best_count / len(xyz)


def _rotation_onto_z(normal: np.ndarray) -> np.ndarray:
    """A rotation taking ``normal`` to +Z (the transpose of the tag frame's, which takes +Z to a normal)."""
    return apriltag.tag_frame(0.0, normal).T


# ---------------------------------------------------------------- dense

def dense_again(scan: Path, out: Path, max_image_size: int, progress: Callable[[str], None] | None = None) -> dict:
    """SCAN's cloud made again from its own sparse model and photographs with the dense step at another
    ``max_image_size``, as a COLMAP user reruns the stereo on a kept model.  ``out`` gets the same sparse
    model, the new points.ply and a reconstruction.json whose dense figures are the new run's."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    details = json.loads((scan / "reconstruction.json").read_text(encoding="utf-8"))
    details["seconds"] = {k: v for k, v in details["seconds"].items() if k not in ("dense", "fusion", "write")}
    options = PhotoScanOptions(max_image_size=max_image_size)
    with staged_folder(out) as staging, tempfile.TemporaryDirectory(prefix="rebar_synth_dense_") as work:
        images = _readable_by_colmap(Path(details["images_folder"]), Path(work) / "photos")
        points, colors = _dense(pycolmap.Reconstruction(str(scan / "sparse")), images, Path(work), options, details,
                                progress or (lambda what: None))
        _write_points(staging / "points.ply", points, colors)
        shutil.copytree(scan / "sparse", staging / "sparse")
        details["points"] = len(points)
        (staging / "reconstruction.json").write_text(json.dumps(details, indent=1) + "\n", encoding="utf-8")
    return details


def _dense(rec, images: Path, work: Path, options: PhotoScanOptions, details: dict, tell):
    """Dense points and colours; photographs larger than --max-image-size are downscaled first."""
    source, model = _downscaled(rec, images, work / "dense_images", options.max_image_size)
    backend = dense.choose_backend(options.dense_backend)
    workspace = dense.make_workspace(model, source, work / "dense")
    fused = dense.reconstruct(workspace, backend, progress=lambda k, n: tell(f"dense {k}/{n}"))
    details["dense"] = fused.to_dict() | {"image_side_px": max(max(c.width, c.height) for c in model.cameras.values())}
    details["seconds"].update({"dense": fused.seconds["depth_maps"], "fusion": fused.seconds["fusion"]})
    if len(fused.points) < 1000:
        raise PhotoScanFailed(f"dense fusion kept {len(fused.points)} points, fewer than 1000: the views overlap "
                              "too little for stereo", details)
    return fused.points, fused.colors


def _downscaled(rec, images: Path, folder: Path, max_side: int):
    """The photographs and a copy of the model at most ``max_side`` px on their long side."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    largest = max(max(c.width, c.height) for c in rec.cameras.values())
    if largest <= max_side:
        return images, rec
    model = pycolmap.Reconstruction(rec)
    factor = max_side / largest
    for camera in model.cameras.values():
        camera.rescale(factor)
    for image in model.images.values():
        if not image.has_pose:
            continue
        camera = model.cameras[image.camera_id]
        color = cv2.imread(str(images / image.name), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
        target = folder / image.name
        target.parent.mkdir(parents=True, exist_ok=True)
        # Only the cameras and the images change size: the dense step reads no 2D feature positions.
        cv2.imwrite(str(target), cv2.resize(color, (camera.width, camera.height), interpolation=cv2.INTER_AREA))
    return folder, model


def _write_points(path: Path, points: np.ndarray, colors: np.ndarray) -> None:
    data = np.empty(len(points), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"),
                                        ("blue", "u1")])
    for k, axis in enumerate("xyz"):
        data[axis] = points[:, k]
    for k, channel in enumerate(("red", "green", "blue")):
        data[channel] = colors[:, k]
    ply.write(path, data)
