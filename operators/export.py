"""Validate Scene and Export Labelled Sample: the scene on screen, read back as a spec (scene/read_back.py)."""

from __future__ import annotations

import json
from pathlib import Path

import bpy

from ..common.errors import UserError
from ..formats.staged import write_text
from .background import BackgroundOperator
from .stage import StageOperator

MAX_SHOWN_PROBLEMS = 8


class REBAR_OT_validate_scene(StageOperator, stage="export"):
    """Check the scene's bars with the command line's rules; the offending bars are selected"""

    bl_idname = "rebar_synth.validate_scene"
    bl_label = "Validate Scene"

    def run(self, context, settings) -> str:
        from ..scene import read_back  # scipy (collisions): imported on use, not at register time

        found = read_back.problems(context.scene)
        settings.problems = "\n".join(p.message for p in found[:MAX_SHOWN_PROBLEMS])
        offending = {obj.name: obj for problem in found for obj in problem.objects}
        if found:
            for obj in context.view_layer.objects:
                obj.select_set(obj.name in offending)
            if offending:
                context.view_layer.objects.active = next(iter(offending.values()))
            raise UserError(f"{len(found)} problem{'s' if len(found) != 1 else ''}, "
                            f"{len(offending)} bar{'s' if len(offending) != 1 else ''} selected", field="scene")
        return f"valid: {len(read_back.read_scene(context.scene)[0]['bars'])} bars"


def out_folder(settings) -> Path:
    if not settings.out_dir:
        raise UserError("choose an output folder", field="Sample Folder")
    return Path(bpy.path.abspath(settings.out_dir))


class REBAR_OT_export_labelled_sample(BackgroundOperator, stage="export"):
    """Reconstruct and label the scene on screen with its cameras, in a background process (Esc or Cancel
    stops it); the labelled cloud is then shown"""

    bl_idname = "rebar_synth.export_labelled_sample"
    bl_label = "Export Labelled Sample"
    cancelled_status = "cancelled: nothing was written"

    def command(self, context, progress_file: Path) -> list[str]:
        from ..pipeline import scene_export  # pulls in scipy and cv2: imported on use
        from ..pipeline.capture_plan import check_camera_models
        from ..scene import read_back

        settings = context.scene.rebar_synth.export
        out = self.out = out_folder(settings)  # what finished() shows, whatever the field says by then
        spec = read_back.scene_spec(context.scene)
        intrinsics, poses, names = read_back.scene_cameras(context.scene)
        check_camera_models(intrinsics, names)  # refused here, not in the background run
        settings.problems = ""
        job_file = progress_file.parent / "job.json"
        write_text(job_file, json.dumps(scene_export.job(spec, intrinsics, poses, names)))
        return scene_export.command(job_file, out, settings.mode, settings.pose_source,
                                    context.scene.rebar_synth.capture.preset, progress_file)

    def progress(self, state: dict) -> tuple[float, str]:
        return state["share"], f"{state['stage']} ({state['share']:.0%})"

    def finished(self, context) -> str:
        from ..scene.labelled_cloud import show_sample

        obj, status = show_sample(self.out)
        for area in (context.screen.areas if context.screen else ()):
            if area.type == "VIEW_3D":
                area.spaces.active.shading.color_type = "VERTEX"  # Attribute: the cloud's instance colours
        return status
