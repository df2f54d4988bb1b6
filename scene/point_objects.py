"""Point clouds in the viewport: one vertex per point, in an object that replaces its earlier self."""

from __future__ import annotations

import bpy
import numpy as np


def kept_indices(count: int, most: int, seed: int = 0) -> np.ndarray:
    """At most ``most`` of ``count`` points, a seeded choice in their order: a viewport cloud stays light."""
    if count <= most:
        return np.arange(count)
    return np.sort(np.random.default_rng(seed).choice(count, most, replace=False))


def point_object(name: str, points: np.ndarray) -> bpy.types.Object:
    """A new object ``name`` (the old one and its mesh removed) with one vertex per point, linked to the
    scene; the caller adds its attributes, then calls ``obj.data.update()``."""
    old = bpy.data.objects.get(name)
    if old is not None:
        mesh = old.data
        bpy.data.objects.remove(old)
        bpy.data.meshes.remove(mesh)
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(points))
    mesh.vertices.foreach_set("co", np.asarray(points, dtype=np.float32).ravel())
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj
