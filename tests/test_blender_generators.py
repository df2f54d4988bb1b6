"""Live generators and hand edits through the real bpy module: what a Blender user changes on screen is
what the spec read back says (scene/read_back.py), and a generator's rebuild keeps the edits."""

from __future__ import annotations

import numpy as np
import pytest

from rebar_synth.model import layouts, spec as spec_mod

SLAB = {"bars_x": 4, "bars_y": 4, "chairs": False, "bow_m": 0.0}  # straight bars: an end moved stays valid


@pytest.fixture
def ui(empty_blend):
    import rebar_synth

    rebar_synth.register()
    yield empty_blend
    rebar_synth.unregister()


def add(bpy, kind, location=(0.0, 0.0, 0.0), **params):
    from rebar_synth.scene import generators

    return generators.add(bpy.context.scene, kind, location, **params)


def read(bpy):
    from rebar_synth.scene import read_back

    return read_back.scene_spec(bpy.context.scene)


def bars_by_id(spec):
    return {bar["id"]: bar for bar in spec["bars"]}


def bar(bpy, bar_id):
    return bpy.data.objects[f"Bar {bar_id:05d}"]


def select_only(bpy, *objects):
    bpy.context.view_layer.update()  # objects linked since the last update are not selectable before it
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]


def move_vertex_in_edit_mode(bpy, obj, index, offset):
    import bmesh

    select_only(bpy, obj)
    bpy.ops.object.mode_set(mode="EDIT")
    mesh = bmesh.from_edit_mesh(obj.data)
    mesh.verts.ensure_lookup_table()
    mesh.verts[index].co.z += offset
    bmesh.update_edit_mesh(obj.data)


def test_a_parameter_change_rebuilds_exactly_that_generator(ui):
    bpy = ui
    from rebar_synth.scene import generators

    slab = add(bpy, "slab", **SLAB)
    column = add(bpy, "column", (0.0, 0.0, 0.1), height_m=0.6)
    column_bars = {o.name: o.as_pointer() for o in generators.bars_of(column)}
    slab_before = len(generators.bars_of(slab))
    slab.rebar_generator.bars_x = 5  # what dragging the slider does: the update callback rebuilds
    assert len(generators.bars_of(slab)) == slab_before + 1
    assert {o.name: o.as_pointer() for o in generators.bars_of(column)} == column_bars  # untouched
    assert slab.rebar_generator.status == f"{slab_before + 1} bars rebuilt"
    spec = read(bpy)  # a column cage standing on a slab mesh is one valid scene
    assert len(spec["bars"]) == slab_before + 1 + len(column_bars)
    slab.rebar_generator.spacing_x_m = 0.01  # below the bar diameter: refused, the last good bars stay
    assert slab.rebar_generator.status.startswith("Error: layout.params.spacing_x_m:")
    assert len(generators.bars_of(slab)) == slab_before + 1


@pytest.mark.parametrize("kind, params", [("slab", {"bars_x": 3, "bars_y": 3}), ("column", {"height_m": 0.5}),
                                          ("column", {"height_m": 0.3, "hook_angle_deg": "180"}),
                                          ("column", {"shape": "circular", "height_m": 0.5, "main_count": 6}),
                                          ("beam", {"length_m": 0.6}), ("beam", {"length_m": 0.6, "hook_angle_deg": "90"}),
                                          ("wall", {"length_m": 0.5, "height_m": 0.5})])
