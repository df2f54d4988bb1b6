"""Export: validate the scene on screen, then reconstruct and label it with its own cameras."""

import bpy
from bpy.props import EnumProperty, StringProperty

from .base import RebarPanel, StageSettings, draw_props, draw_run_button
from .dataset import RebarSynthDatasetSettings


def _items_of(group, name: str) -> list:
    """The enum items of another settings group's property (its annotation, before registration)."""
    return group.__annotations__[name].keywords["items"]


class RebarSynthExportSettings(StageSettings, bpy.types.PropertyGroup):
    # The same modes and pose sources as the Dataset panel's, one list of each.
    mode: EnumProperty(name="Mode", default="depth", items=_items_of(RebarSynthDatasetSettings, "mode"))
    pose_source: EnumProperty(name="Pose Source", items=_items_of(RebarSynthDatasetSettings, "pose_source"))
    out_dir: StringProperty(name="Sample Folder", subtype="DIR_PATH", default="//sample/")
    problems: StringProperty(name="Problems", default="", options={"SKIP_SAVE"},
                             description="What Validate Scene found, one line each")


def estimate_line(scene) -> str:
    """The export's expected time from the measured per-view costs, for the scene's cameras at the
    resolution the export renders them (their own), or why they cannot be exported."""
    from ..common.errors import UserError
    from ..pipeline.capture_plan import check_camera_models
    from ..pipeline.scene_export import MEASURED_AT_COMMIT, estimated_seconds_of_views
    from ..scene import read_back

    cameras = read_back.view_cameras(scene)
    if not cameras:
        return "No cameras: Sample Cameras (Capture) or add your own"
    settings = scene.rebar_synth
    try:
        models = [read_back.camera_intrinsics(c, scene) for c in cameras]
        check_camera_models(models, [c.name for c in cameras])
    except UserError as exc:
        return f"Error: {exc}"
    sizes = [(k.width, k.height) for k in models]
    seconds = estimated_seconds_of_views(settings.export.mode, sizes, settings.capture.preset,
                                         settings.export.pose_source)
    shown = f"{seconds / 60:.0f} min" if seconds >= 120 else f"{seconds:.1f} s" if seconds < 10 else f"{seconds:.0f} s"
    at = " and ".join(f"{width}x{height}" for width, height in dict.fromkeys(sizes))
    return f"{len(cameras)} views at {at}: about {shown} on 2 cores (costs measured at {MEASURED_AT_COMMIT})"


class VIEW3D_PT_rebar_synth_export(RebarPanel, stage="export"):
    bl_label = "Export"

    def draw_settings(self, layout, settings):
        layout.operator("rebar_synth.validate_scene", icon="CHECKMARK")
        for line in settings.problems.splitlines():
            layout.label(text=line, icon="ERROR")
        layout.prop(settings, "mode")
        poses = layout.row()
        poses.enabled = settings.mode == "sfm-mvs"  # only photogrammetry estimates the poses
        poses.prop(settings, "pose_source")
        draw_props(layout, settings, ("out_dir",))
        layout.label(text=estimate_line(bpy.context.scene), icon="TIME")
        draw_run_button(layout, "rebar_synth.export_labelled_sample", self.stage, icon="EXPORT")
