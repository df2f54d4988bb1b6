"""Spacing between centre lines and which bars are neighbours (inspection/spacing.py)."""

import numpy as np

from rebar_synth.inspection.spacing import Piece, bar_spacings, mean_spacing, spacing


def _vertical(owner, x, y, length=1.0):
    return Piece(owner, np.array([x, y, 0.0]), np.array([x, y, length]))


def test_spacing_is_the_mean_distance_over_the_overlap_and_none_when_apart():
    a = Piece(1, np.array([0.0, 0, 0]), np.array([1.0, 0, 0]))
    tilted = Piece(2, np.array([0.0, 0.10, 0]), np.array([1.0, 0.12, 0]))  # 0.10 to 0.12 m away
    # measured 0.11 - 6.5e-6 m: the distance is taken across the lines' bisector, not across the first line
    assert abs(spacing(a, tilted) - 0.11) < 2e-5
    assert spacing(a, Piece(3, np.array([0.0, 0, 0]), np.array([0.0, 1.0, 0]))) is None  # crossing
    assert spacing(a, Piece(4, np.array([2.0, 0.1, 0]), np.array([3.0, 0.1, 0]))) is None  # no overlap


def test_a_row_pairs_each_bar_with_the_next_only():
    row = [_vertical(i, 0.15 * i, 0.0) for i in range(1, 6)]
    pairs = bar_spacings(row)
    assert sorted(pairs) == [(i, i + 1) for i in range(1, 5)]
    assert all(abs(v - 0.15) < 1e-9 for v in pairs.values())


def test_a_column_perimeter_pairs_along_the_faces_not_across_corners_or_the_core():
    # 3 bars per side of a 0.3 m square: 8 bars, 8 face spacings of 0.15 m
    corners = [(0, 0), (0.15, 0), (0.3, 0), (0.3, 0.15), (0.3, 0.3), (0.15, 0.3), (0, 0.3), (0, 0.15)]
    pieces = [_vertical(i + 1, x, y) for i, (x, y) in enumerate(corners)]
    pairs = bar_spacings(pieces)
    assert len(pairs) == 8 and all(abs(v - 0.15) < 1e-9 for v in pairs.values())
    assert (1, 3) not in pairs and (2, 6) not in pairs


def test_ties_are_spaced_by_their_matching_sides():
    def tie(owner, z):
        c = [(0, 0), (0.4, 0), (0.4, 0.4), (0, 0.4)]
        return [Piece(owner, np.array([*c[k], z]), np.array([*c[(k + 1) % 4], z])) for k in range(4)]

    pieces = tie(1, 0.05) + tie(2, 0.20) + tie(3, 0.35)
    pairs = bar_spacings(pieces)
    assert set(pairs) == {(1, 2), (2, 3)} and all(abs(v - 0.15) < 1e-9 for v in pairs.values())
    assert abs(mean_spacing(tie(1, 0.05), tie(2, 0.20)) - 0.15) < 1e-9  # front to front, not front to back


def test_two_bars_turned_against_each_other_measure_their_mean_spacing_however_their_lines_split():
    """6 m bars 160 mm apart at one end and 140 mm at the other (0.19 degrees apart), one seen as one
    line, the other as three of uneven length: the mean over the overlap, 150 mm, as the design's
    own spacing is measured.  A median over line pairs took the one long pair at one end."""
    def point(second, x):
        return np.array([x, 0.16 - 0.02 * x / 6.0 if second else 0.0, 0.0])

    whole = [Piece(1, point(False, 0.0), point(False, 6.0))]
    split = [Piece(2, point(True, a), point(True, b)) for a, b in ((0.0, 0.5), (0.6, 1.2), (1.3, 6.0))]
    assert abs(mean_spacing(whole, split) - 0.15) < 0.0005  # measured 149.8 mm: the gaps between lines
    assert abs(mean_spacing(split, whole) - mean_spacing(whole, split)) < 1e-9


def test_a_tie_hooks_short_corner_pieces_do_not_move_its_spacing():
    def tie(owner, z, hook_z):
        c = [(0, 0), (0.4, 0), (0.4, 0.4), (0, 0.4)]
        sides = [Piece(owner, np.array([*c[k], z]), np.array([*c[(k + 1) % 4], z])) for k in range(4)]
        return sides + [Piece(owner, np.array([0.0, 0.05, hook_z]), np.array([0.05, 0.0, hook_z]))]

    assert abs(mean_spacing(tie(1, 0.05, 0.05), tie(2, 0.20, 0.23)) - 0.15) < 1e-9
