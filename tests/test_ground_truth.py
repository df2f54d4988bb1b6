"""Analytic ground truth: samples on the nominal surface, area-uniform, exact distances."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from scipy.spatial import cKDTree

from rebar_synth.model import layouts, lod, rebar_tables, spec as spec_mod
from rebar_synth.model.bar_geometry import Arc, Line
from rebar_synth.truth.ground_truth import BarDistance, _primitives, _sample_torus, rib_tolerance, sample_surface


@pytest.fixture(scope="module")
def column_bars():
    return spec_mod.bar_models(layouts.make_spec("column", 4))


@pytest.fixture(scope="module")
def small_bars():
    """Short bars in contact and a bent tie: small enough for a dense brute-force grid."""
    z = 0.05 + 0.0159 / 2 + 0.0127 / 2
    return spec_mod.bar_models(spec_mod.check({"bars": [
        {"id": 1, "role": "main", "designation": "D16", "centerline_m": [[0.0, 0.0, 0.05], [0.25, 0.0, 0.05]]},
        {"id": 2, "role": "distribution", "designation": "D13", "centerline_m": [[0.1, -0.1, z], [0.1, 0.1, z]]},
        {"id": 3, "role": "tie", "designation": "D10", "bend_radius_m": 0.02,
         "centerline_m": [[0.0, 0.05, 0.05], [0.15, 0.05, 0.05], [0.15, 0.2, 0.08]]},
    ]}))


@pytest.mark.parametrize("layout", layouts.LAYOUTS)
def test_samples_lie_on_the_nominal_surface_with_their_bar(layout):
    bars = spec_mod.bar_models(layouts.make_spec(layout, 1))
    samples = sample_surface(bars, 50_000, rng=np.random.default_rng(0))
    ids, distance = BarDistance(bars).query(samples.points)
    assert distance.max() < 1e-9  # measured at most 3e-13 m: on the surface but for rounding
    assert np.array_equal(ids, samples.bar_id)
    assert np.allclose(np.linalg.norm(samples.normals, axis=1), 1.0)
    roles = {b.id: spec_mod.ROLES.index(b.role) for b in bars}
    assert all(roles[i] == r for i, r in zip(samples.bar_id[:500], samples.role[:500]))


def test_samples_are_area_uniform_across_segments_bends_and_caps(column_bars):
    """Counts per surface patch follow its area (chi-square), bends included."""
    prims = _primitives(column_bars)
    areas = np.array([p[3] for p in prims])
    n = 400_000
    samples = sample_surface(column_bars, n, rng=np.random.default_rng(1))
    # Recover each sample's patch from geometry, independently of how it was drawn.
    patch = _patch_of(samples.points, prims, column_bars)
    observed = np.bincount(patch, minlength=len(prims))
    expected = n * areas / areas.sum()
    keep = expected > 20
    chi2 = ((observed[keep] - expected[keep]) ** 2 / expected[keep]).sum()
    p_value = stats.chi2.sf(chi2, keep.sum() - 1)
    assert p_value > 1e-3, (chi2, keep.sum())


def test_bends_have_more_area_outside_than_inside(column_bars):
    """Pappus: the outer half of a bend holds phi*r*(pi*R + 2r), the inner phi*r*(pi*R - 2r)."""
    arc = next(p for b in column_bars for p in b.pieces if isinstance(p, Arc) and b.role == "tie")
    bar = next(b for b in column_bars if arc in b.pieces)
    points, _ = _sample_torus(arc, bar.radius, 200_000, np.random.default_rng(2))
    rel = points - arc.center
    in_plane = rel - np.outer(rel @ arc.normal, arc.normal)
    outer = np.linalg.norm(in_plane, axis=1) > arc.radius
    R, r = arc.radius, bar.radius
    expected = (np.pi * R + 2 * r) / (2 * np.pi * R)
    # 200,000 samples: a sampling error of 0.0011; measured 0.0004 off (0.002 at most over seeds 2-6)
    assert outer.mean() == pytest.approx(expected, abs=0.004)
    assert expected - 0.5 > 0.05  # 0.064 here: a naive (u, v)-uniform sampler would be 16 tolerances off


def _patch_of(points, prims, bars):
    """Index of the patch each point lies on (nearest within 1e-6 m)."""
    best = np.full(len(points), -1)
    for k, (kind, index, geom, _) in enumerate(prims):
        r = bars[index].radius
        if kind == "cylinder":
            w = points - geom.start
            t = w @ geom.direction
            radial = np.linalg.norm(w - np.outer(t, geom.direction), axis=1)
            on = (t > -1e-9) & (t < geom.length + 1e-9) & (np.abs(radial - r) < 1e-6)
        elif kind == "torus":
            w = points - geom.center
            z = w @ geom.normal
            x, y = w @ geom.e1, w @ geom.e2
            alpha = np.mod(np.arctan2(y, x), 2 * np.pi)
            tube = np.hypot(np.hypot(x, y) - geom.radius, z)
            on = (alpha <= geom.angle + 1e-9) & (np.abs(tube - r) < 1e-6)
        else:
            centre, normal = geom
            w = points - centre
            on = (np.abs(w @ normal) < 1e-9) & (np.linalg.norm(w, axis=1) <= r + 1e-9)
        best = np.where((best < 0) & on, k, best)
    assert (best >= 0).all()
    return best


def test_distances_agree_with_a_brute_force_reference(small_bars):
    """Against the nearest point of a 0.1 mm surface grid: never below it, at most 0.01 mm above.

    Beyond 1 mm from the surface a grid point 0.07 mm to the side lengthens the distance by under
    0.003 mm; measured at most 0.0022 mm, and every point's bar agreed."""
    grid, grid_ids = _surface_grid(small_bars, step=1e-4)
    tree = cKDTree(grid)
    rng = np.random.default_rng(3)
    lo = np.min([b.points.min(0) for b in small_bars], axis=0) - 0.05
    hi = np.max([b.points.max(0) for b in small_bars], axis=0) + 0.05
    queries = np.vstack([rng.uniform(lo, hi, (3000, 3)),
                         sample_surface(small_bars, 3000, rng=rng).points + rng.normal(0, 0.004, (3000, 3))])
    ids, distance = BarDistance(small_bars).query(queries)
    ref_distance, ref_index = tree.query(queries)
    outside = ref_distance > 1e-3  # inside points: the grid cannot see the interior
    error = ref_distance[outside] - distance[outside]
    assert error.min() > -1e-12 and error.max() < 1e-5
    assert (ids[outside] != grid_ids[ref_index[outside]]).sum() <= 2  # of about 5,300


