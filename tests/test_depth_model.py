"""The depth mode's error model on synthetic depth maps: its statistics match its parameters."""

from __future__ import annotations

import numpy as np
import pytest

from rebar_synth.capture import cameras as cam
from rebar_synth.capture.depth_model import NOISELESS, DepthErrorModel, merge, view_points

K = cam.phone_intrinsics(320, 240)
POSE = cam.look_at(np.array([0.0, 0.0, 0.7]), np.zeros(3), up=(0.0, 1.0, 0.0))


def _plane(z=0.7, cos=1.0):
    return np.full((240, 320), z, dtype=np.float32), np.full((240, 320), cos, dtype=np.float32)


def test_noise_follows_sigma_of_depth():
    model = DepthErrorModel(grazing_start_deg=90, grazing_end_deg=90, edge_drop=0, hole_fraction=0,
                            outlier_fraction=0)
    for z in (0.4, 1.2):
        depth, cos = _plane(z)
        got = view_points(depth, cos, K, POSE, model, np.random.default_rng(0))
        residual = (got.depth - got.true_depth) / model.sigma(got.true_depth)
        assert abs(residual.mean()) < 0.02 and residual.std() == pytest.approx(1.0, abs=0.02)


def test_noiseless_points_back_project_onto_the_true_surface():
    depth, cos = _plane(0.7)
    got = view_points(depth, cos, K, POSE, NOISELESS, np.random.default_rng(0))
    assert len(got.points) == 320 * 240
    assert np.abs(got.points[:, 2]).max() < 1e-7  # the plane z = 0 seen from 0.7 m (float32 depth)
    uv, z = cam.project(got.points, POSE, K)
    assert np.allclose(uv, got.pixels + 0.5, atol=1e-5) and np.allclose(z, 0.7)


def test_grazing_views_drop_out_between_the_two_angles():
    model = DepthErrorModel(sigma_floor_m=0, sigma_at_1m=0, edge_drop=0, hole_fraction=0, outlier_fraction=0)
    depth = np.full((240, 320), 0.7, dtype=np.float32)
    angles = np.linspace(0, 89.9, 320)[None].repeat(240, 0)
    got = view_points(depth, np.cos(np.radians(angles)).astype(np.float32), K, POSE, model, np.random.default_rng(0))
    kept = angles[got.pixels[:, 1], got.pixels[:, 0]]
    assert kept.max() < model.grazing_end_deg
    share = np.isin(np.arange(320), got.pixels[:, 0])
    assert share[angles[0] < model.grazing_start_deg].all()


def test_holes_outliers_and_silhouettes_take_their_share():
    model = DepthErrorModel(grazing_start_deg=90, grazing_end_deg=90, edge_drop=0, hole_fraction=0.1,
                            outlier_fraction=0.02)
    depth, cos = _plane(0.7)
    got = view_points(depth, cos, K, POSE, model, np.random.default_rng(1))
    inliers = (~got.outlier).sum()
    assert inliers / depth.size == pytest.approx(0.9, abs=0.01)
    assert got.outlier.sum() / inliers == pytest.approx(0.02, abs=0.002)
    step = depth.copy()
    step[:, 160:] = 1.4
    edges = DepthErrorModel(sigma_floor_m=0, sigma_at_1m=0, grazing_start_deg=90, grazing_end_deg=90,
                            edge_drop=1.0, hole_fraction=0, outlier_fraction=0)
    got = view_points(step, cos, K, POSE, edges, np.random.default_rng(2))
    assert not np.isin([159, 160], got.pixels[:, 0]).any() and len(got.points) == 240 * 318


def test_merge_keeps_one_mean_point_per_voxel():
    points = np.array([[0.0001, 0.0001, 0.0], [0.0003, 0.0001, 0.0], [0.01, 0.0, 0.0]])
    colors = np.array([[0, 0, 0], [100, 50, 10], [9, 9, 9]], dtype=np.uint8)
    merged, rgb = merge(points, colors, 0.001)
    assert len(merged) == 2
    assert np.allclose(merged[np.argmin(merged[:, 0])], [0.0002, 0.0001, 0.0]) and [50, 25, 5] in rgb.tolist()
