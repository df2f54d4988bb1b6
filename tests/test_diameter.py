"""Diameter classification (Hough and least squares) and centrelines on synthetic bar points."""

from __future__ import annotations

import numpy as np
import pytest

from rebar_synth.inspection import diameter as dm

CENTRE = np.array([0.0013, -0.0008])  # off the origin, so a fit cannot succeed by assuming it
ALL_STANDARD = [(set_name, name, d) for set_name, cands in dm.CANDIDATE_SETS.items() for name, d in cands]


def arc_points(diameter_mm: float, span_deg: float, n: int, rng: np.random.Generator,
               noise_mm: float = 0.0) -> np.ndarray:
    """Points on an arc of a circle around CENTRE, facing a random direction, radial noise added."""
    facing = rng.uniform(0, 2 * np.pi)
    if span_deg >= 360:
        angles = facing + np.linspace(0, 2 * np.pi, n, endpoint=False)
    else:
        angles = facing + rng.uniform(-0.5, 0.5, n) * np.radians(span_deg)
    radii = diameter_mm / 2000.0 + rng.normal(0, noise_mm / 1000.0, n)
    return CENTRE + radii[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])


def unit(vector) -> np.ndarray:
    vector = np.asarray(vector, dtype=float)
    return vector / np.linalg.norm(vector)


