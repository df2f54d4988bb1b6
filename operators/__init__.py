"""Thin operators: read a stage's settings, call scene/ and the domain, report errors; long jobs in the background."""

import bpy

from . import background
from .capture import REBAR_OT_render_views, REBAR_OT_sample_cameras
from .dataset import REBAR_OT_generate_dataset
from .export import REBAR_OT_export_labelled_sample, REBAR_OT_validate_scene
from .generate import REBAR_OT_generate_scene
from .generators import (REBAR_OT_add_generator, REBAR_OT_make_rebar, REBAR_OT_reset_edits, VIEW3D_MT_rebar_add,
                         draw_add_menu)
from .inspect import REBAR_OT_inspect_scan

CLASSES = (REBAR_OT_generate_scene, REBAR_OT_sample_cameras, REBAR_OT_render_views, REBAR_OT_generate_dataset,
           REBAR_OT_inspect_scan, background.REBAR_OT_cancel_job, REBAR_OT_add_generator, REBAR_OT_reset_edits,
           REBAR_OT_make_rebar, REBAR_OT_validate_scene, REBAR_OT_export_labelled_sample, VIEW3D_MT_rebar_add)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_add.append(draw_add_menu)  # Add > Rebar


def unregister():
    background.cancel_all()  # no orphan background run after the add-on is gone
    bpy.types.VIEW3D_MT_add.remove(draw_add_menu)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
