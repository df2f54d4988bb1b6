"""Generate panel: layout and its main parameters, seed, level of detail, appearance, lighting."""

import bpy

from ..operators.generate import LAYOUT_SETTINGS


class VIEW3D_PT_rebar_synth_generate(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Rebar"
    bl_label = "Generate"

    def draw(self, context):
        settings = context.scene.rebar_synth
        layout = self.layout
        layout.use_property_split = True
        layout.prop(settings, "source")
        if settings.source == "SPEC":
            layout.prop(settings, "spec_path")
        else:
            layout.prop(settings, "layout")
            layout.prop(settings, "seed")
            layout.prop(settings, "params_from_seed")
            params = layout.column()
            params.enabled = not settings.params_from_seed
            for name in LAYOUT_SETTINGS[settings.layout]:
                params.prop(settings, name)
            box = layout.column(heading="Look")
            box.prop(settings, "ground")
            box.prop(settings, "lighting")
            if settings.lighting == "HDRI":
                box.prop(settings, "hdri_dir")
        detail = layout.column(heading="Detail")
        detail.prop(settings, "level_of_detail")
        detail.prop(settings, "target_gsd_mm")
        layout.operator("rebar_synth.generate_scene", icon="MOD_LATTICE")
        if settings.status:
            layout.label(text=settings.status, icon="ERROR" if settings.status.startswith("Error") else "INFO")
