"""One labelled sample: spec -> scene -> cameras -> renders -> reconstruction -> labels -> files.

Reconstruction modes:
- ``mesh``: uniform sampling of the true surfaces (bars and ground), the
  simple baseline the synthetic-data paper argues against; needs no render.
- ``depth``: only what the cameras see, from the renderer's exact depth,
  degraded by the MVS-like error model of capture/depth_model.py;
- ``sfm-mvs``: photogrammetry on the renders (recon/photogrammetry.py): SfM, dense
  stereo and fusion, brought into the true frame by the pose source.

The sample is written into a staging folder and moved into place whole.  A
reconstruction that fails is a result too: the folder holds the capture and a
metrics.json with status ``failed`` and the reason, and no labelled points.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import scipy

from ..capture import cameras as cam, camera_files, render_presets
from ..capture.depth_model import NOISELESS, DepthErrorModel, merge, view_points, voxel_keys
from ..common.errors import ReconstructionFailed, UserError
from ..common.memory import peak_rss_mb
from ..common.rng import stream
from ..formats import coco, ply
from ..formats.staged import staged_folder
from ..model import defects
from ..model.spec import bar_models, dumps
from ..recon import photogrammetry
from ..recon.photogrammetry import PhotogrammetryOptions
from ..truth import labels as labels_mod, quality, usability
from ..truth.ground_truth import BarDistance, rib_tolerance, sample_surface
from ..truth.labels import Labels, role_index_to_class
from .capture_plan import capture_settings, check_camera_models, prepare_spec

EXTENSION_DIR = Path(__file__).resolve().parent.parent
MODES = ("mesh", "depth", "sfm-mvs")
DEPTH_VIEW_STREAM = 2  # sub-stream of "reconstruction" per depth view (1: the true-surface samples)
GT_SPACING_M = 1.5e-3  # true-surface samples for the paper's nearest-neighbour labels and gt_points.ply
VISIBLE_SPACING_M = 0.001  # the visible surface's thinning: finer than the tolerance, not to bias completeness


@dataclass(frozen=True)
class SampleOptions:
    mode: str = "sfm-mvs"
    views: int | str = cam.AUTO_VIEWS  # or a count; auto: as many as the sampler takes to cover the bars
    resolution: tuple = (640, 480)
    preset: str = "auto"  # a render preset, or auto: from the level of detail (render_presets.resolve)
    samples: int | None = None  # Cycles samples a pixel; None: the preset's
    sampler: str = "auto"  # a capture sampler, or auto: capture/cameras.py sampler_for
    distance_m: tuple | None = None
    walk_step_mm: float | str = cam.WALK_STEP_MM  # walk: path between frames, or "loop": the views spread round it
    images: bool | None = None  # beauty renders; default: all modes but mesh
    image_format: str = "png"
    label_threshold_m: float = labels_mod.DEFAULT_THRESHOLD_M
    crop_margin_m: float = 0.25  # keep the surroundings this far around the bars, as a user crops a scan
    gsd_mm: float | None = None  # level-of-detail target; default: the capture's nearest distance / focal
    apriltag_mm: float | None = None  # an AprilTag beside the bars; default: 80 mm with --pose-source apriltag
    depth_model: DepthErrorModel = field(default_factory=DepthErrorModel)
    photogrammetry: PhotogrammetryOptions = field(default_factory=PhotogrammetryOptions)

    def check(self) -> "SampleOptions":
        if self.mode not in MODES:
            raise UserError(f"{self.mode!r} is not a mode; allowed: {', '.join(MODES)}", field="--mode")
        w, h = self.resolution
        if not (16 <= w <= 8192 and 16 <= h <= 8192):
            raise UserError(f"{w}x{h} is not allowed; allowed: 16 to 8192 pixels a side", field="--resolution")
        cam.check_views(self.views, "--views")
        if self.image_format not in ("png", "jpeg"):
            raise UserError(f"{self.image_format!r} is not allowed; allowed: png, jpeg", field="--image-format")
        if self.mode == "sfm-mvs" and self.images is False:
            raise UserError("sfm-mvs reconstructs from the renders; leave out --no-images", field="--no-images")
        if not 0.0 <= self.photogrammetry.min_registered <= 1.0:
            raise UserError(f"{self.photogrammetry.min_registered} is not allowed; allowed: a share in [0, 1]",
                            field="--min-registered")
        if self.apriltag_mm is not None and not 10.0 <= self.apriltag_mm <= 2000.0:
            raise UserError(f"{self.apriltag_mm:g} is not allowed; allowed: 10 to 2000 mm", field="--apriltag-mm")
        render_presets.check(self.preset)
        render_presets.check_samples(self.samples)
        cam.check_walk_step(self.walk_step_mm)
        self.photogrammetry.check()
        return self

    @property
    def renders_images(self) -> bool:
        return self.mode != "mesh" if self.images is None else self.images


class _Stages:
    """Wall time and the process's peak memory at the end of each stage."""

    def __init__(self, progress: Callable[[str], None] | None):
        self.records: dict[str, dict] = {}
        self.progress = progress
        self._start = time.perf_counter()

    def run(self, name: str, fn, *args, **kwargs):
        if self.progress:
            self.progress(name)
        start = time.perf_counter()
        result = fn(*args, **kwargs)
        self.records[name] = {"seconds": round(time.perf_counter() - start, 4),
                              "peak_rss_mb": round(peak_rss_mb(), 1)}
        return result

    @property
    def total(self) -> float:
        return time.perf_counter() - self._start


