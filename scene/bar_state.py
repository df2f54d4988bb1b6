"""What a bar object is on screen, and whether the user changed it since it was built.

A bar object is a mesh of centreline vertices with the bar node group's modifier (nodes/bar.py) and
custom properties ``rebar_id``, ``rebar_role``, ``rebar_designation``.  Its *fingerprint* covers what
makes the bar: the vertices in its parent's frame, the modifier's inputs, designation and role.  The
fingerprint taken when it was built is kept on the object (``rebar_built``); a bar whose fingerprint
differs was edited by hand (points moved in Edit Mode, a diameter or rib input changed, ...).
"""

from __future__ import annotations

import hashlib

import bpy
import numpy as np

from ..nodes.bar import BAR_GROUP

MODIFIER = "Rebar Synth Bar"
BUILT = "rebar_built"
BUILT_NAME = "rebar_built_name"  # a duplicate carries its original's name here, not its own
MAX_BAR_ID = 32767  # Blender's object pass index, which renders the instance masks, stops here


def bar_modifier(obj) -> bpy.types.NodesModifier | None:
    for modifier in getattr(obj, "modifiers", ()):
        if modifier.type == "NODES" and modifier.node_group is not None and modifier.node_group.name == BAR_GROUP:
            return modifier
    return None


def is_bar(obj) -> bool:
    return obj.type == "MESH" and "rebar_id" in obj and bar_modifier(obj) is not None


def scene_bars(scene) -> list[bpy.types.Object]:
    """The scene's bar objects, by name."""
    return sorted((o for o in scene.objects if is_bar(o)), key=lambda o: o.name)


def inputs(obj) -> dict:
    """The modifier's inputs by socket name (Diameter, Rib Type, ...), without the material."""
    modifier = bar_modifier(obj)
    out = {}
    for item in modifier.node_group.interface.items_tree:
        if getattr(item, "in_out", None) == "INPUT" and item.socket_type != "NodeSocketGeometry":
            if item.identifier in modifier.keys() and item.socket_type != "NodeSocketMaterial":
                out[item.name] = modifier[item.identifier]
    return out


def set_input(obj, name: str, value) -> None:
    modifier = bar_modifier(obj)
    (item,) = [i for i in modifier.node_group.interface.items_tree
               if getattr(i, "in_out", None) == "INPUT" and i.name == name]
    modifier[item.identifier] = value
    obj.update_tag()


def mesh_data(obj) -> tuple[np.ndarray, list[tuple[int, int]], np.ndarray]:
    """The centreline's vertices in the object's own frame, its edges and each vertex's ``fillet_radius``
    (0 where none); in Edit Mode, what the edit shows now (its mesh holds the data only on leaving)."""
    if obj.mode == "EDIT":
        import bmesh

        edit = bmesh.from_edit_mesh(obj.data)
        edit.verts.index_update()
        layer = edit.verts.layers.float.get("fillet_radius")
        co = np.array([v.co[:] for v in edit.verts], dtype=float).reshape(-1, 3)
        fillet = np.array([v[layer] if layer is not None else 0.0 for v in edit.verts], dtype=np.float32)
        return co, [(e.verts[0].index, e.verts[1].index) for e in edit.edges], fillet
    mesh = obj.data
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    fillet = np.zeros(len(mesh.vertices), dtype=np.float32)
    if "fillet_radius" in mesh.attributes:
        mesh.attributes["fillet_radius"].data.foreach_get("value", fillet)
    return co.reshape(-1, 3), [tuple(e.vertices) for e in mesh.edges], fillet


def fingerprint(obj) -> str:
    co, edges, _ = mesh_data(obj)
    parts = [np.round(co, 7).tobytes(), np.round(np.array(obj.matrix_basis), 7).tobytes(),
             repr(sorted((k, round(float(v), 7)) for k, v in inputs(obj).items())),
             str(obj.get("rebar_designation")), str(obj.get("rebar_role")), repr(edges)]
    return hashlib.sha1(b"|".join(p if isinstance(p, bytes) else p.encode() for p in parts)).hexdigest()


def mark_built(obj) -> None:
    obj[BUILT] = fingerprint(obj)
    obj[BUILT_NAME] = obj.name


def is_duplicate(obj) -> bool:
    """Made by duplicating a built bar (Shift+D copies the custom properties, not the name)."""
    return BUILT_NAME in obj and obj[BUILT_NAME] != obj.name


def is_edited(obj) -> bool:
    """Changed by hand since it was built; a bar the user made (Make Rebar, a duplicate) counts as edited."""
    return BUILT not in obj or is_duplicate(obj) or obj[BUILT] != fingerprint(obj)


def edited_bars(scene) -> list[bpy.types.Object]:
    return [o for o in scene_bars(scene) if is_edited(o)]
