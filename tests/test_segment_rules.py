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


def _mat_of_three(rng, n=6000, r=0.0065, spacing=0.05):
    """Three D13 bars along x, 1.5 m long and ``spacing`` apart: (points, bar of each point)."""
    bars = [_bar(rng, 0.0, 1.5, k * spacing, r, n) for k in range(3)]
    return np.vstack(bars), np.repeat(np.arange(3), n)


def _turned(direction_deg, n):
    angle = np.radians(direction_deg)
    return np.tile([np.cos(angle), np.sin(angle), 0.0], (n, 1))


def _bars_per_line(points, bar_of, directions, options=segment.SegmentOptions()):
    lines, _ = segment._line_instances(points, np.arange(len(points)), directions, options)
    return sorted(tuple(np.unique(bar_of[line.voxels]).tolist()) for line in lines)


def test_parallel_bars_whose_directions_all_lean_a_degree_are_split_across_their_own_axis():
    """On photogrammetric bars the points' directions can all lean by a degree or more (1.5 on an
    unseen slab seed).  Along that axis a 1.5 m bar smears 39 mm across, and bars 50 mm apart meet."""
    points, bar_of = _mat_of_three(np.random.default_rng(2))
    directions = _turned(1.5, len(points))
    assert _bars_per_line(points, bar_of, directions) == [(0,), (1,), (2,)]
    group_axis_only = segment.SegmentOptions(own_axis_rounds=0)
    assert any(len(bars) > 1 for bars in _bars_per_line(points, bar_of, directions, group_axis_only))


def test_points_leaning_off_their_bar_do_not_string_parallel_bars_into_an_oblique_line():
    """A fifth of each bar's points lean 16 degrees off it, as a share did on that slab: as a direction
    group of their own they made lines across several bars."""
    rng = np.random.default_rng(3)
    points, bar_of = _mat_of_three(rng)
    directions = _turned(0.0, len(points))
    leaning = rng.random(len(points)) < 0.2
    directions[leaning] = _turned(16.0, leaning.sum())
    assert _bars_per_line(points, bar_of, directions) == [(0,), (1,), (2,)]
    no_skip = segment.SegmentOptions(skip_found_lines=False)
    assert any(len(bars) > 1 for bars in _bars_per_line(points, bar_of, directions, no_skip))


def test_a_row_of_chairs_under_a_bar_bridged_by_stray_points_is_told_apart():
    """A row of D10 chairs runs under a D16 bar, 28 mm between their axes, the whole bar's length (so
    no stretch of the bar is alone for the splice rule), and stray points at 4 mm steps in the gap join
    the two at DBSCAN's 6 mm.  A tighter DBSCAN finds the two bars."""
    rng = np.random.default_rng(4)
    bar = _bar(rng, 0.0, 1.0, 0.0, 0.008, 6000, arc_deg=150.0, z=0.067)  # its fattened flanks reach down
    chairs = _bar(rng, 0.0, 1.0, -0.018, 0.005, 3000, z=0.045)
    gap_direction = np.array([-0.018, -0.022]) / np.hypot(0.018, 0.022)
    steps = np.array([0.012, 0.016, 0.020])  # from the bar's axis: its surface is at 8 mm, the chair's at 23
    stray = np.column_stack([rng.uniform(0.0, 1.0, 60), *(np.repeat(steps, 20) * gap_direction[:, None])])
    stray[:, 2] += 0.067
    points = np.vstack([bar, chairs, stray])
    bar_of = np.repeat([0, 1, 2], [len(bar), len(chairs), len(stray)])
    directions = _turned(0.0, len(points))
    bars = [line for line in _bars_per_line(points, bar_of, directions) if line != (2,)]
    assert bars == [(0,), (1,)] or bars == [(0, 2), (1,)] or bars == [(0,), (1, 2)], bars
    one_eps = segment.SegmentOptions(apart_eps_m=0.0)
    assert _bars_per_line(points, bar_of, directions, one_eps) == [(0, 1, 2)]


def _chair(line_id, y0, z_top=0.045, r=0.005, length=0.238):
    """A chair's two legs and its top as line pieces, each stopping short of its bends."""
    return [_line(line_id, (0.0, y0, 0.0), (0.0, y0, z_top - 0.015)),
            _line(line_id + 1, (0.0, y0 + 0.02, z_top), (0.0, y0 + length - 0.02, z_top)),
            _line(line_id + 2, (0.0, y0 + length, z_top - 0.015), (0.0, y0 + length, 0.0))]


def test_a_bend_meets_the_next_line_within_a_dozen_radii_so_a_row_of_chairs_stays_apart():
    """Two D10 chairs in a row, 0.126 m apart: the first one's top meets the next one's leg 0.146 m past
    its end, a real bend within 0.03 m."""
    pieces = _chair(1, 0.0) + _chair(4, 0.364)
    lines, points = zip(*pieces)
    offset = np.cumsum([0] + [len(p) for p in points[:-1]])
    for line, start in zip(lines, offset):
        line.voxels = line.voxels + start
    segment._join_lines(np.vstack(points), list(lines), segment.SegmentOptions(), {line.id: 0.005 for line in lines})
    bars = [line.bar for line in lines]
    assert bars[0] == bars[1] == bars[2] and bars[3] == bars[4] == bars[5] and bars[0] != bars[3], bars
    segment._join_lines(np.vstack(points), list(lines), segment.SegmentOptions())  # the fixed 0.15 m reach
    assert len({line.bar for line in lines}) == 1
