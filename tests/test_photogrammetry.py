"""The sfm-mvs mode end to end: real Cycles renders, real pycolmap SfM, the CPU dense backend and
pycolmap's fusion, on a small textured scene; failure as a result; the CUDA choice."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
import pycolmap
import pytest

from conftest import run_cli
from rebar_synth.formats import ply
from rebar_synth.inspection import silhouette
from rebar_synth.model import layouts
from rebar_synth.model.spec import bar_models
from rebar_synth.recon import align, dense, sfm
from rebar_synth.truth.ground_truth import BarDistance, sample_surface

SMALL = ["--layout", "slab", "--seed", "1", "--param", "bars_x=4", "--param", "bars_y=4", "--param", "chairs=false",
         "--param", "spacing_x_m=0.12", "--param", "spacing_y_m=0.12", "--mode", "sfm-mvs", "--views", "12",
         "--sampler", "walk", "--distance", "0.5-0.6", "--resolution", "320x240", "--preset", "draft"]

# Three views of plain bars without a ground: nothing for SfM to register.
BARE = ["--layout", "slab", "--param", "bars_x=3", "--param", "bars_y=3", "--ground", "none", "--level-of-detail",
        "plain", "--views", "3", "--resolution", "160x120"]


@pytest.fixture(scope="module")
def sfm_sample(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sfm") / "sample"
    result = run_cli("sample", *SMALL, "--apriltag-mm", "150", "--out", str(out), timeout=900)
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="module")
def metrics(sfm_sample) -> dict:
    return json.loads((sfm_sample / "metrics.json").read_text())


def test_sfm_registers_the_small_scene_and_its_cameras_align_within_1_mm(metrics):
    sfm = metrics["photogrammetry"]["sfm"]
    assert sfm["registered"] >= 11, sfm  # measured 12 of 12; one view may drop elsewhere
    assert sfm["matcher"] == "sequential"  # a walk: neighbours in time are neighbours in space
    # measured 0.55 and 0.58 mm (two runs); 1 mm is what a usable run needs
    assert metrics["photogrammetry"]["alignment"]["camera_rmse_mm"] <= 1.0, metrics["photogrammetry"]["alignment"]


def test_dense_points_lie_on_the_true_surfaces(sfm_sample, metrics):
    quality = metrics["quality"]
    # Shares of points within 2 mm of a true surface (precision) and of the true surface within 2 mm of a
    # point (completeness); at 320x240 a pixel is 2-4 mm.  Measured 0.89 and 0.73.
    assert quality["precision"] == pytest.approx(0.89, abs=0.03), quality
    assert quality["completeness"] == pytest.approx(0.73, abs=0.06), quality
    # The bars (issue 15): a D10 bar is 4 px wide here and its matching windows hold the ground 50 mm
    # below, so at 320x240 the bars are the weak part (BENCHMARKS.md has the slab default at 640x480).
    # Measured: 29.1 % of the visible bar surface covered; 53.3 % of the points within 10 mm of a bar
    # are over 2 mm from every true surface (fattened); the rebar-labelled points a median 1.93 mm from
    # their bar.
    assert quality["completeness_bars"] == pytest.approx(0.29, abs=0.06), quality
    assert quality["fattened_share"] == pytest.approx(0.53, abs=0.08), quality
    assert quality["rebar_median_mm"] == pytest.approx(1.93, abs=0.4), quality
    spec = json.loads((sfm_sample / "spec.json").read_text())
    points = ply.read(sfm_sample / "points.ply")
    _, to_bars = BarDistance(bar_models(spec)).query(ply.xyz_of(points), exact_within=0.05)
    on_bars = points["instance"] > 0
    assert on_bars.sum() > 6000  # the bars themselves were reconstructed, not only the ground (measured 8,362)
    # the labels' own distances agree with the analytic ones
    assert np.median(to_bars[on_bars]) * 1000 == pytest.approx(quality["rebar_median_mm"], abs=0.01)


def test_labels_on_the_dense_cloud_agree_with_the_papers_nearest_neighbour_labels(metrics):
    assert metrics["label_agreement_nearest_neighbour"] >= 0.999  # measured 0.9998
    assert metrics["labels"]["rebar_points"] == pytest.approx(8400, rel=0.15)  # measured 8,362


def test_apriltag_calibration_recovers_the_true_scale_within_a_quarter_percent(metrics):
    tag = metrics["photogrammetry"]["apriltag"]
    assert tag["views"] >= 8  # measured 9 of the 12 views
    assert abs(tag["scale_error"]) <= 0.0025, tag  # measured -0.125 %


def test_the_sample_keeps_the_aligned_sparse_model_and_per_stage_times(sfm_sample, metrics):
    model = pycolmap.Reconstruction(sfm_sample / "sparse")
    assert model.num_reg_images() == metrics["photogrammetry"]["sfm"]["registered"]
    true = {f["image"].split("/")[-1]: np.array(f["camera_to_world_opencv"])[:3, 3]
            for f in json.loads((sfm_sample / "cameras.json").read_text())["frames"]}
    errors = [np.linalg.norm(c - true[name]) for name, c in align.camera_centres(model).items()]
    assert np.sqrt(np.mean(np.square(errors))) <= 1e-3  # already in the true frame: measured 0.55 mm
    assert {"features", "matching", "mapping", "alignment", "dense", "fusion"} <= set(
        metrics["photogrammetry"]["seconds"])
    assert not (sfm_sample / ".photogrammetry").exists()


def test_inspect_reads_the_samples_photographs_unless_told_not_to(sfm_sample, tmp_path):
    """The sample's sparse model and renders are its photographs.  At 320x240 most bars are under four
    pixels wide and keep the cloud's size; how well outlines size bars is test_silhouette.py's and the
    benchmark's (bench --suite inspect) to say."""
    sources = {}
    for switch in ("auto", "off"):
        out = tmp_path / switch
        result = run_cli("inspect", "--design", str(sfm_sample / "spec.json"), "--scan", str(sfm_sample),
                         "--out", str(out), "--silhouettes", switch)
        assert result.returncode == 0, result.stderr
        report = json.loads((out / "report.json").read_text())
        sized = [bar["measured"] for bar in report["bars"] if bar["measured"] is not None]
        sources[switch] = report["diameters_from"]
        assert sources[switch]["silhouettes"] + sources[switch]["cloud"] == len(sized) >= 4
        assert all(m["silhouette_stations"] >= silhouette.MIN_SAMPLES for m in sized if m["source"] == "silhouettes")
    assert sources["auto"]["photographs"] == _registered(sfm_sample)
    assert sources["off"]["photographs"] == sources["off"]["silhouettes"] == 0


