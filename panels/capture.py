"""Capture and Dataset panels of the Rebar tab."""

import bpy


class VIEW3D_PT_rebar_synth_capture(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Rebar"
    bl_label = "Capture"

    def draw(self, context):
        settings = context.scene.rebar_synth
        layout = self.layout
        layout.use_property_split = True
        layout.prop(settings, "sampler")
        layout.prop(settings, "views")
        column = layout.column(align=True)
        column.prop(settings, "distance_near_m")
        column.prop(settings, "distance_far_m")
        column = layout.column(align=True)
        column.prop(settings, "resolution_x")
        column.prop(settings, "resolution_y")
        layout.prop(settings, "preset")
        layout.operator("rebar_synth.sample_cameras", icon="CAMERA_DATA")
        layout.prop(settings, "render_dir")
        layout.operator("rebar_synth.render_views", icon="RENDER_STILL")
        if settings.capture_status:
            layout.label(text=settings.capture_status,
                         icon="ERROR" if settings.capture_status.startswith("Error") else "INFO")


class VIEW3D_PT_rebar_synth_dataset(bpy.types.Panel):
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Rebar"
    bl_label = "Dataset"

    def draw(self, context):
        settings = context.scene.rebar_synth
        layout = self.layout
        layout.use_property_split = True
        layout.prop(settings, "mode")
        if settings.mode == "sfm-mvs":
            layout.prop(settings, "pose_source")
        layout.prop(settings, "count")
        layout.prop(settings, "workers")
        layout.prop(settings, "dataset_dir")
        layout.label(text="Uses the layout and seed of Generate and the camera settings of Capture")
        if settings.dataset_running:
            layout.operator("rebar_synth.cancel_dataset", icon="CANCEL")
        else:
            layout.operator("rebar_synth.generate_dataset", icon="FILE_VOLUME")
        if settings.dataset_status:
            layout.label(text=settings.dataset_status,
                         icon="ERROR" if settings.dataset_status.startswith("Error") else "INFO")
