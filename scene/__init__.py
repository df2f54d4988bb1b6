"""Blender adapters: the only non-UI code that touches bpy."""
