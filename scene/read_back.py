"""The scene on screen as a spec: what the user sees is what a sample is made of.

Every bar object (scene/bar_state.py) becomes one bar per open polyline of its mesh (a joined object
holds several): its centreline is the mesh's vertices in world space (the object's and its parent's
transforms applied, Edit Mode's current state included), its inside bend radii come from the
``fillet_radius`` the viewport fillets with (a vertex added by hand gets the standard minimum), its
diameter and ribs from the modifier's inputs, designation and role from its properties.  Appearance,
lighting and ground are read from the objects and world nodes where the scene has them, else from the
look the scene was made with.  The spec is validated by model/spec.py, the command line's rules.

Ids: a bar keeps its ``rebar_id``; a duplicate (same id as another) or a second polyline of a joined
object gets the next free id, written back onto the object so that the labels name what is on screen.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass

import bpy
import numpy as np

from ..capture import cameras as cam
from ..common.errors import UserError
from ..model import spec as spec_mod
from ..nodes.bar import RIB_TYPE_INDEX
from ..nodes.materials import GROUNDS
from . import bar_state, generators, lighting
from .render import RESOLUTION

RIB_TYPES_BY_INDEX = {index: name for name, index in RIB_TYPE_INDEX.items()}
BAR_APPEARANCE = ("base_color", "metallic", "roughness", "rust", "stain", "texture_offset")


@dataclass
class Problem:
    message: str
    objects: list  # the bar objects it is about, to select


def _look(scene) -> dict:
    """What the scene was made with: a Generate spec, else the generators' look."""
    text = scene.get("rebar_synth_spec")
    return json.loads(text) if text else generators.look(scene)


def polylines(edges: list[tuple[int, int]], n_vertices: int) -> tuple[list[list[int]], str]:
    """The mesh's open polylines as vertex index lists, and what is wrong where one is no polyline."""
    neighbours = [[] for _ in range(n_vertices)]
    for a, b in edges:
        neighbours[a].append(b)
        neighbours[b].append(a)
    seen, lines = set(), []
    for start in range(n_vertices):
        if start in seen or not neighbours[start]:
            continue
        component, stack = set(), [start]
        while stack:
            v = stack.pop()
            if v not in component:
                component.add(v)
                stack.extend(neighbours[v])
        seen |= component
        if any(len(neighbours[v]) > 2 for v in component):
            return [], f"vertex {min(v for v in component if len(neighbours[v]) > 2)} joins 3 or more edges"
        ends = sorted(v for v in component if len(neighbours[v]) == 1)
        if not ends:
            return [], "a closed loop; a bar's centreline has two ends"
        line, previous = [ends[0]], None
        while len(line) < len(component):
            nxt = next(n for n in neighbours[line[-1]] if n != previous)
            previous = line[-1]
            line.append(nxt)
        lines.append(line)
    return lines, ""


def _bar_entries(obj, scene_look: dict) -> tuple[list[dict], str]:
    """The spec bars of one object (no ids yet), or why it has none."""
    local, edges, fillet = bar_state.mesh_data(obj)
    lines, wrong = polylines(edges, len(local))
    if wrong or not lines:
        return [], wrong or "no edges: a bar's centreline is a polyline of 2 or more vertices"
    matrix = np.array(obj.matrix_world)
    world = local @ matrix[:3, :3].T + matrix[:3, 3]
    values = bar_state.inputs(obj)
    # The modifier and the attribute hold single precision: rounded to 0.1 um, a standard value reads as itself.
    diameter_mm = round(values["Diameter"] * 1000, 4)
    radius = diameter_mm / 2000
    role = str(obj.get("rebar_role", "main"))
    rib_type = RIB_TYPES_BY_INDEX.get(int(values["Rib Type"]), "transverse")
    ribs = {"type": rib_type, "height_mm": 0.0 if rib_type == "plain" else round(values["Rib Height"] * 1000, 4),
            "spacing_mm": round(values["Rib Spacing"] * 1000, 4), "angle_deg": round(values["Rib Angle"], 4)}
    look = {key: (list(obj[f"rebar_{key}"]) if key == "base_color" else float(obj[f"rebar_{key}"]))
            for key in BAR_APPEARANCE if f"rebar_{key}" in obj}
    bars = []
    for line in lines:
        default = spec_mod.default_bend_radius_m(diameter_mm, role if role in spec_mod.ROLES else "main")
        radii = [float(fillet[v]) - radius if fillet[v] > radius else default for v in line[1:-1]]
        bar = {"role": role, "designation": str(obj.get("rebar_designation", "")), "diameter_mm": diameter_mm,
               "centerline_m": [[round(float(c), 9) for c in world[v]] for v in line],
               "bend_radius_m": [round(r, 7) for r in radii], "ribs": dict(ribs)}
        if len(look) == len(BAR_APPEARANCE):
            bar["appearance"] = look
        bars.append(bar)
    return bars, ""


