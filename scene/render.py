"""Cameras and Cycles renders: beauty images, and a data pass for masks and depth.

All views of a pass render in one session with persistent data, so the
scene is synchronised once and only the camera changes between frames.  The
data pass replaces every material by an emission shader that writes
(object index, z-depth, cos incidence) into a float EXR at the pixel centre
(1 sample, a 0.01 px filter): exact ids for the masks and exact depth for
the `depth` reconstruction mode, with no antialiasing blending ids.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import bpy
import numpy as np

from ..capture.cameras import Intrinsics, intrinsics_for_blender, per_view, to_blender
from ..capture.render_presets import RenderPreset
from ..nodes.builder import Tree

CAMERAS_COLLECTION = "Rebar Synth Cameras"
DATA_MATERIAL = "RebarSynth Data Pass v1"


IMAGE_FORMATS = {"png": ("PNG", ".png"), "jpeg": ("JPEG", ".jpg")}  # Blender format, file suffix


GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "METAL", "ONEAPI")  # Cycles' compute device types, preferred first


def find_gpus() -> tuple[str, list]:
    """The first of GPU_BACKENDS this Blender offers devices for, and those devices; ("", []) when none.

    Leaves the Cycles preferences set to that backend (to the last one tried when none has a device)."""
    addon = bpy.context.preferences.addons.get("cycles")
    if addon is None:
        return "", []
    prefs = addon.preferences
    for kind in GPU_BACKENDS:
        try:
            prefs.compute_device_type = kind
        except TypeError:  # a backend this build of Blender lacks
            continue
        prefs.get_devices()
        gpus = [d for d in prefs.devices if d.type == kind]
        if gpus:
            return kind, gpus
    return "", []


def choose_device(scene: bpy.types.Scene) -> str:
    """GPU when Cycles finds one (OptiX, CUDA, HIP, Metal, oneAPI), else the CPU."""
    kind, _ = find_gpus()
    if not kind:
        scene.cycles.device = "CPU"
        return "CPU"
    for device in bpy.context.preferences.addons["cycles"].preferences.devices:
        device.use = device.type == kind
    scene.cycles.device = "GPU"
    return kind


def configure(scene: bpy.types.Scene, intrinsics: Intrinsics, chosen: RenderPreset, seed: int) -> str:
    scene.render.engine = "CYCLES"
    device = choose_device(scene)
    scene.render.resolution_x, scene.render.resolution_y = intrinsics.width, intrinsics.height
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    scene.render.use_persistent_data = True
    scene.cycles.samples = chosen.samples
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = chosen.denoise
    if chosen.denoise:
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
        scene.cycles.denoising_quality = chosen.denoise_quality
        scene.cycles.denoising_prefilter = "FAST" if chosen.denoise_quality == "FAST" else "ACCURATE"
    scene.cycles.max_bounces = chosen.max_bounces
    # The world lights the scene, with at most one lamp (the sky's sun): the light tree has nothing to
    # choose between and only costs (640x480 draft: 15.0 -> 14.1 s a view without it; the data pass: -20 %).
    scene.cycles.use_light_tree = False
    scene.cycles.seed = seed % 2**31
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    return device


PLACED = "rebar_placed"  # a placed camera's pose and lens as placed: one that differs was changed by hand
RESOLUTION = "rebar_resolution"  # a camera's own resolution, where not the scene's (read_back.camera_intrinsics)


def _camera_state(obj) -> str:
    data = obj.data
    values = [*np.array(obj.matrix_world).ravel(), data.lens, data.sensor_width, data.sensor_height,
              data.shift_x, data.shift_y]
    return repr([round(float(v), 6) for v in values])


def changed_cameras() -> list[bpy.types.Object]:
    """The cameras in the placed cameras' collection that were moved, re-lensed or added by hand since
    Sample Cameras placed them: what placing again would lose."""
    collection = bpy.data.collections.get(CAMERAS_COLLECTION)
    return [o for o in (collection.objects if collection else ())
            if o.type != "CAMERA" or o.get(PLACED) != _camera_state(o)]


def place_cameras(scene: bpy.types.Scene, intrinsics: Intrinsics | list[Intrinsics],
                  poses: list[np.ndarray]) -> list[bpy.types.Object]:
    """One camera object per view (replacing earlier ones), named View 0000, ...  ``intrinsics``: one
    camera model for all, or one per view; a view whose size is not the scene's renders at its own."""
    old = bpy.data.collections.get(CAMERAS_COLLECTION)
    if old is not None:
        bpy.data.batch_remove([*old.objects, *[o.data for o in old.objects], old])
    collection = bpy.data.collections.new(CAMERAS_COLLECTION)
    scene.collection.children.link(collection)
    scene_size = (scene.render.resolution_x, scene.render.resolution_y)
    cameras = []
    for k, (model, pose) in enumerate(zip(per_view(intrinsics, len(poses)), poses)):
        data = bpy.data.cameras.new(f"View {k:04d}")
        for key, value in intrinsics_for_blender(model).items():
            setattr(data, key, value)
        data.clip_start, data.clip_end = 0.01, 100.0
        obj = bpy.data.objects.new(f"View {k:04d}", data)
        obj.matrix_world = to_blender(pose).T.tolist()  # mathutils takes rows
        if (model.width, model.height) != scene_size:
            obj[RESOLUTION] = [model.width, model.height]
        collection.objects.link(obj)
        obj[PLACED] = _camera_state(obj)
        cameras.append(obj)
    scene.camera = cameras[0] if cameras else None
    return cameras


