"""Calibration targets in the scene: AprilTags (36h11) as textured cards.

The card's texture is capture/apriltag.tag_image, mapped so that image-right
and image-up run along apriltag.tag_frame's first two columns: the same
layout capture/apriltag.tag_corners_world assumes, so the corners the detector
finds are the corners the spec says.  Nearest-pixel sampling keeps the cells'
edges sharp at any distance.
"""

from __future__ import annotations

import math

import bpy
import numpy as np

from ..capture import apriltag

PIXELS_PER_CELL = 32  # sharper than any capture here resolves a 10 cm tag


def add_markers(markers: list[dict], collection) -> list[bpy.types.Object]:
    return [_apriltag_card(marker, collection) for marker in markers if marker["type"] == "apriltag"]


def _apriltag_card(marker: dict, collection) -> bpy.types.Object:
    side = apriltag.texture_side_m(marker["size_m"], apriltag.CARD_QUIET_ZONE_CELLS)
    half = side / 2
    name = f"AprilTag 36h11 {marker['id']}"
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([(-half, -half, 0), (half, -half, 0), (half, half, 0), (-half, half, 0)], [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop, (u, v) in zip(uv.data, ((0, 0), (1, 0), (1, 1), (0, 1))):
        loop.uv = (u, v)
    mesh.materials.append(_tag_material(marker["id"]))
    obj = bpy.data.objects.new(name, mesh)
    frame = apriltag.tag_frame(math.radians(marker["yaw_deg"]), apriltag.marker_normal(marker))
    matrix = np.eye(4)
    matrix[:3, :3] = frame
    matrix[:3, 3] = marker["center_m"]  # exactly where the spec says: its corners are the calibration's truth
    obj.matrix_world = matrix.T.tolist()  # mathutils takes rows
    collection.objects.link(obj)
    return obj


def _tag_material(tag_id: int) -> bpy.types.Material:
    name = f"RebarSynth AprilTag 36h11 {tag_id} v2"
    material = bpy.data.materials.get(name)
    if material is not None:
        return material
    material = bpy.data.materials.new(name)
    if material.node_tree is None:  # before 5.0 node trees exist only after use_nodes
        material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links
    nodes.clear()
    texture = nodes.new("ShaderNodeTexImage")
    texture.image = _tag_image(tag_id)
    texture.interpolation = "Closest"
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Roughness"].default_value = 0.8  # matte paper: no highlight hides the cells
    links.new(texture.outputs["Color"], bsdf.inputs["Base Color"])
    links.new(bsdf.outputs["BSDF"], nodes.new("ShaderNodeOutputMaterial").inputs["Surface"])
    return material


def _tag_image(tag_id: int) -> bpy.types.Image:
    gray = apriltag.tag_image(tag_id, pixels_per_cell=PIXELS_PER_CELL, quiet_zone_cells=apriltag.CARD_QUIET_ZONE_CELLS)
    height, width = gray.shape
    image = bpy.data.images.new(f"RebarSynth AprilTag 36h11 {tag_id}", width, height)
    image.colorspace_settings.name = "sRGB"
    value = gray[::-1].astype(np.float32) / 255.0  # Blender's rows start at the bottom
    rgba = np.dstack([value, value, value, np.ones_like(value)])
    image.pixels.foreach_set(rgba.ravel())
    image.pack()
    return image
