"""Blender geometry on real Blender (the bpy module): bars match their analytic spec."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rebar_synth.model import layouts, lod, spec as spec_mod
from rebar_synth.model.bar_geometry import Arc, tube_bounds
from rebar_synth.common.errors import UserError
from rebar_synth.truth.ground_truth import BarDistance

ASSETS = Path(__file__).resolve().parent.parent / "assets"
SMALL = {"slab": {"bars_x": 4, "bars_y": 3}, "column": {"height_m": 0.6}, "wall": {"length_m": 0.5, "height_m": 0.5},
         "beam": {"length_m": 0.8}}


def _build(bpy, spec):
    from rebar_synth.scene import build

    result = build.build(spec, assets_dir=ASSETS)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    depsgraph.update()
    return result, depsgraph


def _vertices(obj, depsgraph):
    from rebar_synth.scene.build import evaluated_mesh_arrays

    return evaluated_mesh_arrays(obj, depsgraph)[0]


@pytest.mark.parametrize("layout", layouts.LAYOUTS)
def test_every_layout_builds_and_each_bar_matches_its_spec(empty_blend, layout):
    bpy = empty_blend
    spec = layouts.make_spec(layout, 0, SMALL[layout], level_of_detail="plain")
    result, depsgraph = _build(bpy, spec)
    models = {m.id: m for m in spec_mod.bar_models(spec)}
    assert sorted(result.bar_objects) == sorted(models)
    distance = BarDistance(list(models.values()))
    on_bends = 0
    for bar_id, obj in result.bar_objects.items():
        model = models[bar_id]
        assert obj.name == f"Bar {bar_id:05d}" and obj["rebar_id"] == bar_id and obj.pass_index == bar_id
        vertices = _vertices(obj, depsgraph)
        lo, hi = tube_bounds(list(model.pieces), model.radius)
        assert np.abs(vertices.min(0) - lo).max() < 5e-4 and np.abs(vertices.max(0) - hi).max() < 5e-4, bar_id
        # Every vertex on the nominal surface (chord error of the plain level allowed): bends are
        # arcs of the spec's radius, or their vertices would sit off the analytic torus.
        ids, d = distance.query(vertices)
        assert d.max() < lod.FIXED["plain"].bend_sagitta_m + model.radius * (1 - np.cos(np.pi / 16)) + 1e-6
        on_bends += _count_on_arcs(vertices, model)
    if layout in ("column", "beam"):
        assert on_bends > 100  # ties and stirrups have their bends modelled


def _count_on_arcs(vertices, model):
    count = 0
    for piece in model.pieces:
        if isinstance(piece, Arc):
            w = vertices - piece.center
            alpha = np.mod(np.arctan2(w @ piece.e2, w @ piece.e1), 2 * np.pi)
            inside = (alpha > 0.05) & (alpha < piece.angle - 0.05)
            tube = np.hypot(np.hypot(w @ piece.e1, w @ piece.e2) - piece.radius, w @ piece.normal)
            count += int((inside & (np.abs(tube - model.radius) < 2e-4)).sum())
    return count


RIBBED = {"bars": [
    {"id": 1, "role": "main", "designation": "D16", "centerline_m": [[0, 0, 0.05], [0.3, 0, 0.05], [0.4, 0.1, 0.05]],
     "ribs": {"type": "transverse"}},
    {"id": 2, "role": "main", "designation": "D16", "centerline_m": [[0, 0.2, 0.05], [0.3, 0.2, 0.05]],
     "ribs": {"type": "bamboo"}},
    {"id": 3, "role": "main", "designation": "D16", "centerline_m": [[0, 0.4, 0.05], [0.3, 0.4, 0.05]],
     "ribs": {"type": "helical"}},
]}


@pytest.mark.parametrize("gsd_mm, ribs_expected", [(0.2, True), (1.0, False)])
def test_ribs_are_geometry_only_where_the_gsd_resolves_them(empty_blend, gsd_mm, ribs_expected):
    bpy = empty_blend
    spec = spec_mod.check(RIBBED | {"geometry": {"level_of_detail": "auto", "target_gsd_mm": gsd_mm}})
    result, depsgraph = _build(bpy, spec)
    models = spec_mod.bar_models(spec)
    for model in models:
        vertices = _vertices(result.bar_objects[model.id], depsgraph)
        _, d = BarDistance([model]).query(vertices, signed=True)
        outside = vertices[d > 0.5 * model.rib_height]
        rib_px = model.rib_height / (gsd_mm / 1000)
        assert (rib_px >= lod.RIB_MIN_PIXELS) == ribs_expected
        if ribs_expected:
            assert len(outside) > 100, model.rib_type
            assert d.max() == pytest.approx(model.rib_height, rel=0.1)  # ribs stand out by their height
        else:
            assert len(outside) == 0 and np.abs(d).max() < 1e-4, model.rib_type


def test_the_same_spec_gives_identical_geometry(empty_blend):
    bpy = empty_blend
    spec = layouts.make_spec("column", 2, SMALL["column"], level_of_detail="coarse")
    first, depsgraph = _build(bpy, spec)
    before = {i: _vertices(o, depsgraph) for i, o in first.bar_objects.items()}
    second, depsgraph = _build(bpy, spec_mod.check(spec))
    after = {i: _vertices(o, depsgraph) for i, o in second.bar_objects.items()}
    assert before.keys() == after.keys()
    assert all(np.array_equal(before[i], after[i]) for i in before)


def test_regenerating_replaces_the_previous_scene(empty_blend):
    bpy = empty_blend
    _build(bpy, layouts.make_spec("slab", 0, SMALL["slab"]))
    spec = layouts.make_spec("beam", 0, SMALL["beam"])
    _build(bpy, spec)
    bars = bpy.data.collections["Rebar Synth Bars"].objects
    assert len(bars) == len(spec["bars"])
    assert len([o for o in bpy.data.objects if o.name.startswith("Bar ")]) == len(spec["bars"])
    assert len([m for m in bpy.data.meshes if m.users == 0]) == 0


def test_appearance_and_light_come_from_the_spec(empty_blend):
    bpy = empty_blend
    spec = layouts.make_spec("slab", 0, SMALL["slab"], ground_type="plywood", lighting_type="hdri")
    result, depsgraph = _build(bpy, spec)
    obj = result.bar_objects[1]
    assert obj.evaluated_get(depsgraph).data.materials[0].name == "RebarSynth Steel v3"
    assert list(obj["rebar_base_color"]) == pytest.approx(spec["bars"][0]["appearance"]["base_color"])
    assert result.ground.data.materials[0].name == "RebarSynth Ground Plywood v4"
    world = bpy.context.scene.world
    environment = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeTexEnvironment")
    assert tuple(environment.image.size) == (512, 256)
    assert Path(environment.image.filepath).name == spec["lighting"]["file"].split(":")[1]

    sky_spec = layouts.make_spec("slab", 0, SMALL["slab"], lighting_type="sky")
    _build(bpy, sky_spec)
    assert any(n.bl_idname == "ShaderNodeTexSky" for n in bpy.context.scene.world.node_tree.nodes)
    assert bpy.data.objects["Rebar Synth Sun"].data.energy == pytest.approx(sky_spec["lighting"]["sun_strength"])


def test_a_missing_hdri_is_a_user_error(empty_blend, tmp_path):
    from rebar_synth.scene import build

    spec = layouts.make_spec("slab", 0, SMALL["slab"], lighting_type="hdri")
    spec["lighting"]["file"] = str(tmp_path / "missing.hdr")
    with pytest.raises(UserError, match=r"^lighting\.file: no such HDRI"):
        build.build(spec, assets_dir=ASSETS)


def _sift_features_on_the_ground(bpy, kind: str) -> int:
    """SIFT keypoints (OpenCV's defaults) in one draft render of a small slab on ``kind``, straight
    down from 0.7 m at 320 x 240 (about 2.5 mm a pixel), the ground's grain scaled to the capture as
    `sample` scales it."""
    import tempfile

    import cv2

    from rebar_synth.capture import render_presets
    from rebar_synth.capture.cameras import CaptureSettings, Intrinsics
    from rebar_synth.pipeline.capture_plan import _ground_texture_for_capture
    from rebar_synth.scene import render

    spec = layouts.make_spec("slab", 3, SMALL["slab"], ground_type=kind, lighting_type="hdri")
    lens = Intrinsics(320, 240, 300.0, 300.0, 160.0, 120.0)
    _ground_texture_for_capture(spec, CaptureSettings(distance_m=(0.7, 0.7)), lens)
    _build(bpy, spec)
    scene = bpy.context.scene
    render.configure(scene, lens, render_presets.preset("draft"), 0)
    down = np.eye(4)
    down[:3, :3] = np.diag([1.0, -1.0, -1.0])  # OpenCV axes: x along the world's, looking down
    down[:3, 3] = [0.3, -0.3, 0.7]  # beside the bars, over the ground
    cameras = render.place_cameras(scene, lens, [down])
    with tempfile.TemporaryDirectory() as folder:
        (path,) = render._render_each(scene, cameras, Path(folder), ".png", None)
        return len(cv2.SIFT_create().detect(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE), None))


def test_every_ground_gives_sfm_features_to_find(empty_blend):
    """The ground is what SfM registers a rebar mat against (its repeated crossings match anywhere).
    Plywood's grain once averaged its fine texture away: a slab default on it (seed 7) gave SfM 400-900
    features a view against about 3,000 on soil and failed to register."""
    counts = {kind: _sift_features_on_the_ground(empty_blend, kind) for kind in ("soil", "concrete", "plywood")}
    # measured: soil 1,650, concrete 1,854, plywood 1,516 (82 with the grain averaged in)
    assert min(counts.values()) >= 0.6 * max(counts.values()), counts
