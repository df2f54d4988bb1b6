"""What a sample's capture is, before anything renders: its cameras' settings, and the spec as the
capture makes it (the level of detail its GSD resolves, the ground's grain, an AprilTag card), and the
cameras a caller may give.  ``options`` is always the sample's SampleOptions (pipeline/sample.py,
which imports this module).  bpy-free."""

from __future__ import annotations

import json

from ..capture import cameras as cam, render_presets
from ..capture.apriltag import CARD_QUIET_ZONE_CELLS, texture_side_m
from ..common.errors import UserError
from ..model.spec import DEFAULT_GSD_MM, bar_models
from ..truth.ground_truth import rib_tolerance
from ..truth.quality import NEAR_BAR_M

DISTANCE_BY_LAYOUT = {"column": (0.3, 0.5)}  # the inspection paper; everything else: the synthetic-data paper's 0.7 m
DEFAULT_DISTANCE = (0.6, 0.8)
GRAIN_RATIO = 4.2 / 7.0  # the drawn grain in pixels at the default GSD over the grain wanted at the far distance
DEFAULT_APRILTAG_MM = 80.0
APRILTAG_GAP_M = 0.02  # between the bars' bounds and the tag card
APRILTAG_LIFT_M = 0.0005  # the card above the ground, against z-fighting
# A standing card is clipped this far out from the bars' face: beyond the band in which truth/quality.py
# counts points near a bar, so the card's points are not taken for a fattened bar.
APRILTAG_STANDOFF_M = NEAR_BAR_M + 0.005
STANDING_TAG_HEIGHT = 0.35  # of the structure's height, from its foot


def capture_settings(spec: dict, options) -> cam.CaptureSettings:
    """The sample's capture, its view count resolved where it is auto (a lanes capture of a wide mat
    takes more views than a narrow one's)."""
    bars = bar_models(spec)
    distance = options.distance_m or DISTANCE_BY_LAYOUT.get(spec["layout"]["rule"], DEFAULT_DISTANCE)
    sampler = options.sampler if options.sampler != "auto" else cam.sampler_for(bars)
    step = options.walk_step_mm if options.walk_step_mm == cam.LOOP else options.walk_step_mm / 1000
    settings = cam.CaptureSettings(sampler=sampler, views=options.views, distance_m=tuple(distance), step_m=step).check()
    return cam.with_views_for(cam.outline_of(bars), cam.phone_intrinsics(*options.resolution), settings)


def prepare_spec(spec: dict, options,
                 intrinsics: cam.Intrinsics | list[cam.Intrinsics] | None = None) -> dict:
    """Record the capture in the spec, and let its GSD (nearest distance / focal) set the level of detail.
    ``intrinsics``: cameras given by the caller (a Blender scene's, one model or one per view), recorded
    as such: ``capture.intrinsics`` and ``resolution`` are their one model, or lists of each view's where
    they differ."""
    settings = capture_settings(spec, options)
    given = intrinsics is not None
    views = [intrinsics] if isinstance(intrinsics, cam.Intrinsics) else \
        list(intrinsics or [cam.phone_intrinsics(*options.resolution)])
    models = list(dict.fromkeys(views))
    one = len(models) == 1
    spec = json.loads(json.dumps(spec))
    spec["capture"] = {"sampler": settings.sampler, "views": settings.views, "distance_m": list(settings.distance_m),
                       "resolution": list(options.resolution) if one else [[k.width, k.height] for k in views],
                       "preset": options.preset, "intrinsics": models[0].to_dict() if one else [k.to_dict() for k in views],
                       "mode": options.mode}
    if settings.sampler == "walk":
        spec["capture"]["walk_step_mm"] = options.walk_step_mm
    if options.samples is not None:
        spec["capture"]["samples"] = options.samples
    if given:
        spec["capture"]["cameras"] = "given"
    finest = max(models, key=lambda k: k.fx)  # the level of detail the sharpest view resolves
    spec["geometry"]["target_gsd_mm"] = options.gsd_mm or round(settings.distance_m[0] / finest.fx * 1000, 4)
    ribs = rib_tolerance(bar_models(spec), spec["geometry"]["level_of_detail"],
                         spec["geometry"]["target_gsd_mm"] / 1000)
    spec["capture"]["preset"] = render_presets.resolve(options.preset, ribs_modelled=ribs > 0)
    _ground_texture_for_capture(spec, settings, min(models, key=lambda k: k.fx))  # a grain the coarsest view sees
    _place_apriltag(spec, options)
    return spec


def _ground_texture_for_capture(spec: dict, settings: cam.CaptureSettings, intrinsics: cam.Intrinsics) -> None:
    """The ground's grain follows the capture: the drawn scale (a grain of about 4 px at the default
    GSD) is rescaled to a grain of about 7 px at the farthest camera distance.  A grain near one
    pixel is no texture to SfM but aliasing and render noise that change from view to view
    (measured, 12 walk views at 320x240: 12 of 12 images registered at 7 px, 2 and 10 in two
    models at 4 px, 2 of 12 at 2.5 px)."""
    ground = spec["ground"]
    if ground["type"] != "none" and ground.get("texture_follows_capture", True):
        far_gsd_mm = settings.distance_m[1] / intrinsics.fx * 1000
        ground["texture_scale"] = round(ground["texture_scale"] * DEFAULT_GSD_MM / far_gsd_mm * GRAIN_RATIO, 6)
        ground["texture_follows_capture"] = False  # applied: the written spec replays as it is


def _place_apriltag(spec: dict, options) -> None:
    """An AprilTag card where none is in the spec: on the ground beside the bars (the -y side) of a
    flat structure; on the -y face of one that stands taller than it is deep (a column, a wall), as the
    inspection paper places its tag on the component, where the views that walk round it see it."""
    wanted = options.apriltag_mm or (DEFAULT_APRILTAG_MM if options.photogrammetry.pose_source == "apriltag" else None)
    if wanted is None or any(m["type"] == "apriltag" for m in spec["markers"]):
        return
    size = wanted / 1000
    low, high = cam.bar_bounds(bar_models(spec))
    marker = {"type": "apriltag", "family": "36h11", "id": 0, "size_m": size, "yaw_deg": 0.0}
    if high[2] - low[2] > min(high[:2] - low[:2]):
        centre = [(low[0] + high[0]) / 2, low[1] - APRILTAG_STANDOFF_M, low[2] + STANDING_TAG_HEIGHT * (high[2] - low[2])]
        marker["normal"] = [0.0, -1.0, 0.0]
    else:
        half_card = texture_side_m(size, CARD_QUIET_ZONE_CELLS) / 2
        centre = [(low[0] + high[0]) / 2, low[1] - APRILTAG_GAP_M - half_card, APRILTAG_LIFT_M]
    spec["markers"].append(marker | {"center_m": [round(v, 6) for v in centre]})


def check_camera_models(intrinsics: list[cam.Intrinsics], names: list[str] | None = None) -> None:
    """Each view's camera model is allowed: its size as --resolution's.  Every mode takes cameras that
    differ (sfm-mvs gives SfM one fixed camera per model, dense stereo each view its own lens and size).
    ``names``: the views' camera names, for the message."""
    names = [f"'{name}'" for name in names] if names else [f"view {k}" for k in range(len(intrinsics))]
    for name, model in zip(names, intrinsics):
        if not (16 <= model.width <= 8192 and 16 <= model.height <= 8192):
            raise UserError(f"{name} is {model.width}x{model.height}; allowed: 16 to 8192 pixels a side",
                            field="cameras")
