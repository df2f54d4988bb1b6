"""Inspect panel of the Rebar tab: design, scan, tolerances, run; the result is coloured on the scan."""

import bpy


class VIEW3D_PT_rebar_synth_inspect(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Rebar"
    bl_label = "Inspect"

    def draw(self, context):
        settings = context.scene.rebar_synth
        layout = self.layout
        layout.use_property_split = True
        layout.prop(settings, "design_path")
        layout.prop(settings, "scan_path")
        layout.prop(settings, "report_dir")
        column = layout.column(align=True)
        column.prop(settings, "spacing_tolerance_mm")
        column.prop(settings, "spacing_tolerance_ratio")
        column.prop(settings, "tie_tolerance_share")
        if settings.inspect_running:
            layout.operator("rebar_synth.cancel_inspection", icon="CANCEL")
        else:
            layout.operator("rebar_synth.inspect_scan", icon="VIEWZOOM")
        if settings.inspect_status:
            layout.label(text=settings.inspect_status,
                         icon="ERROR" if settings.inspect_status.startswith("Error") else "INFO")
        layout.label(text="Points: green within tolerance, red issue, blue unmatched (Attribute colour)")
