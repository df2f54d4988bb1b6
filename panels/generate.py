"""Generate: the layout rule and its parameters, or a spec file; seed, level of detail, look, lighting."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from ..model import layouts, rebar_tables
from ..model.spec import DEFAULT_GSD_MM, GROUND_TYPES, LOD_LEVELS, STEEL_FINISHES
from ..operators.generate import LAYOUT_SETTINGS
from .base import RebarPanel, StageSettings, draw_props

_LOD_HELP = {
    "auto": "Ribs and profile detail from the target ground sampling distance",
    "plain": "Nominal cylinders only: the cheapest",
    "coarse": "Ribs with few segments",
    "full": "Ribs with fine segments: the most vertices",
}
_STEEL_HELP = {
    "mixed": "Mill scale, some of it rusting, drawn bar by bar",
    "rusty": "Oxide over most of each bar: matte",
    "bright": "Fresh, shiny steel: it mirrors the sky, which photogrammetry places inside the bar",
}
_DESIGNATIONS = [(d, d, f"{rebar_tables.BAR_SIZES[d].standard}, {rebar_tables.BAR_SIZES[d].diameter_mm} mm")
                 for d in rebar_tables.DESIGNATIONS]


class RebarSynthGenerateSettings(StageSettings, bpy.types.PropertyGroup):
    source: EnumProperty(name="Source", items=[
        ("LAYOUT", "Layout Rule", "Generate a spec from a layout rule and a seed"),
        ("SPEC", "Spec File", "Build the scene of an existing spec.json")], default="LAYOUT")
    spec_path: StringProperty(name="Spec", subtype="FILE_PATH", description="A spec.json to build")
    layout: EnumProperty(name="Layout", items=[(k, k.title(), f"{k.title()} reinforcement") for k in layouts.LAYOUTS])
    seed: IntProperty(name="Seed", min=0, default=0, description="Seed of every random choice")
    params_from_seed: BoolProperty(name="Parameters From Seed", default=True,
                                   description="Draw the layout's parameters from the seed; off: use the values below")
    bars_x: IntProperty(name="Bars Along X", min=2, max=60, default=10)
    bars_y: IntProperty(name="Bars Along Y", min=2, max=60, default=10)
    spacing_x_m: FloatProperty(name="Spacing X", min=0.03, max=1.0, default=0.15, unit="LENGTH")
    spacing_y_m: FloatProperty(name="Spacing Y", min=0.03, max=1.0, default=0.15, unit="LENGTH")
    chairs: BoolProperty(name="Chairs", default=True)
    bow_m: FloatProperty(name="Bending Degree", min=0.0, max=0.1, default=0.005, unit="LENGTH",
                         description="Largest in-plane bow (sagitta) of a bar")
    width_m: FloatProperty(name="Width", min=0.15, max=3.0, default=0.4, unit="LENGTH")
    height_m: FloatProperty(name="Height", min=0.3, max=20.0, default=1.5, unit="LENGTH")
    length_m: FloatProperty(name="Length", min=0.3, max=20.0, default=2.0, unit="LENGTH")
    bars_per_side: IntProperty(name="Bars Per Side", min=2, max=12, default=3)
    tie_spacing_m: FloatProperty(name="Tie Spacing", min=0.05, max=1.0, default=0.15, unit="LENGTH")
    lap_splices: BoolProperty(name="Lap Splices", default=True)
    main_designation: EnumProperty(name="Main Bars", items=_DESIGNATIONS, default="D25")
    level_of_detail: EnumProperty(name="Level of Detail", items=[(k, k.title(), _LOD_HELP[k]) for k in LOD_LEVELS])
    target_gsd_mm: FloatProperty(name="Target GSD (mm/px)", min=0.01, max=100.0, default=DEFAULT_GSD_MM,
                                 description="Millimeters per pixel at the nearest camera")
    ground: EnumProperty(name="Ground", items=[("SEED", "From Seed", "")] +
                         [(g, g.title(), "") for g in GROUND_TYPES], default="SEED")
    lighting: EnumProperty(name="Lighting", items=[("SEED", "From Seed", ""), ("HDRI", "HDRI Folder", ""),
                                                   ("SKY", "Sky and Sun", "")], default="SEED")
    hdri_dir: StringProperty(name="HDRI Folder", subtype="DIR_PATH")
    steel: EnumProperty(name="Steel", items=[(f, f.title(), _STEEL_HELP[f]) for f in STEEL_FINISHES], default="mixed")


class VIEW3D_PT_rebar_synth_generate(RebarPanel, stage="generate"):
    bl_label = "Generate"

    def draw_settings(self, layout, settings):
        layout.prop(settings, "source")
        if settings.source == "SPEC":
            layout.prop(settings, "spec_path")
        else:
            draw_props(layout, settings, ("layout", "seed", "params_from_seed"))
            params = layout.column()
            params.enabled = not settings.params_from_seed
            draw_props(params, settings, LAYOUT_SETTINGS[settings.layout])
            look = ("steel", "ground", "lighting", "hdri_dir") if settings.lighting == "HDRI" else (
                "steel", "ground", "lighting")
            draw_props(layout, settings, look, heading="Look")
        draw_props(layout, settings, ("level_of_detail", "target_gsd_mm"), heading="Detail")
        layout.operator("rebar_synth.generate_scene", icon="MOD_LATTICE")