def test_generator_spec_build_spec_is_the_identity(ui, kind, params):
    bpy = ui
    from rebar_synth.operators.generate import ASSETS_DIR
    from rebar_synth.scene import build, generators

    location = np.array([0.3, -0.2, 0.0])
    gen = add(bpy, kind, tuple(location), seed=2, **params)
    rule = layouts.make_spec(kind, 2, generators.layout_params(gen.rebar_generator))
    first = read(bpy)
    # generator -> spec: the layout rule's bars, where the generator stands, to 0.01 mm
    assert len(first["bars"]) == len(rule["bars"])
    for ours, theirs in zip(first["bars"], rule["bars"]):
        assert np.abs(np.array(ours["centerline_m"]) - location - theirs["centerline_m"]).max() < 1e-5
        assert (ours["designation"], ours["role"], ours["ribs"]["type"]) == \
            (theirs["designation"], theirs["role"], theirs["ribs"]["type"])
    # spec -> build -> spec
    bpy.ops.wm.read_factory_settings(use_empty=True)
    build.build(first, assets_dir=ASSETS_DIR)
    second = read(bpy)
    assert_same_bars(first, second)
    assert second["seed"] == first["seed"]
    for key in ("lighting", "ground", "appearance", "geometry"):
        assert_close(second[key], first[key])


def hook_angles_deg(centreline, axis) -> tuple[float, float]:
    """The bend of a tie's two hooks in the tie's plane (it rises a little per loop along the member):
    between each hook's leg and the side it hooks around, past the hook's bend vertices (one, or two for a
    180-degree hook)."""
    axis = np.asarray(axis, dtype=float)  # the member's: a column's z, a beam's x
    steps = np.diff(np.array(centreline), axis=0)
    plan = steps - np.outer(steps @ axis, axis)
    plan /= np.linalg.norm(plan, axis=1)[:, None]
    per_hook = (len(centreline) - 5) // 2  # the points: two hook ends, the hooks' vertices, three corners
    first_side, last_side = plan[per_hook], plan[-1 - per_hook]
    return (float(np.degrees(np.arccos(np.clip(plan[0] @ first_side, -1, 1)))),
            float(np.degrees(np.arccos(np.clip(plan[-1] @ last_side, -1, 1)))))


@pytest.mark.parametrize("kind, role, axis", [("column", "tie", (0, 0, 1)), ("beam", "stirrup", (1, 0, 0))])
def test_the_hook_angle_rebuilds_the_cage_live_and_the_spec_read_back_has_it(ui, kind, role, axis):
    bpy = ui
    from rebar_synth.common.errors import UserError
    from rebar_synth.scene import generators

    gen = add(bpy, kind, **({"height_m": 0.3} if kind == "column" else {"length_m": 0.5}))
    assert gen.rebar_generator.hook_angle_deg == "135"  # the default: the seismic hook every spec had
    before = {o.name for o in generators.bars_of(gen)}
    for angle in (90, 180, 135):
        gen.rebar_generator.hook_angle_deg = str(angle)  # the panel's choice: the update callback rebuilds
        ties = [b for b in read(bpy)["bars"] if b["role"] == role]
        assert ties and gen.rebar_generator.status.endswith("bars rebuilt")
        for tie in ties:
            # measured: within 1.3e-6 degrees (the read-back centrelines are rounded to 1 nm)
            assert hook_angles_deg(tie["centerline_m"], axis) == pytest.approx((angle, angle), abs=1e-4)
        rule = layouts.make_spec(kind, 0, generators.layout_params(gen.rebar_generator))
        assert rule["layout"]["params"]["hook_angle_deg"] == angle
    assert {o.name for o in generators.bars_of(gen)} == before  # the same slots, rebuilt
    with pytest.raises(UserError, match=r"^layout\.params\.hook_angle_deg: 120 is not allowed; allowed: 90, 135, 180$"):
        layouts.make_spec(kind, 0, {"hook_angle_deg": 120})


def assert_close(got: dict, expected: dict) -> None:
    """The same keys; numbers (and lists of them) within 1e-5, everything else equal."""
    assert got.keys() == expected.keys()
    for key, value in expected.items():
        if isinstance(value, (int, float, list)) and not isinstance(value, bool):
            assert got[key] == pytest.approx(value, abs=1e-5), key
        else:
            assert got[key] == value, key


