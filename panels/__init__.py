"""The "Rebar" tab in the 3D viewport sidebar, one panel per stage."""

import bpy

from .generate import VIEW3D_PT_rebar_synth_generate

CLASSES = (VIEW3D_PT_rebar_synth_generate,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
