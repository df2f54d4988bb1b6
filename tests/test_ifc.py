"""IFC export and import of bar designs, on real files."""

from __future__ import annotations

import math

import ifcopenshell
import ifcopenshell.geom
import ifcopenshell.guid
import ifcopenshell.util.element
import ifcopenshell.util.unit
import numpy as np
import pytest

from rebar_synth.model import bar_geometry, layouts, spec
from rebar_synth.formats import ifc_read, ifc_write
from rebar_synth.common.errors import UserError

TOLERANCE_M = 1e-4  # 0.1 mm


def as_spec(design: dict) -> dict:
    """The design less what a spec has no field for (its provenance)."""
    return {k: v for k, v in design.items() if k in spec.TOP_LEVEL_FIELDS}


def interior_radii(bar: dict) -> list[float]:
    n_inner = len(bar["centerline_m"]) - 2
    radii = bar["bend_radius_m"]
    return list(radii) if isinstance(radii, list) else [radii] * n_inner


def round_trip_errors(original: dict, design: dict) -> tuple[float, float]:
    """Largest vertex and bend-radius differences; asserts everything else is kept exactly."""
    assert len(design["bars"]) == len(original["bars"])
    worst_vertex = worst_radius = 0.0
    for before, after in zip(original["bars"], design["bars"]):
        for key in ("id", "role", "designation", "diameter_mm"):
            assert after[key] == before[key], (before["id"], key)
        a, b = np.asarray(before["centerline_m"]), np.asarray(after["centerline_m"])
        assert a.shape == b.shape, before["id"]
        worst_vertex = max(worst_vertex, float(np.abs(a - b).max()))
        if len(a) > 2:
            diff = np.abs(np.asarray(interior_radii(before)) - np.asarray(after["bend_radius_m"]))
            worst_radius = max(worst_radius, float(diff.max()))
    return worst_vertex, worst_radius


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """export(layout) -> (checked spec, IFC path), each layout written once per module."""
    done: dict[str, tuple[dict, object]] = {}

    def export(layout: str):
        if layout not in done:
            original = spec.check(layouts.make_spec(layout, 0))
            path = tmp_path_factory.mktemp(layout) / f"{layout}.ifc"
            ifc_write.export_spec(original, path)
            done[layout] = original, path
        return done[layout]
    return export


@pytest.fixture
def column(exported):
    return exported("column")


# ---------------------------------------------------------------- round trip

@pytest.mark.parametrize("layout", ["slab", "column"])
def test_round_trip_keeps_bars(exported, layout):
    original, path = exported(layout)
    design = ifc_read.read_design(path)

    vertex_error, radius_error = round_trip_errors(original, design)
    assert vertex_error < TOLERANCE_M
    assert radius_error < TOLERANCE_M
    assert design["source"] == {"ifc": str(path)}
    assert design["units"] == "m" and design["layout"] == {"rule": "custom", "params": {}}
    spec.check(as_spec(design))
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary file left behind


def test_column_has_bent_ties_and_splices(column):
    original, _ = column
    roles = {bar["role"] for bar in original["bars"]}
    assert {"tie", "splice", "main"} <= roles
    assert any(len(bar["centerline_m"]) > 4 for bar in original["bars"] if bar["role"] == "tie")



def bow_of_arcs(inside_radius_m: float, turn: float, bends: int) -> dict:
    """A bar bowed into one circle: every segment is used up by the bends at its ends,
    so the directrix is arcs alone, with no straight piece between or at the ends."""
    radius = inside_radius_m + 0.00953 / 2
    angles = np.concatenate([[0.0], (np.arange(1, bends + 1) - 0.5) * turn, [bends * turn]])
    reach = np.concatenate([[radius], np.full(bends, radius / math.cos(turn / 2)), [radius]])
    points = np.stack([reach * np.sin(angles), radius - reach * np.cos(angles), np.full(bends + 2, 0.05)], axis=1)
    return {"bars": [{"id": 3, "role": "main", "designation": "D10", "centerline_m": points.tolist(),
                      "bend_radius_m": inside_radius_m}]}


