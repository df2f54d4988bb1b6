"""From photographs alone to reports: reconstruct, inspect and survey on photographs with no truth
attached, as a site engineer's phone leaves them.

The photographs are Cycles renders of a small slab with a 150 mm AprilTag beside it (a 12-view walk
at 320x240), written as JPEG with the EXIF a phone writes (make, model, focal length, its 35 mm
equivalent, time).  The sample's cameras.json, spec.json and gt_points.ply are moved out of reach
before any command runs; the test alone reads them, to measure the scale and camera errors.  One
visit's EXIF says 28 mm where the lens is 26 mm (7.7 % off): SfM refines the focal length, and the
tag still gives the scale.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
from plyfile import PlyData

from conftest import run_cli
from rebar_synth.capture import apriltag
from rebar_synth.capture.cameras import PHONE_EQUIVALENT_FOCAL_MM
from rebar_synth.formats import exif
from rebar_synth.pipeline.sample_photos import scan_errors, write_photos

CAPTURE = ["--layout", "slab", "--seed", "1", "--param", "bars_x=4", "--param", "bars_y=4", "--param", "chairs=false",
           "--param", "spacing_x_m=0.12", "--param", "spacing_y_m=0.12", "--mode", "depth", "--images", "--views",
           "12", "--sampler", "walk", "--distance", "0.5-0.6", "--resolution", "320x240", "--preset", "draft",
           "--apriltag-mm", "150"]
TRUTH_FILES = ("cameras.json", "spec.json", "gt_points.ply", "colmap", "points.ply", "metrics.json", "coco.json",
               "masks")
WRONG_FOCAL_35MM = 28.0  # EXIF's claim; the renders' lens is PHONE_EQUIVALENT_FOCAL_MM (26 mm)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> dict:
    """The renders, a design a user would hold, and the truth moved to where no command looks."""
    root = tmp_path_factory.mktemp("site")
    sample = root / "capture"
    result = run_cli("sample", *CAPTURE, "--out", str(sample), timeout=900)
    assert result.returncode == 0, result.stderr
    hidden = root / "hidden_truth"
    hidden.mkdir()
    shutil.copy(sample / "spec.json", root / "design.json")  # no defects: the design is the spec as drawn
    for name in TRUTH_FILES:
        shutil.move(str(sample / name), str(hidden / name))
    return {"root": root, "renders": sample, "truth": hidden, "design": root / "design.json"}


@pytest.fixture(scope="module")
def survey(site) -> Path:
    visits = site["root"] / "visits"
    write_photos(site["renders"] / "images", visits / "2026-03-02", PHONE_EQUIVALENT_FOCAL_MM)
    write_photos(site["renders"] / "images", visits / "2026-03-09", WRONG_FOCAL_35MM)
    out = site["root"] / "survey"
    result = run_cli("survey", "--design", str(site["design"]), "--visits", str(visits / "2026-03-09"),
                     str(visits / "2026-03-02"), "--out", str(out), "--apriltag-mm", "150", timeout=900)
    assert result.returncode == 0, result.stderr
    return out


@pytest.mark.parametrize("visit", ["2026-03-02", "2026-03-09"])
def test_each_visit_is_reconstructed_at_true_scale_from_its_photographs_alone(site, survey, visit):
    scan = survey / visit / "scan"
    details = json.loads((scan / "reconstruction.json").read_text())
    assert details["status"] == "ok" and details["sfm"]["registered"] == 12
    assert all(entry["status"] == "registered" for entry in details["images"].values())
    assert details["camera_groups"][0]["focal_source"] == "EXIF 35 mm-equivalent focal length"
    assert details["scale"]["source"] == "apriltag" and details["scale"]["edge_spread_pct"] < 1.0
    assert details["reprojection_error_px"] < 0.5
    assert {"features", "matching", "mapping", "scale_and_frame", "dense", "fusion"} <= set(details["seconds"])
    errors = scan_errors(site["truth"], scan)
    # The issue's bound, 0.5 %, with EXIF right or 10 % off: SfM refines the focal length, and the scale follows
    # it (about -2x).  Measured over SfM seeds 0-5 and EXIF -11.5 to +11.5 %: -0.09 to -0.24 %, the focal
    # length within 0.15 %, cameras 2.2-2.9 mm (without DSP-SIFT's keypoints: 0.0 to -0.57 %, focal +0.3 %).
    assert errors["cameras"] == 12 and abs(errors["scale_error_pct"]) < 0.5 and errors["camera_median_mm"] < 4.5, errors
    cloud = PlyData.read(str(scan / "points.ply"))["vertex"]
    assert cloud.count > 50_000 and {"red", "green", "blue"} <= {p.name for p in cloud.properties}
    assert np.ptp(np.asarray(cloud["z"])) < 0.5  # metric and Z up: a slab, not a tower


def test_the_wrong_exif_focal_length_is_refined_towards_the_lens(survey):
    details = json.loads((survey / "2026-03-09" / "scan" / "reconstruction.json").read_text())
    prior = details["camera_groups"][0]["focal_px_prior"]
    refined = details["cameras"][0]["params"][0]
    true = PHONE_EQUIVALENT_FOCAL_MM / exif.FULL_FRAME_DIAGONAL_MM * np.hypot(320, 240)
    assert abs(prior / true - 1) > 0.07 and abs(refined / true - 1) < 0.01


def test_each_visit_is_inspected_against_the_design_and_tracked(survey):
    """At 320x240 the dense cloud holds about 500 points a bar: spacings come out within a few mm where
    both bars are found (3 of 6, errors within 10 mm), sizes mostly too uncertain to judge.  The
    benchmark (bench --suite photos) measures them at a phone's resolution."""
    for visit in ("2026-03-02", "2026-03-09"):
        report = json.loads((survey / visit / "report" / "report.json").read_text())
        registration = report["registration"]
        assert registration["registered"] and registration["tilt_deg"] < 2 and registration["fine_rmse_mm"] < 12
        measured = [s for s in report["spacings"] if s["measured_mm"] is not None]
        assert len(measured) >= 2 and all(abs(s["error_mm"]) < 15 for s in measured), report["spacings"]
        sized = [bar for bar in report["bars"] if bar["measured"] is not None]
        assert len(sized) >= 4 and all(bar["measured"]["points"] > 100 for bar in sized)
        for issue in report["issues"]:
            assert issue["evidence"] and issue["kind"] in ("missing_bar", "wrong_diameter", "bar_spacing")
        assert (survey / visit / "report" / "plan.png").stat().st_size > 5_000
    summary = json.loads((survey / "survey.json").read_text())
    assert summary["inspected"] == ["2026-03-02", "2026-03-09"] and summary["failed"] == {}
    assert summary["tracking"]["checkpoints"] == ["2026-03-02", "2026-03-09"]


