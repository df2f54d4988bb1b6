"""IFC out: a spec's bars as IFC4 IfcReinforcingBar (formats/ifc_read.py reads any IFC's bars back in).

A bar's body is an ``IfcSweptDiskSolid`` of radius d/2 along an
``IfcIndexedPolyCurve``: ``IfcLineIndex`` segments for the straight pieces and
``IfcArcIndex`` (start, middle, end) for the bends.  True arcs keep the spec's
fillets exact, and ifcopenshell 0.9.0 tessellates them (the
``IfcSweptDiskSolidPolygonal`` + ``FilletRadius`` variant failed to).  The exact
role, designation and id travel in the property set ``RebarSynth_Bar``, which
the reader prefers to IFC's own attributes.
"""

from __future__ import annotations

import math
from pathlib import Path

import ifcopenshell
import ifcopenshell.api.aggregate
import ifcopenshell.api.context
import ifcopenshell.api.geometry
import ifcopenshell.api.project
import ifcopenshell.api.pset
import ifcopenshell.api.root
import ifcopenshell.api.spatial
import ifcopenshell.api.type
import ifcopenshell.api.unit
import numpy as np

from .staged import staged_file
from ..model import bar_geometry, rebar_tables
from ..model import spec as spec_mod

PSET_NAME = "RebarSynth_Bar"
# IFC4 IfcReinforcingBarTypeEnum has no chair, splice or distribution bar: those keep
# their exact role in the property set, and the enum says what IFC can.
PREDEFINED_TYPE_OF_ROLE = {
    "main": "MAIN", "distribution": "MAIN", "splice": "MAIN",
    "tie": "LIGATURE", "stirrup": "LIGATURE", "chair": "USERDEFINED",
}
USER_TYPE_OF_ROLE = {"chair": "CHAIR"}  # ObjectType where PredefinedType is USERDEFINED
MERGE_TOLERANCE_M = 1e-7  # points closer than this are one: a bowed bar's arcs meet with no line between


def export_spec(spec: dict, path: str | Path) -> None:
    """Write the spec's bars to an IFC4 file at ``path`` (metres), replacing it only when complete."""
    full = spec_mod.check(spec)
    model, body_context, storey = _new_model()
    bar_models = spec_mod.bar_models(full)
    bars = [_add_bar(model, body_context, bar, bar_model) for bar, bar_model in zip(full["bars"], bar_models)]
    ifcopenshell.api.spatial.assign_container(model, products=bars, relating_structure=storey)
    _assign_bar_types(model, full["bars"], bar_models, bars)
    _write_atomically(model, Path(path))


def _new_model() -> tuple[ifcopenshell.file, ifcopenshell.entity_instance, ifcopenshell.entity_instance]:
    """An IFC4 project in metres with site, building and storey; returns the model, Body context, storey."""
    model = ifcopenshell.api.project.create_file(version="IFC4")
    project = ifcopenshell.api.root.create_entity(model, ifc_class="IfcProject", name="Rebar Synth design")
    units = [ifcopenshell.api.unit.add_si_unit(model, unit_type=kind)
             for kind in ("LENGTHUNIT", "AREAUNIT", "VOLUMEUNIT", "PLANEANGLEUNIT")]
    ifcopenshell.api.unit.assign_unit(model, units=units)
    context = ifcopenshell.api.context.add_context(model, context_type="Model")
    body = ifcopenshell.api.context.add_context(model, context_type="Model", context_identifier="Body",
                                                target_view="MODEL_VIEW", parent=context)
    parent = project
    for ifc_class, name in (("IfcSite", "Site"), ("IfcBuilding", "Building"),
                            ("IfcBuildingStorey", "Storey")):
        element = ifcopenshell.api.root.create_entity(model, ifc_class=ifc_class, name=name)
        ifcopenshell.api.aggregate.assign_object(model, products=[element], relating_object=parent)
        ifcopenshell.api.geometry.edit_object_placement(model, product=element)
        parent = element
    return model, body, parent


def _add_bar(model, body_context, bar: dict, bar_model: spec_mod.BarModel) -> ifcopenshell.entity_instance:
    role = bar["role"]
    element = ifcopenshell.api.root.create_entity(model, ifc_class="IfcReinforcingBar",
                                                  predefined_type=PREDEFINED_TYPE_OF_ROLE[role],
                                                  name=f"Bar {bar['id']}")
    element.Tag = str(bar["id"])
    element.ObjectType = USER_TYPE_OF_ROLE.get(role)
    # Identity placement: the centreline is written in world coordinates, as the spec has it.
    ifcopenshell.api.geometry.edit_object_placement(model, product=element)
    ifcopenshell.api.geometry.assign_representation(model, product=element,
                                                    representation=_body(model, body_context, bar_model))
    pset = ifcopenshell.api.pset.add_pset(model, product=element, name=PSET_NAME)
    ifcopenshell.api.pset.edit_pset(model, pset=pset, properties={
        "BarId": bar["id"], "Role": role, "Designation": bar["designation"]})
    return element


def _body(model, body_context, bar_model: spec_mod.BarModel) -> ifcopenshell.entity_instance:
    points, segments = _directrix_indices(bar_model)
    curve = model.createIfcIndexedPolyCurve(
        model.createIfcCartesianPointList3D(points),
        [model.create_entity("IfcArcIndex" if kind == "arc" else "IfcLineIndex", tuple(indices))
         for kind, indices in segments],
        False)
    solid = model.createIfcSweptDiskSolid(curve, bar_model.radius)
    return model.createIfcShapeRepresentation(body_context, "Body", "AdvancedSweptSolid", [solid])


