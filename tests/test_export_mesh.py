"""`export-mesh`: the rebar as a triangle mesh other tools open, each face knowing its bar and role."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import plyfile
import pytest
import trimesh

from conftest import run_cli
from rebar_synth.formats import mesh_export, scans
from rebar_synth.model import spec as spec_mod
from rebar_synth.model.spec import bar_models
from rebar_synth.truth.ground_truth import BarDistance
from rebar_synth.truth.labels import ROLE_CLASS

MEASURED_VERTEX_OFFSET_M = 4.5e-6  # the bent tie's vertices, off its true torus by the path's sampling
CHORD_M = 1 - np.cos(np.pi / mesh_export.SIDES)  # how far inside the circle a profile's side lies, per m of radius
# A bend's path is a polyline of chords (sagitta up to MAX_SAGITTA_M): the tube between two of its vertices
# cuts inside the torus on the outer side of the bend and bulges out of it on the inner side, measured 38 um.
MEASURED_BULGE_M = 3.8e-5


@pytest.fixture
def spec_file(tmp_path, valid_spec) -> Path:
    """Two crossing bars and a bent tie: straight tubes, a bend, and three roles."""
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(valid_spec))
    return path


def _export(spec: Path, out: Path) -> None:
    result = run_cli("export-mesh", "--spec", str(spec), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"wrote {out} (3 bars, ")


def test_the_ply_carries_bar_id_and_semantic_on_every_face(tmp_path, spec_file, valid_spec):
    out = tmp_path / "bars.ply"
    _export(spec_file, out)
    faces = plyfile.PlyData.read(str(out))["face"]
    assert {p.name for p in faces.properties} == {"vertex_indices", "bar_id", "semantic"}
    bar_id, semantic = np.asarray(faces["bar_id"]), np.asarray(faces["semantic"])
    assert sorted(np.unique(bar_id)) == [bar["id"] for bar in valid_spec["bars"]]
    for bar in valid_spec["bars"]:
        assert set(semantic[bar_id == bar["id"]]) == {ROLE_CLASS[bar["role"]]}


def test_the_tubes_lie_on_each_bars_nominal_surface(tmp_path, spec_file):
    """Vertices on the true surface; face centres inside it by at most the profile's and the path's chord errors."""
    out = tmp_path / "bars.ply"
    _export(spec_file, out)
    data = plyfile.PlyData.read(str(out))
    vertices = np.column_stack([data["vertex"][a] for a in "xyz"]).astype(float)
    triangles = np.vstack(data["face"]["vertex_indices"])
    bar_id = np.asarray(data["face"]["bar_id"])
    for bar in bar_models(spec_mod.check(spec_mod.load(spec_file))):
        mine = triangles[bar_id == bar.id]
        distance = BarDistance([bar]).query(vertices[np.unique(mine)], signed=True)[1]
        assert np.abs(distance).max() <= MEASURED_VERTEX_OFFSET_M + 1e-6  # margin: float32 coordinates
        centres = BarDistance([bar]).query(vertices[mine].mean(axis=1), signed=True)[1]
        assert centres.max() <= MEASURED_BULGE_M + 1e-6
        assert centres.min() >= -bar.radius * CHORD_M - mesh_export.MAX_SAGITTA_M - 1e-6


def test_the_glb_has_one_named_geometry_per_bar_and_stands_y_up(tmp_path, spec_file, valid_spec):
    out = tmp_path / "bars.glb"
    _export(spec_file, out)
    scene = trimesh.load(out)
    names = [mesh_export.bar_name(bar["id"], bar["role"]) for bar in valid_spec["bars"]]
    assert sorted(scene.geometry) == names == ["bar_00001_main", "bar_00002_distribution", "bar_00003_tie"]
    z = np.array([p[2] for bar in valid_spec["bars"] for p in bar["centerline_m"]])
    heights = np.vstack([m.vertices for m in scene.geometry.values()])[:, 1]  # glTF's up is +Y
    assert heights.min() == pytest.approx(z.min() - 0.0159 / 2, abs=1e-6)  # the D16 main bar's underside
    back = scans.read_scan(out).points  # read as glTF: Y-up turned back to Z-up
    assert back[:, 2].min() == pytest.approx(z.min() - 0.0159 / 2, abs=2e-4)


def test_the_obj_has_one_object_per_bar(tmp_path, spec_file):
    out = tmp_path / "bars.obj"
    _export(spec_file, out)
    objects = [line.split()[1] for line in out.read_text().splitlines() if line.startswith("o ")]
    assert objects == ["bar_00001_main", "bar_00002_distribution", "bar_00003_tie"]


def test_a_sample_folder_or_an_ifc_design_gives_the_same_bars(tmp_path, spec_file):
    sample = tmp_path / "sample"
    sample.mkdir()
    (sample / "spec.json").write_text(spec_file.read_text())
    ifc = tmp_path / "design.ifc"
    assert run_cli("export-ifc", "--spec", str(spec_file), "--out", str(ifc)).returncode == 0
    counts = []
    for source in (sample, ifc):
        out = tmp_path / f"{source.name}.ply"
        _export(source, out)
        counts.append(np.unique(plyfile.PlyData.read(str(out))["face"]["bar_id"]).tolist())
    assert counts == [[1, 2, 3], [1, 2, 3]]


@pytest.mark.parametrize("spec, out, message", [
    ("spec.json", "bars.stl", "--out: '{out}' is not a mesh format this writes; allowed: .ply, .glb, .obj"),
    ("missing.json", "bars.ply", "--spec: no such file '{spec}'"),
    ("empty_folder", "bars.ply", "--spec: '{spec}' holds no spec.json"),
])
def test_a_bad_export_is_one_line_and_writes_nothing(tmp_path, spec_file, spec, out, message):
    (tmp_path / "empty_folder").mkdir()
    spec, out = tmp_path / spec, tmp_path / out
    result = run_cli("export-mesh", "--spec", str(spec), "--out", str(out))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert message.format(out=out, spec=spec) in result.stderr
    assert not out.exists()