def assert_same_bars(first, second):
    a, b = bars_by_id(first), bars_by_id(second)
    assert a.keys() == b.keys()
    for bar_id in a:
        assert (b[bar_id]["role"], b[bar_id]["designation"]) == (a[bar_id]["role"], a[bar_id]["designation"])
        assert b[bar_id]["diameter_mm"] == pytest.approx(a[bar_id]["diameter_mm"])
        assert_close(b[bar_id]["ribs"], a[bar_id]["ribs"])
        assert_close(b[bar_id]["appearance"], a[bar_id]["appearance"])
        assert np.abs(np.array(b[bar_id]["centerline_m"]) - a[bar_id]["centerline_m"]).max() < 1e-5
        assert np.abs(np.array(b[bar_id]["bend_radius_m"]) - a[bar_id]["bend_radius_m"]).max(initial=0) < 1e-5


def test_moved_point_changed_diameter_duplicate_and_deletion_appear_in_the_spec(ui):
    bpy = ui
    from rebar_synth.scene import bar_state

    add(bpy, "slab", **SLAB)
    before = bars_by_id(read(bpy))
    moved, thicker, copied, deleted = bar(bpy, 1001), bar(bpy, 1002), bar(bpy, 1006), bar(bpy, 1004)
    move_vertex_in_edit_mode(bpy, moved, 0, -0.004)  # read back while still in Edit Mode
    after_move = bars_by_id(read(bpy))
    bpy.ops.object.mode_set(mode="OBJECT")
    bar_state.set_input(thicker, "Diameter", 0.010)  # thinner: a thicker one would cut the top layer
    reribbed = bar(bpy, 1005)
    bar_state.set_input(reribbed, "Rib Spacing", 0.010)
    bar_state.set_input(reribbed, "Rib Height", 0.0008)
    select_only(bpy, copied)
    bpy.ops.object.duplicate()
    duplicate = bpy.context.active_object
    duplicate.location.z += 0.3  # well clear of the slab
    bpy.data.objects.remove(deleted)
    spec = bars_by_id(read(bpy))

    assert after_move[1001]["centerline_m"][0][2] == pytest.approx(before[1001]["centerline_m"][0][2] - 0.004, abs=1e-6)
    assert spec[1001]["centerline_m"] == after_move[1001]["centerline_m"]
    assert spec[1002]["diameter_mm"] == pytest.approx(10.0) and before[1002]["diameter_mm"] == pytest.approx(12.7)
    assert (spec[1005]["ribs"]["spacing_mm"], spec[1005]["ribs"]["height_mm"]) == pytest.approx((10.0, 0.8))
    assert spec[1005]["ribs"]["spacing_mm"] != pytest.approx(before[1005]["ribs"]["spacing_mm"])
    new_id = max(before) + 1
    assert duplicate.name == "Bar 01006.001" and duplicate["rebar_id"] == new_id  # read back gave it its own id
    assert np.allclose(np.array(spec[new_id]["centerline_m"]) - spec[1006]["centerline_m"], [0, 0, 0.3], atol=1e-6)
    assert 1004 not in spec and len(spec) == len(before)
    assert all(bar_state.is_edited(o) for o in (moved, thicker, reribbed, duplicate))
    assert not bar_state.is_edited(bar(bpy, 1003))


def test_a_parameter_change_after_hand_edits_keeps_them_and_reset_edits_drops_them(ui):
    bpy = ui
    from rebar_synth.scene import bar_state, generators

    slab = add(bpy, "slab", **SLAB)
    moved, deleted = bar(bpy, 1001), bar(bpy, 1004)
    moved.location.z += 0.05  # a hand edit of the whole bar (G Z in the viewport)
    edited_points = bars_by_id(read(bpy))[1001]["centerline_m"]
    bpy.data.objects.remove(deleted)
    slab.rebar_generator.seed = 5  # another variation: every untouched bar is rebuilt
    spec = bars_by_id(read(bpy))
    assert spec[1001]["centerline_m"] == edited_points and 1004 not in spec
    assert slab.rebar_generator.status == "6 bars rebuilt; kept as you left them: 1 edited and 1 deleted " \
                                          "(Reset Edits rebuilds them)"
    assert generators.edits_of(slab) == (1, 1)
    select_only(bpy, slab)
    assert bpy.ops.rebar_synth.reset_edits() == {"FINISHED"}  # the button asks first (invoke_confirm)
    spec = bars_by_id(read(bpy))
    assert 1004 in spec and spec[1001]["centerline_m"] != edited_points and len(spec) == 8
    assert generators.edits_of(slab) == (0, 0)
    assert not any(bar_state.is_edited(o) for o in generators.bars_of(slab))