@pytest.mark.parametrize("case, message", [
    ("no_focal_length", "have no EXIF focal length nor 35 mm equivalent; give --camera"),
    ("blurred", "of 12 images are blurred"),
    ("tag_covered", "tag 36h11 not detected in any of 12 images; seen at most"),
    ("tag_in_one_view", "seen in only one of"),
])
def test_photographs_that_give_no_scan_say_why_on_one_line_and_exit_3(site, tmp_path, case, message):
    without = case == "no_focal_length"
    photos = write_photos(site["renders"] / "images", tmp_path / "photos", None if without else 26.0,
                          None if without else 4.2, blur_px=6.0 if case == "blurred" else 0.0)
    if case == "tag_covered":
        _cover_the_tag(photos)
    kept = ("IMG_0002.jpg", "IMG_0009.jpg", "IMG_0010.jpg", "IMG_0011.jpg")  # of these, only 9 sees the tag
    if case == "tag_in_one_view":
        for path in photos.glob("*.jpg"):
            if path.name not in kept:
                path.unlink()
    out = tmp_path / "scan"
    result = run_cli("reconstruct", "--images", str(photos), "--out", str(out), "--apriltag-mm", "150")
    assert result.returncode == 3, result.stderr
    assert result.stderr.startswith("unusable: ") and result.stderr.count("\n") == 1 and message in result.stderr
    details = json.loads((out / "reconstruction.json").read_text())
    assert details["status"] == "failed" and message in details["reason"]
    assert len(details["images"]) == (len(kept) if case == "tag_in_one_view" else 12)
    if case == "tag_in_one_view":
        assert "(IMG_0009.jpg)" in result.stderr and details["apriltag"]["seen"] == {"0": ["IMG_0009.jpg"]}
    assert not (out / "points.ply").exists()


def _cover_the_tag(photos: Path) -> None:
    """A grey card over the tag wherever it shows, the EXIF kept: the photographs of a site without one."""
    for path in sorted(photos.glob("*.jpg")):
        found = exif.read_photo(path, photos)
        bgr = cv2.imread(str(path))
        for corners in apriltag.detect(cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)).values():
            centre = corners.mean(0)
            cv2.fillPoly(bgr, [((corners - centre) * 1.6 + centre).astype(np.int32)], (128, 128, 128))
        exif.write_jpeg(path, bgr[..., ::-1], found.focal_mm, found.focal_35mm, found.make, found.model)


def test_a_scan_needs_a_scale_and_a_bad_option_names_its_flag(site, tmp_path):
    for args, message in ((["--images", str(site["renders"] / "images")], "--apriltag-mm: nothing gives the scale"),
                          (["--images", str(site["renders"] / "images"), "--apriltag-mm", "x"],
                           "--apriltag-mm: 'x' is not allowed"),
                          (["--images", str(tmp_path), "--apriltag-mm", "80"], "holds no photographs")):
        result = run_cli("reconstruct", *args, "--out", str(tmp_path / "scan"))
        assert result.returncode == 2 and result.stderr.count("\n") == 1 and message in result.stderr, result.stderr
