"""Rebar Synth: labelled synthetic rebar scenes in Blender.

Register and unregister only.  Blender imports this package as
``bl_ext.<repo>.rebar_synth``; the command line imports it as ``rebar_synth``.
Nothing heavy is imported until ``register`` runs.
"""


def register():
    from . import operators, panels  # bpy and the UI: imported at register time, not by the command line

    operators.register()
    panels.register()


def unregister():
    from . import operators, panels  # imported at register time, as above

    panels.unregister()
    operators.unregister()
