"""Scans in the formats users have: the same inspection whatever the file, and one clear line for a bad one.

One small real sample (a 4 x 4 slab in mesh mode) is written as LAS, as XYZ in millimetres, and as PLY
files with other property names, types and layouts; `inspect` must report the same spacings on each.
"""

from __future__ import annotations

import json
from pathlib import Path

import laspy
import numpy as np
import plyfile
import pytest
import trimesh
from laspy.vlrs.known import GeoKeyDirectoryVlr, GeoKeyEntryStruct, WktCoordinateSystemVlr
from scipy.spatial import cKDTree

from conftest import run_cli
from rebar_synth.common.errors import UserError
from rebar_synth.formats import ply, scans

SPACING_TOLERANCE_MM = 0.1  # what the issue asks: the same report within 0.1 mm on every spacing
LAS_SCALE_M = 1e-5  # LAS stores integers: coordinates are quantised to this step


@pytest.fixture(scope="module")
def sample(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("scans") / "slab"
    result = run_cli("sample", "--layout", "slab", "--seed", "0", "--param", "bars_x=4", "--param", "bars_y=4",
                     "--param", "chairs=false", "--mode", "mesh", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def cloud(sample) -> np.ndarray:
    return ply.read(sample / "points.ply")


def _inspect(sample: Path, scan: Path, out: Path, *options: str) -> dict:
    result = run_cli("inspect", "--design", str(sample / "spec.json"), "--scan", str(scan), "--out", str(out), *options)
    assert result.returncode == 0, result.stderr
    return json.loads((out / "report.json").read_text())


@pytest.fixture(scope="module")
def reference(sample, tmp_path_factory) -> dict:
    return _inspect(sample, sample / "points.ply", tmp_path_factory.mktemp("reference"))


def write_las(path: Path, xyz: np.ndarray, extra: dict[str, np.ndarray] | None = None, vlr=None) -> None:
    header = laspy.LasHeader(point_format=3, version="1.4" if isinstance(vlr, WktCoordinateSystemVlr) else "1.2")
    header.scales, header.offsets = [LAS_SCALE_M] * 3, xyz.min(axis=0)
    for name in extra or {}:
        header.add_extra_dim(laspy.ExtraBytesParams(name=name, type=np.int32))
    if vlr is not None:
        header.vlrs.append(vlr)
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz.T
    for name, values in (extra or {}).items():
        las[name] = values
    las.write(path)


def _renamed_ply(path: Path, data: np.ndarray, text: bool) -> None:
    """The cloud as another tool writes it: double coordinates, CloudCompare's names, extra properties."""
    renamed = np.empty(len(data), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8"), ("nx", "f4"), ("ny", "f4"),
                                         ("nz", "f4"), ("diffuse_red", "u1"), ("diffuse_green", "u1"),
                                         ("diffuse_blue", "u1"), ("scalar_Instance", "f4"), ("scalar_Label", "u2")])
    for axis in "xyz":
        renamed[axis] = data[axis]
    renamed["nx"], renamed["ny"], renamed["nz"] = 0.0, 0.0, 1.0
    for colour in ("red", "green", "blue"):
        renamed[f"diffuse_{colour}"] = data[colour]
    renamed["scalar_Instance"], renamed["scalar_Label"] = data["instance"], data["semantic"]
    plyfile.PlyData([plyfile.PlyElement.describe(renamed, "vertex")], text=text, byte_order=">").write(str(path))


def _as_las(data, path):
    write_las(path, ply.xyz_of(data))
    return []


def _as_xyz_mm(data, path):
    np.savetxt(path, ply.xyz_of(data) * 1000.0, fmt="%.4f")  # 0.1 um: far below the float32 cloud's own step
    return ["--units", "mm"]


def _as_big_endian_ply(data, path):
    _renamed_ply(path, data, text=False)
    return []


# A text PLY reads through the same parse at any size (test_a_ply_from_another_tool_reads_its_values_exactly);
# plyfile takes most of a minute to write this whole cloud as text, so it is not inspected whole here.
@pytest.mark.parametrize("write, suffix", [(_as_las, ".las"), (_as_xyz_mm, ".xyz"), (_as_big_endian_ply, ".ply")],
                         ids=["las", "xyz-in-mm", "big-endian-ply-renamed"])
def test_inspect_reports_the_same_spacings_whatever_the_file(tmp_path, sample, cloud, reference, write, suffix):
    scan = tmp_path / f"scan{suffix}"
    options = write(cloud, scan)
    report = _inspect(sample, scan, tmp_path / "report", *options)
    assert len(reference["spacings"]) == 6  # 3 gaps in each direction of the 4 x 4 slab, every one measured
    assert [s["bars"] for s in report["spacings"]] == [s["bars"] for s in reference["spacings"]]
    for ours, theirs in zip(report["spacings"], reference["spacings"]):
        assert ours["measured_mm"] == pytest.approx(theirs["measured_mm"], abs=SPACING_TOLERANCE_MM), ours["bars"]
    assert [i["key"] for i in report["issues"]] == [i["key"] for i in reference["issues"]]


def test_a_ply_from_another_tool_reads_its_values_exactly(tmp_path, cloud):
    for text in (True, False):
        path = tmp_path / f"renamed_{text}.ply"
        _renamed_ply(path, cloud[:2000], text)
        scan = scans.read_scan(path)
        assert np.array_equal(scan.points, ply.xyz_of(cloud[:2000]))
        assert np.array_equal(scan.fields["scalar_Instance"], cloud["instance"][:2000])
        assert scan.fields["scalar_Label"].dtype == np.uint16 and scan.unit == "m"


# ---------------------------------------------------------------- one line for each bad file

def _truncated_ply(tmp_path, sample):
    raw = (sample / "points.ply").read_bytes()
    path = tmp_path / "cut.ply"
    path.write_bytes(raw[:len(raw) // 2])
    return path, [], "is truncated: its header declares 553,950 vertices, the file holds 276,9"


def _nan_xyz(tmp_path, sample):
    path = tmp_path / "nan.xyz"
    path.write_text("0.1 0.2 0.3\n0.4 nan 0.5\n1.2 0.2 0.3\n")
    return path, [], "has 1 points with NaN or infinite coordinates (the first is point 1)"


def _slab_in_mm(tmp_path, sample):
    path = tmp_path / "slab_mm.xyz"
    np.savetxt(path, ply.read_xyz(sample / "points.ply") * 1000.0, fmt="%.3f")
    return path, [], "larger than any rebar cage (at most 100 m); is it in mm"


def _unknown_format(tmp_path, sample):
    path = tmp_path / "scan.e57"
    path.write_bytes(b"ASTM-E57" + bytes(100))
    return path, [], "is not a scan format this reads (.e57); allowed: .ply, .obj"


def _empty(tmp_path, sample):
    path = tmp_path / "empty.las"
    path.touch()
    return path, [], "is empty"


def _metres_said_to_be_mm(tmp_path, sample):
    return sample / "points.ply", ["--units", "mm"], "smaller than one bar (at least 20 mm); is it in m"


@pytest.mark.parametrize("make", [_unknown_format, _empty, _truncated_ply, _nan_xyz, _slab_in_mm,
                                  _metres_said_to_be_mm])
def test_a_bad_scan_file_is_exit_2_and_one_line_naming_it(tmp_path, sample, make):
    path, options, message = make(tmp_path, sample)
    out = tmp_path / "report"
    result = run_cli("inspect", "--design", str(sample / "spec.json"), "--scan", str(path), "--out", str(out),
                     *options)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert f"'{path}'" in result.stderr and message in result.stderr
    assert not out.exists()


def test_segment_names_a_bad_scan_the_same_way(tmp_path, sample):
    path, _, message = _truncated_ply(tmp_path, sample)
    result = run_cli("segment", "--sample", str(path), "--out", str(tmp_path / "pred.npz"))
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert result.stderr.startswith(f"error: --sample: '{path}' ") and message in result.stderr


def _cut(path: Path, keep: float = 0.5) -> Path:
    raw = path.read_bytes()
    cut = path.with_name("cut_" + path.name)
    cut.write_bytes(raw[:int(len(raw) * keep)])
    return cut


@pytest.mark.parametrize("suffix, message", [(".stl", "is truncated: its header declares"),
                                             (".glb", "is truncated: its header declares"),
                                             (".las", "is truncated: its header declares 1,000 points, the file "
                                                      "holds 4"),
                                             (".laz", "cannot be read as LAZ ("),
                                             (".pts", "is truncated: its last line holds"),
                                             (".off", "cannot be read as OFF (")])
def test_a_truncated_file_of_each_binary_or_counted_format_is_said_to_be(tmp_path, suffix, message):
    xyz = np.random.default_rng(1).uniform(0.0, 1.0, (1000, 3))
    path = tmp_path / f"whole{suffix}"
    if suffix in (".las", ".laz"):
        write_las(path, xyz)
    elif suffix == ".pts":
        path.write_text("1000\n" + "\n".join(f"{x} {y} {z} 12 200 200 200" for x, y, z in xyz))
    else:
        trimesh.creation.icosphere(subdivisions=3, radius=0.2).export(path)
    assert len(scans.read_scan(path).points) > 0
    cut = _cut(path)
    with pytest.raises(UserError) as error:
        scans.read_scan(cut)
    assert str(error.value).startswith(f"--scan: '{cut}' ") and message in str(error.value)
    assert "\n" not in str(error.value)


GLTF_WITH_A_MISSING_BUFFER = json.dumps({
    "asset": {"version": "2.0"}, "buffers": [{"uri": "missing.bin", "byteLength": 36}],
    "bufferViews": [{"buffer": 0, "byteLength": 36}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
    "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}], "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}]})


@pytest.mark.parametrize("name, text, message", [
    ("buffer.gltf", GLTF_WITH_A_MISSING_BUFFER, "refers to 'missing.bin', which is not beside it"),
    ("cut.gltf", '{"asset": ', "is not glTF JSON (Expecting value: line 1 column 11"),
    ("faces.obj", "v 0 0 0\nv 1 0 0\nf 1 2 3\n", "cannot be read as OBJ (index 2 is out of bounds"),
    ("faces.off", "OFF\n3 1 0\n0 0 0\n1 1 1\n", "cannot be read as OFF (cannot reshape"),
])
def test_a_damaged_mesh_file_is_one_line_naming_it(tmp_path, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(UserError) as error:
        scans.read_scan(path)
    assert str(error.value).startswith(f"--scan: '{path}' ") and message in str(error.value)


@pytest.mark.parametrize("header, message", [
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n", "has no end_header line"),
    (b"ply\nformat binary_middle_endian 1.0\nend_header\n",
     "is not a format; allowed: binary_little_endian, binary_big_endian, ascii"),
    (b"ply\nformat ascii 1.0\nelement vertex two\nend_header\n", "is not 'element NAME COUNT'"),
    (b"ply\nformat ascii 1.0\nproperty float x\nend_header\n", "comes before any element"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float128 x\nend_header\n", "is not 'property TYPE NAME'"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float x\nend_header\n", "repeats"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nfoo\nend_header\n", "is not a PLY header line"),
    (b"ply\nelement vertex 1\nproperty float x\nend_header\n1\n", "has no format line"),
    (b"ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n3 0 1 2\n",
     "has no vertex element"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nend_header\n1 2\n3 4\n",
     "is truncated: its header declares 3 vertices, the file holds 2"),
    (b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nend_header\n1 2\n3",
     "is truncated: its last line holds 1 of the 2 values of the line before"),
    (b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nend_header\n1 2\n3\n1 2\n",
     "has a malformed vertex line (the number of columns changed from 2 to 1 at row 2)"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 b\n",
     "has a malformed vertex line (could not convert string 'b' to float64 at row 0, column 2.)"),
    (b"ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty double x\nend_header\n" + bytes(12),
     "is truncated: its header declares 2 vertices, the file holds 1"),
    (b"PLY\n", "is not a PLY file"),
])
def test_every_malformed_ply_is_a_user_error_naming_the_file(tmp_path, header, message):
    path = tmp_path / "bad.ply"
    path.write_bytes(header)
    with pytest.raises(UserError) as error:
        ply.read(path, field="--scan")
    assert str(error.value).startswith(f"--scan: '{path}' ") and message in str(error.value)


def test_a_ply_without_x_y_z_names_what_it_has(tmp_path):
    path = tmp_path / "uvw.ply"
    path.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float u\nproperty float v\n"
                     b"property float z\nend_header\n0 0 0\n")
    with pytest.raises(UserError, match=r"has no vertex property x, y \(it has u, v, z\)"):
        scans.read_scan(path)


# ---------------------------------------------------------------- meshes, LAS, units, up

CYLINDER_R, CYLINDER_H, SIDES = 0.05, 0.4, 256


def _export_y_up(mesh, path: Path) -> None:
    """glTF is Y-up: a Z-up mesh is turned before export, as Blender's glTF exporter does."""
    turned = mesh.copy()
    turned.apply_transform([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])
    turned.export(path)


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".glb", ".off", ".ply"])
def test_a_mesh_becomes_points_on_its_surface_at_the_density_asked(tmp_path, suffix):
    cylinder = trimesh.creation.cylinder(radius=CYLINDER_R, height=CYLINDER_H, sections=SIDES)
    path = tmp_path / f"cylinder{suffix}"
    _export_y_up(cylinder, path) if suffix == ".glb" else cylinder.export(path)
    sample_mm = 2.0
    points = scans.read_scan(path, sample_mm=sample_mm).points
    expected = cylinder.area / (sample_mm / 1000) ** 2  # one point per 2 x 2 mm of surface
    assert abs(len(points) - expected) <= 1  # the file's float32 vertices change the area a little
    radial, height = np.hypot(points[:, 0], points[:, 1]), np.abs(points[:, 2])
    chord = CYLINDER_R * (1 - np.cos(np.pi / SIDES))  # how far inside the circle a side's flat face lies
    on_side = (radial >= CYLINDER_R - chord - 1e-7) & (radial <= CYLINDER_R + 1e-7) & (height <= CYLINDER_H / 2 + 1e-7)
    on_cap = np.isclose(height, CYLINDER_H / 2, atol=1e-7) & (radial <= CYLINDER_R + 1e-7)
    assert (on_side | on_cap).all()  # a GLB read Z-up again: its axis is along Z
    # Uniform random points of density 1/s^2 lie s/2 from their nearest neighbour on average (Poisson);
    # measured 0.1 % off, and 1 % is a few standard errors of a mean over 35,000 points.
    nearest = cKDTree(points).query(points, k=2)[0][:, 1]
    assert nearest.mean() * 1000 == pytest.approx(sample_mm / 2, rel=0.01)


def test_a_mesh_in_millimetres_is_sampled_at_the_spacing_asked_in_millimetres(tmp_path):
    """--sample-mm is a real spacing: a mesh in mm with --units mm gives the points of the same mesh in m."""
    cylinder = trimesh.creation.cylinder(radius=CYLINDER_R, height=CYLINDER_H, sections=SIDES)
    cylinder.export(tmp_path / "m.stl")
    cylinder.copy().apply_scale(1000.0).export(tmp_path / "mm.stl")
    in_m = scans.read_scan(tmp_path / "m.stl", sample_mm=2.0).points
    in_mm = scans.read_scan(tmp_path / "mm.stl", units="mm", sample_mm=2.0).points
    assert abs(len(in_mm) - len(in_m)) <= 1  # float32 vertices change the area a little
    assert np.abs(in_mm.max(axis=0) - in_m.max(axis=0)).max() < 1e-3  # and both are in metres


def test_a_mesh_is_sampled_the_same_every_time(tmp_path):
    path = tmp_path / "ball.stl"
    trimesh.creation.icosphere(subdivisions=2, radius=0.1).export(path)
    assert np.array_equal(scans.read_scan(path).points, scans.read_scan(path).points)  # ids stay valid


def test_las_and_laz_round_trip_with_their_extra_dimensions(tmp_path, cloud):
    xyz, ids = ply.xyz_of(cloud[::50]), cloud["instance"][::50]
    for suffix in (".las", ".laz"):
        path = tmp_path / f"cloud{suffix}"
        write_las(path, xyz, {"instance": ids})
        scan = scans.read_scan(path)
        assert np.abs(scan.points - xyz).max() <= LAS_SCALE_M / 2 + 1e-9  # rounded to the nearest step
        assert np.array_equal(scan.fields["instance"], ids) and scan.unit == "m"
    assert (tmp_path / "cloud.laz").stat().st_size < (tmp_path / "cloud.las").stat().st_size / 2


def _geokeys(linear: int, vertical: int | None = None) -> GeoKeyDirectoryVlr:
    keys = []
    for key_id, code in ((3076, linear), (4099, vertical)):
        if code is not None:
            key = GeoKeyEntryStruct()
            key.id, key.count, key.value_offset = key_id, 1, code
            keys.append(key)
    vlr = GeoKeyDirectoryVlr()
    vlr.geo_keys_header.key_directory_version, vlr.geo_keys_header.number_of_keys = 1, len(keys)
    vlr.geo_keys = keys
    return vlr


US_FOOT = 1200 / 3937
NY_STATE_PLANE = ('PROJCS["NAD83 / New York Long Island (ftUS)",GEOGCS["NAD83",'
                  'DATUM["North_American_Datum_1983",SPHEROID["GRS 1980",6378137,298.257222101]],'
                  'PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],'
                  'PROJECTION["Lambert_Conformal_Conic_2SP"],UNIT["US survey foot",0.3048006096012192]]')


@pytest.mark.parametrize("vlr, horizontal, vertical, unit", [
    (_geokeys(9002), 0.3048, 0.3048, "ft"),
    (_geokeys(9003, 9001), US_FOOT, 1.0, "US survey ft across, m up"),
    (WktCoordinateSystemVlr(NY_STATE_PLANE), US_FOOT, US_FOOT, "US survey foot"),
])
def test_a_las_unit_is_read_from_its_coordinate_system(tmp_path, vlr, horizontal, vertical, unit):
    metres = np.random.default_rng(2).uniform(0.0, 2.0, (500, 3))
    path = tmp_path / "feet.las"
    write_las(path, metres / np.array([horizontal, horizontal, vertical]), vlr=vlr)
    scan = scans.read_scan(path)
    assert scan.unit == unit
    assert np.abs(scan.points - metres).max() < LAS_SCALE_M  # the quantisation step, scaled by under 1
    as_given = scans.read_scan(path, units="m")  # --units overrides the file's own unit
    assert as_given.unit == "m" and np.abs(as_given.points * [horizontal, horizontal, vertical] - metres).max() < 1e-5


@pytest.mark.parametrize("up", scans.UP_AXES)
def test_up_turns_the_files_axis_to_z_by_a_rotation(tmp_path, cloud, up):
    xyz = ply.xyz_of(cloud[::20])
    turn = np.column_stack([scans.to_z_up(np.eye(3)[k], up)[0] for k in range(3)])  # columns: images of x, y, z
    assert np.allclose(turn @ turn.T, np.eye(3)) and np.linalg.det(turn) == pytest.approx(1.0)
    axis = np.eye(3)["xyz".index(up[-1])] * (-1 if up.startswith("-") else 1)
    assert np.allclose(turn @ axis, [0, 0, 1])  # the file's up is now +Z
    path = tmp_path / "turned.xyz"
    np.savetxt(path, xyz @ turn, fmt="%.7f")  # the same slab stored with `up` as its up axis: turn^-1 = turn^T
    assert np.abs(scans.read_scan(path, up=up).points - xyz).max() < 1e-6


def test_inspect_takes_up_and_units_together(tmp_path, sample, cloud, reference):
    """The slab in inches, Y up (x, z, -y), as a PTS list: inspect --units in --up y reports the same spacings."""
    xyz = ply.xyz_of(cloud)
    stored = np.column_stack([xyz[:, 0], xyz[:, 2], -xyz[:, 1]]) / 0.0254
    path = tmp_path / "slab.pts"
    np.savetxt(path, stored, fmt="%.5f", header=str(len(stored)), comments="")
    report = _inspect(sample, path, tmp_path / "report", "--units", "in", "--up", "y")
    for ours, theirs in zip(report["spacings"], reference["spacings"], strict=True):
        assert ours["measured_mm"] == pytest.approx(theirs["measured_mm"], abs=SPACING_TOLERANCE_MM)


# ---------------------------------------------------------------- segment and evaluate on other files

def test_segment_and_evaluate_on_a_las_copy_match_the_sample_itself(tmp_path, sample, cloud):
    las = tmp_path / "copy.las"
    write_las(las, ply.xyz_of(cloud))
    lines = {}
    for name, scan in (("ply", sample), ("las", las)):
        pred = tmp_path / f"{name}.npz"
        assert run_cli("segment", "--sample", str(scan), "--out", str(pred)).returncode == 0
        extra = ["--scan", str(las)] if name == "las" else []
        result = run_cli("evaluate", "--sample", str(sample), "--pred", str(pred), *extra)
        assert result.returncode == 0, result.stderr
        lines[name] = result.stdout.strip().split(" (carried")[0]
    assert lines["las"] == lines["ply"] and "ap50 100.0" in lines["ply"]


def test_evaluate_takes_a_labelled_cloud_as_the_prediction(tmp_path, sample, cloud):
    """The truth's own ids as a LAS extra dimension, every third point: carried over, they score 100."""
    keep = np.arange(0, len(cloud), 3)
    pred = tmp_path / "labelled.las"
    write_las(pred, ply.xyz_of(cloud)[keep], {"instance": cloud["instance"][keep]})
    result = run_cli("evaluate", "--sample", str(sample), "--pred", str(pred))
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("all bars: ap_coco 100.0, ap_scannet 100.0")
    assert f"carried from {len(keep):,} scan points to the sample's {len(cloud):,}; 0 had none within 10 mm" \
        in result.stdout
    unlabelled = tmp_path / "plain.las"
    write_las(unlabelled, ply.xyz_of(cloud)[keep])
    result = run_cli("evaluate", "--sample", str(sample), "--pred", str(unlabelled))
    assert result.returncode == 2 and "has no per-point 'instance' (it has classification)" in result.stderr
