"""Malformed specs: each gives exit code 2 and one line naming the field, never a traceback."""

from __future__ import annotations

import json
import math

import pytest

from conftest import run_cli
from rebar_synth.model import spec as spec_mod
from rebar_synth.common.errors import UserError


def _set(path: str, value):
    """A mutation setting one field (dotted path, list indices as numbers)."""
    def mutate(spec: dict) -> None:
        *parents, last = path.split(".")
        node = spec
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        node[int(last) if last.isdigit() else last] = value
    return mutate


def _many_bars(spec: dict) -> None:
    spec["bars"] = [{"id": i + 1, "role": "main", "designation": "D10",
                     "centerline_m": [[0.0, 0.02 * i, 0.0], [0.1, 0.02 * i, 0.0]]} for i in range(10_001)]


def _self_crossing(spec: dict) -> None:
    spec["bars"][2]["centerline_m"] = [[0.0, 0.3, 0.05], [0.3, 0.3, 0.05], [0.3, 0.6, 0.05], [0.15, 0.6, 0.05],
                                       [0.15, 0.1, 0.05]]


MALFORMED = [
    ("unknown designation", _set("bars.0.designation", "D17"), "bars[0].designation"),
    ("negative diameter", _set("bars.0.diameter_mm", -5.0), "bars[0].diameter_mm"),
    ("zero diameter", _set("bars.0.diameter_mm", 0), "bars[0].diameter_mm"),
    ("NaN diameter", _set("bars.0.diameter_mm", math.nan), "bars[0].diameter_mm"),
    ("absurd diameter", _set("bars.0.diameter_mm", 500.0), "bars[0].diameter_mm"),
    ("one centreline point", _set("bars.0.centerline_m", [[0.0, 0.0, 0.0]]), "bars[0].centerline_m"),
    ("point of two numbers", _set("bars.0.centerline_m", [[0.0, 0.0, 0.0], [1.0, 0.0]]), "bars[0].centerline_m[1]"),
    ("point with text", _set("bars.0.centerline_m", [[0, 0, 0], [1, "a", 0]]), "bars[0].centerline_m[1]"),
    ("NaN coordinate", _set("bars.0.centerline_m", [[math.nan, 0, 0], [1, 0, 0]]), "bars[0].centerline_m[0]"),
    ("repeated point: zero length", _set("bars.0.centerline_m", [[0, 0, 0], [0, 0, 0]]), "bars[0].centerline_m[1]"),
    ("coordinate far away", _set("bars.0.centerline_m", [[0, 0, 0], [500.0, 0, 0]]), "bars[0].centerline_m[1]"),
    ("bar longer than 100 m", _set("bars.0.centerline_m", [[-75.0, 5, 0], [75.0, 5, 0]]), "bars[0].centerline_m"),
    ("bend below the minimum", _set("bars.2.bend_radius_m", 0.005), "bars[2].bend_radius_m"),
    ("negative bend radius", _set("bars.2.bend_radius_m", -0.02), "bars[2].bend_radius_m"),
    ("bend too big for its segment", _set("bars.2.bend_radius_m", 2.0), "bars[2].bend_radius_m"),
    ("bend radius list too short", _set("bars.2.bend_radius_m", [0.02, 0.02]), "bars[2].bend_radius_m"),
    ("hairpin in one vertex", _set("bars.2.centerline_m", [[0, 0.3, 0.05], [0.3, 0.3, 0.05], [0.0, 0.3, 0.05]]),
     "bars[2].centerline_m"),
    ("duplicate id", _set("bars.1.id", 1), "bars[1].id"),
    ("id zero", _set("bars.0.id", 0), "bars[0].id"),
    ("id as text", _set("bars.0.id", "one"), "bars[0].id"),
    ("unknown role", _set("bars.0.role", "hoop"), "bars[0].role"),
    ("steel through steel", _set("bars.1.centerline_m", [[0.5, -0.5, 0.05], [0.5, 0.5, 0.05]]), "bars[0] (id 1) and bars[1] (id 2)"),
    ("bar through itself", _self_crossing, "bars[2] (id 3)"),
    ("unknown rib type", _set("bars.0.ribs", {"type": "knurled"}), "bars[0].ribs.type"),
    ("ribs too high", _set("bars.0.ribs", {"type": "transverse", "height_mm": 5.0}), "bars[0].ribs.height_mm"),
    ("rib angle too flat", _set("bars.0.ribs", {"type": "transverse", "angle_deg": 10.0}), "bars[0].ribs.angle_deg"),
    ("unknown bar field", _set("bars.0.diamter_mm", 16), "bars[0].diamter_mm"),
    ("over 10 000 bars", _many_bars, "bars:"),
    ("no bars", _set("bars", []), "bars:"),
    ("unknown top-level field", _set("colour", "red"), "colour:"),
    ("foreign schema", _set("schema", "something/else"), "schema:"),
    ("future version", _set("version", 99), "version:"),
    ("millimeters", _set("units", "mm"), "units:"),
    ("negative seed", _set("seed", -1), "seed:"),
    ("unknown level of detail", _set("geometry", {"level_of_detail": "ultra"}), "geometry.level_of_detail"),
    ("zero GSD", _set("geometry", {"target_gsd_mm": 0}), "geometry.target_gsd_mm"),
    ("unknown ground", _set("ground", {"type": "grass"}), "ground.type"),
    ("unknown lighting", _set("lighting", {"type": "laser"}), "lighting.type"),
    ("markers not a list", _set("markers", {"id": 0}), "markers:"),
    ("AprilTag id past the family", _set("markers", [{"id": 587, "size_m": 0.08, "center_m": [0, 0, 0]}]),
     "markers[0].id"),
    ("AprilTag of zero size", _set("markers", [{"id": 0, "size_m": 0, "center_m": [0, 0, 0]}]), "markers[0].size_m"),
    ("AprilTag without a place", _set("markers", [{"id": 0, "size_m": 0.08}]), "markers[0].center_m"),
    ("AprilTag facing nowhere", _set("markers", [{"id": 0, "size_m": 0.08, "center_m": [0, 0, 0], "normal": [0, 0, 0]}]),
     "markers[0].normal"),
    ("unknown tag family", _set("markers", [{"family": "16h5", "id": 0, "size_m": 0.08, "center_m": [0, 0, 0]}]),
     "markers[0].family"),
    ("defects not a list", _set("defects", {"type": "shift"}), "defects:"),
    ("unknown recorded defect", _set("defects", [{"type": "bend", "bar": 1}]), "defects[0].type"),
    ("recorded defect without a bar", _set("defects", [{"type": "missing"}]), "defects[0].bar"),
]


