"""The Scene's settings, ``scene.rebar_synth``: one group per stage, each defined beside its panel."""

import bpy
from bpy.props import PointerProperty

from .capture import RebarSynthCaptureSettings
from .dataset import RebarSynthDatasetSettings
from .export import RebarSynthExportSettings
from .generate import RebarSynthGenerateSettings
from .generators import RebarSynthGenerator
from .inspect import RebarSynthInspectSettings

STAGE_SETTINGS = (RebarSynthGenerateSettings, RebarSynthCaptureSettings, RebarSynthDatasetSettings,
                  RebarSynthInspectSettings, RebarSynthExportSettings)


class RebarSynthSettings(bpy.types.PropertyGroup):
    generate: PointerProperty(type=RebarSynthGenerateSettings)
    capture: PointerProperty(type=RebarSynthCaptureSettings)
    dataset: PointerProperty(type=RebarSynthDatasetSettings)
    inspect: PointerProperty(type=RebarSynthInspectSettings)
    export: PointerProperty(type=RebarSynthExportSettings)


def register():
    for cls in (*STAGE_SETTINGS, RebarSynthSettings):  # a group is registered before the group that points to it
        bpy.utils.register_class(cls)
    bpy.types.Scene.rebar_synth = PointerProperty(type=RebarSynthSettings)
    bpy.utils.register_class(RebarSynthGenerator)
    bpy.types.Object.rebar_generator = PointerProperty(type=RebarSynthGenerator)  # a generator's parameters


def unregister():
    del bpy.types.Object.rebar_generator
    bpy.utils.unregister_class(RebarSynthGenerator)
    del bpy.types.Scene.rebar_synth
    for cls in (RebarSynthSettings, *reversed(STAGE_SETTINGS)):
        bpy.utils.unregister_class(cls)