def test_joined_bars_are_read_back_as_two_bars(ui):
    bpy = ui
    add(bpy, "slab", **SLAB)
    first, second = bar(bpy, 1001), bar(bpy, 1002)
    select_only(bpy, first, second)
    bpy.ops.object.join()
    spec = bars_by_id(read(bpy))
    assert "Bar 01002" not in bpy.data.objects and len(spec) == 8  # one object, two polylines, two bars
    assert 1001 in spec and max(spec) == 1009  # the second polyline got the next free id


def test_make_rebar_turns_a_drawn_polyline_into_a_bar_of_the_chosen_designation_and_role(ui):
    bpy = ui
    curve = bpy.data.curves.new("Drawn", "CURVE")
    spline = curve.splines.new("POLY")
    spline.points.add(2)
    for point, co in zip(spline.points, [(0, 0, 0.1), (0.3, 0, 0.1), (0.3, 0.3, 0.1)]):
        point.co = (*co, 1.0)
    obj = bpy.data.objects.new("Drawn", curve)
    bpy.context.scene.collection.objects.link(obj)
    obj.location.x = 1.0
    select_only(bpy, obj)
    assert bpy.ops.rebar_synth.make_rebar(designation="D16", role="tie") == {"FINISHED"}
    (made,) = read(bpy)["bars"]
    assert (made["designation"], made["role"], made["diameter_mm"]) == ("D16", "tie", pytest.approx(15.9))
    assert np.allclose(made["centerline_m"], [[1, 0, 0.1], [1.3, 0, 0.1], [1.3, 0.3, 0.1]], atol=1e-6)
    assert made["bend_radius_m"] == pytest.approx([spec_mod.default_bend_radius_m(15.9, "tie")])
    assert obj.hide_get()  # the drawn curve is kept, hidden


def test_validate_reports_an_interpenetrating_edit_with_both_bar_ids_and_selects_them(ui):
    bpy = ui
    add(bpy, "slab", **SLAB)
    settings = bpy.context.scene.rebar_synth.export
    assert bpy.ops.rebar_synth.validate_scene() == {"FINISHED"} and settings.status == "valid: 8 bars"
    top = bar(bpy, 1005)  # a bar of the top layer, pushed down through the bottom layer's bars
    top.location.z -= 0.012
    with pytest.raises(RuntimeError, match="problems, 5 bars selected"):
        bpy.ops.rebar_synth.validate_scene()
    first = settings.problems.splitlines()[0]
    assert "(id 1005)" in first and "interpenetrate" in first and "(id 100" in first.replace("(id 1005)", "")
    assert {o.name for o in bpy.context.selected_objects} == {"Bar 01005", "Bar 01001", "Bar 01002", "Bar 01003",
                                                              "Bar 01004"}


def test_validate_reports_a_bend_too_tight_for_a_thicker_tie(ui):
    bpy = ui
    from rebar_synth.scene import bar_state

    add(bpy, "column", height_m=0.5, lap_splices=False)
    tie = bar(bpy, 1001)
    bar_state.set_input(tie, "Diameter", 0.025)  # the tie's bends stay as drawn: too tight for 25 mm
    with pytest.raises(RuntimeError, match="problem"):
        bpy.ops.rebar_synth.validate_scene()
    problems = bpy.context.scene.rebar_synth.export.problems
    assert "'Bar 01001'.bend_radius_m" in problems and "below the minimum inside bend radius" in problems
    assert tie in bpy.context.selected_objects


