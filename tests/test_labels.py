"""Analytic label baking on a spec whose points lie near only some of its bars."""

from __future__ import annotations

import numpy as np

from rebar_synth.truth import labels
from rebar_synth.model import layouts
from rebar_synth.truth.ground_truth import BarDistance, sample_surface
from rebar_synth.model.spec import bar_models


def test_points_near_only_the_lowest_id_bar_still_get_its_classes():
    bars = bar_models(layouts.make_spec("slab", seed=0))
    first = min(bars, key=lambda bar: bar.id)
    on_first = sample_surface([first], density_per_m2=2e5, rng=np.random.default_rng(0)).points
    baked = labels.bake(on_first, BarDistance(bars))
    assert (baked.instance == first.id).all()
    assert (baked.semantic == labels.ROLE_CLASS[first.role]).all()
