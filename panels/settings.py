"""The Scene's settings, ``scene.rebar_synth``: one group per stage, each defined beside its panel."""

import bpy
from bpy.props import PointerProperty

from .capture import RebarSynthCaptureSettings
from .dataset import RebarSynthDatasetSettings
from .generate import RebarSynthGenerateSettings
from .inspect import RebarSynthInspectSettings

STAGE_SETTINGS = (RebarSynthGenerateSettings, RebarSynthCaptureSettings, RebarSynthDatasetSettings,
                  RebarSynthInspectSettings)


class RebarSynthSettings(bpy.types.PropertyGroup):
    generate: PointerProperty(type=RebarSynthGenerateSettings)
    capture: PointerProperty(type=RebarSynthCaptureSettings)
    dataset: PointerProperty(type=RebarSynthDatasetSettings)
    inspect: PointerProperty(type=RebarSynthInspectSettings)


def register():
    for cls in (*STAGE_SETTINGS, RebarSynthSettings):  # a group is registered before the group that points to it
        bpy.utils.register_class(cls)
    bpy.types.Scene.rebar_synth = PointerProperty(type=RebarSynthSettings)


def unregister():
    del bpy.types.Scene.rebar_synth
    for cls in (RebarSynthSettings, *reversed(STAGE_SETTINGS)):
        bpy.utils.unregister_class(cls)
