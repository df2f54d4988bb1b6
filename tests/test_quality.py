"""Reconstruction quality (core/quality.py) on a known plane, bpy-free."""

from __future__ import annotations

import numpy as np

from rebar_synth.model import layouts, spec as spec_mod
from rebar_synth.truth import quality
from rebar_synth.capture.cameras import look_at, phone_intrinsics
from rebar_synth.truth.ground_truth import BarDistance

HEIGHT_M = 0.5
AWAY = np.array([50.0, 0.0, 0.0])  # ground far from the slab's bars: its true surface is the ground plane


def _ground_view():
    """A camera 0.5 m above the ground looking straight down: its z-depth is 0.5 m at every pixel."""
    intrinsics = phone_intrinsics(80, 60)
    depth = np.full((60, 80), HEIGHT_M, dtype=np.float32)
    return intrinsics, depth, look_at(AWAY + [0.0, 0.0, HEIGHT_M], AWAY)


def test_completeness_counts_only_the_visible_surface_inside_the_kept_region():
    intrinsics, depth, pose = _ground_view()
    everything, _ = quality.visible_surface([depth], [np.zeros(depth.shape, np.int32)], intrinsics, [pose])
    box = (AWAY - [1.0, 1.0, 0.01], AWAY + [0.0, 1.0, 0.01])  # the half of x <= 50 m
    kept, on_bar = quality.visible_surface([depth], [np.zeros(depth.shape, np.int32)], intrinsics, [pose], box)
    assert np.all(kept[:, 0] <= AWAY[0]) and not on_bar.any()
    assert 0.4 < len(kept) / len(everything) < 0.6
    # A reconstruction of exactly the kept half is complete there, and half complete against all it saw.
    far_bars = BarDistance(spec_mod.bar_models(layouts.make_spec("slab", 0)))
    inside = quality.quality(kept, kept, on_bar, far_bars, ground_z=0.0)
    against_all = quality.quality(kept, everything, np.zeros(len(everything), bool), far_bars, ground_z=0.0)
    assert inside["completeness"] == 1.0 and inside["accuracy_median_mm"] < 1e-3
    assert 0.4 < against_all["completeness"] < 0.6