def _registered(sample: Path) -> int:
    return json.loads((sample / "metrics.json").read_text())["photogrammetry"]["sfm"]["registered"]


def test_the_same_photographs_give_the_same_cameras_and_cloud_on_every_run(sfm_sample, tmp_path):
    """A sample is reproducible only if SfM and fusion are.  COLMAP's extractor numbered the images as its
    threads finished them, its bundle adjustment and its fusion (colmap#1621) raced on several threads:
    the images are numbered in name order and those two run on one thread.  The sweep's own threads each
    fill their own view."""
    model = pycolmap.Reconstruction(sfm_sample / "sparse")
    names = sorted(image.name for image in model.images.values())
    camera = next(iter(model.cameras.values()))
    lens = [sfm.CameraGroup(tuple(names), "PINHOLE", tuple(camera.params))]
    centres = []
    for run in range(2):
        result = sfm.run_sfm(sfm_sample / "images", names, lens, tmp_path / f"sfm{run}", "walk", sfm.SfmOptions(seed=1))
        centres.append(align.camera_centres(result.reconstruction))
    assert len(centres[0]) >= 11 and centres[0].keys() == centres[1].keys()
    assert all(np.array_equal(centres[0][name], centres[1][name]) for name in centres[0])
    clouds = [dense.reconstruct(dense.make_workspace(model, sfm_sample / "images", tmp_path / f"dense{run}"), "cpu").points
              for run in range(2)]
    assert len(clouds[0]) > 10000 and np.array_equal(*clouds)


def test_the_sweep_is_bounded_by_the_sparse_points_that_reproject_well(sfm_sample):
    """A few mistriangulated two-view points would stretch the sweep far over the mat: the ranging
    points are those within MAX_RANGING_ERROR_PX, and on the small scene that is nearly all of them."""
    model = pycolmap.Reconstruction(sfm_sample / "sparse")
    kept = dense.ranging_points(model)
    errors = np.array([p.error for p in model.points3D.values()])
    assert len(kept) == np.sum(errors <= dense.MAX_RANGING_ERROR_PX) >= 0.9 * len(errors)
    top = max(bar.points[:, 2].max() + bar.radius for bar in bar_models(json.loads((sfm_sample / "spec.json").read_text())))
    assert np.sort(kept[:, 2])[-5] < top + 0.02  # the fifth highest: as high as the sweep's range may end
    stray = pycolmap.Reconstruction()
    for z, error in ((0.05, 0.2), (0.40, 1.9)):
        stray.points3D[stray.add_point3D(np.array([0.0, 0.0, z]), pycolmap.Track(), np.zeros(3, np.uint8))].error = error
    assert dense.ranging_points(stray).tolist() == [[0.0, 0.0, 0.05]]


def test_pose_source_apriltag_places_the_model_without_the_true_cameras(tmp_path):
    out = tmp_path / "tag"
    result = run_cli("sample", *SMALL, "--pose-source", "apriltag", "--apriltag-mm", "150", "--out", str(out),
                     timeout=900)
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    # measured -0.14 %; a camera error of 1.09 mm (measured, not used to place the model); precision 0.885
    assert abs(metrics["photogrammetry"]["apriltag"]["scale_error"]) <= 0.0025
    assert metrics["photogrammetry"]["alignment"]["camera_rmse_mm"] <= 2.5
    assert metrics["quality"]["precision"] == pytest.approx(0.885, abs=0.03), metrics["quality"]


