"""From photographs alone to reports: reconstruct, inspect and survey on photographs with no truth
attached, as a site engineer's phone leaves them.

The photographs are Cycles renders of a small slab with two AprilTags beside it, 150 mm and 100 mm
(a 12-view walk at 320x240), written as JPEG with the EXIF a phone writes (make, model, focal length,
its 35 mm equivalent, time).  The sample's cameras.json, spec.json and gt_points.ply are moved out of
reach before any command runs; the test alone reads them, to measure the scale and camera errors.
One visit's EXIF says 28 mm where the lens is 26 mm (7.7 % off): SfM refines the focal length, and
the tags still give the scale.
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
from rebar_synth.capture import apriltag, camera_files
from rebar_synth.capture.cameras import PHONE_EQUIVALENT_FOCAL_MM, bar_bounds
from rebar_synth.cli.parser import parse_params
from rebar_synth.formats import exif
from rebar_synth.inspection import design_check
from rebar_synth.model import layouts
from rebar_synth.model.spec import bar_models
from rebar_synth.pipeline.capture_plan import APRILTAG_GAP_M, APRILTAG_LIFT_M
from rebar_synth.pipeline.sample_photos import frame_errors, photo_name, scan_errors, write_photos

SLAB = ["bars_x=4", "bars_y=4", "chairs=false", "spacing_x_m=0.12", "spacing_y_m=0.12"]
CAPTURE = ["--mode", "depth", "--images", "--views", "12", "--sampler", "walk", "--distance", "0.5-0.6", "--resolution",
           "320x240", "--preset", "draft"]
TAGS_MM = {0: 150.0, 1: 100.0}  # id 0 where `sample --apriltag-mm 150` puts it, id 1 on its left
TAGS = "0:150,1:100"
SECOND_TAG_OFFSET_M = -0.22  # along x from tag 0: in 8 of the 12 views, beside tag 0 in 6
TRUTH_FILES = ("cameras.json", "spec.json", "gt_points.ply", "colmap", "points.ply", "metrics.json", "coco.json",
               "masks")
WRONG_FOCAL_35MM = 28.0  # EXIF's claim; the renders' lens is PHONE_EQUIVALENT_FOCAL_MM (26 mm)
TAG_SPREAD_PCT = 1.0
SCALE_POINTS_ERROR_PCT = 0.5  # measured -0.12 %, as the tags gave on the same photographs


def _slab_with_two_tags(path: Path) -> Path:
    spec = layouts.make_spec("slab", 1, parse_params(SLAB))
    low, high = bar_bounds(bar_models(spec))
    centre = np.array([(low[0] + high[0]) / 2, low[1] - APRILTAG_GAP_M - apriltag.texture_side_m(
        TAGS_MM[0] / 1000, apriltag.CARD_QUIET_ZONE_CELLS) / 2, APRILTAG_LIFT_M])
    spec["markers"] = [{"type": "apriltag", "family": "36h11", "id": tag_id, "size_m": size_mm / 1000,
                        "center_m": (centre + [SECOND_TAG_OFFSET_M * tag_id, 0, 0]).round(6).tolist(), "yaw_deg": 0.0}
                       for tag_id, size_mm in TAGS_MM.items()]
    path.write_text(json.dumps(spec), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> dict:
    """The renders, a design a user would hold, and the truth moved to where no command looks."""
    root = tmp_path_factory.mktemp("site")
    sample = root / "capture"
    result = run_cli("sample", "--spec", str(_slab_with_two_tags(root / "drawn.json")), *CAPTURE, "--out", str(sample),
                     timeout=900)
    assert result.returncode == 0, result.stderr
    hidden = root / "hidden_truth"
    hidden.mkdir()
    shutil.copy(sample / "spec.json", root / "design.json")  # no defects: the design is the spec as drawn
    for name in TRUTH_FILES:
        shutil.move(str(sample / name), str(hidden / name))
    (root / "drawn.json").unlink()
    assert sorted(path.name for path in sample.iterdir()) == ["images"]  # nothing of the truth beside the photos
    return {"root": root, "renders": sample, "truth": hidden, "design": root / "design.json"}


@pytest.fixture(scope="module")
def survey(site) -> Path:
    visits = site["root"] / "visits"
    write_photos(site["renders"] / "images", visits / "2026-03-02", PHONE_EQUIVALENT_FOCAL_MM)
    write_photos(site["renders"] / "images", visits / "2026-03-09", WRONG_FOCAL_35MM)
    out = site["root"] / "survey"
    result = run_cli("survey", "--design", str(site["design"]), "--visits", str(visits / "2026-03-09"),
                     str(visits / "2026-03-02"), "--out", str(out), "--apriltag-mm", TAGS, timeout=900)
    assert result.returncode == 0, result.stderr
    (site["root"] / "survey_stdout.txt").write_text(result.stdout)
    return out


@pytest.mark.parametrize("visit", ["2026-03-02", "2026-03-09"])
def test_each_visit_is_reconstructed_at_true_scale_from_its_photographs_alone(site, survey, visit):
    scan = survey / visit / "scan"
    details = json.loads((scan / "reconstruction.json").read_text())
    assert details["status"] == "ok" and details["sfm"]["registered"] == 12
    assert all(entry["status"] == "registered" for entry in details["images"].values())
    assert details["camera_groups"][0]["focal_source"] == "EXIF 35 mm-equivalent focal length"
    assert details["scale"]["source"] == "apriltag" and details["scale"]["edge_spread_pct"] < 1.0
    tags = details["apriltag"]["tags"]  # the two sizes check each other
    assert {k: t["size_mm"] for k, t in tags.items()} == {"0": 150.0, "1": 100.0}, tags
    assert all(t["consistent"] and t["views"] >= 4 for t in tags.values()) and "warnings" not in details, details
    assert details["scale"]["spread_between_tags_pct"] < TAG_SPREAD_PCT, details["apriltag"]
    assert details["reprojection_error_px"] < 0.5
    assert {"features", "matching", "mapping", "scale_and_frame", "dense", "fusion"} <= set(details["seconds"])
    errors = scan_errors(site["truth"], scan)
    # The bound, 0.5 %, with EXIF right or 10 % off: SfM refines the focal length, and the scale follows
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
    both bars are found (3 of 6, errors within 10 mm).  The bars are 4 to 7 px wide in the photographs;
    under 5 px the cloud's circles name sizes from D10 to D32 for a D13 and a bar can leave too few points
    to be found: the report judges neither there, says so, and raises no issue (the slab is as designed).  The
    benchmark (bench --suite photos) measures them at a phone's resolution."""
    for visit in ("2026-03-02", "2026-03-09"):
        report = json.loads((survey / visit / "report" / "report.json").read_text())
        registration = report["registration"]
        assert registration["registered"] and registration["tilt_deg"] < 2 and registration["fine_rmse_mm"] < 12
        measured = [s for s in report["spacings"] if s["measured_mm"] is not None]
        assert len(measured) >= 2 and all(abs(s["error_mm"]) < 15 for s in measured), report["spacings"]
        sized = [bar for bar in report["bars"] if bar["measured"] is not None]
        assert len(sized) >= 4 and all(bar["measured"]["points"] > 100 for bar in sized)
        widths = [bar["width_px"] for bar in report["bars"]]  # measured: 4.2 to 6.4 px
        assert all(3.5 < width < 7.5 for width in widths), widths
        thin = [bar for bar in report["bars"] if not bar["resolved"]]  # measured: the five under 5 px
        assert all(bar["width_px"] < design_check.MIN_RESOLVED_WIDTH_PX for bar in thin) and len(thin) >= 3, widths
        assert all(bar["status"] in ("not_seen", "unresolved", "diameter_uncertain") for bar in thin), thin
        assert any(warning.startswith(f"{len(thin)} of 8 bars are under") for warning in report["warnings"]), report
        assert report["issues"] == [], report["issues"]
        assert (survey / visit / "report" / "plan.png").stat().st_size > 5_000
    printed = (survey.parent / "survey_stdout.txt").read_text()
    assert printed.count("0 issues\n  warning: ") == 2 and "0 persisting, 0 resolved, 0 not checked, 0 new" in printed
    summary = json.loads((survey / "survey.json").read_text())
    assert summary["inspected"] == ["2026-03-02", "2026-03-09"] and summary["failed"] == {}
    assert summary["tracking"]["checkpoints"] == ["2026-03-02", "2026-03-09"]