def test_light_and_ground_changed_on_screen_appear_in_the_spec(ui):
    bpy = ui
    from rebar_synth.nodes.materials import ground_material

    add(bpy, "slab", **SLAB)
    spec = read(bpy)
    background = next(n for n in bpy.context.scene.world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground")
    background.inputs["Strength"].default_value *= 2
    sun = bpy.data.objects["Rebar Synth Sun"]  # the generators' default light is sky and sun
    sun.data.energy = 4.25
    ground = next(o for o in bpy.context.scene.objects if o.name.startswith("Ground"))
    ground.data.materials[0] = ground_material("plywood")
    changed = read(bpy)
    assert changed["lighting"]["strength"] == pytest.approx(2 * spec["lighting"]["strength"], rel=1e-5)
    assert changed["lighting"]["sun_strength"] == pytest.approx(4.25)
    assert changed["lighting"]["sun_elevation_deg"] == pytest.approx(spec["lighting"]["sun_elevation_deg"], abs=1e-4)
    assert changed["ground"]["type"] == "plywood"
    ground.hide_set(True)
    assert read(bpy)["ground"]["type"] == "none"


def test_make_rebar_takes_a_mesh_polyline_in_its_edge_order(ui):
    bpy = ui
    mesh = bpy.data.meshes.new("Drawn")
    mesh.from_pydata([(0.3, 0.3, 0.2), (0, 0, 0.2), (0.3, 0, 0.2)], [(1, 2), (2, 0)], [])
    obj = bpy.data.objects.new("Drawn", mesh)
    bpy.context.scene.collection.objects.link(obj)
    select_only(bpy, obj)
    assert bpy.ops.rebar_synth.make_rebar(designation="D10", role="main") == {"FINISHED"}
    (made,) = read(bpy)["bars"]
    assert np.allclose(made["centerline_m"], [[0.3, 0.3, 0.2], [0.3, 0, 0.2], [0, 0, 0.2]], atol=1e-6)
    branched = bpy.data.meshes.new("Branched")
    branched.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], [(0, 1), (0, 2), (0, 3)], [])
    fork = bpy.data.objects.new("Fork", branched)
    bpy.context.scene.collection.objects.link(fork)
    select_only(bpy, fork)
    with pytest.raises(RuntimeError, match="'Fork' is no single polyline \\(vertex 0 joins 3 or more edges\\)"):
        bpy.ops.rebar_synth.make_rebar(designation="D10", role="main")
    bpy.ops.curve.primitive_bezier_circle_add(radius=0.2)  # a closed loop would lose its closing side
    loop = bpy.context.active_object.name  # 'BézierCircle'
    with pytest.raises(RuntimeError, match=f"curve: '{loop}' is a closed curve; allowed: an open one"):
        bpy.ops.rebar_synth.make_rebar(designation="D10", role="tie")


def test_generate_asks_before_replacing_bars_edited_by_hand_and_leaves_generators_alone(ui):
    bpy = ui
    from rebar_synth.nodes.materials import ground_material
    from rebar_synth.operators.generate import edited_generated_bars, edits_generate_replaces
    from rebar_synth.scene import generators, read_back

    slab = add(bpy, "slab", **SLAB)
    settings = bpy.context.scene.rebar_synth.generate
    settings.params_from_seed, settings.bars_x, settings.bars_y = False, 3, 3
    settings.ground, settings.lighting = "concrete", "SKY"
    assert bpy.ops.rebar_synth.generate_scene() == {"FINISHED"}
    environment = sorted(o.name for o in bpy.context.scene.objects if o.name.startswith(("Ground", "Rebar Synth Sun")))
    assert environment == ["Ground", "Rebar Synth Sun"]  # Generate's own: the generator's light and ground gave way
    assert read_back.read_scene(bpy.context.scene)[0]["ground"]["type"] == "concrete"
    assert edited_generated_bars() == []  # the button regenerates without asking
    bpy.data.objects["Bar 00001"].location.z -= 0.01
    assert [o.name for o in edited_generated_bars()] == ["Bar 00001"]  # the button asks (invoke_confirm) first
    assert edits_generate_replaces(bpy.context.scene) == ["1 edited bars"]
    assert bpy.ops.rebar_synth.generate_scene() == {"FINISHED"}
    assert len(generators.bars_of(slab)) == 8  # a generator's bars are no part of the generated scene
    assert edits_generate_replaces(bpy.context.scene) == []
    bpy.data.objects["Rebar Synth Sun"].data.energy *= 1.5  # lighting and ground read back are edits too
    ground = bpy.data.collections["Rebar Synth Environment"].objects["Ground"]
    ground.data.materials[0] = ground_material("plywood")  # made of concrete
    assert edits_generate_replaces(bpy.context.scene) == ["lighting", "ground"]


