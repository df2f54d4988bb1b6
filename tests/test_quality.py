"""Reconstruction quality (truth/quality.py) and the usable-output judgement (truth/usability.py), bpy-free."""

from __future__ import annotations

import numpy as np
import pytest

from rebar_synth.model import layouts, spec as spec_mod
from rebar_synth.truth import quality, usability
from rebar_synth.capture.cameras import look_at, phone_intrinsics
from rebar_synth.pipeline.sample import visible_surface
from rebar_synth.truth.ground_truth import BarDistance, sample_surface

HEIGHT_M = 0.5
AWAY = np.array([50.0, 0.0, 0.0])  # ground far from the slab's bars: its true surface is the ground plane


def _ground_view():
    """A camera 0.5 m above the ground looking straight down: its z-depth is 0.5 m at every pixel."""
    intrinsics = phone_intrinsics(80, 60)
    depth = np.full((60, 80), HEIGHT_M, dtype=np.float32)
    return intrinsics, depth, look_at(AWAY + [0.0, 0.0, HEIGHT_M], AWAY)


def test_completeness_counts_only_the_visible_surface_inside_the_kept_region():
    intrinsics, depth, pose = _ground_view()
    everything, _ = visible_surface([depth], [np.zeros(depth.shape, np.int32)], intrinsics, [pose])
    box = (AWAY - [1.0, 1.0, 0.01], AWAY + [0.0, 1.0, 0.01])  # the half of x <= 50 m
    kept, on_bar = visible_surface([depth], [np.zeros(depth.shape, np.int32)], intrinsics, [pose], box)
    assert np.all(kept[:, 0] <= AWAY[0]) and not on_bar.any()
    assert 0.4 < len(kept) / len(everything) < 0.6
    # A reconstruction of exactly the kept half is complete there, and half complete against all it saw.
    far_bars = BarDistance(spec_mod.bar_models(layouts.make_spec("slab", 0)))
    inside = quality.quality(kept, kept, on_bar, far_bars, ground_z=0.0)
    against_all = quality.quality(kept, everything, np.zeros(len(everything), bool), far_bars, ground_z=0.0)
    assert inside["completeness"] == 1.0 and inside["accuracy_median_mm"] < 1e-3
    assert 0.4 < against_all["completeness"] < 0.6


def test_the_visible_surface_names_the_bar_of_each_point_and_can_keep_the_bars_alone():
    intrinsics, depth, pose = _ground_view()
    instance = np.zeros(depth.shape, np.int32)
    instance[:, :20] = 5  # a quarter of the image shows bar 5
    everything, bar_id = visible_surface([depth], [instance], intrinsics, [pose])
    assert set(np.unique(bar_id)) == {0, 5} and 0.2 < (bar_id == 5).mean() < 0.3
    bars, bars_id = visible_surface([depth], [instance], intrinsics, [pose], bars_only=True)
    assert np.all(bars_id == 5) and len(bars) == (bar_id == 5).sum()


@pytest.fixture(scope="module")
def slab_surface():
    """The true bar surface of a small slab, its distances, and the ground it stands on."""
    bars = spec_mod.bar_models(layouts.make_spec("slab", 0, {"bars_x": 3, "bars_y": 3}))
    truth = sample_surface(bars, density_per_m2=1 / 0.002 ** 2, rng=np.random.default_rng(1))
    ground = np.column_stack([np.random.default_rng(2).uniform(-0.2, 0.8, (20_000, 2)), np.zeros(20_000)])
    return truth, BarDistance(bars), ground


@pytest.mark.parametrize("kept_share", [0.0, 0.3, 1.0])
def test_bar_completeness_alone_equals_qualitys_bar_completeness(slab_surface, kept_share):
    truth, distance, ground = slab_surface
    keep = np.random.default_rng(3).uniform(size=len(truth.points)) < kept_share
    cloud = np.vstack([truth.points[keep], ground])
    _, to_bars = distance.query(cloud, exact_within=0.01)
    visible = np.vstack([truth.points, ground])
    visible_bar = np.concatenate([truth.bar_id, np.zeros(len(ground), np.int32)])
    full = quality.quality(cloud, visible, visible_bar, distance, ground_z=0.0)
    alone = quality.bar_completeness(cloud, to_bars, visible, visible_bar)
    assert alone == full["completeness_bars"]
    if kept_share == 0.0:  # the ground alone: it covers only the undersides of bars within 2 mm of it
        assert alone < 0.01
    elif kept_share == 1.0:
        assert alone == 1.0
    else:  # a kept point covers itself and its neighbours within 2 mm: more than its share
        assert kept_share < alone < 1.0


