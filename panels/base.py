"""What every panel of the Rebar tab shares: its place in the sidebar, its stage's settings, its status line."""

import bpy
from bpy.props import StringProperty

from ..operators import background
from ..operators.stage import OfStage


class StageSettings:
    """What every stage's PropertyGroup has (Blender registers a mixin's properties with the group)."""

    status: StringProperty(name="Status", default="", description="What the stage's last run did, or its error")


class RebarPanel(OfStage, bpy.types.Panel):
    """A panel of one stage; not registered itself.  A subclass names its stage in its class
    statement and draws that stage's settings in ``draw_settings``; the status line follows."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Rebar"

    def draw(self, context):
        settings = getattr(context.scene.rebar_synth, self.stage)
        self.layout.use_property_split = True
        self.draw_settings(self.layout, settings)
        if settings.status:
            self.layout.label(text=settings.status, icon="ERROR" if settings.status.startswith("Error") else "INFO")

    def draw_settings(self, layout, settings) -> None:
        raise NotImplementedError


def draw_props(layout, data, names, **column_options) -> None:
    """One column of ``data``'s properties ``names``, in that order."""
    column = layout.column(**column_options)
    for name in names:
        column.prop(data, name)


def draw_run_button(layout, idname: str, stage: str, icon: str) -> None:
    """The button that starts the stage's background run, or while that run goes, the one that cancels it."""
    if background.is_running(stage):
        layout.operator("rebar_synth.cancel_job", icon="CANCEL").job = stage
    else:
        layout.operator(idname, icon=icon)