def test_bow_of_arcs_alone_round_trips(tmp_path):
    original = spec.check(bow_of_arcs(5.0, 0.1, 4))
    path = tmp_path / "bow.ifc"
    ifc_write.export_spec(original, path)
    model = ifcopenshell.open(path)  # entities live only as long as their file
    (element,) = model.by_type("IfcReinforcingBar")
    segments = element.Representation.Representations[0].Items[0].Directrix.Segments
    assert [s.is_a() for s in segments] == ["IfcArcIndex"] * 4

    design = ifc_read.read_design(path)
    vertex_error, radius_error = round_trip_errors(original, design)
    assert vertex_error < TOLERANCE_M and radius_error < TOLERANCE_M
    spec.check(as_spec(design))  # the recovered bends still fit their segments

def test_written_file_is_typed_swept_disks_on_arcs(column):
    original, path = column
    model = ifcopenshell.open(path)
    assert model.schema == "IFC4"
    assert ifcopenshell.util.unit.calculate_unit_scale(model) == 1.0
    elements = model.by_type("IfcReinforcingBar")
    assert len(elements) == len(original["bars"])
    by_tag = {e.Tag: e for e in elements}
    for bar in original["bars"]:
        element = by_tag[str(bar["id"])]
        bar_type = ifcopenshell.util.element.get_type(element)
        assert bar_type.is_a("IfcReinforcingBarType") and bar_type.Name == bar["designation"]
        assert bar_type.NominalDiameter == pytest.approx(bar["diameter_mm"] / 1000.0, abs=1e-12)
        assert bar_type.BarSurface == "TEXTURED"
        psets = ifcopenshell.util.element.get_psets(element)
        assert psets["RebarSynth_Bar"]["Role"] == bar["role"]
        (representation,) = element.Representation.Representations
        assert (representation.RepresentationIdentifier, representation.RepresentationType) == (
            "Body", "AdvancedSweptSolid")
        (solid,) = representation.Items
        assert solid.is_a("IfcSweptDiskSolid")
        assert solid.Radius == pytest.approx(bar["diameter_mm"] / 2000.0, abs=1e-12)
        assert solid.Directrix.is_a("IfcIndexedPolyCurve")
        arcs = [s for s in solid.Directrix.Segments if s.is_a("IfcArcIndex")]
        assert len(arcs) == len(bar["centerline_m"]) - 2  # every interior vertex of a column bar bends
    predefined = {ifcopenshell.util.element.get_predefined_type(e) for e in elements}
    assert predefined == {"MAIN", "LIGATURE"}


def test_chairs_are_user_defined(exported):
    original, path = exported("slab")
    model = ifcopenshell.open(path)
    chair_ids = {str(b["id"]) for b in original["bars"] if b["role"] == "chair"}
    assert chair_ids
    for element in model.by_type("IfcReinforcingBar"):
        expected = "CHAIR" if element.Tag in chair_ids else "MAIN"
        assert ifcopenshell.util.element.get_predefined_type(element) == expected


def test_bent_bar_tessellates_to_its_tube(column):
    original, path = column
    model = ifcopenshell.open(path)
    tie = next(bar for bar in original["bars"] if bar["role"] == "tie")
    element = next(e for e in model.by_type("IfcReinforcingBar") if e.Tag == str(tie["id"]))
    settings = ifcopenshell.geom.settings()
    settings.set("use-world-coords", True)
    shape = ifcopenshell.geom.create_shape(settings, element)
    verts = np.asarray(shape.geometry.verts).reshape(-1, 3)
    (model_bar,) = [m for m in spec.bar_models(original) if m.id == tie["id"]]
    lo, hi = bar_geometry.tube_bounds(list(model_bar.pieces), model_bar.radius)
    assert len(shape.geometry.faces) > 0
    np.testing.assert_allclose(verts.min(0), lo, atol=5e-4)  # tessellation chords stay within 0.5 mm
    np.testing.assert_allclose(verts.max(0), hi, atol=5e-4)


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "design.ifc"
    path.write_text("old contents")

    def half_write(model, target, format=None):
        with open(target, "w") as handle:
            handle.write("ISO-10303-21;\nHEADER;")
        raise OSError("disk full")

    monkeypatch.setattr(ifcopenshell.file, "write", half_write)
    with pytest.raises(OSError, match="disk full"):
        ifc_write.export_spec(spec.check(layouts.make_spec("column", 0)), path)
    assert path.read_text() == "old contents"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


