"""Thin operators: read a stage's settings, call scene/ and the domain, report errors; long jobs in the background."""

import bpy

from . import background
from .capture import REBAR_OT_render_views, REBAR_OT_sample_cameras
from .dataset import REBAR_OT_generate_dataset
from .generate import REBAR_OT_generate_scene
from .inspect import REBAR_OT_inspect_scan

CLASSES = (REBAR_OT_generate_scene, REBAR_OT_sample_cameras, REBAR_OT_render_views, REBAR_OT_generate_dataset,
           REBAR_OT_inspect_scan, background.REBAR_OT_cancel_job)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister():
    background.cancel_all()  # no orphan background run after the add-on is gone
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
