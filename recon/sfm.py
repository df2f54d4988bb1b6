"""Structure from motion with pycolmap, on renders (intrinsics known) or a user's photographs.

Cameras come as ``CameraGroup``s: the images one physical camera took, its COLMAP model and
starting parameters, and whether bundle adjustment refines them.  Renders are one PINHOLE group
with the true fx, fy, cx, cy, held fixed: what SfM has to find is the poses, as with a calibrated
phone.  A user's photographs are one group per camera (EXIF make, model, size and focal length),
SIMPLE_RADIAL or OPENCV from the EXIF focal length, refined.

Matching (``SfmOptions.matcher``: exhaustive, sequential or spatial; ``choose_matcher`` for auto)
follows the capture: sequential when the images are in capture order (a walk, or photographs
sorted by EXIF time: neighbours in time are neighbours in space) and too many for exhaustive,
exhaustive while the pair count is affordable, spatial (with camera positions as priors, as a
phone's AR tracking gives them) beyond.  ``known`` skips pose estimation and triangulates matched
features with the exact poses, which separates MVS error from pose error.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from ..capture.cameras import Intrinsics
from ..common.errors import UserError

MATCHERS = ("auto", "exhaustive", "sequential", "spatial")
CAMERA_MODELS = ("PINHOLE", "SIMPLE_RADIAL", "OPENCV")
TIME_ORDERED = ("walk", "time")  # captures whose image order is the order they were taken in
MAPPERS = ("incremental", "global")
TAKES_CANCELLATION_TOKEN = {"extract_features", "match_exhaustive", "match_sequential", "match_spatial",
                            "incremental_mapping", "triangulate_points", "undistort_images", "patch_match_stereo",
                            "stereo_fusion"}  # global_mapping takes none
# Lanes overlap their neighbours along the lane and across: a lane's next frame can be the capture's
# last, so sequential pairing misses it, while the nearest cameras in space are the views that share the
# ground (lanes, 48 views: matching 2.7x faster than exhaustive, the cameras as accurate).
POSITION_PAIRED = ("lanes", "known")
SPATIAL_NEIGHBOURS = 16  # spatial matching: each image against this many nearest camera positions
MAPPING_THREADS = 1  # reproducible cameras (_map)
EXHAUSTIVE_MAX_VIEWS = 150  # 11 175 pairs: beyond, matching dominates the sample's time on 2 cores


@dataclass(frozen=True)
class SfmOptions:
    matcher: str = "auto"
    mapper: str = "incremental"
    max_features: int = 8192
    seed: int = 0
    sequential_overlap: int = 10  # sequential matching: each image against this many next ones
    # DSP-SIFT with affine shapes: better-placed keypoints, which a focal length refined from EXIF needs (12
    # photos at 320x240: the scale 0.09-0.24 % off with them, 0.0-0.57 % without; extraction 7x as long there,
    # 1.4x at 1920x1440).  Renders' cameras are known and held: they do without.
    accurate_features: bool = False

    def check(self) -> "SfmOptions":
        if self.matcher not in MATCHERS:
            raise UserError(f"{self.matcher!r} is not a matcher; allowed: {', '.join(MATCHERS)}", field="--matcher")
        if not 1 <= self.sequential_overlap <= 1000:
            raise UserError(f"{self.sequential_overlap!r} is not allowed; allowed: 1 to 1000",
                            field="--sequential-overlap")
        if self.mapper not in MAPPERS:
            raise UserError(f"{self.mapper!r} is not a mapper; allowed: {', '.join(MAPPERS)}", field="--mapper")
        return self


@dataclass
class SfmResult:
    reconstruction: object | None  # pycolmap.Reconstruction: the largest model
    registered: list[str]
    failed: list[str]
    model_sizes: list[int]  # registered images of every model found, largest first
    matcher: str
    mapper: str
    device: str
    seconds: dict = field(default_factory=dict)

    @property
    def registration_ratio(self) -> float:
        total = len(self.registered) + len(self.failed)
        return len(self.registered) / total if total else 0.0

    def to_dict(self) -> dict:
        return {"matcher": self.matcher, "mapper": self.mapper, "device": self.device,
                "registered": len(self.registered), "images": len(self.registered) + len(self.failed),
                "registration_ratio": round(self.registration_ratio, 4), "failed_images": self.failed,
                "model_sizes": self.model_sizes,
                "sparse_points": self.reconstruction.num_points3D() if self.reconstruction is not None else 0,
                "seconds": self.seconds}


@dataclass(frozen=True)
class CameraGroup:
    """The images one camera took, its COLMAP model and parameters (COLMAP's order), refined or held."""

    names: tuple
    model: str = "PINHOLE"
    params: tuple = ()
    refine: bool = False

    @classmethod
    def pinhole(cls, names, intrinsics: Intrinsics) -> "CameraGroup":
        return cls(tuple(names), "PINHOLE", (intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy), False)

    @classmethod
    def pinholes(cls, names, intrinsics: list[Intrinsics]) -> list["CameraGroup"]:
        """One fixed pinhole group per camera model among the views (``intrinsics``: one per name), in the
        order the models first appear: renders of cameras that differ in lens or resolution."""
        by_model: dict = {}
        for name, model in zip(names, intrinsics):
            by_model.setdefault(model, []).append(name)
        return [cls.pinhole(group, model) for model, group in by_model.items()]

    def check(self) -> "CameraGroup":
        if self.model not in CAMERA_MODELS:
            raise UserError(f"{self.model!r} is not a camera model; allowed: {', '.join(CAMERA_MODELS)}",
                            field="--camera-model")
        return self


def choose_matcher(requested: str, views: int, capture_order: str, has_priors: bool = True) -> str:
    """``requested`` unless auto.  Auto: sequential for a walk; spatial for lanes and known poses, where
    the camera positions say which views overlap; exhaustive up to EXHAUSTIVE_MAX_VIEWS; beyond,
    sequential when the order is the capture's (``capture_order`` in TIME_ORDERED), else spatial with
    position priors, else exhaustive (slow, but nothing else pairs unordered unposed images)."""
    if requested != "auto":
        return requested
    if capture_order == "walk":
        return "sequential"
    if capture_order in POSITION_PAIRED and has_priors:
        return "spatial"
    if views <= EXHAUSTIVE_MAX_VIEWS:
        return "exhaustive"
    if capture_order in TIME_ORDERED:
        return "sequential"
    return "spatial" if has_priors else "exhaustive"


def device():
    """CUDA SIFT and matching where this pycolmap has it, else the CPU."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    return pycolmap.Device.cuda if pycolmap.has_cuda else pycolmap.Device.cpu


def quiet_logs() -> None:
    """pycolmap logs every image at INFO to stderr; warnings and errors still show."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    pycolmap.logging.minloglevel = 1


def extract_and_match(database: Path, image_dir: Path, names: list[str], cameras, matcher: str,
                      options: SfmOptions, centres: np.ndarray | None, seconds: dict) -> None:
    """SIFT features of every image (``cameras``: an Intrinsics for all, or CameraGroups), then matching."""
    groups = _groups(names, cameras)
    start = time.perf_counter()
    for group in groups:
        extract_features(database, image_dir, group, options)
    seconds["features"] = round(time.perf_counter() - start, 3)
    start = time.perf_counter()
    match_features(database, names, matcher, options, centres)
    seconds["matching"] = round(time.perf_counter() - start, 3)


def _groups(names: list[str], cameras) -> list[CameraGroup]:
    if isinstance(cameras, Intrinsics):
        return [CameraGroup.pinhole(names, cameras)]
    return [group.check() for group in cameras]


def extract_features(database: Path, image_dir: Path, group: CameraGroup, options: SfmOptions) -> None:
    """One camera's images into the database; each call adds one camera (CameraMode.SINGLE)."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    quiet_logs()
    reader = pycolmap.ImageReaderOptions(camera_model=group.model,
                                         camera_params=",".join(f"{p:.9g}" for p in group.params))
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.sift.max_num_features = options.max_features
    extraction.sift.domain_size_pooling = extraction.sift.estimate_affine_shape = options.accurate_features
    extraction.num_threads = os.cpu_count() or 1  # said outright: "all threads" (-1) logs a memory warning

    def extract(names):
        cancellable(pycolmap.extract_features, database, image_dir, image_names=list(names),
                    camera_mode=pycolmap.CameraMode.SINGLE, reader_options=reader, extraction_options=extraction,
                    device=device())

    # The extractor's threads number the images as they finish, so the ids (and with them the mapper's
    # choices) changed from run to run.  The first image makes the group's camera; the rest are entered
    # on it first, in the group's order, and the extractor keeps an image's id.
    first, *rest = group.names
    extract([first])
    if rest:  # no names would mean every image in the folder
        _enter_images(database, rest, first)
        extract(rest)


def _enter_images(database: Path, names: list[str], beside: str) -> None:
    """``names`` entered in the database, in this order, on the camera of the image ``beside``."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    db = pycolmap.Database.open(database)
    try:
        camera_id = db.read_image_with_name(beside).camera_id
        rig_id = db.read_rig_with_sensor(pycolmap.sensor_t(pycolmap.SensorType.CAMERA, camera_id)).rig_id
        for name in names:
            image_id = db.write_image(pycolmap.Image(name=name, camera_id=camera_id))
            frame = pycolmap.Frame()
            frame.rig_id = rig_id
            frame.add_data_id(pycolmap.data_t(pycolmap.sensor_t(pycolmap.SensorType.CAMERA, camera_id), image_id))
            db.write_frame(frame)  # as the extractor does for the images it enters: one frame each, on its rig
    finally:
        db.close()


def match_features(database: Path, names: list[str], matcher: str, options: SfmOptions,
                   centres: np.ndarray | None = None) -> None:
    """Pairs by ``matcher`` (exhaustive, sequential in name order, as COLMAP sorts them; spatial from
    ``centres``), verified."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    if matcher == "spatial":
        if centres is None:
            raise UserError("spatial matching needs camera positions; allowed here: exhaustive, sequential",
                            field="--matcher")
        _write_position_priors(database, names, centres)
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = options.seed
    match = {"exhaustive": pycolmap.match_exhaustive, "sequential": pycolmap.match_sequential,
             "spatial": pycolmap.match_spatial}[matcher]
    pairing = {"exhaustive": pycolmap.ExhaustivePairingOptions, "sequential": pycolmap.SequentialPairingOptions,
               "spatial": pycolmap.SpatialPairingOptions}[matcher]()
    if matcher == "spatial":
        pairing.ignore_z = False  # the cameras circle a structure in 3D, not a flat aerial grid
        pairing.max_num_neighbors = SPATIAL_NEIGHBOURS
    if matcher == "sequential":
        pairing.overlap = options.sequential_overlap
    cancellable(match, database, pairing_options=pairing, verification_options=verification, device=device())


def _write_position_priors(database: Path, names: list[str], centres: np.ndarray) -> None:
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    db = pycolmap.Database.open(database)
    try:
        by_name = {image.name: image for image in db.read_all_images()}
        for name, centre in zip(names, centres):
            prior = pycolmap.PosePrior(position=np.asarray(centre, dtype=float),
                                       coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN,
                                       corr_data_id=by_name[name].data_id)
            db.write_pose_prior(prior)
    finally:
        db.close()


def run_sfm(image_dir: Path, names: list[str], cameras, workdir: Path, capture_order: str,
            options: SfmOptions, centres: np.ndarray | None = None) -> SfmResult:
    """Features, matching and mapping; the largest model is the result (None when there is none).

    ``cameras``: an Intrinsics (one fixed pinhole camera) or CameraGroups; ``capture_order``: the
    sampler's name, or "time" for photographs sorted by capture time (see choose_matcher)."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    options = options.check()
    matcher = choose_matcher(options.matcher, len(names), capture_order, centres is not None)
    workdir.mkdir(parents=True, exist_ok=True)
    database = workdir / "database.db"
    seconds: dict = {}
    extract_and_match(database, image_dir, names, cameras, matcher, options, centres, seconds)
    sparse = workdir / "sparse"
    sparse.mkdir(exist_ok=True)
    start = time.perf_counter()
    refine = any(group.refine for group in _groups(names, cameras))
    models = _map(database, image_dir, sparse, options, refine)
    seconds["mapping"] = round(time.perf_counter() - start, 3)
    ranked = sorted(models.values(), key=lambda rec: rec.num_reg_images(), reverse=True)
    best = ranked[0] if ranked else None
    registered = sorted(image.name for image in best.images.values() if image.has_pose) if best else []
    failed = sorted(set(names) - set(registered))
    return SfmResult(best, registered, failed, [rec.num_reg_images() for rec in ranked], matcher,
                     options.mapper, "cuda" if pycolmap.has_cuda else "cpu", seconds)


def _map(database: Path, image_dir: Path, sparse: Path, options: SfmOptions, refine: bool = False) -> dict:
    """``refine``: focal length and distortion refined (EXIF gives only a start); the principal point
    never is, as it is poorly determined and drifts on weak geometry."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    # Bundle adjustment on several threads sums in a different order each run, and the mapper's next
    # choices follow its result: the same database gave other cameras run to run (colmap#727); on one
    # thread it gives the same.
    if options.mapper == "global":
        pipeline = pycolmap.GlobalPipelineOptions()
        pipeline.random_seed = options.seed
        pipeline.num_threads = pipeline.mapper.num_threads = MAPPING_THREADS
        adjustment = pipeline.mapper.bundle_adjustment
        adjustment.refine_focal_length = adjustment.refine_extra_params = refine
        adjustment.refine_principal_point = False
        return cancellable(pycolmap.global_mapping, database, image_dir, sparse, options=pipeline)
    pipeline = pycolmap.IncrementalPipelineOptions()
    pipeline.random_seed = options.seed
    pipeline.num_threads = MAPPING_THREADS
    pipeline.ba_refine_focal_length = pipeline.ba_refine_extra_params = refine
    pipeline.ba_refine_principal_point = False
    return cancellable(pycolmap.incremental_mapping, database, image_dir, sparse, options=pipeline)


def triangulate_known(image_dir: Path, names: list[str], cameras, camera_to_world: list[np.ndarray],
                      workdir: Path, options: SfmOptions) -> SfmResult:
    """Features and exhaustive matching, then points triangulated with the exact poses (no pose estimation).
    ``cameras``: an Intrinsics for all images, or CameraGroups (as run_sfm's)."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    workdir.mkdir(parents=True, exist_ok=True)
    database = workdir / "database.db"
    seconds: dict = {}
    matcher = choose_matcher(options.matcher, len(names), "known")
    extract_and_match(database, image_dir, names, cameras, matcher, options,
                      np.array([pose[:3, 3] for pose in camera_to_world]), seconds)
    start = time.perf_counter()
    known = _known_reconstruction(database, names, camera_to_world)
    out = workdir / "sparse"
    out.mkdir(exist_ok=True)
    rec = cancellable(pycolmap.triangulate_points, known, database, image_dir, out)
    seconds["mapping"] = round(time.perf_counter() - start, 3)
    return SfmResult(rec, sorted(names), [], [len(names)], matcher, "known poses",
                     "cuda" if pycolmap.has_cuda else "cpu", seconds)


def _known_reconstruction(database: Path, names: list[str], camera_to_world) -> object:
    """A model with the database's cameras (one per camera group) and image ids and the exact poses, without points."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    db = pycolmap.Database.open(database)
    try:
        images = {image.name: image for image in db.read_all_images()}
        cameras = {camera.camera_id: camera for camera in db.read_all_cameras()}
    finally:
        db.close()
    rec = pycolmap.Reconstruction()
    for camera_id in sorted({images[name].camera_id for name in names}):
        rec.add_camera_with_trivial_rig(cameras[camera_id])
    for name, pose in zip(names, camera_to_world):
        world_to_camera = np.linalg.inv(pose)
        image = pycolmap.Image(name=name, camera_id=images[name].camera_id, image_id=images[name].image_id)
        rec.add_image_with_trivial_frame(image, pycolmap.Rigid3d(world_to_camera[:3, :4]))
    return rec


def cancellable(call: Callable, *args, **kwargs):
    """Run a long pycolmap call in a worker thread so that Ctrl-C (or SIGTERM, which the CLI turns into
    KeyboardInterrupt) reaches this thread at once and cancels the call through its token, where the
    call takes one; without a token the call runs to its end first."""
    import pycolmap  # on use: the command line's parser imports this module and needs none of it

    if call.__name__ in TAKES_CANCELLATION_TOKEN:
        kwargs["cancellation_token"] = token = pycolmap.CancellationToken()
    else:
        token = None
    outcome: dict = {}

    def work():
        try:
            outcome["value"] = call(*args, **kwargs)
        except BaseException as error:  # handed to the caller's thread below
            outcome["error"] = error

    worker = threading.Thread(target=work, daemon=True)
    worker.start()
    try:
        while worker.is_alive():
            worker.join(0.2)
    except KeyboardInterrupt:
        if token is not None:
            token.cancel()
        worker.join()
        raise
    if "error" in outcome:
        raise outcome["error"]
    return outcome.get("value")