def test_a_tag_declared_10_percent_too_large_is_reported_inconsistent_and_left_out_of_the_scale(site, survey,
                                                                                               tmp_path):
    """Tag 1 is 100 mm; the user says 110.  Two tags cannot say which is wrong: tag 0, the frame tag (more
    views), keeps the scale, and the one line names tag 1 with the size it measures."""
    photos = survey.parent / "visits" / "2026-03-02"
    result = run_cli("reconstruct", "--images", str(photos), "--out", str(tmp_path / "scan"), "--apriltag-mm",
                     "0:150,1:110", timeout=600)
    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stdout.splitlines() if "warning:" in line]
    assert len(warnings) == 1 and "tag 1 is inconsistent: declared 110 mm, it measures " in warnings[0], result.stdout
    measured_mm = float(warnings[0].split("it measures ")[1].split(" mm")[0])
    assert abs(measured_mm - TAGS_MM[1]) < 1.0, warnings  # measured: 99.9 mm
    details = json.loads((tmp_path / "scan" / "reconstruction.json").read_text())
    tags = details["apriltag"]["tags"]
    assert tags["0"]["consistent"] and not tags["1"]["consistent"] and details["apriltag"]["frame_tag"] == 0
    assert abs(tags["1"]["off_agreed_scale_pct"] - 10) < TAG_SPREAD_PCT, tags
    assert abs(details["scale"]["spread_between_tags_pct"] - 10) < TAG_SPREAD_PCT and len(details["warnings"]) == 1
    assert abs(scan_errors(site["truth"], tmp_path / "scan")["scale_error_pct"]) < 0.5