def half_seen_ribbed_bar(diameter_mm: float, rng: np.random.Generator, length_m: float = 0.5,
                         n: int = 3000) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, axis point, axis direction): the camera-facing half of a tilted ribbed bar.

    0.3 mm noise; transverse rib crests 2 mm wide every 12 mm stand 0.5 mm proud; 2 % of the
    points are outliers scattered within three radii of the axis.
    """
    axis_point, axis = np.array([0.3, -0.2, 0.8]), unit([1.0, 0.35, 0.2])
    towards_camera = unit(np.cross(axis, [0.0, 0.0, 1.0]))
    across = np.cross(axis, towards_camera)
    radius = diameter_mm / 2000.0
    station = rng.uniform(-length_m / 2, length_m / 2, n)
    angle = rng.uniform(-np.pi / 2, np.pi / 2, n)
    on_crest = np.mod(station, 0.012) < 0.002
    r = radius + 0.5e-3 * on_crest + rng.normal(0, 0.3e-3, n)
    u_off, v_off = r * np.cos(angle), r * np.sin(angle)
    outliers = rng.choice(n, int(0.02 * n), replace=False)
    u_off[outliers], v_off[outliers] = rng.uniform(-3 * radius, 3 * radius, (2, len(outliers)))
    points = axis_point + station[:, None] * axis + u_off[:, None] * towards_camera + v_off[:, None] * across
    return points, axis_point, axis


def distance_to_line(point, line_point, line_direction) -> float:
    offset = np.asarray(point) - line_point
    return float(np.linalg.norm(offset - (offset @ line_direction) * line_direction))


# --- candidates -----------------------------------------------------------------------------

def test_standard_candidate_sets_hold_the_paper_and_astm_sizes():
    assert [d for _, d in dm.CANDIDATE_SETS["cns"]] == [9.53, 12.7, 15.9, 19.1, 22.2, 25.4, 28.7, 32.2]
    assert [name for name, _ in dm.CANDIDATE_SETS["astm"]] == [f"#{i}" for i in range(3, 12)]
    assert dm.resolve_candidates(["D10", "#4"]) == (("D10", 9.53), ("#4", 12.7))
    assert dm.resolve_candidates("ASTM") == dm.CANDIDATE_SETS["astm"]
    with pytest.raises(ValueError):
        dm.resolve_candidates(["D11"])


def test_nearest_designation():
    assert dm.nearest_designation(15.2) == "CNS D16"
    assert dm.nearest_designation(33.0, "astm") == "#10"
    assert dm.nearest_designation(float("nan")) is None


# --- Hough ----------------------------------------------------------------------------------

def test_hough_circle_counts_every_point_of_a_clean_circle_and_finds_its_centre():
    points = arc_points(19.1, 360, 300, np.random.default_rng(0))
    votes, centre = dm.hough_circle(points, 0.0191 / 2)
    assert votes == 300
    assert np.linalg.norm(centre - CENTRE) < 1e-9  # measured 1e-18 m: exact but for rounding


@pytest.mark.parametrize("span_deg", [360, 180, 120])
@pytest.mark.parametrize("set_name", list(dm.CANDIDATE_SETS))
def test_hough_names_every_standard_diameter_on_clean_sections(set_name, span_deg):
    candidates = dm.CANDIDATE_SETS[set_name]
    for seed, (name, diameter_mm) in enumerate(candidates):
        points = arc_points(diameter_mm, span_deg, 300, np.random.default_rng(seed))
        result = dm.classify_hough(points, candidates)
        assert result.designation == name, (span_deg, result.votes_per_candidate)
        assert np.linalg.norm(result.centre - CENTRE) < 1e-9  # measured at most 3e-18 m


@pytest.mark.parametrize("set_name,name,diameter_mm", ALL_STANDARD)
def test_hough_is_right_48_times_in_50_on_half_arcs_with_half_a_millimetre_of_noise(
        set_name, name, diameter_mm):
    candidates = dm.CANDIDATE_SETS[set_name]
    trials = 50
    right = sum(
        dm.classify_hough(arc_points(diameter_mm, 180, 200, np.random.default_rng(1000 + trial), noise_mm=0.5),
                          candidates).designation == name
        for trial in range(trials))
    assert right >= 48  # measured 50 of 50 for every size; two misses allowed


def test_hough_ignores_outliers_that_a_plain_fit_would_follow():
    rng = np.random.default_rng(3)
    points = np.vstack([arc_points(15.9, 180, 200, rng), CENTRE + rng.uniform(-0.03, 0.03, (40, 2))])
    assert dm.classify_hough(points).designation == "CNS D16"


# --- least squares --------------------------------------------------------------------------

@pytest.mark.parametrize("span_deg", [180, 120])
@pytest.mark.parametrize("diameter_mm", [9.53, 22.2, 32.2])
def test_lsq_recovers_the_radius_of_a_clean_arc(diameter_mm, span_deg):
    fit = dm.fit_circle_lsq(arc_points(diameter_mm, span_deg, 200, np.random.default_rng(5)))
    # measured at most 2e-17 m off and an rms of 6e-18 m: exact but for rounding
    assert abs(fit.radius_m - diameter_mm / 2000.0) < 1e-9
    assert np.linalg.norm(fit.centre - CENTRE) < 1e-9
    assert fit.inliers == 200 and fit.rms_m < 1e-12


def test_lsq_shrugs_off_outliers_on_a_noisy_half_arc():
    rng = np.random.default_rng(6)
    arc = arc_points(25.4, 180, 300, rng, noise_mm=0.3)
    points = np.vstack([arc, CENTRE + rng.uniform(-0.04, 0.04, (15, 2))])
    fit = dm.fit_circle_lsq(points)
    assert abs(fit.diameter_mm - 25.4) < 0.15  # measured 0.017 mm; over seeds 0-19 at most 0.11 mm
    assert dm.nearest_designation(fit.diameter_mm) == "CNS D25"


# --- sections and line instances ------------------------------------------------------------

def test_cross_sections_cut_the_bar_into_slices_and_drop_sparse_ones():
    points, axis_point, axis = half_seen_ribbed_bar(19.1, np.random.default_rng(7))
    lone = axis_point + 0.4 * axis  # a few points past the end make a slice too sparse to keep
    points = np.vstack([points, lone + np.random.default_rng(8).normal(0, 1e-3, (5, 3))])
    origin, direction, u, v = dm.axis_frame(points)
    assert abs(direction @ axis) > np.cos(np.radians(0.15))  # measured 0.07 deg; over seeds 0-19 at most 0.10
    assert abs(u @ direction) < 1e-12 and abs(v @ direction) < 1e-12 and abs(u @ v) < 1e-12
    sections = dm.cross_sections(points, origin, direction, u, v, 0.05)
    assert len(sections) == 10
    assert all(s.shape[1] == 2 and len(s) >= dm.MIN_SLICE_POINTS for s in sections)


@pytest.mark.parametrize("name,diameter_mm", [("CNS D10", 9.53), ("CNS D19", 19.1), ("CNS D32", 32.2)])
def test_inspect_line_names_a_half_seen_ribbed_bar_and_finds_its_axis(name, diameter_mm):
    points, axis_point, axis = half_seen_ribbed_bar(diameter_mm, np.random.default_rng(int(diameter_mm * 100)))
    line = dm.inspect_line(points)
    # Measured here and over 10 more seeds a size: every slice voted for the size; the least-squares
    # diameter 0.07-0.19 mm high (the ribs stand proud); the axis within 0.014 deg and 0.08 mm.
    assert line.designation_hough == name and line.vote_share >= 0.95
    assert line.designation_lsq == name and line.agree
    assert 0.0 < line.diameter_lsq_mm - diameter_mm < 0.3
    angle_deg = np.degrees(np.arccos(min(1.0, abs(line.centreline_direction @ axis))))
    assert angle_deg < 0.05
    for station in (-0.25, 0.0, 0.25):  # both ends and the middle of the bar
        on_fit = line.centreline_origin + station * line.centreline_direction
        assert distance_to_line(on_fit, axis_point, axis) < 0.15e-3
    # The centroid of a half-seen bar is off its axis by d / pi (a half circle's); the fitted centreline is not.
    assert distance_to_line(points.mean(axis=0), axis_point, axis) == pytest.approx(diameter_mm / 1000 / np.pi,
                                                                                   rel=0.05)


def test_a_dense_bar_is_measured_on_thinned_slices_as_closely_as_on_every_point(monkeypatch):
    points, _, axis = half_seen_ribbed_bar(19.1, np.random.default_rng(0), n=60_000)
    thinned, cap = dm.inspect_line(points), dm.MAX_SECTION_POINTS
    monkeypatch.setattr(dm, "MAX_SECTION_POINTS", len(points))
    every = dm.inspect_line(points)
    assert min(s.n_points for s in thinned.slices) > 5 * cap  # the slices were thinned
    assert thinned.designation_hough == every.designation_hough == "CNS D19" and thinned.vote_share == 1.0
    # Seeds 0-4 and D10, D19, D32 measured: the thinned diameter within 0.05 mm of every point's, the
    # axis within 0.01 deg; six times faster.
    assert thinned.diameter_lsq_mm == pytest.approx(every.diameter_lsq_mm, abs=0.05)
    assert np.degrees(np.arccos(min(1.0, abs(thinned.centreline_direction @ axis)))) < 0.02


def test_inspect_line_is_deterministic():
    points, _, _ = half_seen_ribbed_bar(15.9, np.random.default_rng(9), length_m=0.2, n=1200)
    first, second = dm.inspect_line(points), dm.inspect_line(points)
    assert first.designation_hough == second.designation_hough
    assert first.diameter_lsq_mm == second.diameter_lsq_mm
    assert np.array_equal(first.centreline_origin, second.centreline_origin)
    assert np.array_equal(first.centreline_direction, second.centreline_direction)


def test_inspect_line_on_a_stub_shorter_than_a_slice_still_finds_a_point_of_the_axis():
    # Long enough against its width for PCA to find the axis, which one slice cannot refine.
    points, axis_point, axis = half_seen_ribbed_bar(12.7, np.random.default_rng(10), length_m=0.045, n=400)
    line = dm.inspect_line(points)
    assert len(line.slices) == 1 and line.designation_hough == "CNS D13" and line.vote_share == 1.0
    # measured 0.38 mm, the worst of seeds 10-29 (median 0.09 mm): one slice of 400 points
    assert distance_to_line(line.centreline_origin, axis_point, axis) < 0.5e-3
    with pytest.raises(ValueError):
        dm.inspect_line(points[:5])
