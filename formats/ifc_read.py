"""IFC in: the bars of any IFC file (IFC2X3 or IFC4) as a design, a spec without scene settings.

Reading inverts the fillet formats/ifc_write.py writes: a bend's corner vertex is where the tangent
lines at its arc's two ends meet, and its inside bend radius is the arc radius less the bar radius.
Using the arc's own tangents (not the neighbouring straight pieces) also recovers bars made of arcs
alone, such as a bowed bar.  The exact role, designation and id come from the property set
``RebarSynth_Bar`` where a file has it; files from other tools fall back on IFC's own attributes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import ifcopenshell
import ifcopenshell.util.element
import ifcopenshell.util.placement
import ifcopenshell.util.unit
import numpy as np

from .ifc_write import PSET_NAME
from ..common.errors import UserError
from ..model import bar_geometry, rebar_tables
from ..model import spec as spec_mod

# A file without our property set: IFC's roles (IFC4 PredefinedType, IFC2X3 BarRole, or a
# USERDEFINED ObjectType) to the closest spec role; the rest are main bars.
ROLE_OF_IFC_TYPE = {
    "MAIN": "main", "LIGATURE": "tie", "RING": "tie", "SHEAR": "stirrup", "PUNCHING": "stirrup",
    "CHAIR": "chair", "SPACEBAR": "chair",
}
SUPPORTED_BODY = ("one IfcSweptDiskSolid along an IfcIndexedPolyCurve, IfcPolyline "
                  "or IfcCompositeCurve of those")


@dataclass(frozen=True)
class _Segment:
    kind: str  # "line" (a polyline of two or more points) or "arc" (start, middle, end)
    points: np.ndarray  # (n, 3)


@dataclass(frozen=True)
class _SweptDisk:
    radius: float  # file units
    segments: list  # _Segment, file units, already in world coordinates
    fillet_radius: float | None  # IfcSweptDiskSolidPolygonal: centreline radius at every polyline corner


def read_design(path: str | Path) -> dict:
    """The bars of an IFC file (IFC2X3 or IFC4) as a design: a spec without scene settings, in metres."""
    path = Path(path)
    model = _open(path)
    elements = sorted(model.by_type("IfcReinforcingBar"), key=lambda e: e.id())
    if not elements:
        raise UserError(f"'{path}' holds no IfcReinforcingBar; a design needs at least one bar")
    scale = ifcopenshell.util.unit.calculate_unit_scale(model)  # file length unit -> metres
    bars = [_read_bar(element, scale) for element in elements]
    _assign_missing_ids(bars)
    return {"schema": spec_mod.SCHEMA, "version": spec_mod.VERSION, "units": "m",
            "source": {"ifc": str(path)}, "bars": bars, "layout": {"rule": "custom", "params": {}}}


def _open(path: Path) -> ifcopenshell.file:
    if not path.exists():
        raise UserError(f"no such file '{path}'")
    if not path.is_file():
        raise UserError(f"'{path}' is not a file; expected an IFC file (.ifc)")
    try:
        return ifcopenshell.open(path, format=_ifc_format(path))
    except Exception as exc:  # the parser raises several unrelated types for a file it cannot read
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(f"'{path}' is not an IFC file ifcopenshell can read ({reason})") from None


def _ifc_format(path: Path) -> str:
    # Any other extension is tried as STEP text, the form nearly every IFC takes.
    return ".ifcZIP" if path.suffix.lower() == ".ifczip" else ".ifc"


def _read_bar(element, scale: float) -> dict:
    label = _bar_label(element)
    disk = _swept_disk(element, label)
    own = ifcopenshell.util.element.get_psets(element).get(PSET_NAME, {})
    bar_type = ifcopenshell.util.element.get_type(element)
    role = own.get("Role") if own.get("Role") in spec_mod.ROLES else _role_from_ifc(element)
    # 1e-6 mm rounding drops the float noise of d/2 written in metres; nothing real is that small.
    diameter_mm = round(2.0 * disk.radius * scale * 1000.0, 6)
    bar_radius_m = diameter_mm / 2000.0
    if disk.fillet_radius is not None:
        corner_radius_m = disk.fillet_radius * scale - bar_radius_m
    else:  # a sharp polyline corner has no radius; a spec bar bends at least by its role's minimum
        corner_radius_m = spec_mod.default_bend_radius_m(diameter_mm, role)
    segments = [_Segment(s.kind, s.points * scale) for s in disk.segments]
    vertices, bend_radii = _polyline(segments, bar_radius_m, corner_radius_m, label)
    bar = {"id": _bar_id(element, own), "role": role,
           "designation": _designation(element, bar_type, own, diameter_mm, scale),
           "diameter_mm": diameter_mm, "centerline_m": vertices.tolist(), "bend_radius_m": bend_radii}
    if _first_attribute("BarSurface", bar_type, element) == "PLAIN":
        bar["ribs"] = {"type": "plain"}  # the rest of the ribs is the spec's default
    return bar


def _bar_label(element) -> str:
    name = element.Name or element.Tag
    return f"IfcReinforcingBar #{element.id()}" + (f" '{name}'" if name else "")


# ---------------------------------------------------------------- body

def _swept_disk(element, label: str) -> _SweptDisk:
    """The bar's one swept disk, its directrix in world coordinates (file units)."""
    representation = _body_representation(element)
    if representation is None:
        raise UserError(f"{label} has no body representation; supported: {SUPPORTED_BODY}")
    placement = np.eye(4)
    if element.ObjectPlacement is not None:
        placement = ifcopenshell.util.placement.get_local_placement(element.ObjectPlacement)
    items = _resolved_items(representation, placement)
    if len(items) != 1 or not items[0][1].is_a("IfcSweptDiskSolid"):
        found = ", ".join(sorted({item.is_a() for _, item in items})) or "nothing"
        raise UserError(f"{label}: body is {found}; supported: {SUPPORTED_BODY}")
    matrix, solid = items[0]
    segments = [_Segment(s.kind, _transform(matrix, s.points)) for s in _curve_segments(solid.Directrix, label)]
    fillet = getattr(solid, "FilletRadius", None) if solid.is_a("IfcSweptDiskSolidPolygonal") else None
    return _SweptDisk(float(solid.Radius), segments, float(fillet) if fillet else None)


