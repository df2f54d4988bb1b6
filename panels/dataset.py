"""Dataset: many samples from the Generate and Capture settings, made in a background process."""

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

from .base import RebarPanel, StageSettings, draw_props, draw_run_button


class RebarSynthDatasetSettings(StageSettings, bpy.types.PropertyGroup):
    mode: EnumProperty(name="Mode", default="sfm-mvs", items=[
        ("sfm-mvs", "SfM + MVS", "Photogrammetry on the renders: COLMAP SfM, dense stereo, fusion"),
        ("depth", "Depth", "What the cameras see, with an MVS-like error model"),
        ("mesh", "Mesh", "Uniform samples of the true surfaces (no render)")])
    pose_source: EnumProperty(name="Pose Source", items=[
        ("gt-align", "Camera Centres", "Align the SfM model to the true camera centres"),
        ("apriltag", "AprilTag", "Scale and place the model by an AprilTag beside the bars"),
        ("known", "Exact Poses", "Skip pose estimation: triangulate with the exact poses")])
    count: IntProperty(name="Samples", min=1, max=100000, default=10)
    executor: EnumProperty(name="Run On", items=[
        ("local", "This Computer", "Parallel Blender processes on this computer"),
        ("dask", "Dask Scheduler", "The workers of a running Dask cluster (README: More than one machine)")])
    workers: IntProperty(name="Workers", min=1, max=64, default=1, description="Parallel Blender processes")
    scheduler: StringProperty(name="Scheduler", default="",
                              description="The Dask scheduler's address, e.g. tcp://head:8786; the output folder "
                                          "must be one every worker can write (a shared path)")
    out_dir: StringProperty(name="Output Folder", subtype="DIR_PATH", default="//dataset/")


class VIEW3D_PT_rebar_synth_dataset(RebarPanel, stage="dataset"):
    bl_label = "Dataset"

    def draw_settings(self, layout, settings):
        layout.prop(settings, "mode")
        poses = layout.row()
        poses.enabled = settings.mode == "sfm-mvs"  # only photogrammetry estimates the poses
        poses.prop(settings, "pose_source")
        draw_props(layout, settings, ("count", "executor"))
        here, cluster = layout.column(), layout.column()
        here.enabled, cluster.enabled = settings.executor == "local", settings.executor == "dask"
        here.prop(settings, "workers")
        cluster.prop(settings, "scheduler")
        draw_props(layout, settings, ("out_dir",))
        layout.label(text="Uses the layout and seed of Generate and the camera settings of Capture")
        draw_run_button(layout, "rebar_synth.generate_dataset", self.stage, icon="FILE_VOLUME")
