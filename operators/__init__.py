"""Thin operators: read the panel's settings, call scene/ and core/, report errors."""

import bpy

from .capture import REBAR_OT_render_views, REBAR_OT_sample_cameras
from .dataset import REBAR_OT_cancel_dataset, REBAR_OT_generate_dataset, cancel_dataset
from .generate import REBAR_OT_generate_scene

CLASSES = (REBAR_OT_generate_scene, REBAR_OT_sample_cameras, REBAR_OT_render_views, REBAR_OT_generate_dataset,
           REBAR_OT_cancel_dataset)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    cancel_dataset()  # no orphan background run after the add-on is gone
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
