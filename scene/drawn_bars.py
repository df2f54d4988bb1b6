"""Make Rebar: a bar along a curve or polyline the user drew, with the designation and role chosen."""

from __future__ import annotations

import bpy
import numpy as np

from ..common.errors import UserError
from ..model import spec as spec_mod
from . import bar_state, generators


def centreline_of(obj) -> np.ndarray:
    """World points a curve or polyline draws: a curve's control points (its bends become standard
    bends), a mesh's vertices in edge order."""
    from .read_back import polylines  # scipy (via the cameras): imported on use, not at register time

    matrix = np.array(obj.matrix_world)
    if obj.type == "CURVE":
        if len(obj.data.splines) != 1:
            raise UserError(f"'{obj.name}' has {len(obj.data.splines)} splines; allowed: one", field="curve")
        spline = obj.data.splines[0]
        if spline.use_cyclic_u:
            raise UserError(f"'{obj.name}' is a closed curve; allowed: an open one (a bar has two ends: "
                            "open it, Alt+C, where the bar laps)", field="curve")
        points = [p.co[:3] for p in (spline.bezier_points if spline.type == "BEZIER" else spline.points)]
        local = np.array(points, dtype=float)
    elif obj.type == "MESH":
        if obj.mode == "EDIT":
            obj.update_from_editmode()
        lines, wrong = polylines([tuple(e.vertices) for e in obj.data.edges], len(obj.data.vertices))
        if wrong or len(lines) != 1:
            raise UserError(f"'{obj.name}' is no single polyline ({wrong or f'{len(lines)} polylines'})",
                            field="polyline")
        local = np.array([obj.data.vertices[v].co[:] for v in lines[0]], dtype=float)
    else:
        raise UserError(f"'{obj.name}' is a {obj.type.lower()}; allowed: a curve or a mesh polyline", field="object")
    return local @ matrix[:3, :3].T + matrix[:3, 3]


def make_rebar(scene, obj, designation: str, role: str) -> bpy.types.Object:
    """A bar along ``obj``'s centreline, beside it in its collection; ``obj`` is hidden, not deleted."""
    from .build import bar_object_name, make_bar  # cv2 (AprilTag cards): imported on use

    bar_id = 1 + max((int(o["rebar_id"]) for o in bar_state.scene_bars(scene)), default=0)
    points = centreline_of(obj)
    document = spec_mod.check({"seed": 0, "bars": [{"id": bar_id, "role": role, "designation": designation,
                                                    "centerline_m": points.tolist()}]})
    look = generators.look(scene)
    (model,) = spec_mod.bar_models(document)
    bar, _ = make_bar(model, document["bars"][0]["appearance"], look["appearance"], look["geometry"])
    bar.name = bar.data.name = bar_object_name(bar_id)
    for collection in obj.users_collection:
        collection.objects.link(bar)
    obj.hide_set(True)
    del bar[bar_state.BUILT]  # made by hand: an edit of its own
    return bar
