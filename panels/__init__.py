"""The "Rebar" tab in the 3D viewport sidebar, one panel per stage."""

import bpy

from .capture import VIEW3D_PT_rebar_synth_capture, VIEW3D_PT_rebar_synth_dataset
from .generate import VIEW3D_PT_rebar_synth_generate
from .inspect import VIEW3D_PT_rebar_synth_inspect

CLASSES = (VIEW3D_PT_rebar_synth_generate, VIEW3D_PT_rebar_synth_capture, VIEW3D_PT_rebar_synth_dataset,
           VIEW3D_PT_rebar_synth_inspect)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