# ---------------------------------------------------------------- files from other tools

def foreign_model(schema: str) -> ifcopenshell.file:
    """A bare project in millimetres, as another tool might write it (no property set of ours)."""
    model = ifcopenshell.file(schema=schema)
    origin = model.createIfcAxis2Placement3D(model.createIfcCartesianPoint((0.0, 0.0, 0.0)))
    context = model.createIfcGeometricRepresentationContext(None, "Model", 3, 1e-5, origin)
    millimetre = model.createIfcSIUnit(None, "LENGTHUNIT", "MILLI", "METRE")
    model.createIfcProject(ifcopenshell.guid.new(), None, "Other tool", None, None, None, None,
                           [context], model.createIfcUnitAssignment([millimetre]))
    return model


def add_foreign_bar(model, directrix, radius_mm: float, placement, **attributes):
    context = model.by_type("IfcGeometricRepresentationContext")[0]
    solid = model.createIfcSweptDiskSolid(directrix, radius_mm, None, None, None)
    body = model.createIfcShapeRepresentation(context, "Body", "AdvancedSweptSolid", [solid])
    return model.create_entity("IfcReinforcingBar", GlobalId=ifcopenshell.guid.new(),
                               ObjectPlacement=placement,
                               Representation=model.createIfcProductDefinitionShape(None, None, [body]),
                               **attributes)


def placement_rotated_and_moved(model, location_mm):
    """Local x along world y, local y along world -x (90 degrees about z), at location_mm."""
    axes = model.createIfcAxis2Placement3D(model.createIfcCartesianPoint(location_mm),
                                           model.createIfcDirection((0.0, 0.0, 1.0)),
                                           model.createIfcDirection((0.0, 1.0, 0.0)))
    return model.createIfcLocalPlacement(None, axes)


def test_millimetre_file_with_placed_bar_reads_in_metres(tmp_path):
    # An L bar in local millimetres: corner (500, 0, 0), inside bend radius 60 mm, 16 mm bar.
    corner, inside, radius = np.array([500.0, 0.0, 0.0]), 60.0, 8.0
    centreline_radius = inside + radius
    start_tangent, end_tangent = corner - [centreline_radius, 0, 0], corner + [0, centreline_radius, 0]
    centre = np.array([corner[0] - centreline_radius, centreline_radius, 0.0])
    middle = centre + centreline_radius * bar_geometry.unit(corner - centre)
    model = foreign_model("IFC4")
    points = model.createIfcCartesianPointList3D(
        [[0.0, 0.0, 0.0], start_tangent.tolist(), middle.tolist(), end_tangent.tolist(), [500.0, 300.0, 0.0]])
    directrix = model.createIfcIndexedPolyCurve(points, [
        model.createIfcLineIndex((1, 2)), model.createIfcArcIndex((2, 3, 4)), model.createIfcLineIndex((4, 5))],
        False)
    add_foreign_bar(model, directrix, radius, placement_rotated_and_moved(model, (1000.0, 2000.0, 500.0)),
                    Name="L bar", Tag="7", NominalDiameter=16.0, PredefinedType="LIGATURE")
    path = tmp_path / "mm.ifc"
    model.write(str(path))

    (bar,) = ifc_read.read_design(path)["bars"]
    assert (bar["id"], bar["role"], bar["diameter_mm"]) == (7, "tie", 16.0)
    assert bar["designation"] in ("#5", "D16")  # the standard sizes nearest 16 mm (15.9 mm)
    np.testing.assert_allclose(bar["centerline_m"], [[1.0, 2.0, 0.5], [1.0, 2.5, 0.5], [0.7, 2.5, 0.5]],
                               atol=1e-9)
    np.testing.assert_allclose(bar["bend_radius_m"], [0.060], atol=1e-9)


