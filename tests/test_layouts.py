"""Layout rules: defaults within the papers' ranges, valid, deterministic, with clear parameter errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rebar_synth.model import appearance, layouts, spec as spec_mod
from rebar_synth.model.bar_geometry import fillets
from rebar_synth.common.errors import UserError


@pytest.mark.parametrize("layout", layouts.LAYOUTS)
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_every_layout_gives_a_valid_spec_from_a_seed_alone(layout, seed):
    spec = layouts.make_spec(layout, seed)
    assert spec_mod.problems(spec) == []
    assert spec["layout"]["rule"] == layout and spec["seed"] == seed
    assert all(v is not None for v in spec["layout"]["params"].values())
    assert [b["id"] for b in spec["bars"]] == list(range(1, len(spec["bars"]) + 1))


def test_same_seed_same_spec_and_other_seeds_differ():
    first = spec_mod.dumps(layouts.make_spec("slab", 11))
    assert first == spec_mod.dumps(layouts.make_spec("slab", 11))
    assert first != spec_mod.dumps(layouts.make_spec("slab", 12))


def test_a_written_spec_replays_to_itself():
    spec = layouts.make_spec("column", 5)
    import json

    assert spec_mod.dumps(spec_mod.check(json.loads(spec_mod.dumps(spec)))) == spec_mod.dumps(spec)


def test_the_steel_finish_draws_each_bars_look_from_its_ranges_and_mixed_is_the_seeds_own():
    looks = {finish: [b["appearance"] for b in layouts.make_spec("slab", 4, steel_finish=finish)["bars"]]
             for finish in spec_mod.STEEL_FINISHES}
    assert looks["mixed"] == [b["appearance"] for b in layouts.make_spec("slab", 4)["bars"]]
    for finish, looks_of in looks.items():
        (metallic_low, metallic_high), (rough_low, rough_high), _ = appearance.STEEL_FINISHES[finish]
        assert all(metallic_low <= a["metallic"] <= metallic_high and rough_low <= a["roughness"] <= rough_high
                   for a in looks_of), finish
    assert max(a["metallic"] for a in looks["rusty"]) < min(a["metallic"] for a in looks["bright"])
    # a spec that names its finish replays to the same bars, and an unknown one is refused by name
    rusty = layouts.make_spec("slab", 4, steel_finish="rusty")
    bare = {**rusty, "bars": [{k: v for k, v in b.items() if k != "appearance"} for b in rusty["bars"]]}
    assert spec_mod.check(bare)["bars"] == rusty["bars"]
    with pytest.raises(UserError, match=r"^appearance\.finish: 'chrome' is not allowed; allowed: mixed, rusty, bright"):
        spec_mod.check({**rusty, "appearance": {**rusty["appearance"], "finish": "chrome"}})
    with pytest.raises(UserError, match=r"^appearance\.finish: \['rusty'\] is not allowed"):
        spec_mod.check({**bare, "appearance": {**rusty["appearance"], "finish": ["rusty"]}})


def test_slab_defaults_follow_the_synthetic_data_paper():
    for seed in range(20):
        params = layouts.make_spec("slab", seed)["layout"]["params"]
        assert 8 <= params["bars_x"] <= 14 and 8 <= params["bars_y"] <= 14
        assert 0.05 <= params["spacing_x_m"] <= 0.25 and 0.05 <= params["spacing_y_m"] <= 0.25


def test_slab_has_two_touching_orthogonal_layers_with_jitter_and_bow():
    spec = layouts.make_spec("slab", 3, {"chairs": False, "bow_m": 0.004})
    bars = spec_mod.bar_models(spec)
    bottom = [b for b in bars if b.role == "main"]
    top = [b for b in bars if b.role == "distribution"]
    assert len(bottom) == spec["layout"]["params"]["bars_x"] and len(top) == spec["layout"]["params"]["bars_y"]
    dz = top[0].points[0, 2] - bottom[0].points[0, 2]
    assert dz == pytest.approx(bottom[0].radius + top[0].radius)
    directions = np.array([b.points[-1] - b.points[0] for b in bottom])
    assert np.all(np.abs(directions[:, 0]) > 50 * np.abs(directions[:, 1]))  # along x, slightly rotated
    bowed = [b for b in bottom if len(b.points) > 2]
    assert bowed, "bending degree makes some bars bow"
    ys = [b.points[:, 1].mean() for b in bottom]
    spacing = spec["layout"]["params"]["spacing_x_m"]
    assert np.diff(ys) == pytest.approx(spacing, abs=2 * spec["layout"]["params"]["jitter_m"] + 0.005)


def test_column_ties_close_with_135_degree_hooks_and_mains_are_lapped():
    spec = layouts.make_spec("column", 0)
    bars = spec_mod.bar_models(spec)
    ties = [b for b in bars if b.role == "tie"]
    params = spec["layout"]["params"]
    assert len(ties) == math.floor((params["height_m"] - 0.1) / params["tie_spacing_m"]) + 1
    turns = [math.degrees(f.turn) for f in fillets(ties[0].points, ties[0].centreline_bend_radii)]
    assert turns == pytest.approx([135, 90, 90, 90, 135], abs=0.05)  # the tie rises slightly per loop
    mains = [b for b in bars if b.role == "main"]
    assert len(mains) == 4 * (params["bars_per_side"] - 1)
    splices = [b for b in bars if b.role == "splice"]
    assert len(splices) == len(mains) - 1
    assert all(s.points[-1, 2] == pytest.approx(params["lap_length_m"]) for s in splices)


@pytest.mark.parametrize("layout, role", [("column", "tie"), ("beam", "stirrup")])
@pytest.mark.parametrize("angle, extension_diameters, at_least_mm", [(90, 12, 0), (135, 6, 75), (180, 4, 65)])
def test_tie_hooks_bend_to_the_chosen_angle_and_run_on_by_the_standards_extension(layout, role, angle,
                                                                               extension_diameters, at_least_mm):
    spec = layouts.make_spec(layout, 0, {"hook_angle_deg": angle})
    assert spec_mod.problems(spec) == [] and spec["layout"]["params"]["hook_angle_deg"] == angle
    tie = next(b for b in spec_mod.bar_models(spec) if b.role == role)
    bends = fillets(tie.points, tie.centreline_bend_radii)
    per_hook = (len(bends) - 3) // 2  # the loop's three corners sit between the hooks' bends
    assert per_hook == (2 if angle == 180 else 1)
    turns = [math.degrees(f.turn) for f in bends]
    assert sum(turns[:per_hook]) == pytest.approx(angle, abs=0.05) and \
        sum(turns[-per_hook:]) == pytest.approx(angle, abs=0.05)  # the tie rises slightly per loop
    extension = max(extension_diameters * 2 * tie.radius, at_least_mm / 1000)
    for leg, bend in ((tie.points[1] - tie.points[0], bends[0]), (tie.points[-1] - tie.points[-2], bends[-1])):
        # measured: 0.006 to 0.029 mm long, the leg's share of the loop's rise
        assert np.linalg.norm(leg) - bend.tangent_length == pytest.approx(extension, abs=4e-5)


def test_circular_column_wall_and_beam():
    circular = spec_mod.bar_models(layouts.make_spec("column", 1, {"shape": "circular", "main_count": 10}))
    assert sum(b.role == "main" for b in circular) == 10
    wall = spec_mod.bar_models(layouts.make_spec("wall", 1))
    faces = {round(float(b.points[0, 1]), 3) for b in wall if b.role == "main"}
    assert len(faces) == 2  # vertical bars on two faces
    beam = spec_mod.bar_models(layouts.make_spec("beam", 1))
    stirrups = [b for b in beam if b.role == "stirrup"]
    assert stirrups and all(np.ptp(s.points[:, 0]) < 0.05 for s in stirrups)  # stirrups across the x axis


@pytest.mark.parametrize("layout, params, field", [
    ("slab", {"bars_x": 100}, "layout.params.bars_x"),
    ("slab", {"spacing_x_m": "wide"}, "layout.params.spacing_x_m"),
    ("slab", {"designation_x": "D17"}, "layout.params.designation_x"),
    ("slab", {"colour": 1}, "layout.params.colour"),
    ("slab", {"chairs": True, "cover_m": 0.01}, "layout.params.cover_m"),
    ("slab", {"spacing_x_m": 0.03, "designation_x": "D32", "chairs": False}, "layout.params.spacing_x_m"),
    ("slab", {"spacing_x_m": 0.04, "designation_x": "D32", "jitter_m": 0.01, "chairs": False}, "interpenetrate"),
    ("column", {"width_m": 0.16, "main_designation": "D32"}, "layout.params.width_m"),
    ("column", {"bars_per_side": 1.5}, "layout.params.bars_per_side"),
    ("column", {"hook_angle_deg": 120}, "layout.params.hook_angle_deg: 120 is not allowed; allowed: 90, 135, 180"),
    ("beam", {"hook_angle_deg": "90"}, "layout.params.hook_angle_deg"),
])
def test_bad_layout_parameters_name_the_parameter(layout, params, field):
    with pytest.raises(UserError, match=field.replace(".", r"\.").replace("[", r"\[")):
        layouts.make_spec(layout, 0, params)
