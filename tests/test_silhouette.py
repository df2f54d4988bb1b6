"""Bar sizes from their outlines in the photographs (inspection/silhouette.py), on real Cycles renders.

The scene is a small slab with one bar placed a size smaller than designed, rendered in 8 views at
640x480 (the sfm-mvs default's pixels) with exact poses from cameras.json, beside its exact `mesh`
cloud: the test measures the outlines alone, with no photogrammetric error on top.  What SfM poses and
MVS clouds give is in BENCHMARKS.md (bench --suite inspect, the sfm-mvs row); the plumbing from a
sample's sparse model is tested on the photogrammetric sample in test_photogrammetry.py.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pycolmap
import pytest

from conftest import run_cli
from rebar_synth.formats import ply
from rebar_synth.inspection import silhouette
from rebar_synth.inspection.design_check import inspect
from rebar_synth.model import spec as spec_mod
from rebar_synth.model.rebar_tables import bar_size

SLAB = ["--layout", "slab", "--seed", "1", "--param", "bars_x=4", "--param", "bars_y=4", "--param", "chairs=false",
        "--param", "spacing_x_m=0.12", "--param", "spacing_y_m=0.12", "--mode", "mesh", "--images", "--views", "8",
        "--distance", "0.5-0.6", "--resolution", "640x480", "--preset", "draft"]
SMALLER = 6  # a D13 placed as D10
OUTLINE_ERROR_MM = 1.2  # measured: 0.10 to 0.85 mm under the nominal size, over the 7 bars told apart


@pytest.fixture(scope="module")
def slab(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("outlines") / "sample"
    defects = json.dumps([{"type": "diameter", "bar": SMALLER}])
    result = run_cli("sample", *SLAB, "--defects", defects, "--out", str(out), timeout=600)
    assert result.returncode == 0, result.stderr
    return out


def _views(sample: Path) -> list[silhouette.View]:
    """The renders with their exact cameras, as a sparse model's views carry them."""
    views = []
    for frame in json.loads((sample / "cameras.json").read_text())["frames"]:
        k = frame["intrinsics"]
        camera = pycolmap.Camera(model="PINHOLE", width=k["width"], height=k["height"],
                                 params=[k["fx"], k["fy"], k["cx"], k["cy"]])
        cam_from_world = np.linalg.inv(np.array(frame["camera_to_world_opencv"]))[:3]
        views.append(silhouette.View(frame["image"], camera, cam_from_world, _reader(sample / frame["image"])))
    return views


def _reader(path: Path):
    import cv2

    return lambda: cv2.imread(str(path)).astype(np.float32)


def _inspect(sample: Path, design_file: str) -> dict:
    design = spec_mod.check(json.loads((sample / design_file).read_text()))
    points = ply.xyz_of(ply.read(sample / "points.ply"))
    return inspect(design, points, views=_views(sample)).report


def test_each_bar_is_sized_by_its_outline_within_a_millimetre(slab):
    report = _inspect(slab, "spec.json")  # the slab as built: the smaller bar's true size is its design
    sized = [bar for bar in report["bars"] if bar["measured"] is not None]
    assert len(sized) >= 7 and report["diameters_from"] == {"photographs": 8, "silhouettes": len(sized), "cloud": 0}
    for bar in sized:
        measured = bar["measured"]
        assert measured["designation"] == bar["designation"], bar
        nominal = bar_size(bar["designation"]).diameter_mm
        assert abs(measured["silhouette_mm"] - nominal) < OUTLINE_ERROR_MM, bar
        assert measured["silhouette_stations"] >= silhouette.MIN_SAMPLES


def test_a_bar_a_size_smaller_than_designed_is_an_issue_with_its_outline_as_evidence(slab):
    report = _inspect(slab, "design.json")
    assert [issue["key"] for issue in report["issues"]] == [f"diameter:{SMALLER}"]
    issue = report["issues"][0]
    assert (issue["design"], issue["measured"]) == ("D13", "D10")
    assert abs(issue["evidence"]["silhouette_mm"] - bar_size("D10").diameter_mm) < OUTLINE_ERROR_MM
    assert "silhouettes" in issue["message"]


def test_a_scan_folder_without_a_sparse_model_has_no_photographs_to_size_by(slab, tmp_path):
    assert silhouette.views_of_scan(slab) == []  # a mesh sample: images, but no reconstruction's cameras
    assert silhouette.views_of_scan(tmp_path) == []


def test_a_bars_width_in_the_photographs_is_its_diameter_over_depth_in_the_views_that_hold_it():
    camera = pycolmap.Camera(model="PINHOLE", width=640, height=480, params=[800.0, 800.0, 320.0, 240.0])
    looking_down_z = np.hstack([np.eye(3), [[0.0], [0.0], [0.0]]])
    near, far = (silhouette.View(name, camera, looking_down_z + [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, shift]],
                                 lambda: None) for name, shift in (("near", 0.0), ("far", 1.0)))
    stations = np.column_stack([np.linspace(-0.1, 0.1, 5), np.zeros(5), np.ones(5)])  # 1 m ahead of "near"
    assert silhouette.width_px(stations, 0.010, [near]) == pytest.approx(8.0)
    assert silhouette.width_px(stations, 0.010, [near, far, far]) == pytest.approx(4.0)  # 2 m from "far"
    beside = stations + [5.0, 0.0, 0.0]  # out of frame
    assert silhouette.width_px(np.vstack([stations, beside]), 0.010, [near]) == pytest.approx(8.0)
    assert silhouette.width_px(beside, 0.010, [near]) is None and silhouette.width_px(stations, 0.010, []) is None
