"""Generators: the parameters of the active generator object (a slab mesh, column cage, beam cage or wall),
each rebuilding its bars when changed, with its bar count and what it kept of the hand edits."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from ..model import rebar_tables
from ..scene import bar_state, generators

_DESIGNATIONS = [(d, d, f"{rebar_tables.BAR_SIZES[d].standard}, {rebar_tables.BAR_SIZES[d].diameter_mm} mm")
                 for d in rebar_tables.DESIGNATIONS]


def _rebuild(self, context):
    if self.uid and not self.building:
        generators.rebuild(self.id_data)


def _designation(name, default):
    return EnumProperty(name=name, items=_DESIGNATIONS, default=default, update=_rebuild)


def _length(name, low, high, default, **options):
    return FloatProperty(name=name, min=low, max=high, default=default, unit="LENGTH", update=_rebuild, **options)


class RebarSynthGenerator(bpy.types.PropertyGroup):
    """``Object.rebar_generator``: a generator's layout parameters (model/layouts.py checks their ranges)."""

    kind: EnumProperty(name="Kind", items=[(k, k.title(), f"{k.title()} reinforcement") for k in generators.KINDS],
                       update=_rebuild)
    uid: IntProperty(name="Generator Id", default=0, options={"HIDDEN"})
    made_as: StringProperty(default="", options={"HIDDEN"})  # the object's name: a copy has another
    building: BoolProperty(default=False, options={"HIDDEN", "SKIP_SAVE"})
    built_count: IntProperty(default=0, options={"HIDDEN"})
    skipped_slots: StringProperty(default="[]", options={"HIDDEN"})
    status: StringProperty(name="Status", default="")
    seed: IntProperty(name="Seed", min=0, default=0, update=_rebuild,
                      description="Seed of the variation: jitter, bow and rotation of the bars")
    # slab
    bars_x: IntProperty(name="Bars Along X", min=2, max=60, default=6, update=_rebuild)
    bars_y: IntProperty(name="Bars Along Y", min=2, max=60, default=6, update=_rebuild)
    spacing_x_m: _length("Spacing X", 0.03, 1.0, 0.15)
    spacing_y_m: _length("Spacing Y", 0.03, 1.0, 0.15)
    designation_x: _designation("Bars Along X", "D13")
    designation_y: _designation("Bars Along Y", "D13")
    chairs: BoolProperty(name="Chairs", default=True, update=_rebuild)
    bow_m: _length("Bending Degree", 0.0, 0.1, 0.005, description="Largest in-plane bow (sagitta) of a bar")
    cover_m: _length("Cover", 0.0, 0.2, 0.05)
    # column, beam, wall
    shape: EnumProperty(name="Shape", items=[("rectangular", "Rectangular", ""), ("circular", "Circular", "")],
                        update=_rebuild)
    width_m: _length("Width", 0.15, 3.0, 0.4, description="Section size along x (diameter when circular)")
    depth_m: _length("Depth", 0.15, 3.0, 0.4)
    height_m: _length("Height", 0.3, 20.0, 1.5)
    length_m: _length("Length", 0.3, 20.0, 2.0)
    thickness_m: _length("Thickness", 0.1, 1.0, 0.2)
    main_designation: _designation("Main Bars", "D25")
    bars_per_side: IntProperty(name="Bars Per Side", min=2, max=12, default=3, update=_rebuild)
    main_count: IntProperty(name="Main Bars", min=4, max=40, default=8, update=_rebuild)
    tie_designation: _designation("Ties", "D13")
    tie_spacing_m: _length("Tie Spacing", 0.05, 1.0, 0.15)
    hook_angle_deg: EnumProperty(name="Hook Angle", default="135", update=_rebuild,
                                 items=[(str(a), f"{a}°", f"{a}-degree hooks" + (" (seismic)" if a == 135 else ""))
                                        for a in rebar_tables.HOOK_ANGLES_DEG],
                                 description="Bend of the hooks of the rectangular ties and the stirrups")
    lap_splices: BoolProperty(name="Lap Splices", default=True, update=_rebuild)
    bars_across: IntProperty(name="Bars Across", min=2, max=12, default=3, update=_rebuild)
    bars_up: IntProperty(name="Bars Up", min=2, max=12, default=2, update=_rebuild)
    stirrup_designation: _designation("Stirrups", "D10")
    stirrup_spacing_m: _length("Stirrup Spacing", 0.05, 1.0, 0.15)
    vertical_designation: _designation("Vertical Bars", "D13")
    horizontal_designation: _designation("Horizontal Bars", "D13")
    vertical_spacing_m: _length("Vertical Spacing", 0.05, 1.0, 0.2)
    horizontal_spacing_m: _length("Horizontal Spacing", 0.05, 1.0, 0.2)


class VIEW3D_PT_rebar_synth_generators(bpy.types.Panel):
    bl_label = "Generators"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Rebar"
    stage = "generators"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        row = layout.row(align=True)
        for kind in generators.KINDS:
            row.operator("rebar_synth.add_generator", text=kind.title()).kind = kind
        layout.operator("rebar_synth.make_rebar", icon="CURVE_PATH")
        obj = context.active_object
        if obj is not None and bar_state.is_bar(obj):
            edited = bar_state.is_edited(obj)
            layout.label(text=f"{obj.name}: {'edited by hand, kept on rebuild' if edited else 'as generated'}",
                         icon="GREASEPENCIL" if edited else "CHECKMARK")
            obj = obj.parent  # a generator's bar shows its generator
        if not generators.is_generator(obj):
            layout.label(text="Select a generator to edit its parameters")
            return
        props = obj.rebar_generator
        layout.label(text=f"{obj.name}: {len(generators.bars_of(obj))} bars", icon="MOD_LATTICE")
        layout.prop(props, "kind")
        if props.kind == "column":
            layout.prop(props, "shape")
        column = layout.column()
        for name in generators.shown_params(props):
            if name != "shape":
                column.prop(props, name)
        layout.prop(props, "seed")
        edited, deleted = generators.edits_of(obj)
        if edited or deleted:
            layout.operator("rebar_synth.reset_edits", icon="LOOP_BACK")
        if props.status:
            layout.label(text=props.status, icon="ERROR" if props.status.startswith("Error") else "INFO")
