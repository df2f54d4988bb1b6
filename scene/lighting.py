"""World lighting from the spec: an HDRI (rotated, scaled) or a procedural sky with a sun."""

from __future__ import annotations

import math
from pathlib import Path

import bpy

from ..common.errors import UserError
from ..nodes.builder import Tree

WORLD = "Rebar Synth World"
SUN = "Rebar Synth Sun"


def hdri_path(file: str, assets_dir: Path) -> Path:
    """'builtin:<name>' is one of the shipped HDRIs; anything else is a path."""
    path = assets_dir / "hdri" / file.split(":", 1)[1] if file.startswith("builtin:") else Path(file)
    if not path.is_file():
        raise UserError(f"no such HDRI file '{path}'; allowed: an existing .hdr or .exr file or "
                        "builtin:overcast_sky.hdr, builtin:low_sun.hdr", field="lighting.file")
    return path


def apply(light: dict, scene: bpy.types.Scene, collection, assets_dir: Path) -> None:
    world = bpy.data.worlds.get(WORLD) or bpy.data.worlds.new(WORLD)
    if world.node_tree is None:  # before 5.0 node trees exist only after use_nodes
        world.use_nodes = True
    world.node_tree.nodes.clear()
    scene.world = world
    t = Tree(world.node_tree)
    output = t.node("ShaderNodeOutputWorld")
    if light["type"] == "hdri":
        image = bpy.data.images.load(str(hdri_path(light["file"], assets_dir)), check_existing=True)
        if light["file"].startswith("builtin:") and not image.packed_file:
            image.pack()  # a few KB: the saved .blend keeps its light wherever it is opened
        mapping = t.node("ShaderNodeMapping", {"Vector": t.node("ShaderNodeTexCoord").outputs["Generated"],
                                               "Rotation": (0.0, 0.0, math.radians(light["rotation_deg"]))})
        environment = t.node("ShaderNodeTexEnvironment", {"Vector": mapping}, image=image)
        background = t.node("ShaderNodeBackground", {"Color": environment, "Strength": light["strength"]})
    else:
        sky = t.node("ShaderNodeTexSky")
        types = sky.bl_rna.properties["sky_type"].enum_items.keys()
        sky.sky_type = "MULTIPLE_SCATTERING" if "MULTIPLE_SCATTERING" in types else "NISHITA"
        sky.sun_elevation = math.radians(light["sun_elevation_deg"])
        sky.sun_rotation = math.radians(light["sun_azimuth_deg"])
        background = t.node("ShaderNodeBackground", {"Color": sky, "Strength": light["strength"] * 0.3})
        _sun(light, collection)
    t.connect(background, output.inputs["Surface"])


def _sun(light: dict, collection) -> None:
    data = bpy.data.lights.new(SUN, "SUN")
    data.energy = light["sun_strength"]
    data.angle = math.radians(0.53)
    sun = bpy.data.objects.new(SUN, data)
    elevation = math.radians(light["sun_elevation_deg"])
    azimuth = math.radians(light["sun_azimuth_deg"])
    sun.rotation_euler = (math.pi / 2 - elevation, 0.0, azimuth + math.pi / 2)
    collection.objects.link(sun)