def test_a_known_distance_clicked_in_the_photographs_gives_the_scale_and_the_ground_gives_up(site, survey, tmp_path):
    """--scale-points with two points, each at its pixels in three photographs: the tags' outer corners, as
    a user would click the ends of a tape (here at the true projections), 0.35 m apart."""
    spec = json.loads((site["truth"] / "spec.json").read_text())
    intrinsics, poses, _ = camera_files.read_cameras_json(site["truth"] / "cameras.json")
    K = np.array([[intrinsics.fx, 0, intrinsics.cx], [0, intrinsics.fy, intrinsics.cy], [0, 0, 1]])
    ends = []
    for marker, side in zip(spec["markers"], (max, min)):  # tag 0's corner away from tag 1, and tag 1's from tag 0
        corners = apriltag.tag_corners_world(np.array(marker["center_m"]), marker["size_m"])
        ends.append(side(corners, key=lambda corner: corner[0]))
    views = [0, 3, 6]  # both ends in view
    clicked = {"distance_mm": float(np.linalg.norm(ends[0] - ends[1]) * 1000),
               "points": [{photo_name(k): apriltag.project(end[None], K, poses[k])[0].tolist() for k in views}
                          for end in ends]}
    (tmp_path / "tape.json").write_text(json.dumps(clicked))
    photos = survey.parent / "visits" / "2026-03-02"
    result = run_cli("reconstruct", "--images", str(photos), "--out", str(tmp_path / "scan"), "--scale-points",
                     str(tmp_path / "tape.json"), timeout=600)
    assert result.returncode == 0, result.stderr
    assert "scale from scale points" in result.stdout and "warning" not in result.stdout, result.stdout
    details = json.loads((tmp_path / "scan" / "reconstruction.json").read_text())
    assert details["scale"]["source"] == "scale points" and details["up"]["source"] == "dominant ground plane"
    assert "apriltag" not in details
    errors = scan_errors(site["truth"], tmp_path / "scan")
    assert abs(errors["scale_error_pct"]) < SCALE_POINTS_ERROR_PCT, errors
    cloud = PlyData.read(str(tmp_path / "scan" / "points.ply"))["vertex"]
    assert np.ptp(np.percentile(np.asarray(cloud["z"]), [1, 99])) < 0.1  # Z up from the ground (measured 0.08 m)