def test_pose_source_known_triangulates_with_the_exact_poses(tmp_path):
    out = tmp_path / "known"
    result = run_cli("sample", *SMALL, "--pose-source", "known", "--out", str(out), timeout=900)
    assert result.returncode == 0, result.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["photogrammetry"]["sfm"]["mapper"] == "known poses"
    assert metrics["photogrammetry"]["sfm"]["matcher"] == "spatial"  # the exact positions pair the views
    # measured 3,192 sparse points, precision 0.93, completeness 0.81
    assert metrics["photogrammetry"]["sfm"]["sparse_points"] > 2700
    assert metrics["quality"]["precision"] == pytest.approx(0.93, abs=0.03), metrics["quality"]
    assert metrics["quality"]["completeness"] == pytest.approx(0.81, abs=0.06), metrics["quality"]


def test_auto_matching_follows_the_capture():
    from rebar_synth.recon.sfm import choose_matcher

    assert choose_matcher("auto", 48, "walk") == "sequential"
    assert choose_matcher("auto", 48, "lanes") == "spatial"  # a lane's neighbour can be the capture's last frame
    assert choose_matcher("auto", 48, "lanes", has_priors=False) == "exhaustive"
    assert choose_matcher("auto", 48, "orbit") == "exhaustive"
    assert choose_matcher("auto", 400, "orbit", has_priors=False) == "exhaustive"
    assert choose_matcher("auto", 400, "time") == "sequential"
    assert choose_matcher("exhaustive", 48, "lanes") == "exhaustive"


def test_a_capture_sfm_cannot_register_fails_with_its_reason_and_no_labelled_file(tmp_path):
    out = tmp_path / "bare"
    result = run_cli("sample", *BARE, "--mode", "sfm-mvs", "--out", str(out), timeout=600)
    assert result.returncode == 3, result.stderr  # cli.EXIT_RECONSTRUCTION_FAILED
    assert "Traceback" not in result.stderr and result.stderr.strip().splitlines()[-1].startswith("failed: ")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "failed" and "SfM" in metrics["reason"]
    assert not (out / "points.ply").exists() and (out / "images").is_dir()


def test_the_cuda_dense_backend_is_chosen_where_pycolmap_has_cuda():
    if not pycolmap.has_cuda:
        assert dense.choose_backend() == "cpu"
        pytest.skip("this pycolmap is built without CUDA (the pycolmap-cuda12 package has it): "
                    "the CPU backend was chosen; PatchMatch stereo cannot run here")
    assert dense.choose_backend() == "cuda"


def test_icp_recovers_a_small_rigid_offset_of_the_true_surface():
    bars = bar_models(layouts.make_spec("slab", seed=2))
    surface = sample_surface(bars, density_per_m2=2e5, rng=np.random.default_rng(0)).points
    angle = np.radians(0.1)
    rotation = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    moved = surface[::3] @ rotation.T + np.array([0.0015, -0.001, 0.0008])
    rigid, report = align.icp_refine(moved, surface, max_distance_m=0.005)
    back = align.transform_points(rigid, moved)
    # measured: back onto the surface to 4e-16 m; the points moved 2.16 mm on average, turned 0.1 deg
    assert np.median(np.linalg.norm(back - surface[::3], axis=1)) < 1e-6
    assert report["mean_shift_mm"] == pytest.approx(2.16, abs=0.05)
    assert report["rotation_deg"] == pytest.approx(0.1, abs=0.005)



def test_a_dataset_records_a_failed_reconstruction_and_goes_on(tmp_path):
    result = run_cli("dataset", *BARE, "--mode", "sfm-mvs", "--count", "1", "--out", str(tmp_path / "ds"),
                     timeout=600)
    assert result.returncode == 1, result.stderr  # some samples failed
    document = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    entry = document["samples"][0]
    assert entry["status"] == "failed" and "SfM" in entry["reason"]
    assert document["splits"] == {"train": [], "val": []}
    assert not (tmp_path / "ds" / "points" / f"{entry['name']}.bin").exists()


def test_sweep_writes_a_row_per_run_and_a_chart_and_reuses_finished_runs(tmp_path):
    args = ["sweep", "--factor", "views", "--values", "2,3", "--seeds", "1", *BARE[:-4], "--resolution", "160x120",
            "--out", str(tmp_path)]
    first = run_cli(*args, timeout=600)
    assert first.returncode == 0, first.stderr
    with open(tmp_path / "sweep_views.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["value"], r["status"]) for r in rows] == [("2", "failed"), ("3", "failed")]
    assert all(r["reason"] for r in rows)
    chart = cv2.imread(str(tmp_path / "sweep_views.png"))
    assert chart is not None and chart.shape[0] > 100 and chart.std() > 10  # a drawn chart, not a blank
    stamp = (tmp_path / "runs" / "views-2" / "000000" / "metrics.json").stat().st_mtime_ns
    again = run_cli(*args, timeout=600)
    assert again.returncode == 0 and "0% of 1 ok" in again.stdout
    assert (tmp_path / "runs" / "views-2" / "000000" / "metrics.json").stat().st_mtime_ns == stamp
