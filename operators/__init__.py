"""Thin operators: read the panel's settings, call scene/ and core/, report errors."""

import bpy

from .capture import REBAR_OT_render_views, REBAR_OT_sample_cameras
from .dataset import REBAR_OT_cancel_dataset, REBAR_OT_generate_dataset, cancel_dataset
from .generate import REBAR_OT_generate_scene
from .inspect import REBAR_OT_cancel_inspection, REBAR_OT_inspect_scan, cancel_inspection

CLASSES = (REBAR_OT_generate_scene, REBAR_OT_sample_cameras, REBAR_OT_render_views, REBAR_OT_generate_dataset,
           REBAR_OT_cancel_dataset, REBAR_OT_inspect_scan, REBAR_OT_cancel_inspection)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    cancel_dataset()  # no orphan background run after the add-on is gone
    cancel_inspection()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
