"""The baseline segmenter's rules for telling one bar from two, on clouds built to the shapes that
photogrammetric slabs and lap splices give (tests/test_inspection.py runs it on real samples)."""

from __future__ import annotations

import numpy as np

from rebar_synth.inspection import segment

GROUND_POINTS = 60_000
BAR_POINTS = 20_000


def _bar(rng, x0, x1, y, r, n, arc_deg=100.0, noise_m=0.0003, z=0.05):
    """Points on the upper arc (what cameras above see) of a bar along x."""
    x = rng.uniform(x0, x1, n)
    angle = np.radians(rng.uniform(-arc_deg, arc_deg, n))
    radius = r + rng.normal(0.0, noise_m, n)
    return np.column_stack([x, y + radius * np.sin(angle), z + radius * np.cos(angle)])


def _ground(rng):
    n = GROUND_POINTS
    return np.column_stack([rng.uniform(-0.1, 1.1, n), rng.uniform(-0.2, 0.2, n), rng.normal(0.0, 0.0003, n)])


def test_a_bar_widened_by_points_inside_and_beside_it_stays_one_line():
    """Over a stretch of a D10 bar the stereo put points inside the steel and a skirt beside it, as on
    shiny photogrammetric bars: the section is wider there, but no second bar lies beside it."""
    rng = np.random.default_rng(0)
    r = 0.0048
    sunk = _bar(rng, 0.3, 0.6, 0.0, 0.45 * r, 2500, arc_deg=60.0, noise_m=0.0008)
    skirt = np.column_stack([rng.uniform(0.3, 0.6, 1500), rng.choice([-1, 1], 1500) * rng.uniform(r, r + 0.004, 1500),
                             0.05 + rng.uniform(-0.003, 0.002, 1500)])
    cloud = np.vstack([_ground(rng), _bar(rng, 0.0, 1.0, 0.0, r, BAR_POINTS), sunk, skirt])
    result = segment.segment(cloud)
    assert len(result.lines) == 1, [(line.id, len(line.voxels)) for line in result.lines]  # was 2: a "splice"
    on_bar = result.instance[GROUND_POINTS:GROUND_POINTS + BAR_POINTS]
    assert np.all(on_bar == on_bar[0]) and on_bar[0] > 0


def test_a_lap_splice_tied_beside_its_bar_is_a_bar_of_its_own():
    rng = np.random.default_rng(1)
    r = 0.0127  # D25, a column's lap
    cloud = np.vstack([_ground(rng), _bar(rng, 0.0, 1.0, 0.0, r, BAR_POINTS), _bar(rng, 0.4, 1.0, 2 * r, r, 12_000)])
    result = segment.segment(cloud)
    main = result.instance[GROUND_POINTS:GROUND_POINTS + BAR_POINTS]
    lap = result.instance[GROUND_POINTS + BAR_POINTS:]
    main_id, lap_id = np.bincount(main).argmax(), np.bincount(lap).argmax()
    assert main_id > 0 and lap_id > 0 and main_id != lap_id
    # measured 94.6 % and 96.7 %: the points where the two touch go either way
    assert np.mean(main == main_id) > 0.9 and np.mean(lap == lap_id) > 0.9


def _line(line_id, start, end, n=200):
    rng = np.random.default_rng(line_id)
    points = np.linspace(start, end, n) + rng.normal(0.0, 0.0005, (n, 3))
    return segment._line(line_id, points, np.arange(n)), points


def _bars_after_join(*segments):
    lines, points = zip(*(_line(k + 1, *ends) for k, ends in enumerate(segments)))
    offset = np.cumsum([0] + [len(p) for p in points[:-1]])
    for line, start in zip(lines, offset):
        line.voxels = line.voxels + start
    segment._join_lines(np.vstack(points), list(lines), segment.SegmentOptions())
    return [line.bar for line in lines]


def test_pieces_overlapping_along_one_axis_are_one_bar_and_pieces_end_to_end_are_not():
    along = ((0.0, 0.0, 0.05), (0.8, 0.0, 0.05))
    overlapping = ((0.5, 0.001, 0.05), (1.1, 0.001, 0.05))
    next_in_row = ((1.2, 0.0, 0.05), (1.5, 0.0, 0.05))  # a row of chairs: one after the other
    beside = ((0.2, 0.0096, 0.05), (0.7, 0.0096, 0.05))  # a D10 lap splice, two radii off
    bars = _bars_after_join(along, overlapping, next_in_row, beside)
    assert bars[0] == bars[1]
    assert len({bars[0], bars[2], bars[3]}) == 3