def test_brute_force_over_every_chunk_matches_the_kd_tree(column_bars):
    rng = np.random.default_rng(4)
    surface = sample_surface(column_bars, 2000, rng=rng).points
    queries = np.vstack([rng.uniform([-0.4, -0.4, -0.1], [0.4, 0.4, 1.6], (2000, 3)),
                         surface + rng.normal(0, 0.003, surface.shape)])
    distance = BarDistance(column_bars)
    ids_k, dist_k = distance.query(queries, signed=True)
    ids_all, dist_all = distance.query_exhaustive(queries, signed=True)
    assert np.allclose(dist_k, dist_all, atol=1e-12)
    assert np.array_equal(ids_k, ids_all)


def test_points_inside_the_steel_measure_to_the_nearer_wall_or_cap():
    bars = spec_mod.bar_models(spec_mod.check({"bars": [
        {"id": 5, "role": "main", "designation": "D32", "centerline_m": [[0, 0, 0], [1, 0, 0]]}]}))
    r = bars[0].radius
    ids, d = BarDistance(bars).query(np.array([[0.5, 0.0, 0.0], [0.5, 0.01, 0.0], [0.003, 0.0, 0.0],
                                               [1.2, 0.0, 0.0], [1.1, r + 0.1, 0.0]]))
    assert np.allclose(d, [r, r - 0.01, 0.003, 0.2, np.hypot(0.1, 0.1)])
    assert (ids == 5).all()


def test_rib_tolerance_is_the_highest_modelled_rib(column_bars):
    assert rib_tolerance(column_bars) == pytest.approx(max(b.rib_height for b in column_bars))
    plain = spec_mod.bar_models(spec_mod.check({"bars": [
        {"id": 1, "role": "main", "designation": "D10", "centerline_m": [[0, 0, 0], [1, 0, 0]],
         "ribs": {"type": "plain"}}]}))
    assert rib_tolerance(plain) == 0.0
    assert rib_tolerance(column_bars, "plain") == 0.0  # ribs not modelled: nothing stands out
    assert rib_tolerance(column_bars, "auto", 2e-4) == pytest.approx(max(b.rib_height for b in column_bars))


