"""Thin operators: read the panel's settings, call scene/ and core/, report errors."""

import bpy

from .generate import REBAR_OT_generate_scene

CLASSES = (REBAR_OT_generate_scene,)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
