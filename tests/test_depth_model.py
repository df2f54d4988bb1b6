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
        # 76,800 points: the sampling error of the mean is 0.0036 and of the std 0.0026; measured (seeds
        # 0-4) |mean| <= 0.005 and |std - 1| <= 0.003.  The bounds are about 4 of those errors.
        assert abs(residual.mean()) < 0.015 and residual.std() == pytest.approx(1.0, abs=0.01)


def test_noiseless_points_back_project_onto_the_true_surface():
    depth, cos = _plane(0.7)
    got = view_points(depth, cos, K, POSE, NOISELESS, np.random.default_rng(0))
    assert len(got.points) == 320 * 240
    assert np.abs(got.points[:, 2]).max() < 1e-7  # the plane z = 0 seen from 0.7 m (float32 depth)
    uv, z = cam.project(got.points, POSE, K)
    assert np.allclose(uv, got.pixels + 0.5, atol=1e-9) and np.allclose(z, 0.7)  # measured 3e-14 px off


def test_grazing_views_drop_out_between_the_two_angles():
    model = DepthErrorModel(sigma_floor_m=0, sigma_at_1m=0, edge_drop=0, hole_fraction=0, outlier_fraction=0)
    depth = np.full((240, 320), 0.7, dtype=np.float32)
    angles = np.linspace(0, 89.9, 320)[None].repeat(240, 0)
    got = view_points(depth, np.cos(np.radians(angles)).astype(np.float32), K, POSE, model, np.random.default_rng(0))
    kept = angles[got.pixels[:, 1], got.pixels[:, 0]]
    assert kept.max() < model.grazing_end_deg
    share = np.isin(np.arange(320), got.pixels[:, 0])
    assert share[angles[0] < model.grazing_start_deg].all()
    # Between the ends the survival falls linearly: in each 5-degree band, (end - its mean angle) / 20 of
    # the pixels are kept.  A band holds about 4,300 pixels (sampling error 0.008); measured over seeds
    # 0-4 within 0.014 of the line, so 0.03 is about 4 sampling errors.
    survived = np.zeros(angles.shape, bool)
    survived[got.pixels[:, 1], got.pixels[:, 0]] = True
    span = model.grazing_end_deg - model.grazing_start_deg
    for low in np.arange(model.grazing_start_deg, model.grazing_end_deg, 5.0):
        band = (angles[0] >= low) & (angles[0] < low + 5)
        expected = (model.grazing_end_deg - angles[0][band].mean()) / span
        assert survived[:, band].mean() == pytest.approx(expected, abs=0.03), low


def test_holes_outliers_and_silhouettes_take_their_share():
    model = DepthErrorModel(grazing_start_deg=90, grazing_end_deg=90, edge_drop=0, hole_fraction=0.1,
                            outlier_fraction=0.02)
    depth, cos = _plane(0.7)
    got = view_points(depth, cos, K, POSE, model, np.random.default_rng(1))
    inliers = (~got.outlier).sum()
    # The holes are a quantile of a random field, so exactly 10 % of the pixels (measured 0.9000); the
    # outliers are a rounded count (measured 0.02 - 6e-6).  The margins allow a few ties and one point.
    assert inliers / depth.size == pytest.approx(0.9, abs=1e-3)
    assert got.outlier.sum() / inliers == pytest.approx(0.02, abs=1e-4)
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
