"""The "Rebar" tab in the 3D viewport sidebar: one panel per stage, each file with its stage's properties."""

import bpy

from . import settings
from .capture import VIEW3D_PT_rebar_synth_capture
from .dataset import VIEW3D_PT_rebar_synth_dataset
from .export import VIEW3D_PT_rebar_synth_export
from .generate import VIEW3D_PT_rebar_synth_generate
from .generators import VIEW3D_PT_rebar_synth_generators
from .inspect import VIEW3D_PT_rebar_synth_inspect

PANELS = (VIEW3D_PT_rebar_synth_generators, VIEW3D_PT_rebar_synth_generate, VIEW3D_PT_rebar_synth_capture,
          VIEW3D_PT_rebar_synth_export, VIEW3D_PT_rebar_synth_dataset, VIEW3D_PT_rebar_synth_inspect)


def register():
    settings.register()
    for cls in PANELS:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(PANELS):
        bpy.utils.unregister_class(cls)
    settings.unregister()