def read_scene(scene, assign_ids: bool = True) -> tuple[dict, list, list[Problem]]:
    """(the normalized spec of the scene, the object of each of its bars, the objects that are no bar)."""
    scene.view_layers[0].update()  # world matrices of bars whose parent moved are stale until then
    scene_look = _look(scene)
    entries, unusable = [], []
    for obj in bar_state.scene_bars(scene):
        bars, wrong = _bar_entries(obj, scene_look)
        if wrong:
            unusable.append(Problem(f"'{obj.name}': {wrong}", [obj]))
        entries += [(obj, k, bar) for k, bar in enumerate(bars)]
    # The first claim on an id keeps it: the original before its duplicates, an object's first polyline.
    entries.sort(key=lambda e: (int(e[0]["rebar_id"]), bar_state.is_duplicate(e[0]), e[0].name, e[1]))
    next_id = 1 + max((int(e[0]["rebar_id"]) for e in entries), default=0)
    used, objects, bars = set(), [], []
    for obj, k, bar in entries:
        bar_id = int(obj["rebar_id"])
        if bar_id in used:
            bar_id, next_id = next_id, next_id + 1
            if k == 0 and assign_ids:
                obj["rebar_id"], obj.pass_index = bar_id, bar_id
        used.add(bar_id)
        bars.append({"id": bar_id} | bar)
        objects.append(obj)
    document = {key: scene_look[key] for key in ("seed", "geometry", "markers") if key in scene_look}
    document |= {"layout": {"rule": "custom", "params": {}}, "bars": bars,
                 "appearance": _appearance(scene_look, objects), "lighting": _lighting(scene, scene_look),
                 "ground": _ground(scene, scene_look),
                 "defects": [d for d in scene_look.get("defects", []) if d.get("bar") in used]}
    return spec_mod.normalize(document), objects, unusable


def _appearance(scene_look: dict, objects: list) -> dict:
    out = dict(scene_look["appearance"])
    if objects and "rebar_rust_color" in objects[0]:
        out["rust_color"] = list(objects[0]["rebar_rust_color"])
        out["texture_scale"] = float(objects[0]["rebar_texture_scale"])
    return out


def _lighting(scene, scene_look: dict) -> dict:
    """The look's lighting with what the world nodes and the sun on screen say now."""
    light = dict(scene_look["lighting"])
    world = scene.world
    nodes = world.node_tree.nodes if world is not None and world.node_tree is not None else []
    by_type = {node.bl_idname: node for node in nodes}
    background = by_type.get("ShaderNodeBackground")
    if background is not None and not background.inputs["Strength"].is_linked:
        strength = background.inputs["Strength"].default_value
        light["strength"] = round(strength if light["type"] == "hdri" else strength / 0.3, 6)
    mapping = by_type.get("ShaderNodeMapping")
    if light["type"] == "hdri" and mapping is not None:
        light["rotation_deg"] = round(math.degrees(mapping.inputs["Rotation"].default_value[2]), 6)
    sun = scene.objects.get(lighting.SUN)
    if light["type"] == "sky" and sun is not None:
        light["sun_elevation_deg"] = round(math.degrees(math.pi / 2 - sun.rotation_euler[0]), 6)
        light["sun_azimuth_deg"] = round(math.degrees(sun.rotation_euler[2] - math.pi / 2), 6)
        light["sun_strength"] = round(sun.data.energy, 6)
    return light


def _ground(scene, scene_look: dict) -> dict:
    """The look's ground as the visible ground object says: its Rebar Synth ground material is its type
    (swap the material, the type follows), its size and texture properties."""
    ground = dict(scene_look["ground"])
    types = {name: kind for kind, name in GROUNDS.items()}
    shown = [(o, types[m.name]) for o in scene.objects if o.type == "MESH" and o.visible_get()
             for m in o.data.materials if m is not None and m.name in types]
    if not shown:
        return ground | {"type": "none"}
    obj, ground["type"] = shown[0]
    ground["size_m"] = round(float(max(obj.dimensions[0], obj.dimensions[1])), 6)
    for key in ("texture_scale", "color_jitter", "texture_offset"):
        if f"ground_{key}" in obj:
            ground[key] = float(obj[f"ground_{key}"])
    return ground