def _directrix_indices(bar_model: spec_mod.BarModel) -> tuple[list[list[float]], list[tuple[str, list[int]]]]:
    """The filleted centreline as indexed points and ("line" | "arc", 1-based indices) segments.

    A vertex the bar passes straight through stays a point of its straight run, so it
    round-trips as a vertex; a bend becomes one arc through its start, middle and end.
    """
    vertices = bar_model.points
    directions = bar_geometry.unit(np.diff(vertices, axis=0))
    points = _PointList()
    segments: list[tuple[str, list[int]]] = []
    run = [points.add(vertices[0])]
    for k in range(1, len(vertices) - 1):
        bend = _bend_points(vertices[k], directions[k - 1], directions[k], bar_model.centreline_bend_radii[k - 1])
        if bend is None:
            run.append(points.add(vertices[k]))
            continue
        start, middle, end = (points.add(p) for p in bend)
        run.append(start)
        _append_line(segments, run)
        segments.append(("arc", [start, middle, end]))
        run = [end]
    run.append(points.add(vertices[-1]))
    _append_line(segments, run)
    return points.coordinates, segments


def _bend_points(vertex, d_in, d_out, centreline_radius: float) -> tuple | None:
    """Start, middle and end of the arc filleting ``vertex`` (None where the bar runs straight on).

    The same fillet as ``bar_geometry.build_path``, but measured from the vertex rather
    than from the arc's centre, with the turn from atan2 rather than arccos: a gentle
    bow's centre lies hundreds of metres away, and points taken from there lose the
    micrometres of sagitta that fix its radius when the file is read back.
    """
    half_turn = math.atan2(np.linalg.norm(d_out - d_in), np.linalg.norm(d_out + d_in))
    if 2.0 * half_turn < 1e-9:  # build_path's threshold: no arc here either
        return None
    tangent_length = centreline_radius * math.tan(half_turn)
    # The arc's middle lies towards the centre, R / cos(half) - R from the vertex, written cancellation-free.
    sagitta_offset = centreline_radius * 2.0 * math.sin(half_turn / 2.0) ** 2 / math.cos(half_turn)
    return (vertex - d_in * tangent_length,
            vertex + bar_geometry.unit(d_out - d_in) * sagitta_offset,
            vertex + d_out * tangent_length)


def _append_line(segments: list, run: list[int]) -> None:
    indices = [i for n, i in enumerate(run) if n == 0 or i != run[n - 1]]
    if len(indices) > 1:  # a bend that uses its whole segment leaves no straight piece
        segments.append(("line", indices))


class _PointList:
    """1-based indexed points; a point within MERGE_TOLERANCE_M of the last one reuses its index."""

    def __init__(self):
        self.coordinates: list[list[float]] = []

    def add(self, point) -> int:
        point = [float(c) for c in point]
        if self.coordinates and math.dist(point, self.coordinates[-1]) < MERGE_TOLERANCE_M:
            return len(self.coordinates)
        self.coordinates.append(point)
        return len(self.coordinates)


def _assign_bar_types(model, bars: list[dict], bar_models: list, elements: list) -> None:
    """One IfcReinforcingBarType per designation (and diameter and surface, should a spec vary them)."""
    groups: dict[tuple, list[int]] = {}
    for i, bar in enumerate(bars):
        groups.setdefault(_type_key(bar), []).append(i)
    for (designation, diameter_mm, surface), members in groups.items():
        size = rebar_tables.bar_size(designation)
        name = designation if size and size.diameter_mm == diameter_mm else f"{designation} {diameter_mm:g} mm"
        roles = {bars[i]["role"] for i in members}
        # A type states what all its bars share; bars of mixed roles say theirs themselves.
        predefined = {PREDEFINED_TYPE_OF_ROLE[r] for r in roles}
        user_types = {USER_TYPE_OF_ROLE.get(r) for r in roles}
        shared = predefined.pop() if len(predefined) == 1 and len(user_types) == 1 else "NOTDEFINED"
        bar_type = ifcopenshell.api.root.create_entity(model, ifc_class="IfcReinforcingBarType",
                                                       predefined_type=shared, name=name)
        if shared == "USERDEFINED":
            bar_type.ElementType = user_types.pop()
        diameter_m = diameter_mm / 1000.0
        bar_type.NominalDiameter = diameter_m
        bar_type.CrossSectionArea = math.pi * diameter_m ** 2 / 4.0
        bar_type.BarSurface = surface
        lengths = [bar_geometry.path_length(bar_models[i].pieces) for i in members]
        if max(lengths) - min(lengths) < 1e-9:
            bar_type.BarLength = lengths[0]
        ifcopenshell.api.type.assign_type(model, related_objects=[elements[i] for i in members],
                                          relating_type=bar_type)


def _type_key(bar: dict) -> tuple[str, float, str]:
    surface = "PLAIN" if bar["ribs"]["type"] == "plain" else "TEXTURED"
    return bar["designation"], float(bar["diameter_mm"]), surface


def _write_atomically(model: ifcopenshell.file, path: Path) -> None:
    """Write beside ``path`` and rename into place, so a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with staged_file(path) as temporary:
        model.write(str(temporary), format=".ifc")