def test_bar_completeness_is_none_where_the_cameras_saw_no_bar(slab_surface):
    _, _, ground = slab_surface
    assert quality.bar_completeness(ground, np.ones(len(ground)), ground, np.zeros(len(ground), np.int32)) is None


# ------------------------------------------------------------------ usable output (truth/usability.py)

def _judge(completeness=0.8, camera_mm=0.2, seen=(1, 2), labels=None):
    labels = np.repeat([1, 2], 50) if labels is None else labels
    return usability.judge(completeness, camera_mm, list(seen), labels)


def test_a_cloud_that_passes_every_check_is_usable():
    assert _judge() == {"ok": True, "failures": [], "completeness_bars": 0.8, "camera_rmse_mm": 0.2, "bars_seen": 2,
                        "bars_missing": []}


@pytest.mark.parametrize("completeness, ok", [(0.5, True), (0.4999, False), (0.0, False)])
def test_usable_needs_half_the_visible_bar_surface(completeness, ok):
    judged = _judge(completeness=completeness)
    assert judged["ok"] is ok
    if not ok:
        assert judged["failures"] == [f"the cloud covers {completeness:.1%} of the visible bar surface, under 50%"]


def test_a_capture_that_saw_no_bar_is_not_usable():
    assert _judge(completeness=None)["failures"] == ["the cameras saw no bar"]


@pytest.mark.parametrize("camera_mm, ok", [(0.0, True), (0.99, True), (1.0, False), (None, False)])
def test_usable_needs_cameras_under_a_millimetre(camera_mm, ok):
    assert _judge(camera_mm=camera_mm)["ok"] is ok


@pytest.mark.parametrize("labelled, ok", [(usability.MIN_BAR_POINTS, True), (usability.MIN_BAR_POINTS - 1, False)])
def test_every_seen_bar_must_be_in_the_cloud(labelled, ok):
    labels = np.concatenate([np.full(50, 1), np.full(labelled, 2), np.zeros(100, int)])
    judged = _judge(labels=labels)
    assert judged["ok"] is ok
    assert judged["bars_missing"] == ([] if ok else [2])
    if not ok:
        assert judged["failures"] == ["1 of the 2 bars the cameras see is missing from the cloud (ids 2)"]


def test_a_bar_counts_as_seen_from_a_square_centimetre_of_its_surface():
    visible_bar = np.concatenate([np.full(usability.MIN_SEEN_POINTS, 3), np.full(usability.MIN_SEEN_POINTS - 1, 4),
                                  np.zeros(500, int)])
    assert usability.seen_bars(visible_bar) == [3]


def test_a_run_without_a_cloud_or_judgement_is_not_usable():
    failed = usability.not_reconstructed("SfM made no model from 4 images")
    assert failed["ok"] is False and failed["failures"] == ["SfM made no model from 4 images"]
    assert usability.usable_of({"status": "ok"})["ok"] is False
    assert usability.usable_of({"usable": _judge()})["ok"] is True


def test_fattening_splits_into_points_in_the_air_beside_a_bar_and_points_inside_its_steel():
    spec = layouts.make_spec("slab", 0, {"bars_x": 3, "bars_y": 3})
    bar = next(b for b in spec["bars"] if b["id"] == 5)  # a top-layer bar: nothing lies above it
    axis = np.asarray(bar["centerline_m"])
    along = np.vstack([a + t * (b - a) for a, b in zip(axis[:-1], axis[1:]) for t in np.linspace(0, 1, 5)[:-1]])
    along = along[1:]  # the first lies on the bar's end face
    radius = bar["diameter_mm"] / 2000
    up = np.array([0.0, 0.0, 1.0])
    on_top, in_air, in_steel = along + radius * up, along + (radius + 0.004) * up, along + 0.25 * radius * up
    cloud = np.vstack([on_top, on_top, in_air, in_steel])  # half on the surface, a quarter each off it
    distance = BarDistance(spec_mod.bar_models(spec))
    measured = quality.quality(cloud, on_top, np.full(len(on_top), 5), distance, ground_z=0.0)
    assert measured["fattened_share"] == pytest.approx(0.5, abs=1e-3)
    assert measured["fattened_in_air_share"] == pytest.approx(0.25, abs=1e-3)
    assert measured["fattened_in_steel_share"] == pytest.approx(0.25, abs=1e-3)