def test_ifc2x3_polyline_bar_gets_its_role_minimum_bend(tmp_path):
    model = foreign_model("IFC2X3")
    directrix = model.createIfcPolyline([model.createIfcCartesianPoint(p) for p in
                                         ((0.0, 0.0, 0.0), (400.0, 0.0, 0.0), (400.0, 0.0, 300.0))])
    origin = model.createIfcLocalPlacement(None, model.createIfcAxis2Placement3D(
        model.createIfcCartesianPoint((0.0, 0.0, 0.0))))
    add_foreign_bar(model, directrix, 6.0, origin, Name="no tag", NominalDiameter=12.0,
                    CrossSectionArea=113.1, BarRole="LIGATURE")
    path = tmp_path / "old.ifc"
    model.write(str(path))

    design = ifc_read.read_design(path)
    (bar,) = design["bars"]
    assert (bar["id"], bar["role"], bar["diameter_mm"]) == (1, "tie", 12.0)
    np.testing.assert_allclose(bar["centerline_m"], [[0, 0, 0], [0.4, 0, 0], [0.4, 0, 0.3]], atol=1e-12)
    # A polyline corner has no radius: the tie minimum, 4 bar diameters inside diameter.
    assert bar["bend_radius_m"] == [pytest.approx(0.024)]
    spec.check(as_spec(design))


# ---------------------------------------------------------------- errors

def test_file_without_bars_is_refused(tmp_path):
    path = tmp_path / "x.ifc"
    foreign_model("IFC4").write(str(path))
    with pytest.raises(UserError) as caught:
        ifc_read.read_design(path)
    assert str(caught.value) == f"'{path}' holds no IfcReinforcingBar; a design needs at least one bar"


def test_non_ifc_file_is_refused(tmp_path):
    path = tmp_path / "notes.ifc"
    path.write_text("not a model\n")
    with pytest.raises(UserError, match=r"'.*notes\.ifc' is not an IFC file ifcopenshell can read"):
        ifc_read.read_design(path)


def test_missing_file_is_refused(tmp_path):
    path = tmp_path / "absent.ifc"
    with pytest.raises(UserError) as caught:
        ifc_read.read_design(path)
    assert str(caught.value) == f"no such file '{path}'"


def test_bar_that_is_not_a_swept_disk_is_named(tmp_path):
    model = foreign_model("IFC4")
    context = model.by_type("IfcGeometricRepresentationContext")[0]
    profile = model.createIfcCircleProfileDef("AREA", None, None, 8.0)
    solid = model.createIfcExtrudedAreaSolid(profile, None, model.createIfcDirection((0.0, 0.0, 1.0)), 1000.0)
    body = model.createIfcShapeRepresentation(context, "Body", "SweptSolid", [solid])
    element = model.create_entity("IfcReinforcingBar", GlobalId=ifcopenshell.guid.new(), Name="B1",
                                  Representation=model.createIfcProductDefinitionShape(None, None, [body]))
    path = tmp_path / "extruded.ifc"
    model.write(str(path))
    with pytest.raises(UserError) as caught:
        ifc_read.read_design(path)
    message = str(caught.value)
    assert f"IfcReinforcingBar #{element.id()} 'B1'" in message
    assert "body is IfcExtrudedAreaSolid; supported: one IfcSweptDiskSolid" in message
    assert "\n" not in message


def test_invalid_spec_is_not_exported(tmp_path):
    bad = spec.check(layouts.make_spec("column", 0))
    bad["bars"][0]["designation"] = "D99"
    with pytest.raises(UserError, match="designation"):
        ifc_write.export_spec(bad, tmp_path / "bad.ifc")
    assert not any(tmp_path.iterdir())



def test_plain_bars_keep_their_surface(tmp_path, valid_spec):
    valid_spec["bars"][0]["ribs"] = {"type": "plain"}
    original = spec.check(valid_spec)
    path = tmp_path / "plain.ifc"
    ifc_write.export_spec(original, path)
    model = ifcopenshell.open(path)  # entities live only as long as their file
    surfaces = {e.Tag: ifcopenshell.util.element.get_type(e).BarSurface for e in model.by_type("IfcReinforcingBar")}
    assert surfaces == {"1": "PLAIN", "2": "TEXTURED", "3": "TEXTURED"}
    design = ifc_read.read_design(path)
    assert [b.get("ribs", {}).get("type") for b in design["bars"]] == ["plain", None, None]
    assert spec.check(as_spec(design))["bars"][0]["ribs"]["type"] == "plain"
    assert max(round_trip_errors(original, design)) < TOLERANCE_M
