"""The rebar of a spec as a triangle mesh that CloudCompare, MeshLab, Open3D or Blender open.

Each bar is its nominal tube (true-arc bends sampled within ``MAX_SAGITTA_M``, a ``SIDES``-sided
profile) swept by trimesh.  Which bar a face belongs to travels with the file:
- PLY: one mesh whose faces carry ``bar_id`` and ``semantic`` (the role's class, as in the point labels);
- GLB and OBJ: one named object per bar, ``bar_00001_main``, which those formats keep and every viewer lists.

Coordinates are metres.  PLY and OBJ keep the spec's Z-up frame (neither format has an up axis, and
CloudCompare, MeshLab and Open3D take the file as it is); GLB is turned Y-up, as glTF 2.0 requires, so
that Blender's and three.js's importers stand it upright (formats/scans.py turns it back on reading).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..common.errors import UserError
from ..model.bar_geometry import polyline
from ..model.spec import bar_models
from ..truth.labels import ROLE_CLASS
from .staged import staged_file

SUFFIXES = (".ply", ".glb", ".obj")
# Z-up to glTF's Y-up: the inverse of formats.scans.to_z_up(..., "y"), i.e. (x, y, z) -> (x, z, -y).
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
SIDES = 24  # the profile's chord error is then under 1 % of the radius
MAX_CHORD_M = 0.05
MAX_SAGITTA_M = 1e-4


def bar_name(bar_id: int, role: str) -> str:
    return f"bar_{bar_id:05d}_{role}"


def bar_meshes(spec: dict) -> list[tuple[int, str, object]]:
    """``(bar id, role, trimesh.Trimesh)`` for every bar of a checked spec."""
    import trimesh  # half a second to import (shapely with it): only when a mesh is exported
    from shapely.geometry import Point

    out = []
    for bar in bar_models(spec):
        profile = Point(0.0, 0.0).buffer(bar.radius, quad_segs=SIDES // 4)
        path = polyline(list(bar.pieces), MAX_CHORD_M, MAX_SAGITTA_M)
        out.append((bar.id, bar.role, trimesh.creation.sweep_polygon(profile, path)))
    return out


def write_mesh(spec: dict, path: Path) -> dict:
    """Write the spec's bars to ``path`` (.ply, .glb or .obj); returns the counts for the command's line."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise UserError(f"'{path}' is not a mesh format this writes; allowed: {', '.join(SUFFIXES)}", field="--out")
    meshes = bar_meshes(spec)
    path.parent.mkdir(parents=True, exist_ok=True)
    with staged_file(path, suffix=suffix) as temporary:
        if suffix == ".ply":
            _one_mesh_with_face_labels(meshes).export(temporary, file_type="ply")
        else:
            _one_object_per_bar(meshes, y_up=suffix == ".glb").export(temporary, file_type=suffix[1:])
    return {"bars": len(meshes), "faces": int(sum(len(m.faces) for _, _, m in meshes))}


def _one_object_per_bar(meshes, y_up: bool):
    import trimesh  # see bar_meshes

    scene = trimesh.Scene()
    for bar_id, role, mesh in meshes:
        if y_up:
            mesh.apply_transform(Z_UP_TO_Y_UP)
        scene.add_geometry(mesh, geom_name=bar_name(bar_id, role), node_name=bar_name(bar_id, role))
    return scene


def _one_mesh_with_face_labels(meshes):
    import trimesh  # see bar_meshes

    joined = trimesh.util.concatenate([mesh for _, _, mesh in meshes])
    joined.face_attributes["bar_id"] = np.concatenate(
        [np.full(len(mesh.faces), bar_id, dtype=np.int32) for bar_id, _, mesh in meshes])
    joined.face_attributes["semantic"] = np.concatenate(
        [np.full(len(mesh.faces), ROLE_CLASS[role], dtype=np.int32) for _, role, mesh in meshes])
    return joined