@pytest.mark.parametrize("case, message", [
    ("no_focal_length", "have no EXIF focal length nor 35 mm equivalent; give --camera"),
    ("blurred", "of 12 images are blurred"),
    ("tag_covered", "tag 36h11 id 0, 1 not detected in any of 12 images; seen at most"),
    ("tag_in_one_view", "seen in only one of"),
    ("too_few_registered", "need 50%): the views overlap too little"),
])
def test_photographs_that_give_no_scan_say_why_on_one_line_and_exit_3(site, tmp_path, case, message):
    without = case == "no_focal_length"
    photos = write_photos(site["renders"] / "images", tmp_path / "photos", None if without else 26.0,
                          None if without else 4.2, blur_px=6.0 if case == "blurred" else 0.0)
    if case == "tag_covered":
        _cover_the_tag(photos)
    if case == "too_few_registered":
        _replace_with_noise(photos, keep=("IMG_0004.jpg", "IMG_0005.jpg", "IMG_0006.jpg", "IMG_0007.jpg"))
    kept = ("IMG_0002.jpg", "IMG_0009.jpg", "IMG_0010.jpg", "IMG_0011.jpg")  # of these, only 9 sees tag 0
    if case == "tag_in_one_view":
        for path in photos.glob("*.jpg"):
            if path.name not in kept:
                path.unlink()
    out = tmp_path / "scan"
    result = run_cli("reconstruct", "--images", str(photos), "--out", str(out), "--apriltag-mm", TAGS)
    assert result.returncode == 3, result.stderr
    assert result.stderr.startswith("unusable: ") and result.stderr.count("\n") == 1 and message in result.stderr
    details = json.loads((out / "reconstruction.json").read_text())
    assert details["status"] == "failed" and message in details["reason"]
    assert len(details["images"]) == (len(kept) if case == "tag_in_one_view" else 12)
    if case == "tag_in_one_view":  # tag 1 shows in IMG_0002 alone
        assert "id 0 seen in only one of 4 images (IMG_0009.jpg)" in result.stderr
        assert details["apriltag"]["seen"]["0"] == ["IMG_0009.jpg"]
        assert all(len(views) == 1 for views in details["apriltag"]["seen"].values()), details["apriltag"]
    if case == "tag_covered":
        assert details["apriltag"]["seen"] == {} and "tags" not in details["apriltag"]
    if case == "too_few_registered":
        failed = [name for name, entry in details["images"].items() if entry["status"] == "failed"]
        assert len(failed) >= 8 and all("not registered by SfM" in details["images"][n]["reason"] for n in failed)
        assert details["sfm"]["registered"] <= 4 and "apriltag" not in details
    if case == "blurred":
        assert all(entry["status"] == "blurred" for entry in details["images"].values()) and "sfm" not in details
    if case == "no_focal_length":
        assert all(entry["reason"] == "EXIF has no focal length" for entry in details["images"].values())
    assert not (out / "points.ply").exists()


def _replace_with_noise(photos: Path, keep: tuple) -> None:
    """Photographs of nothing (smoothed noise, about as sharp as the renders, same EXIF) but for ``keep``."""
    rng = np.random.default_rng(0)
    for path in sorted(photos.glob("*.jpg")):
        if path.name not in keep:
            found = exif.read_photo(path, photos)
            noise = cv2.GaussianBlur(rng.integers(0, 256, (found.height, found.width, 3)).astype(np.uint8), (0, 0), 0.9)
            exif.write_jpeg(path, noise, found.focal_mm, found.focal_35mm, found.make, found.model)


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


def test_a_scale_points_file_that_is_not_two_clicked_points_names_its_flag(tmp_path):
    one_point = {"distance_mm": 500, "points": [{"IMG_0001.jpg": [10, 20], "IMG_0002.jpg": [30, 40]}]}
    (tmp_path / "one.json").write_text(json.dumps(one_point))
    for path, message in ((tmp_path / "none.json", "is not readable as JSON"),
                          (tmp_path / "one.json", "is not allowed; allowed: a .json file")):
        result = run_cli("reconstruct", "--images", str(tmp_path), "--out", str(tmp_path / "scan"), "--scale-points",
                         str(path))
        assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
        assert result.stderr.startswith("error: --scale-points: ") and message in result.stderr, result.stderr


def test_the_frame_error_splits_into_tilt_turn_and_origin():
    tilt, turn = np.radians(0.7), np.radians(-2.0)
    about_x = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    about_z = np.array([[np.cos(turn), -np.sin(turn), 0], [np.sin(turn), np.cos(turn), 0], [0, 0, 1]])
    errors = frame_errors(about_z @ about_x, np.array([0.003, -0.004, 0.0]))
    assert errors == {"frame_tilt_deg": pytest.approx(0.7, abs=1e-3), "frame_turn_deg": pytest.approx(-2.0, abs=0.01),
                      "frame_origin_mm": pytest.approx(5.0)}