def _surface_grid(bars, step):
    pts, ids = [], []
    for bar in bars:
        r = bar.radius
        around = np.arange(0, 2 * np.pi, step / r)
        for piece in bar.pieces:
            if isinstance(piece, Line):
                helper = np.array([0, 0, 1.0]) if abs(piece.direction[2]) < 0.9 else np.array([1.0, 0, 0])
                n1 = np.cross(piece.direction, helper)
                n1 /= np.linalg.norm(n1)
                n2 = np.cross(piece.direction, n1)
                t = np.arange(0, piece.length + step, step).clip(0, piece.length)
                ring = r * (np.outer(np.cos(around), n1) + np.outer(np.sin(around), n2))
                pts.append((piece.start + np.outer(t, piece.direction))[:, None, :] + ring[None])
            else:
                phi = np.arange(0, piece.angle + step / piece.radius, step / piece.radius).clip(0, piece.angle)
                outward = np.outer(np.cos(phi), piece.e1) + np.outer(np.sin(phi), piece.e2)
                centre = piece.center + piece.radius * outward
                ring = r * (np.cos(around)[None, :, None] * outward[:, None, :]
                            + np.sin(around)[None, :, None] * piece.normal)
                pts.append(centre[:, None, :] + ring)
        for end, normal in ((bar.pieces[0].start, bar.pieces[0].direction), (bar.pieces[-1].end, bar.pieces[-1].direction)):
            helper = np.array([0, 0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0, 0])
            n1 = np.cross(normal, helper)
            n1 /= np.linalg.norm(n1)
            n2 = np.cross(normal, n1)
            rho = np.arange(0, r, step)
            disc = (rho[:, None, None] * (np.cos(around)[None, :, None] * n1 + np.sin(around)[None, :, None] * n2))
            pts.append(end + disc)
        count = sum(p.size // 3 for p in pts) - sum(i.size for i in ids)
        ids.append(np.full(count, bar.id))
    return np.concatenate([p.reshape(-1, 3) for p in pts]), np.concatenate(ids)


def test_the_fast_query_is_exact_near_the_steel_and_close_beyond(column_bars):
    rng = np.random.default_rng(6)
    surface = sample_surface(column_bars, 3000, rng=rng)
    queries = np.vstack([surface.points + surface.normals * rng.uniform(0, 0.012, (3000, 1)),
                         rng.uniform([-0.6, -0.6, -0.1], [0.6, 0.6, 1.7], (3000, 3))])
    distance = BarDistance(column_bars)
    ids_fast, fast = distance.query(queries, exact_within=0.012)
    ids_exact, exact = distance.query_exhaustive(queries)
    near = exact <= 0.012
    assert near.sum() > 3000
    assert np.allclose(fast[near], exact[near], atol=1e-12) and np.array_equal(ids_fast[near], ids_exact[near])
    excess = fast[~near] - exact[~near]
    # measured: exact for more than half of the far points, at most 23 mm over (the nearest chunk's bound)
    assert excess.min() > -1e-12 and np.median(excess) < 1e-9 and excess.max() < 0.03


@pytest.mark.parametrize("rib_type", [t for t in spec_mod.RIB_TYPES if t != "plain"])
def test_ribs_are_modelled_from_two_pixels_and_finely_from_six(rib_type):
    """model/lod.py's thresholds tested at their values: 2 px of rib height for ribs, 6 px for full detail."""
    assert (lod.RIB_MIN_PIXELS, lod.FULL_RIB_PIXELS) == (2.0, 6.0)
    for size in rebar_tables.BAR_SIZES.values():
        radius, rib = size.diameter_mm / 2000, size.rib_height_mm / 1000

        def level(rib_px):
            return lod.resolve("auto", rib / rib_px, radius, rib, rib_type).level

        assert [level(px) for px in (1.999, 2.0, 2.001, 5.999, 6.0)] == ["plain", "coarse", "coarse", "coarse",
                                                                          "full"], size.designation
        assert lod.resolve("auto", rib / 6.0, radius, rib, "plain").level == "plain"  # nothing to model