def test_sample_cameras_auto_walks_lanes_over_a_slab_and_orbits_a_column(ui):
    bpy = ui
    from mathutils import Vector
    from rebar_synth.scene import generators

    capture = bpy.context.scene.rebar_synth.capture
    assert capture.sampler == "auto"
    capture.views, capture.resolution_x, capture.resolution_y = 4, 32, 24
    capture.views_auto = False  # the count asked for, not as many as cover the mat
    slab = add(bpy, "slab", **SLAB)
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    # Four views cannot cover the mat: the status says so, with the count that would.
    assert capture.status.startswith("4 cameras placed (lanes); they cover ") and "views all of it" in capture.status
    needed = int(capture.status.split(", ")[-1].split(" views")[0])
    capture.views_auto = True  # as many as cover the mat: the count the status named
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    assert capture.status == f"{max(needed, 24)} cameras placed (lanes)"  # 24: MIN_AUTO_VIEWS
    capture.views_auto = False
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    cameras = bpy.data.collections["Rebar Synth Cameras"].objects
    top = max(v.co.z for o in generators.bars_of(slab) for v in o.data.vertices)
    for camera in cameras:  # above the mat, looking down at it (a Blender camera looks along its -z)
        assert camera.matrix_world.translation.z > top
        assert (camera.matrix_world.to_3x3() @ Vector((0.0, 0.0, -1.0))).z < -0.5
    bpy.data.batch_remove([slab, *generators.bars_of(slab)])
    add(bpy, "column", height_m=0.6)
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    assert capture.status == "4 cameras placed (orbit)"
    capture.sampler, capture.walk_loop = "walk", True
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    assert capture.status == "4 cameras placed (walk)"  # round the whole loop: nothing left uncovered
    capture.walk_loop = False
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    assert capture.status.startswith("4 cameras placed (walk); they cover ")


def test_sample_cameras_asks_before_replacing_cameras_moved_or_changed_by_hand(ui):
    bpy = ui
    from rebar_synth.scene import render

    capture = bpy.context.scene.rebar_synth.capture
    capture.views, capture.resolution_x, capture.resolution_y = 3, 32, 24
    capture.views_auto = False  # the count asked for, not as many as cover the mat
    add(bpy, "slab", **SLAB)
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    assert render.changed_cameras() == []  # the button places again without asking
    bpy.data.objects["View 0001"].location.x += 0.05
    bpy.data.objects["View 0002"].data.lens = 35.0
    bpy.context.view_layer.update()
    assert [o.name for o in render.changed_cameras()] == ["View 0001", "View 0002"]  # the button asks first
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}  # a script, or Replace in the question
    assert render.changed_cameras() == []


def test_render_views_renders_and_writes_each_cameras_own_lens_and_resolution(ui, tmp_path):
    bpy = ui
    import cv2

    from rebar_synth.capture import camera_files

    capture = bpy.context.scene.rebar_synth.capture
    capture.views, capture.resolution_x, capture.resolution_y = 2, 32, 24
    capture.views_auto = False  # the count asked for, not as many as cover the mat
    capture.render_dir = str(tmp_path / "renders")
    add(bpy, "slab", **SLAB)
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    bpy.data.objects["View 0000"].data.lens = 30.0
    bpy.data.objects["View 0001"]["rebar_resolution"] = [40, 30]  # its own resolution
    assert bpy.ops.rebar_synth.render_views() == {"FINISHED"}
    models, _, images = camera_files.read_views(tmp_path / "renders" / "cameras.json")
    assert images == ["images/0000.png", "images/0001.png"]
    assert models[0].fx == pytest.approx(30.0 / 36.0 * 32)  # the 30 mm lens on a 36 mm sensor, not the phone's
    assert (models[1].width, models[1].height) == (40, 30) and models[1].fx != pytest.approx(models[0].fx)
    for model, image in zip(models, images):
        assert cv2.imread(str(tmp_path / "renders" / image)).shape[:2] == (model.height, model.width)
    assert (bpy.context.scene.render.resolution_x, bpy.context.scene.render.resolution_y) == (32, 24)  # restored