def _body_representation(element):
    representations = element.Representation.Representations if element.Representation else ()
    for representation in representations:
        if representation.RepresentationIdentifier == "Body":
            return representation
    # Some exporters leave the identifier out; a lone representation is then the body.
    return representations[0] if len(representations) == 1 else None


def _resolved_items(representation, matrix: np.ndarray) -> list[tuple[np.ndarray, object]]:
    """Geometric items with their full matrices, mapped items (a type's shared shape) unfolded."""
    out = []
    for item in representation.Items:
        if item.is_a("IfcMappedItem"):
            inner = matrix @ ifcopenshell.util.placement.get_mappeditem_transformation(item)
            out.extend(_resolved_items(item.MappingSource.MappedRepresentation, inner))
        else:
            out.append((matrix, item))
    return out


def _transform(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def _curve_segments(curve, label: str) -> list[_Segment]:
    if curve.is_a("IfcIndexedPolyCurve"):
        return _indexed_segments(curve)
    if curve.is_a("IfcPolyline"):
        return [_Segment("line", _points3(p.Coordinates for p in curve.Points))]
    if curve.is_a("IfcCompositeCurve"):
        segments = []
        for part in curve.Segments:
            pieces = _curve_segments(part.ParentCurve, label)
            segments.extend(pieces if part.SameSense else _reversed(pieces))
        return segments
    raise UserError(f"{label}: directrix is {curve.is_a()}; supported: {SUPPORTED_BODY}")


def _indexed_segments(curve) -> list[_Segment]:
    points = _points3(curve.Points.CoordList)
    if not curve.Segments:  # no segments: one polyline through every point
        return [_Segment("line", points)]
    segments = []
    for segment in curve.Segments:
        chosen = points[np.asarray(segment.wrappedValue) - 1]
        kind = "arc" if segment.is_a("IfcArcIndex") and not _collinear(chosen) else "line"
        segments.append(_Segment(kind, chosen))  # IFC: an arc through collinear points is a polyline
    return segments


def _points3(coordinates) -> np.ndarray:
    rows = [list(map(float, c)) + [0.0] * (3 - len(c)) for c in coordinates]  # a 2D curve lies at z = 0
    return np.asarray(rows, dtype=float)


def _reversed(segments: list[_Segment]) -> list[_Segment]:
    return [_Segment(s.kind, s.points[::-1]) for s in reversed(segments)]


def _collinear(points: np.ndarray) -> bool:
    u, v = points[1] - points[0], points[2] - points[0]
    return np.linalg.norm(np.cross(u, v)) <= 1e-12 * max(np.linalg.norm(u) * np.linalg.norm(v), 1e-300)


# ---------------------------------------------------------------- centreline

def _polyline(segments: list[_Segment], bar_radius_m: float, corner_radius_m: float,
              label: str) -> tuple[np.ndarray, list[float]]:
    """The spec centreline (vertices, inside bend radius per interior vertex) of lines and arcs.

    An arc is a filleted vertex; a point inside a polyline, or where two polylines
    meet, is a corner of ``corner_radius_m``; where a line meets an arc is a
    tangent point, not a vertex.
    """
    vertices = [segments[0].points[0]]
    radii: list[float] = []
    previous = None
    for segment in segments:
        if segment.kind == "arc":
            corner, centreline_radius = _arc_corner(segment.points, label)
            vertices.append(corner)
            radii.append(centreline_radius - bar_radius_m)
        else:
            corners = segment.points[:-1] if previous == "line" else segment.points[1:-1]
            vertices.extend(corners)
            radii.extend([corner_radius_m] * len(corners))
        previous = segment.kind
    vertices.append(segments[-1].points[-1])
    return np.asarray(vertices), [float(r) for r in radii]


def _arc_corner(points: np.ndarray, label: str) -> tuple[np.ndarray, float]:
    """The vertex an arc fillets (where its end tangents meet) and the arc's radius.

    Worked in the arc's plane from the chord and the middle point's offset, not from
    the circle's centre: a gentle bow's centre lies hundreds of metres away, and lines
    meeting at a tiny angle would put the vertex micrometres off.  With the chord's
    half length a and the centre a distance k behind the chord, the end tangents meet
    a^2 / k in front of the chord's midpoint and the radius is hypot(k, a).
    """
    start, middle, end = points
    half_chord = np.linalg.norm(end - start) / 2.0
    along = (end - start) / (2.0 * half_chord)
    chord_middle = (start + end) / 2.0
    x = float(np.dot(middle - chord_middle, along))
    bulge = middle - chord_middle - x * along
    q = float(np.linalg.norm(bulge))
    centre_behind = ((half_chord - x) * (half_chord + x) - q * q) / (2.0 * q)
    if centre_behind <= 0.0:  # the tangents at the ends are parallel or diverge
        raise UserError(f"{label}: a bend of 180 degrees or more has no corner vertex; supported: "
                        f"bends of at most {bar_geometry.MAX_TURN_DEG:g} degrees (split a hairpin in two)")
    corner = chord_middle + bulge / q * (half_chord ** 2 / centre_behind)
    return corner, float(math.hypot(centre_behind, half_chord))


# ---------------------------------------------------------------- attributes

def _role_from_ifc(element) -> str:
    kind = ifcopenshell.util.element.get_predefined_type(element)
    if not kind or kind == "NOTDEFINED":
        kind = getattr(element, "BarRole", None)  # IFC2X3 names the role here
        if kind == "USERDEFINED":
            kind = element.ObjectType
    return ROLE_OF_IFC_TYPE.get(str(kind or "").upper(), "main")


def _bar_id(element, own: dict) -> int | None:
    """Our property set's id, else an integer Tag; None leaves it to ``_assign_missing_ids``."""
    for value in (own.get("BarId"), element.Tag):
        try:
            number = int(value)
        except (TypeError, ValueError):
            continue
        if 1 <= number <= 2**31 - 1:
            return number
    return None


def _assign_missing_ids(bars: list[dict]) -> None:
    """Number bars with no id (or a repeated one) 1, 2, ... skipping the ids already taken."""
    taken: set[int] = set()
    for bar in bars:
        if bar["id"] in taken:
            bar["id"] = None
        if bar["id"] is not None:
            taken.add(bar["id"])
    candidate = 1
    for bar in bars:
        if bar["id"] is None:
            while candidate in taken:
                candidate += 1
            bar["id"] = candidate
            taken.add(candidate)


def _designation(element, bar_type, own: dict, diameter_mm: float, scale: float) -> str:
    """Our property set's designation, else a type named like a standard size, else the nearest size."""
    for name in (own.get("Designation"), bar_type.Name if bar_type else None):
        if isinstance(name, str) and rebar_tables.bar_size(name):
            return name
    # IFC4 puts the nominal diameter on the type, IFC2X3 on the bar.
    nominal = _first_attribute("NominalDiameter", bar_type, element)
    nominal_mm = float(nominal) * scale * 1000.0 if nominal else diameter_mm
    return min(rebar_tables.DESIGNATIONS, key=lambda n: abs(rebar_tables.BAR_SIZES[n].diameter_mm - nominal_mm))


def _first_attribute(name: str, *holders):
    """The attribute from the first holder (type, then occurrence) that sets it."""
    for holder in holders:
        value = getattr(holder, name, None) if holder is not None else None
        if value:
            return value
    return None
