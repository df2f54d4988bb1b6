"""Build a Blender scene from a spec: one object per bar, the ground, the light.

Regenerating replaces the previous Rebar Synth collection instead of piling up.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import bpy
import numpy as np

from ..model import lod
from ..model.bar_geometry import fillets
from ..truth.ground_truth import rib_tolerance
from ..model.spec import BarModel, bar_models, dumps
from ..nodes.bar import RIB_TYPE_INDEX, bar_group
from ..nodes.materials import ground_material, steel_material
from .markers import add_markers
from . import bar_state, lighting

COLLECTION = "Rebar Synth"
BARS_COLLECTION = "Rebar Synth Bars"
ENVIRONMENT_COLLECTION = "Rebar Synth Environment"


@dataclass
class BuildResult:
    bar_objects: dict[int, bpy.types.Object] = field(default_factory=dict)
    details: dict[int, lod.Detail] = field(default_factory=dict)
    ground: bpy.types.Object | None = None
    markers: list = field(default_factory=list)


def bar_object_name(bar_id: int) -> str:
    return f"Bar {bar_id:05d}"


def clear() -> None:
    """Remove everything a previous build made (objects, their meshes, the collections)."""
    doomed = []
    for name in (BARS_COLLECTION, ENVIRONMENT_COLLECTION, COLLECTION):
        coll = bpy.data.collections.get(name)
        if coll is None:
            continue
        for obj in coll.objects:
            doomed.append(obj)
            if obj.data is not None:
                doomed.append(obj.data)
        doomed.append(coll)
    if doomed:
        bpy.data.batch_remove(list(dict.fromkeys(doomed)))


def build(spec: dict, *, assets_dir: Path, scene: bpy.types.Scene | None = None,
          progress: Callable[[float], None] | None = None) -> BuildResult:
    """The scene of a validated spec; ``progress`` receives 0..1 as bars are made."""
    scene = scene or bpy.context.scene
    clear()
    root = bpy.data.collections.new(COLLECTION)
    scene.collection.children.link(root)
    bars_coll = bpy.data.collections.new(BARS_COLLECTION)
    env_coll = bpy.data.collections.new(ENVIRONMENT_COLLECTION)
    root.children.link(bars_coll)
    root.children.link(env_coll)

    result = BuildResult()
    geometry = spec["geometry"]
    models = bar_models(spec)
    for k, (bar, model) in enumerate(zip(spec["bars"], models)):
        obj, detail = make_bar(model, bar["appearance"], spec["appearance"], geometry)
        bars_coll.objects.link(obj)
        result.bar_objects[model.id] = obj
        result.details[model.id] = detail
        if progress and (k % 50 == 0 or k == len(models) - 1):
            progress((k + 1) / len(models))
    result.ground = make_ground(spec["ground"], models, env_coll)
    result.markers = add_markers(spec.get("markers", []), env_coll)
    lighting.apply(spec["lighting"], scene, env_coll, assets_dir)
    scene["rebar_synth_spec"] = dumps(spec)  # the .blend carries the spec that made it
    scene["rebar_synth_rib_tolerance_m"] = rib_tolerance(models, geometry["level_of_detail"],
                                                         geometry["target_gsd_mm"] / 1000.0)
    return result


def make_bar(model: BarModel, bar_look: dict, scene_look: dict, geometry: dict) -> tuple[bpy.types.Object, lod.Detail]:
    """One bar object (not linked to a collection), marked as built (scene/bar_state.py)."""
    group = bar_group()
    identifiers = {item.name: item.identifier for item in group.interface.items_tree
                   if getattr(item, "in_out", None) == "INPUT"}
    detail = lod.resolve(geometry["level_of_detail"], geometry["target_gsd_mm"] / 1000.0, model.radius,
                         model.rib_height, model.rib_type)
    obj = _bar_object(model, detail, group, identifiers, steel_material())
    _set_appearance(obj, bar_look, scene_look)
    bar_state.mark_built(obj)
    return obj, detail


def _bar_object(model: BarModel, detail: lod.Detail, group, identifiers, material) -> bpy.types.Object:
    name = bar_object_name(model.id)
    mesh = bpy.data.meshes.new(name)
    n = len(model.points)
    mesh.from_pydata(model.points.tolist(), [(i, i + 1) for i in range(n - 1)], [])
    centre_radii = np.zeros(n)
    counts = np.ones(n, dtype=np.int32)
    bends = model.centreline_bend_radii
    for k, f in enumerate(fillets(model.points, bends)):
        centre_radii[k + 1] = bends[k] if f.turn > 1e-9 else 0.0
        counts[k + 1] = lod.fillet_segments(f.turn, bends[k], detail.bend_sagitta_m)
    mesh.attributes.new("fillet_radius", "FLOAT", "POINT").data.foreach_set("value", centre_radii.astype(np.float32))
    mesh.attributes.new("fillet_count", "INT", "POINT").data.foreach_set("value", counts)
    obj = bpy.data.objects.new(name, mesh)
    obj["rebar_id"] = model.id
    obj["rebar_role"] = model.role
    obj["rebar_designation"] = model.designation
    obj["rebar_level_of_detail"] = detail.level
    obj.pass_index = model.id  # the Object Index pass gives instance masks
    from ..truth.labels import ROLE_CLASS  # scipy: imported on use, not at register time

    obj["category_id"] = ROLE_CLASS[model.role]  # the semantic class, where BlenderProc's segmentation looks
    modifier = obj.modifiers.new(bar_state.MODIFIER, "NODES")
    modifier.node_group = group
    values = {
        "Diameter": 2 * model.radius,
        "Profile Resolution": detail.profile_segments,
        "Ribs": detail.ribs,
        "Rib Type": RIB_TYPE_INDEX[model.rib_type],
        "Rib Height": model.rib_height,
        "Rib Spacing": model.rib_spacing,
        "Rib Angle": model.rib_angle_deg,
        "Rib Ring Resolution": max(detail.rib_ring_segments, 3),
        "Rib Tube Resolution": max(detail.rib_tube_segments, 3),
        "Material": material,
    }
    for key, value in values.items():
        modifier[identifiers[key]] = value
    return obj


def _set_appearance(obj, bar_look: dict, scene_look: dict) -> None:
    obj["rebar_base_color"] = list(bar_look["base_color"])
    obj["rebar_metallic"] = bar_look["metallic"]
    obj["rebar_roughness"] = bar_look["roughness"]
    obj["rebar_rust"] = bar_look["rust"]
    obj["rebar_stain"] = bar_look["stain"]
    obj["rebar_texture_offset"] = bar_look["texture_offset"]
    obj["rebar_rust_color"] = list(scene_look["rust_color"])
    obj["rebar_texture_scale"] = scene_look["texture_scale"]


def make_ground(ground: dict, models: list[BarModel], collection) -> bpy.types.Object | None:
    if ground["type"] == "none":
        return None
    points = np.concatenate([m.points for m in models])
    cx, cy = (points[:, :2].min(0) + points[:, :2].max(0)) / 2
    half = ground.get("size_m", 4.0) / 2
    mesh = bpy.data.meshes.new("Ground")
    mesh.from_pydata([(cx - half, cy - half, 0), (cx + half, cy - half, 0), (cx + half, cy + half, 0),
                      (cx - half, cy + half, 0)], [], [(0, 1, 2, 3)])
    mesh.materials.append(ground_material(ground["type"]))
    obj = bpy.data.objects.new("Ground", mesh)
    obj["ground_texture_scale"] = ground["texture_scale"]
    obj["ground_color_jitter"] = ground["color_jitter"]
    obj["ground_texture_offset"] = ground["texture_offset"]
    collection.objects.link(obj)
    return obj


def evaluated_mesh_arrays(obj: bpy.types.Object, depsgraph=None) -> tuple[np.ndarray, int]:
    """World-space vertices of the evaluated (geometry-nodes) mesh and its face count."""
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        co = np.empty(len(mesh.vertices) * 3)
        mesh.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        matrix = np.array(evaluated.matrix_world)
        world = co @ matrix[:3, :3].T + matrix[:3, 3]
        return world, len(mesh.polygons)
    finally:
        evaluated.to_mesh_clear()
