"""Generators and hand-made bars: add a live generator, turn a curve into a bar, drop a generator's edits."""

from __future__ import annotations

import bpy
from bpy.props import EnumProperty

from ..common.errors import UserError
from ..model import rebar_tables, spec as spec_mod
from ..scene import bar_state, drawn_bars, generators

_KINDS = [("slab", "Slab Mesh", "Two layers of bars on chairs"),
          ("column", "Column Cage", "Main bars inside ties, rectangular or circular"),
          ("beam", "Beam Cage", "Longitudinal bars inside stirrups"),
          ("wall", "Wall", "Two faces of vertical and horizontal bars")]


def _report(operator, message: str, error: bool = False) -> set[str]:
    operator.report({"ERROR" if error else "INFO"}, message)
    return {"CANCELLED"} if error else {"FINISHED"}


class REBAR_OT_add_generator(bpy.types.Operator):
    """Add a rebar generator at the 3D cursor; its parameters rebuild its bars as you change them"""

    bl_idname = "rebar_synth.add_generator"
    bl_label = "Add Rebar Generator"
    bl_options = {"REGISTER", "UNDO"}

    kind: EnumProperty(name="Kind", items=_KINDS)
    shape: EnumProperty(name="Shape", items=[("rectangular", "Rectangular", ""), ("circular", "Circular", "")])

    def execute(self, context):
        params = {"shape": self.shape} if self.kind == "column" else {}
        try:
            obj = generators.add(context.scene, self.kind, tuple(context.scene.cursor.location), **params)
        except UserError as exc:
            return _report(self, str(exc), error=True)
        context.view_layer.update()  # the new objects are selectable only after it
        for other in context.selected_objects:
            other.select_set(False)
        obj.select_set(True)
        context.view_layer.objects.active = obj
        return _report(self, f"{obj.name}: {obj.rebar_generator.status}")


class REBAR_OT_reset_edits(bpy.types.Operator):
    """Drop the hand edits of the active generator's bars (edited bars are rebuilt, deleted ones come back)"""

    bl_idname = "rebar_synth.reset_edits"
    bl_label = "Reset Edits"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return generators.is_generator(context.active_object)

    def invoke(self, context, event):
        edited, deleted = generators.edits_of(context.active_object)
        return context.window_manager.invoke_confirm(
            self, event, title="Reset Edits", confirm_text="Reset",
            message=f"Lose {edited} edited and restore {deleted} deleted bars of {context.active_object.name}?")

    def execute(self, context):
        return _report(self, generators.reset_edits(context.active_object))


def _designations():
    return [(d, d, f"{rebar_tables.BAR_SIZES[d].diameter_mm} mm") for d in rebar_tables.DESIGNATIONS]


class REBAR_OT_make_rebar(bpy.types.Operator):
    """Turn each selected curve or polyline into a bar of this designation and role (the source is hidden)"""

    bl_idname = "rebar_synth.make_rebar"
    bl_label = "Make Rebar"
    bl_options = {"REGISTER", "UNDO"}

    designation: EnumProperty(name="Designation", items=_designations(), default="D13")
    role: EnumProperty(name="Role", items=[(r, r.title(), "") for r in spec_mod.ROLES])

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        sources = [o for o in context.selected_objects if o.type in ("CURVE", "MESH") and not bar_state.is_bar(o)]
        if not sources:
            return _report(self, "Make Rebar: select a curve or a mesh polyline", error=True)
        try:
            made = [drawn_bars.make_rebar(context.scene, o, self.designation, self.role) for o in sources]
        except UserError as exc:
            return _report(self, str(exc), error=True)
        return _report(self, f"{len(made)} bar{'s' if len(made) != 1 else ''}: {', '.join(b.name for b in made)}")


class VIEW3D_MT_rebar_add(bpy.types.Menu):
    """Add > Rebar"""

    bl_idname = "VIEW3D_MT_rebar_add"
    bl_label = "Rebar"

    def draw(self, context):
        layout = self.layout
        layout.operator("rebar_synth.add_generator", text="Slab Mesh", icon="MESH_GRID").kind = "slab"
        column = layout.operator("rebar_synth.add_generator", text="Column Cage (Rectangular)", icon="MESH_CUBE")
        column.kind, column.shape = "column", "rectangular"
        circular = layout.operator("rebar_synth.add_generator", text="Column Cage (Circular)", icon="MESH_CYLINDER")
        circular.kind, circular.shape = "column", "circular"
        layout.operator("rebar_synth.add_generator", text="Beam Cage", icon="MESH_CUBE").kind = "beam"
        layout.operator("rebar_synth.add_generator", text="Wall", icon="MESH_PLANE").kind = "wall"
        layout.separator()
        layout.operator("rebar_synth.make_rebar", icon="CURVE_PATH")


def draw_add_menu(self, context):
    self.layout.menu(VIEW3D_MT_rebar_add.bl_idname, icon="MOD_LATTICE")
