"""Capture: sample cameras around the built scene, then render them (modal: progress, Esc cancels)."""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import numpy as np

from ..capture import cameras as cam, camera_files, render_presets
from ..common.errors import UserError
from ..model.spec import bar_models, check


def scene_spec(scene) -> dict:
    text = scene.get("rebar_synth_spec")
    if not text:
        raise UserError("this scene has no rebar yet; generate it first", field="scene")
    return check(json.loads(text))


def sample_views(scene, settings) -> tuple[cam.Intrinsics, list[np.ndarray]]:
    from ..truth.ground_truth import BarDistance  # scipy: imported on use, not at register time

    spec = scene_spec(scene)
    bars = bar_models(spec)
    capture = cam.CaptureSettings(sampler=settings.sampler, views=settings.views,
                                  distance_m=(settings.distance_near_m, settings.distance_far_m)).check()
    intrinsics = cam.phone_intrinsics(settings.resolution_x, settings.resolution_y)
    views = cam.sample_for_seed(spec["seed"], bars, BarDistance(bars), intrinsics, capture)
    return intrinsics, [v["camera_to_world_opencv"] for v in views]


class REBAR_OT_sample_cameras(bpy.types.Operator):
    """Place camera objects around the rebar with the chosen sampler (visibility-checked)"""

    bl_idname = "rebar_synth.sample_cameras"
    bl_label = "Sample Cameras"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        from ..truth.ground_truth import rib_tolerance
        from ..scene import render

        settings = context.scene.rebar_synth
        try:
            intrinsics, poses = sample_views(context.scene, settings)
        except UserError as exc:
            settings.capture_status = f"Error: {exc}"
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        spec = json.loads(context.scene["rebar_synth_spec"])
        geometry = spec["geometry"]
        ribs = rib_tolerance(bar_models(spec), geometry["level_of_detail"], geometry["target_gsd_mm"] / 1000)
        chosen = render_presets.resolve(settings.preset, ribs_modelled=ribs > 0)
        render.configure(context.scene, intrinsics, render_presets.preset(chosen), spec["seed"])
        render.place_cameras(context.scene, intrinsics, poses)
        settings.capture_status = f"{len(poses)} cameras placed ({settings.sampler})"
        return {"FINISHED"}


class REBAR_OT_render_views(bpy.types.Operator):
    """Render every sampled camera to the render folder, with cameras.json; Esc cancels"""

    bl_idname = "rebar_synth.render_views"
    bl_label = "Render Views"

    _timer = None
    _index = 0

    def invoke(self, context, event):
        from ..scene.render import CAMERAS_COLLECTION

        collection = bpy.data.collections.get(CAMERAS_COLLECTION)
        if collection is None or not collection.objects:
            self.report({"ERROR"}, "cameras: none placed yet; press Sample Cameras first")
            return {"CANCELLED"}
        self.cameras = sorted(collection.objects, key=lambda o: o.name)
        self.folder = Path(bpy.path.abspath(context.scene.rebar_synth.render_dir))
        try:
            (self.folder / "images").mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self.report({"ERROR"}, f"Render Folder: cannot write to '{self.folder}' ({exc.strerror})")
            return {"CANCELLED"}
        self._index = 0
        context.window_manager.progress_begin(0, len(self.cameras))
        self._timer = context.window_manager.event_timer_add(0.1, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):  # headless and scripted use: render them all at once
        from ..scene.render import CAMERAS_COLLECTION, render_views

        cameras = sorted(bpy.data.collections[CAMERAS_COLLECTION].objects, key=lambda o: o.name)
        folder = Path(bpy.path.abspath(context.scene.rebar_synth.render_dir))
        render_views(context.scene, cameras, folder / "images")
        self._write_cameras(context, folder, cameras)
        return {"FINISHED"}

    def modal(self, context, event):
        from ..scene.render import render_views

        settings = context.scene.rebar_synth
        if event.type == "ESC":
            return self._finish(context, f"cancelled after {self._index} of {len(self.cameras)} views", {"CANCELLED"})
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        camera = self.cameras[self._index]
        render_views(context.scene, [camera], self.folder / "images", start=self._index)
        self._index += 1
        context.window_manager.progress_update(self._index)
        settings.capture_status = f"rendered {self._index} of {len(self.cameras)}"
        if self._index == len(self.cameras):
            self._write_cameras(context, self.folder, self.cameras)
            return self._finish(context, f"{self._index} views in {self.folder}", {"FINISHED"})
        return {"RUNNING_MODAL"}

    def _write_cameras(self, context, folder, cameras):
        from ..capture.cameras import OPENCV_TO_BLENDER

        scene = context.scene
        intrinsics = cam.phone_intrinsics(scene.render.resolution_x, scene.render.resolution_y)
        poses = [np.array(c.matrix_world) @ OPENCV_TO_BLENDER for c in cameras]
        names = [f"images/{k:04d}.png" for k in range(len(cameras))]
        camera_files.write_cameras_json(folder / "cameras.json", intrinsics, poses, names)

    def _finish(self, context, message, result):
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        context.scene.rebar_synth.capture_status = message
        self.report({"INFO"}, f"Rebar Synth: {message}")
        return result