def environment_edits(scene) -> list[str]:
    """What of the lighting and ground on screen ("lighting", "ground") differs from the look the scene
    was made with: what building its environment again would lose."""
    if not (scene.get("rebar_synth_spec") or scene.get(generators.LOOK)):
        return []  # nothing made yet, nothing edited
    made = _look(scene)
    shown = {"lighting": _lighting(scene, made), "ground": _ground(scene, made)}
    return [name for name, now in shown.items() if not _same(made[name], now)]


def _same(made: dict, now: dict) -> bool:
    """The values read back are those made, up to the single precision Blender keeps them in."""
    for key, value in now.items():
        was = made.get(key, value)  # a value the look leaves to its default is not an edit
        if isinstance(value, float) and isinstance(was, (int, float)):
            if not math.isclose(value, was, rel_tol=1e-5, abs_tol=1e-4):
                return False
        elif value != was:
            return False
    return True


def _named(message: str, objects: list) -> str:
    """The spec's ``bars[i]`` as the object's name: what a Blender user finds in the outliner."""
    return re.sub(r"bars\[(\d+)\]", lambda m: f"'{objects[int(m[1])].name}'", message)


def problems(scene) -> list[Problem]:
    """Everything the command line would refuse in this scene, each with the bars it is about."""
    document, objects, found = read_scene(scene)
    if not document["bars"]:
        return found + [Problem("the scene has no bars: add a generator or Make Rebar on a curve", [])]
    for message in spec_mod.problems(document):
        indices = [int(i) for i in re.findall(r"bars\[(\d+)\]", message)]
        found.append(Problem(_named(message, objects), [objects[i] for i in dict.fromkeys(indices)]))
    most = bar_state.MAX_BAR_ID
    past = [obj for bar, obj in zip(document["bars"], objects) if bar["id"] > most]
    if past:
        more = f" and {len(past) - 1} more bars" if len(past) > 1 else ""
        found.append(Problem(f"'{past[0].name}'{more}: id past {most}, where Blender's object index (the "
                             f"instance masks) stops; allowed: 1 to {most} (renumber the rebar_id property)", past))
    return found


def scene_spec(scene) -> dict:
    """The scene's spec, checked as the command line checks one; the first problem is a UserError."""
    found = problems(scene)
    if found:
        more = f" (and {len(found) - 1} more)" if len(found) > 1 else ""
        raise UserError(found[0].message + more, field="scene")
    return spec_mod.check(read_scene(scene)[0])


def camera_intrinsics(obj, scene) -> cam.Intrinsics:
    """The camera's own lens, at its own resolution (``rebar_resolution``) or the scene's."""
    data = obj.data
    if data.type != "PERSP":
        raise UserError(f"'{obj.name}' is a {data.type.lower()} camera; allowed: perspective", field="cameras")
    if RESOLUTION in obj:
        width, height = (int(v) for v in obj[RESOLUTION])
    else:
        share = scene.render.resolution_percentage / 100
        width, height = round(scene.render.resolution_x * share), round(scene.render.resolution_y * share)
    fit = data.sensor_fit
    if fit == "AUTO":
        fit = "HORIZONTAL" if width >= height else "VERTICAL_AUTO"
    if fit == "VERTICAL":
        f, scale = data.lens / data.sensor_height * height, height
    elif fit == "VERTICAL_AUTO":
        f, scale = data.lens / data.sensor_width * height, height
    else:
        f, scale = data.lens / data.sensor_width * width, width
    return cam.Intrinsics(width, height, round(f, 6), round(f, 6), round(width / 2 - data.shift_x * scale, 6),
                          round(height / 2 + data.shift_y * scale, 6))


def view_cameras(scene) -> list:
    """The scene's cameras that are views of a sample, by name: all but those disabled in renders."""
    return sorted((o for o in scene.objects if o.type == "CAMERA" and not o.hide_render), key=lambda o: o.name)


def scene_cameras(scene) -> tuple[list[cam.Intrinsics], list[np.ndarray], list[str]]:
    """The scene's cameras (by name): each one's own camera model, OpenCV camera-to-world poses, names."""
    cameras = view_cameras(scene)
    if not cameras:
        raise UserError("the scene has none; press Sample Cameras or add a camera", field="cameras")
    return [camera_intrinsics(c, scene) for c in cameras], camera_poses(cameras), [c.name for c in cameras]


def camera_poses(cameras: list) -> list[np.ndarray]:
    """OpenCV camera-to-world poses of the cameras."""
    poses = []
    for obj in cameras:
        matrix = np.array(obj.matrix_world)
        matrix[:3, :3] /= np.linalg.norm(matrix[:3, :3], axis=0)  # a scaled camera sees as an unscaled one
        poses.append(matrix @ cam.OPENCV_TO_BLENDER)
    return poses