def test_the_photos_bench_inspects_a_kept_scan_again_and_keeps_its_reconstruction(site, survey, tmp_path):
    """bench --suite photos --reinspect: a scene kept by --keep-scans is inspected again at this commit; the
    row keeps the reconstruction's figures and commit beside the inspection's."""
    from rebar_synth.bench import photos_suite
    from rebar_synth.bench.kept_rows import measured_at
    from rebar_synth.bench.sections import Stamp

    scene = tmp_path / "kept" / "slab-000001"  # the tiny size's one scene, as --keep-scans names it
    shutil.copytree(site["truth"], scene / "truth")
    shutil.copytree(survey / "2026-03-02" / "scan", scene / "scan")
    rows = tmp_path / "rows"
    rows.mkdir()
    kept = json.loads((Path(__file__).parent / "data" / "photos_tiny_slab-000001.json").read_text(encoding="utf-8"))
    (rows / "slab-000001.json").write_text(json.dumps(kept), encoding="utf-8")
    stamp = Stamp("fedcba9", "2026-12-31", "bench", "here", "bpy")
    row = photos_suite.run_photos_suite("tiny", rows, stamp, reinspect=tmp_path / "kept")["rows"][0]
    assert json.loads((rows / "slab-000001.json").read_text(encoding="utf-8")) == row
    assert {k: row[k] for k in ("commit", "date", "reconstruct_s", "stages", "points")} == {
        k: kept[k] for k in ("commit", "date", "reconstruct_s", "stages", "points")}
    points = PlyData.read(str(scene / "scan" / "points.ply"))["vertex"].count
    assert row["report"]["segmentation"]["points"] == points != kept["report"]["segmentation"]["points"]
    assert row["report"]["diameters_from"]["photographs"] == 12 and abs(row["scale_error_pct"]) < 0.5
    assert measured_at(row) == f"`{kept['commit']}`, {kept['date']}; inspected again at `fedcba9`, 2026-12-31"


def test_the_dense_size_bench_makes_a_kept_scan_again_smaller_and_inspects_both(site, survey, tmp_path):
    """bench --suite photos-dense: the kept scan's cloud made again from its own sparse model at half the
    photographs' size, then both inspected; a rerun inspects the remade scan without making it again."""
    from rebar_synth.bench import dense_size_suite

    scene = tmp_path / "kept" / "slab-000001"
    shutil.copytree(site["truth"], scene / "truth")
    shutil.copytree(survey / "2026-03-02" / "scan", scene / "scan")
    result = dense_size_suite.run_dense_size_suite(tmp_path / "kept", sides=(160,))
    kept, remade = result["rows"]
    assert (kept["side_px"], remade["side_px"]) == (320, 160) and kept["scene"] == remade["scene"] == "slab-000001"
    assert 0 < remade["points"] < kept["points"] / 2  # a quarter of the pixels
    assert remade["report"]["diameters_from"]["photographs"] == 12  # the outlines still read the full photographs
    # the bars are judged by their width in the cloud's images: a quarter of the pixels loses bars, not as "missing"
    assert remade["report"]["cloud_image_scale"] == 0.5 and remade["report"]["issues"] == []
    assert "wide in the images the cloud was made from (50% size)" in remade["report"]["warnings"][0]
    remade_scan = scene / "scan-dense-160"
    assert PlyData.read(str(remade_scan / "points.ply"))["vertex"].count == remade["points"]
    assert abs(scan_errors(site["truth"], remade_scan)["scale_error_pct"]) < 0.5  # the same sparse model and frame
    made = (remade_scan / "points.ply").stat().st_mtime_ns
    again = dense_size_suite.run_dense_size_suite(tmp_path / "kept", sides=(160,))["rows"][1]
    assert (remade_scan / "points.ply").stat().st_mtime_ns == made and again["dense_s"] == remade["dense_s"]
    text = dense_size_suite.dense_size_report(result)
    assert "| slab-000001 | 160 px |" in text and "- 160 px, 1 scene: dense and fusion" in text