@pytest.mark.parametrize("mutate, field", [m[1:] for m in MALFORMED], ids=[m[0] for m in MALFORMED])
def test_malformed_spec_exits_2_with_one_line_naming_the_field(tmp_path, valid_spec, mutate, field):
    mutate(valid_spec)
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(valid_spec))
    result = run_cli("validate", str(path))
    assert result.returncode == 2, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ") and field in lines[0], lines[0]
    assert "Traceback" not in result.stderr + result.stdout


@pytest.mark.parametrize("content, field", [("{not json", "not valid JSON"), ("[1, 2]", "JSON object")])
def test_unreadable_spec_file_is_one_line(tmp_path, content, field):
    path = tmp_path / "spec.json"
    path.write_text(content)
    result = run_cli("validate", str(path))
    assert result.returncode == 2 and field in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_missing_spec_file(tmp_path):
    result = run_cli("validate", str(tmp_path / "nope.json"))
    assert result.returncode == 2 and "no such file" in result.stderr


def test_valid_spec_passes_and_every_problem_is_listed(tmp_path, valid_spec):
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(valid_spec))
    ok = run_cli("validate", str(path))
    assert ok.returncode == 0 and "valid (3 bars)" in ok.stdout
    valid_spec["bars"][0]["role"] = "hoop"
    valid_spec["bars"][1]["designation"] = "D99"
    path.write_text(json.dumps(valid_spec))
    listed = run_cli("validate", "--all", str(path))
    assert listed.returncode == 2
    assert [line.split(":")[1].strip() for line in listed.stderr.splitlines()] == ["bars[0].role",
                                                                                     "bars[1].designation"]


def test_defaults_come_from_the_standard_tables(valid_spec):
    full = spec_mod.check(valid_spec)
    d16 = full["bars"][0]
    assert d16["diameter_mm"] == 15.9
    assert d16["ribs"] == {"type": "transverse", "height_mm": 0.7, "spacing_mm": 11.1, "angle_deg": 60.0}
    assert d16["bend_radius_m"] == pytest.approx(3 * 0.0159)  # ACI: 6 d_b inside diameter
    assert full["bars"][2]["bend_radius_m"] == 0.02


def test_check_raises_the_first_problem_with_a_count(valid_spec):
    valid_spec["bars"][0]["role"] = "hoop"
    valid_spec["bars"][1]["role"] = "hoop"
    with pytest.raises(UserError, match=r"^bars\[0\]\.role: .* \(and 1 more problem\)$"):
        spec_mod.check(valid_spec)