def test_bar_ids_stay_within_the_object_index_that_renders_the_masks(ui):
    bpy = ui
    from rebar_synth.scene import generators

    wall = add(bpy, "wall", length_m=20.0, height_m=0.6, vertical_spacing_m=0.5, horizontal_spacing_m=0.5)
    before = {o.name for o in generators.bars_of(wall)}
    props = wall.rebar_generator
    props.building = True  # three values, one rebuild
    props.height_m, props.vertical_spacing_m, props.horizontal_spacing_m = 5.5, 0.05, 0.05
    props.building = False
    generators.rebuild(wall)  # 1012 bars at these spacings: past the generator's 1000 ids
    assert props.status.startswith("Error: 1012 bars; allowed: up to 1000 per generator")
    assert {o.name for o in generators.bars_of(wall)} == before  # the last good bars stay
    wall.rebar_generator.uid = 31  # the 31st generator's ids end at 32000 (the index stops at 32767)
    with pytest.raises(RuntimeError, match=r"generators: generator 32 would give bar ids past 32767 .* allowed: 31"):
        bpy.ops.rebar_synth.add_generator(kind="slab")


def test_a_copied_generator_builds_its_own_bars_and_a_deleted_ones_bars_stay(ui):
    bpy = ui
    from rebar_synth.scene import generators

    slab = add(bpy, "slab", **SLAB)
    slab.name = "Mat"  # renamed (F2) before it was copied
    copy = slab.copy()  # what Shift+D on the generator makes: its properties, uid included
    copy.location.x += 2.0
    slab.users_collection[0].objects.link(copy)
    slab.rebar_generator.seed = 1  # the original changed first: it keeps its bars' uid
    assert slab.rebar_generator.uid == 1
    originals = {o.name: o.as_pointer() for o in generators.bars_of(slab)}
    copy.rebar_generator.bars_x = 3
    assert copy.rebar_generator.uid != slab.rebar_generator.uid
    assert {o.name: o.as_pointer() for o in generators.bars_of(slab)} == originals  # the original's bars
    assert len(generators.bars_of(copy)) == 3 + 4 and all(o.parent == copy for o in generators.bars_of(copy))
    slab.rebar_generator.bars_y = 5  # the original is still the original
    assert len(generators.bars_of(slab)) == 4 + 5 and all(o.parent == slab for o in generators.bars_of(slab))
    kept = {o.name for o in generators.bars_of(copy)}
    bpy.data.objects.remove(copy)  # deleting a generator leaves its bars on screen
    third = add(bpy, "slab", (0.0, 2.0, 0.0), **SLAB)
    assert third.rebar_generator.uid not in (1, 2) and kept <= set(bpy.data.objects.keys())
    assert len(read(bpy)["bars"]) == 9 + 7 + 8


def test_validate_reports_bar_ids_past_the_object_index_and_selects_those_bars(ui):
    bpy = ui
    add(bpy, "slab", **SLAB)
    bar(bpy, 1002)["rebar_id"] = 40000  # what renumbering by hand, or a spec's own ids, can give
    with pytest.raises(RuntimeError, match="scene: 1 problem, 1 bar selected"):
        bpy.ops.rebar_synth.validate_scene()
    problems = bpy.context.scene.rebar_synth.export.problems.splitlines()
    assert problems == ["'Bar 01002': id past 32767, where Blender's object index (the instance masks) stops; "
                        "allowed: 1 to 32767 (renumber the rebar_id property)"]
    assert [o.name for o in bpy.context.selected_objects] == ["Bar 01002"]