def run_sample(spec: dict, options: SampleOptions, out: Path, progress: Callable[[str], None] | None = None,
               cameras: tuple[cam.Intrinsics | list[cam.Intrinsics], list[np.ndarray]] | None = None) -> dict:
    """Write one complete sample folder; returns its metrics.  ``cameras`` (intrinsics: one camera model,
    or one per view; camera-to-world OpenCV poses): views chosen elsewhere (a Blender scene's,
    pipeline/scene_export.py) instead of the sampler's, each rendered with its own lens and resolution."""
    options = options.check()
    if cameras:
        cameras = (cam.per_view(cameras[0], len(cameras[1])), [np.asarray(pose, dtype=float) for pose in cameras[1]])
        check_camera_models(cameras[0])
    spec = prepare_spec(spec, options, cameras[0] if cameras else None)
    stages = _Stages(progress)
    with staged_folder(out) as stage_dir:
        (stage_dir / "spec.json").write_text(dumps(spec), encoding="utf-8")
        if spec["defects"]:  # the design the defects depart from: what `inspect --design` takes
            (stage_dir / "design.json").write_text(dumps(defects.design_of(spec)), encoding="utf-8")
        bars = bar_models(spec)
        distance = stages.run("ground_truth", BarDistance, bars)
        coverage = None
        if cameras:
            intrinsics, poses = cameras
        else:
            phone = cam.phone_intrinsics(*options.resolution)
            settings = capture_settings(spec, options)
            views = stages.run("cameras", cam.sample_for_seed, spec["seed"], bars, distance, phone, settings)
            coverage = cam.views_to_cover(cam.outline_of(bars), phone, settings)
            poses = [v["camera_to_world_opencv"] for v in views]
            intrinsics = cam.per_view(phone, len(poses))
        names = [f"images/{k:04d}{'.jpg' if options.image_format == 'jpeg' else '.png'}" for k in range(len(poses))]
        camera_files.write_cameras_json(stage_dir / "cameras.json", intrinsics, poses, names)
        camera_files.write_colmap_text(stage_dir / "colmap", intrinsics, poses, names)
        rendered = None
        if options.renders_images or options.mode == "depth":
            rendered = stages.run("render", _render, spec, options, intrinsics, poses, stage_dir, progress)
            stages.run("masks", _write_masks, spec, rendered["data"], stage_dir, names, intrinsics)
        truth = stages.run("gt_points", sample_surface, bars, density_per_m2=1 / GT_SPACING_M ** 2,
                           rng=stream(spec["seed"], "reconstruction", 1))
        capture = _Capture(stage_dir, names, progress)
        try:
            points, colors, n_true = stages.run("reconstruction", RECONSTRUCTORS[options.mode], spec, options,
                                                bars, intrinsics, poses, rendered, truth, capture=capture)
        except ReconstructionFailed as failure:
            metrics = _failed_metrics(spec, options, stages, rendered, failure)
            (stage_dir / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n", encoding="utf-8")
            return metrics
        points, colors, n_true = _crop(points, colors, n_true, bars, options.crop_margin_m)
        baked = stages.run("labels", _labels, points, n_true, truth, distance, options.label_threshold_m,
                           0.0 if spec["ground"]["type"] != "none" else None)
        nn = stages.run("labels_nearest_neighbour", _nearest_neighbour_labels, points, n_true, truth,
                        options.label_threshold_m, baked)
        stages.run("write_points", _write_point_files, stage_dir, truth, points, colors, baked)
        cloud_quality, visible_bar = None, None
        if options.mode != "mesh":  # mesh mode's cloud is the true surface itself: complete by construction
            cloud_quality, visible_bar = stages.run("quality", _quality, spec, options, points, baked, rendered,
                                                    intrinsics, poses, distance, _crop_box(bars, options.crop_margin_m))
        metrics = _metrics(spec, options, stages, points, truth, baked, nn, rendered, distance)
        metrics["capture_coverage"] = coverage
        if options.mode == "sfm-mvs":
            metrics["photogrammetry"] = capture.details
        if cloud_quality is not None:
            metrics["quality"] = cloud_quality
        metrics["usable"] = _usable(spec, options, cloud_quality, visible_bar, capture.details, baked.instance)
        (stage_dir / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n", encoding="utf-8")
    return metrics


# ---------------------------------------------------------------- stages

def _crop_box(bars, margin):
    """The region every cloud keeps: the bars' bounds and ``margin`` around them."""
    low, high = cam.bar_bounds(bars)
    return low - margin, high + margin


def _crop(points, colors, n_true, bars, margin):
    """Keep the surroundings within ``margin`` of the bars; the first ``n_true`` (true samples) stay."""
    low, high = _crop_box(bars, margin)
    rest = points[n_true:]
    if len(rest) and np.all(rest.min(0) >= low) and np.all(rest.max(0) <= high):
        return points, colors, n_true  # all inside already (mesh mode's ground is drawn there): no copies
    inside = np.all((points >= low) & (points <= high), axis=1)
    inside[:n_true] = True
    return points[inside], colors[inside], n_true


def _labels(points, n_true, truth, distance, threshold, ground_z):
    """Analytic labels; the first ``n_true`` points are samples of the true surfaces, labelled as drawn."""
    rest = labels_mod.bake(points[n_true:], distance, threshold, ground_z)
    return Labels(np.concatenate([truth.bar_id[:n_true], rest.instance]),
                  np.concatenate([role_index_to_class(truth.role[:n_true]), rest.semantic]),
                  np.concatenate([np.zeros(n_true, dtype=np.float32), rest.distance]))


def _nearest_neighbour_labels(points, n_true, truth, threshold, baked):
    """The paper's labels.  A true sample's nearest neighbour in the sampling is itself, and a point
    farther than the threshold from every true surface has no true sample that near: only the rest
    are looked up."""
    out = np.zeros(len(points), dtype=np.int32)
    out[:n_true] = truth.bar_id[:n_true]
    near = np.nonzero(baked.distance[n_true:] <= threshold)[0] + n_true
    out[near] = labels_mod.nearest_neighbour(points[near], truth, threshold)
    return out


def _render(spec, options, intrinsics, poses, stage_dir, progress):
    from ..scene.quiet import blender_log_hidden  # deferred: scene/ is the bpy side, loaded only to render

    with blender_log_hidden():
        return _render_views_and_data(spec, options, intrinsics, poses, stage_dir, progress)


def _render_views_and_data(spec, options, intrinsics, poses, stage_dir, progress):
    from ..scene import interrupts  # deferred with bpy below: scene/ is the bpy side

    with interrupts.deferred():  # importing bpy registers add-ons, which swallow Ctrl-C
        import bpy

        from ..scene import build, render

    with interrupts.deferred():
        bpy.ops.wm.read_factory_settings(use_empty=True)
    build.build(spec, assets_dir=EXTENSION_DIR / "assets")
    scene = bpy.context.scene
    device = render.configure(scene, intrinsics[0], render_presets.of_capture(spec["capture"]), spec["seed"])
    cameras = render.place_cameras(scene, intrinsics, poses)
    tick = (lambda what: (lambda k: progress(f"{what} {k}/{len(poses)}"))) if progress else (lambda what: None)
    images = []
    start = time.perf_counter()
    exposure = None
    if options.renders_images:
        with tempfile.TemporaryDirectory(dir=stage_dir, prefix=".metering-") as metering:
            exposure = render.meter_exposure(scene, cameras, Path(metering))
        images = render.render_views(scene, cameras, stage_dir / "images", options.image_format, tick("render"))
    beauty = time.perf_counter() - start
    with tempfile.TemporaryDirectory(dir=stage_dir, prefix=".data_pass-") as data_dir:
        data = render.render_data_pass(scene, cameras, Path(data_dir), tick("data pass"))
    return {"device": device, "images": images, "data": data, "exposure_ev": exposure,
            "seconds": {"beauty": round(beauty, 3), "data_pass": round(time.perf_counter() - start - beauty, 3)}}


def _write_masks(spec, data, stage_dir, names, intrinsics):
    role_of = {bar["id"]: bar["role"] for bar in spec["bars"]}
    (stage_dir / "masks").mkdir()

    def one_view(k):  # OpenCV's PNG writer and pycocotools' encoder release the GIL: views run side by side
        mask_name = f"masks/{Path(names[k]).stem}.png"
        cv2.imwrite(str(stage_dir / mask_name), data[k].instance.astype(np.uint16))
        image = {"id": k + 1, "file_name": names[k], "width": intrinsics[k].width, "height": intrinsics[k].height,
                 "mask": mask_name}
        return image, coco.annotations(data[k].instance, k + 1, role_of, 1)

    with ThreadPoolExecutor(os.cpu_count() or 1) as pool:
        views = list(pool.map(one_view, range(len(data))))
    anns = [ann for _, view_anns in views for ann in view_anns]
    for number, ann in enumerate(anns, start=1):
        ann["id"] = number
    document = coco.document([v[0] for v in views], anns, version=software_versions()["rebar_synth"])
    (stage_dir / "coco.json").write_text(json.dumps(document) + "\n", encoding="utf-8")


@dataclass
class _Capture:
    """What a reconstructor may need besides the scene: where the sample is written, progress, and a
    place for what it measured."""
    stage_dir: Path
    names: list
    progress: Callable[[str], None] | None
    details: dict = field(default_factory=dict)


def _mesh_points(spec, options, bars, intrinsics, poses, rendered, truth, capture):
    """The uniform true-surface samples themselves (one every GT_SPACING_M), and the ground under the bars."""
    rng = stream(spec["seed"], "reconstruction")
    points, colors = truth.points, _bar_palette(spec)[truth.bar_id]
    if spec["ground"]["type"] != "none":
        low = points[:, :2].min(0) - options.crop_margin_m
        high = points[:, :2].max(0) + options.crop_margin_m
        n = int(np.prod(high - low) / GT_SPACING_M ** 2)
        ground = np.column_stack([rng.uniform(low, high, (n, 2)), np.zeros(n)])
        points = np.vstack([points, ground])
        colors = np.vstack([colors, np.full((n, 3), 128, dtype=np.uint8)])
    return points, colors, len(truth.points)


def _depth_points(spec, options, bars, intrinsics, poses, rendered, truth, capture):
    """What the cameras see, degraded view by view (each with its own random stream, the views
    side by side on every core), merged on a GSD-sized voxel grid."""
    low, high = _crop_box(bars, options.crop_margin_m)

    def one_view(k):  # cropped as the merged cloud will be, so nothing is merged only to be dropped
        view = rendered["data"][k]
        got = view_points(view.depth, view.cos_incidence, intrinsics[k], poses[k], options.depth_model,
                          stream(spec["seed"], "reconstruction", DEPTH_VIEW_STREAM, k))
        inside = np.all((got.points >= low) & (got.points <= high), axis=1)
        # Single precision, as points.ply stores them: half the bytes to merge, and labels baked on
        # exactly the coordinates written.
        return (got.points[inside].astype(np.float32),
                _colors_at(rendered["images"], k, got.pixels[inside], spec, view.instance))

    with ThreadPoolExecutor(os.cpu_count() or 1) as pool:
        views = list(pool.map(one_view, range(len(poses))))
    voxel = spec["geometry"]["target_gsd_mm"] / 1000
    return (*merge([v[0] for v in views], [v[1] for v in views], voxel), 0)


def _bar_palette(spec) -> np.ndarray:
    """sRGB colour per bar id (index 0, not rebar: grey) from the spec's base colours."""
    palette = np.full((max(bar["id"] for bar in spec["bars"]) + 1, 3), 128.0)
    for bar in spec["bars"]:
        palette[bar["id"]] = np.clip(np.array(bar["appearance"]["base_color"]) ** (1 / 2.2) * 255, 0, 255)
    return palette.astype(np.uint8)


def _colors_at(images, k, pixels, spec, instance):
    """The rendered colour of each pixel; without renders, the bar's base colour (ground grey)."""
    if not images:
        return _bar_palette(spec)[instance[pixels[:, 1], pixels[:, 0]]]
    image = cv2.imread(str(images[k]), cv2.IMREAD_COLOR)[..., ::-1]
    return image[pixels[:, 1], pixels[:, 0]]


def _photogrammetry_points(spec, options, bars, intrinsics, poses, rendered, truth, capture):
    """SfM + MVS on the renders, in the true frame (see recon/photogrammetry.py); per-stage times join the sample's."""
    markers = [m for m in spec.get("markers", []) if m.get("type") == "apriltag"]
    result = photogrammetry.reconstruct(  # each view with its own camera model
        capture.stage_dir / "images", [Path(name).name for name in capture.names], intrinsics, poses,
        spec["capture"]["sampler"], options.photogrammetry, capture.stage_dir / ".photogrammetry",
        marker=markers[0] if markers else None, true_surface=truth.points,
        progress=capture.progress, seed=spec["seed"])
    capture.details.update(result.details)
    return result.points, result.colors, 0


RECONSTRUCTORS = {"mesh": _mesh_points, "depth": _depth_points, "sfm-mvs": _photogrammetry_points}


def visible_surface(depths: list[np.ndarray], instances: list[np.ndarray],
                    intrinsics: cam.Intrinsics | list[cam.Intrinsics], camera_to_world: list[np.ndarray], box=None,
                    bars_only: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Exact points of what the cameras saw (the renderer's depth), thinned on a 1 mm grid, and the
    bar each lies on (its id, 0 where it is no bar).  ``box`` (low, high corners): only what lies inside, the region the sample keeps of every cloud
    (the bars and a margin, as a user crops a scan).  Ground the cameras saw beyond it is dropped
    from every reconstruction alike, and counting it as missing would measure the crop, not the
    reconstruction.  ``bars_only``: only what the cameras saw of the bars (a tenth of the pixels)."""
    rng = np.random.default_rng(0)  # the noiseless model draws nothing; view_points wants a generator
    points, bar_ids = [], []
    for depth, instance, model, pose in zip(depths, instances, cam.per_view(intrinsics, len(depths)), camera_to_world):
        if bars_only:
            depth = np.where(instance > 0, depth, 0.0)  # a depth of 0 is no surface to view_points
        got = view_points(depth, np.ones_like(depth), model, pose, NOISELESS, rng)
        seen, pixels = got.points, got.pixels
        if box is not None:
            inside = np.all((seen >= box[0]) & (seen <= box[1]), axis=1)
            seen, pixels = seen[inside], pixels[inside]
        points.append(seen)
        bar_ids.append(instance[pixels[:, 1], pixels[:, 0]].astype(np.int32))
    if not points:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int32)
    points, bar_ids = np.concatenate(points), np.concatenate(bar_ids)
    _, keep = np.unique(voxel_keys(points, VISIBLE_SPACING_M), return_index=True)
    return points[keep], bar_ids[keep]


def _quality(spec, options, points, baked, rendered, intrinsics, poses, distance, box):
    """The cloud's quality against what the cameras saw, and the bar id of each visible point.
    sfm-mvs measures all of it; depth, whose errors its model sets, only the bar completeness the
    usable judgement needs (the full measure would double the mode's seconds)."""
    depths, instances = [view.depth for view in rendered["data"]], [view.instance for view in rendered["data"]]
    if options.mode != "sfm-mvs":
        visible, visible_bar = visible_surface(depths, instances, intrinsics, poses, box, bars_only=True)
        bars_covered = quality.bar_completeness(points, baked.distance, visible, visible_bar)
        error = baked.distance if spec["ground"]["type"] == "none" else np.minimum(baked.distance, np.abs(points[:, 2]))
        return {"tolerance_mm": quality.TOLERANCE_M * 1000, "completeness_bars": bars_covered,
                **quality.bar_edges(baked.distance, error, label_threshold_m=options.label_threshold_m)}, visible_bar
    visible, visible_bar = visible_surface(depths, instances, intrinsics, poses, box)
    ground_z = 0.0 if spec["ground"]["type"] != "none" else None
    return quality.quality(points, visible, visible_bar, distance, ground_z,
                           label_threshold_m=options.label_threshold_m), visible_bar


def _usable(spec, options, cloud_quality, visible_bar, photogrammetry_details, cloud_instance) -> dict:
    """The usable-output judgement (truth/usability.py).  ``mesh`` samples every bar's true surface:
    all bars are seen and its bar completeness is 1 by construction."""
    if cloud_quality is None:
        seen, completeness_bars = sorted(bar["id"] for bar in spec["bars"]), 1.0
    else:
        seen, completeness_bars = usability.seen_bars(visible_bar), cloud_quality["completeness_bars"]
    exact_poses = options.mode != "sfm-mvs" or options.photogrammetry.pose_source == "known"
    camera_rmse_mm = 0.0 if exact_poses else photogrammetry_details.get("alignment", {}).get("camera_rmse_mm")
    return usability.judge(completeness_bars, camera_rmse_mm, seen, cloud_instance)


def _write_point_files(stage_dir, truth, points, colors, baked):
    gt_colors = np.full((len(truth.points), 3), 200, dtype=np.uint8)
    ply.write_points(stage_dir / "gt_points.ply", truth.points, gt_colors, truth.bar_id,
                     role_index_to_class(truth.role), np.zeros(len(truth.points), dtype=np.float32))
    ply.write_points(stage_dir / "points.ply", points, colors, baked.instance, baked.semantic, baked.distance)


def software_versions() -> dict:
    versions = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
                "rebar_synth": tomllib.loads((EXTENSION_DIR / "blender_manifest.toml").read_text())["version"]}
    bpy = sys.modules.get("bpy")  # only if this process runs Blender: importing it costs a second
    if bpy is not None:
        versions["blender"] = bpy.app.version_string
    return versions


def _failed_metrics(spec, options, stages, rendered, failure: ReconstructionFailed) -> dict:
    return {"status": "failed", "reason": failure.reason, "mode": options.mode, "seed": spec["seed"],
            "layout": spec["layout"]["rule"], "capture": spec["capture"],
            "device": rendered["device"] if rendered else None, "stages": stages.records,
            "total_seconds": round(stages.total, 3), "photogrammetry": failure.details,
            "usable": usability.not_reconstructed(failure.reason), "software": software_versions()}


def _metrics(spec, options, stages, points, truth, baked, nn, rendered, distance) -> dict:
    rebar = (baked.instance > 0) | (nn > 0)
    agreement = float((baked.instance == nn).mean()) if len(nn) else None
    return {
        "status": "ok",
        "mode": options.mode,
        "seed": spec["seed"],
        "layout": spec["layout"]["rule"],
        "capture": spec["capture"],
        "device": rendered["device"] if rendered else None,
        "render_seconds": rendered["seconds"] if rendered else None,
        "exposure_ev": rendered["exposure_ev"] if rendered else None,
        "stages": stages.records,
        "total_seconds": round(stages.total, 3),
        "points": int(len(points)),
        "gt_points": int(len(truth.points)),
        "labels": labels_mod.statistics(baked),
        "label_threshold_m": options.label_threshold_m,
        "label_agreement_nearest_neighbour": agreement,
        "label_agreement_nearest_neighbour_rebar": float((baked.instance[rebar] == nn[rebar]).mean()) if rebar.any() else None,
        "rib_tolerance_m": rib_tolerance(distance.bars, spec["geometry"]["level_of_detail"],
                                         spec["geometry"]["target_gsd_mm"] / 1000),
        "depth_model": options.depth_model.to_dict() if options.mode == "depth" else None,
        "software": software_versions(),
    }
