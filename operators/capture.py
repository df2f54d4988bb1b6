"""Capture: sample cameras around the built scene, then render them (modal: progress, Esc cancels)."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np

from ..capture import cameras as cam, camera_files, render_presets
from ..common.errors import UserError
from ..model.spec import bar_models
from ..scene import bar_state, render
from .stage import ModalOrWait, StageOperator, report_done, report_error


def scene_spec(scene) -> dict:
    """The bars on screen, hand edits and generators included (scene/read_back.py)."""
    from ..scene import read_back  # scipy (collisions): imported on use, not at register time

    if not any(bar_state.is_bar(o) for o in scene.objects):
        raise UserError("this scene has no rebar yet; generate it or add a generator first", field="scene")
    return read_back.scene_spec(scene)


def chosen_sampler(settings, bars) -> str:
    """The panel's sampler; Auto as the command line resolves it, from the bars on screen."""
    return cam.sampler_for(bars) if settings.sampler == "auto" else settings.sampler


def chosen_views(settings) -> int | str:
    """The panel's view count, or auto (as many as cover the bars) while Auto Views is on."""
    return cam.AUTO_VIEWS if settings.views_auto else settings.views


def sample_views(spec: dict, settings) -> tuple[cam.Intrinsics, list[np.ndarray], str, str]:
    """The intrinsics, camera-to-world poses, the sampler that placed them and what they leave uncovered."""
    from ..truth.ground_truth import BarDistance  # scipy: imported on use, not at register time

    bars = bar_models(spec)
    sampler = chosen_sampler(settings, bars)
    capture = cam.CaptureSettings(sampler=sampler, views=chosen_views(settings),
                                  distance_m=(settings.distance_near_m, settings.distance_far_m),
                                  step_m=cam.LOOP if settings.walk_loop else settings.walk_step_mm / 1000).check()
    intrinsics = cam.phone_intrinsics(settings.resolution_x, settings.resolution_y)
    views = cam.sample_for_seed(spec["seed"], bars, BarDistance(bars), intrinsics, capture)
    coverage = cam.views_to_cover(cam.outline_of(bars), intrinsics, capture)
    short = (f"; they cover {coverage['covered_share']:.0%} of {coverage['what']}, {coverage['views_to_cover']} "
             f"views all of it" if coverage and coverage["covered_share"] < 1 else "")
    return intrinsics, [v["camera_to_world_opencv"] for v in views], sampler, short


class REBAR_OT_sample_cameras(StageOperator, stage="capture"):
    """Place camera objects around the rebar with the chosen sampler (visibility-checked)"""

    bl_idname = "rebar_synth.sample_cameras"
    bl_label = "Sample Cameras"

    def invoke(self, context, event):
        """The button asks before it replaces placed cameras moved or changed by hand."""
        changed = render.changed_cameras()
        if not changed:
            return self.execute(context)
        return context.window_manager.invoke_confirm(
            self, event, title="Replace Cameras", confirm_text="Replace",
            message=f"{len(changed)} of the placed cameras were moved or changed by hand; replace them?")

    def run(self, context, settings) -> str:
        from ..truth.ground_truth import rib_tolerance  # scipy: imported on use, not at register time

        spec = scene_spec(context.scene)
        intrinsics, poses, sampler, short = sample_views(spec, settings)
        geometry = spec["geometry"]
        ribs = rib_tolerance(bar_models(spec), geometry["level_of_detail"], geometry["target_gsd_mm"] / 1000)
        chosen = render_presets.resolve(settings.preset, ribs_modelled=ribs > 0)
        render.configure(context.scene, intrinsics, render_presets.preset(chosen, intrinsics.width * intrinsics.height),
                         spec["seed"])
        render.place_cameras(context.scene, intrinsics, poses)
        return f"{len(poses)} cameras placed ({sampler}){short}"


def placed_cameras() -> list:
    collection = bpy.data.collections.get(render.CAMERAS_COLLECTION)
    if collection is None or not collection.objects:
        raise UserError("none placed yet; press Sample Cameras first", field="cameras")
    return sorted(collection.objects, key=lambda o: o.name)


def images_folder(settings) -> Path:
    folder = Path(bpy.path.abspath(settings.render_dir))
    try:
        (folder / "images").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot write to '{folder}' ({exc.strerror})", field="Render Folder") from None
    return folder


def write_cameras(scene, folder: Path, cameras: list) -> None:
    """cameras.json with each camera's own lens and resolution (changed by hand or not) and poses."""
    from ..scene import read_back  # scipy (collisions): imported on use, not at register time

    names = [f"images/{k:04d}.png" for k in range(len(cameras))]
    camera_files.write_cameras_json(folder / "cameras.json", [read_back.camera_intrinsics(c, scene) for c in cameras],
                                    read_back.camera_poses(cameras), names)


class REBAR_OT_render_views(ModalOrWait, bpy.types.Operator):
    """Render every sampled camera to the render folder, with cameras.json; Esc cancels"""

    bl_idname = "rebar_synth.render_views"
    bl_label = "Render Views"

    def execute(self, context):
        from ..scene import read_back  # scipy (collisions): imported on use, not at register time

        settings = context.scene.rebar_synth.capture
        try:
            self.cameras, self.folder = placed_cameras(), images_folder(settings)
            for camera in self.cameras:  # a camera cameras.json cannot describe: refused before rendering
                read_back.camera_intrinsics(camera, context.scene)
        except UserError as exc:
            return report_error(self, settings, str(exc))
        self.rendered = 0
        if self.wait:
            render.render_views(context.scene, self.cameras, self.folder / "images")
            self.rendered = len(self.cameras)
            return self._finish(context)
        return self.start_ticks(context, len(self.cameras), every_s=0.1)

    def modal(self, context, event):
        if event.type == "ESC":
            self.stop_ticks(context)
            context.scene.rebar_synth.capture.status = f"cancelled after {self.rendered} of {len(self.cameras)} views"
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        render.render_views(context.scene, [self.cameras[self.rendered]], self.folder / "images", start=self.rendered)
        self.rendered += 1
        context.window_manager.progress_update(self.rendered)
        context.scene.rebar_synth.capture.status = f"rendered {self.rendered} of {len(self.cameras)}"
        return self._finish(context) if self.rendered == len(self.cameras) else {"RUNNING_MODAL"}

    def _finish(self, context) -> set[str]:
        self.stop_ticks(context)
        write_cameras(context.scene, self.folder, self.cameras)
        return report_done(self, context.scene.rebar_synth.capture, f"{self.rendered} views in {self.folder}")