METERING_VIEWS = 3
METERING_SCALE_PERCENT = 12
MIDDLE_GREY = 0.18


def meter_exposure(scene, cameras, folder: Path) -> float:
    """Auto-exposure as a phone does it, locked for the whole capture: a tiny render of a few views
    sets the exposure (EV) that brings their mean linear luminance to middle grey.  A physical sky
    with its sun otherwise burns the ground to white, and a white ground has no texture for SfM."""
    picks = [cameras[int(k)] for k in np.linspace(0, len(cameras) - 1, min(METERING_VIEWS, len(cameras)))]
    saved = (scene.cycles.samples, scene.cycles.use_denoising, scene.render.resolution_percentage,
             scene.view_settings.exposure)
    scene.cycles.samples, scene.cycles.use_denoising = 4, False
    scene.render.resolution_percentage = METERING_SCALE_PERCENT
    scene.view_settings.exposure = 0.0
    settings = scene.render.image_settings
    settings.file_format, settings.color_mode, settings.color_depth = "OPEN_EXR", "RGB", "32"
    folder.mkdir(parents=True, exist_ok=True)
    try:
        paths = _render_each(scene, picks, folder, ".exr", None)
    finally:
        (scene.cycles.samples, scene.cycles.use_denoising, scene.render.resolution_percentage,
         scene.view_settings.exposure) = saved
    luminance = np.mean([_mean_luminance(path) for path in paths])
    exposure = float(np.clip(np.log2(MIDDLE_GREY / max(luminance, 1e-6)), -12.0, 12.0))
    scene.view_settings.exposure = exposure
    return exposure


def _mean_luminance(path: Path) -> float:
    image = bpy.data.images.load(str(path))
    try:
        image.colorspace_settings.name = "Non-Color"
        pixels = np.empty(image.size[0] * image.size[1] * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
    rgb = pixels.reshape(-1, 4)[:, :3]
    return float((rgb @ np.array([0.2126, 0.7152, 0.0722])).mean())


def render_views(scene, cameras, folder: Path, image_format: str = "png",
                 progress: Callable[[int], None] | None = None, start: int = 0) -> list[Path]:
    """The beauty image of every view: images/0000.png, ... (numbered from ``start``)

    Blender renders lossless PNGs; OpenCV then writes the final files, which
    leaves out the render times Cycles stamps into them (same seed, same bytes)
    and makes JPEG a single lossy step.
    """
    import cv2  # 0.13 s to import, and operators/capture.py imports this module at Blender's register time

    _, suffix = IMAGE_FORMATS[image_format]
    settings = scene.render.image_settings
    settings.file_format, settings.color_mode, settings.color_depth = "PNG", "RGB", "8"
    scene.render.film_transparent = False
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder.parent, prefix=".beauty-") as raw:
        rendered = _render_each(scene, cameras, Path(raw), ".png", progress, start)
        paths = []
        for path in rendered:
            final = folder / (path.stem + suffix)
            params = [cv2.IMWRITE_JPEG_QUALITY, 95] if suffix == ".jpg" else [cv2.IMWRITE_PNG_COMPRESSION, 6]
            cv2.imwrite(str(final), cv2.imread(str(path), cv2.IMREAD_UNCHANGED), params)
            paths.append(final)
    return paths


