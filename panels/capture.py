"""Capture: how cameras are sampled around the built scene, the render preset, and the render folder."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from .base import RebarPanel, StageSettings, draw_props


class RebarSynthCaptureSettings(StageSettings, bpy.types.PropertyGroup):
    sampler: EnumProperty(name="Sampler", default="auto", items=[
        ("auto", "Auto", "Lanes over a flat mat (a slab), an orbit around anything standing"),
        ("orbit", "Orbit", "Rings around the target at set elevations"),
        ("hemisphere", "Hemisphere", "A shell between two distances, evenly spread, with jitter"),
        ("walk", "Walk", "A person with a phone walking around the structure, frames 5-10 cm apart"),
        ("lanes", "Lanes", "A person photographing a mat from above, walking lanes along it")])
    views_auto: BoolProperty(name="Auto Views", default=True,
                             description="As many views as the sampler takes to cover the bars (--views auto): "
                                         "lanes over a wide mat take more; an orbit takes 48")
    views: IntProperty(name="Views", min=1, max=2000, default=48)
    distance_near_m: FloatProperty(name="Nearest", min=0.05, max=50.0, default=0.6, unit="LENGTH")
    distance_far_m: FloatProperty(name="Farthest", min=0.05, max=50.0, default=0.8, unit="LENGTH")
    walk_step_mm: FloatProperty(name="Walk Step (mm)", min=10.0, max=1000.0, default=75.0,
                                description="Path between a walk's frames, as --walk-step-mm")
    walk_loop: BoolProperty(name="Whole Loop", default=False,
                            description="Spread the views evenly round one whole walk (--walk-step-mm loop)")
    resolution_x: IntProperty(name="Width", min=16, max=8192, default=640, subtype="PIXEL")
    resolution_y: IntProperty(name="Height", min=16, max=8192, default=480, subtype="PIXEL")
    preset: EnumProperty(name="Render Preset", default="auto", items=[
        ("auto", "Auto", "Draft, or Standard where the level of detail models ribs"),
        ("draft", "Draft", "4 samples (8 under 640x480), fast denoiser"), ("standard", "Standard", "16 samples, denoised"),
        ("final", "Final", "64 samples, denoised, 8 bounces")])
    render_dir: StringProperty(name="Render Folder", subtype="DIR_PATH", default="//renders/")


class VIEW3D_PT_rebar_synth_capture(RebarPanel, stage="capture"):
    bl_label = "Capture"

    def draw_settings(self, layout, settings):
        draw_props(layout, settings, ("sampler", "views_auto"))
        count = layout.row()
        count.enabled = not settings.views_auto  # shown greyed while Auto Views picks the count
        count.prop(settings, "views")
        draw_props(layout, settings, ("distance_near_m", "distance_far_m"), align=True)
        if settings.sampler == "walk":
            draw_props(layout, settings, ("walk_loop",) if settings.walk_loop else ("walk_loop", "walk_step_mm"))
        draw_props(layout, settings, ("resolution_x", "resolution_y"), align=True)
        layout.prop(settings, "preset")
        layout.operator("rebar_synth.sample_cameras", icon="CAMERA_DATA")
        layout.prop(settings, "render_dir")
        layout.operator("rebar_synth.render_views", icon="RENDER_STILL")