def _render_each(scene, cameras, folder: Path, suffix: str, progress, start: int = 0) -> list[Path]:
    """Each camera at its own resolution (``rebar_resolution``), or the scene's."""
    scene_size = (scene.render.resolution_x, scene.render.resolution_y)
    paths = []
    try:
        for k, camera in enumerate(cameras):
            scene.camera = camera
            size = tuple(int(v) for v in camera.get(RESOLUTION, scene_size))
            if size != (scene.render.resolution_x, scene.render.resolution_y):  # a one-camera capture renders as before
                scene.render.resolution_x, scene.render.resolution_y = size
            path = folder / f"{start + k:04d}{suffix}"
            scene.render.filepath = str(path)
            bpy.ops.render.render(write_still=True)
            paths.append(path)
            if progress:
                progress(k + 1)
    finally:
        if scene_size != (scene.render.resolution_x, scene.render.resolution_y):
            scene.render.resolution_x, scene.render.resolution_y = scene_size
    return paths


@dataclass
class DataPass:
    instance: np.ndarray  # (H, W) int32, bar id or 0
    depth: np.ndarray  # (H, W) float32, z along the optical axis, 0 where nothing was hit
    cos_incidence: np.ndarray  # (H, W) float32, |normal . view ray|


def render_data_pass(scene, cameras, folder: Path, progress: Callable[[int], None] | None = None) -> list[DataPass]:
    """Per view: exact bar ids, z-depth and incidence at every pixel centre."""
    saved = (scene.cycles.samples, scene.cycles.use_denoising, scene.cycles.max_bounces, scene.cycles.filter_width,
             scene.render.film_transparent, scene.view_layers[0].material_override)
    scene.cycles.samples, scene.cycles.use_denoising, scene.cycles.max_bounces = 1, False, 0
    scene.cycles.filter_width = 0.01
    scene.render.film_transparent = True
    scene.view_layers[0].material_override = _data_material()
    settings = scene.render.image_settings
    settings.file_format, settings.color_mode, settings.color_depth = "OPEN_EXR", "RGBA", "32"
    settings.exr_codec = "NONE"  # read back at once and deleted: compressing it only costs time
    folder.mkdir(parents=True, exist_ok=True)
    try:
        paths = _render_each(scene, cameras, folder, ".exr", progress)
    finally:
        (scene.cycles.samples, scene.cycles.use_denoising, scene.cycles.max_bounces, scene.cycles.filter_width,
         scene.render.film_transparent, scene.view_layers[0].material_override) = saved
    return [_read_data_exr(path) for path in paths]


def _data_material() -> bpy.types.Material:
    material = bpy.data.materials.get(DATA_MATERIAL)
    if material is not None:
        return material
    material = bpy.data.materials.new(DATA_MATERIAL)
    if material.node_tree is None:
        material.use_nodes = True
    material.node_tree.nodes.clear()
    t = Tree(material.node_tree)
    index = t.node("ShaderNodeObjectInfo").outputs["Object Index"]
    depth = t.node("ShaderNodeCameraData").outputs["View Z Depth"]
    geometry = t.node("ShaderNodeNewGeometry")
    facing = t.math("ABSOLUTE", t.vmath("DOT_PRODUCT", geometry.outputs["Normal"], geometry.outputs["Incoming"]))
    color = t.node("ShaderNodeCombineXYZ", {"X": index, "Y": depth, "Z": facing})
    emission = t.node("ShaderNodeEmission", {"Color": color, "Strength": 1.0})
    t.connect(emission, t.node("ShaderNodeOutputMaterial").inputs["Surface"])
    return material


def _read_data_exr(path: Path) -> DataPass:
    image = bpy.data.images.load(str(path))
    try:
        image.colorspace_settings.name = "Non-Color"
        width, height = image.size
        pixels = np.empty(width * height * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
    rgba = pixels.reshape(height, width, 4)[::-1]  # Blender stores the bottom row first
    hit = rgba[..., 3] > 0.5
    return DataPass(instance=np.where(hit, np.rint(rgba[..., 0]), 0).astype(np.int32),
                    depth=np.where(hit, rgba[..., 1], 0.0).astype(np.float32),
                    cos_incidence=np.where(hit, rgba[..., 2], 0.0).astype(np.float32))
