"""The Generators panel, the Add > Rebar menu and the Export panel's estimate, drawn against the recording
layout of test_blender_ui (each property path, operator and icon checked against the real RNA)."""

from __future__ import annotations

import pytest

from test_blender_ui import Drawn, PanelOn, RecordingLayout

KINDS = [("slab", {}), ("column", {"shape": "rectangular"}), ("column", {"shape": "circular"}), ("beam", {}),
         ("wall", {})]


@pytest.fixture
def ui(empty_blend):
    import rebar_synth

    rebar_synth.register()
    yield empty_blend
    rebar_synth.unregister()


class MenuLayout(RecordingLayout):
    """A menu's layout also has separators and submenus."""

    def separator(self, **options):
        self._check("separator", options)

    def menu(self, menu, **options):
        self._check("menu", options)
        assert self._bpy.types.Menu.bl_rna_get_subclass_py(menu) is not None, menu
        self._drawn.labels.append(menu)


def draw_class(bpy, cls, layout_class=RecordingLayout) -> Drawn:
    drawn = Drawn()
    PanelOn(cls, layout_class(bpy, drawn)).draw(bpy.context)
    return drawn


def generators_panel(bpy) -> Drawn:
    from rebar_synth.panels.generators import VIEW3D_PT_rebar_synth_generators

    return draw_class(bpy, VIEW3D_PT_rebar_synth_generators)


@pytest.mark.parametrize("kind, params", KINDS)
def test_the_generators_panel_shows_the_active_generators_parameters_and_bar_count(ui, kind, params):
    bpy = ui
    from rebar_synth.scene import generators

    assert bpy.ops.rebar_synth.add_generator(kind=kind, **params) == {"FINISHED"}
    obj = bpy.context.active_object
    drawn = generators_panel(bpy)
    props = obj.rebar_generator
    assert all(data == props for data, _ in drawn.props)
    shown = {path for _, path in drawn.props}
    assert shown == {"kind", "seed", *generators.shown_params(props)}
    assert f"{obj.name}: {len(generators.bars_of(obj))} bars" in drawn.labels
    assert [values for idname, values in drawn.operators if idname == "rebar_synth.add_generator"] == \
        [{"kind": k} for k in generators.KINDS]
    assert ("rebar_synth.make_rebar", {}) in drawn.operators
    assert not any(idname == "rebar_synth.reset_edits" for idname, _ in drawn.operators)
    assert drawn.labels[-1] == props.status  # the status line comes last


def test_the_generators_panel_offers_reset_edits_once_a_bar_is_edited_and_asks_nothing_without_one(ui):
    bpy = ui
    drawn = generators_panel(bpy)
    assert drawn.labels == ["Select a generator to edit its parameters"] and not drawn.props
    assert bpy.ops.rebar_synth.add_generator(kind="slab") == {"FINISHED"}
    bar = bpy.data.objects["Bar 01001"]
    bar.location.z -= 0.01
    assert ("rebar_synth.reset_edits", {}) in generators_panel(bpy).operators
    bpy.context.view_layer.objects.active = bar  # a generator's bar shows its state, then its generator
    drawn = generators_panel(bpy)
    assert drawn.labels[:2] == ["Bar 01001: edited by hand, kept on rebuild", "Rebar Slab: 16 bars"]
    assert bar["category_id"] == 2  # main: BlenderProc's segmentation reads this property


def test_the_add_menu_has_every_generator_and_make_rebar(ui):
    bpy = ui
    from rebar_synth.operators.generators import VIEW3D_MT_rebar_add, draw_add_menu

    drawn = draw_class(bpy, VIEW3D_MT_rebar_add, MenuLayout)
    added = [values for idname, values in drawn.operators if idname == "rebar_synth.add_generator"]
    assert added == [{"kind": "slab"}, {"kind": "column", "shape": "rectangular"},
                     {"kind": "column", "shape": "circular"}, {"kind": "beam"}, {"kind": "wall"}]
    assert ("rebar_synth.make_rebar", {}) in drawn.operators
    entry = Drawn()
    draw_add_menu(type("AddMenu", (), {"layout": MenuLayout(bpy, entry)})(), bpy.context)
    assert entry.labels == ["VIEW3D_MT_rebar_add"]  # Add > Rebar


def test_the_export_estimate_comes_from_the_measured_per_view_costs(ui):
    bpy = ui
    from rebar_synth.panels.export import estimate_line
    from rebar_synth.pipeline.scene_export import estimated_seconds

    # The benchmark's own capture (48 views at 640x480) gives back its measured seconds (BENCHMARKS.md).
    assert estimated_seconds("mesh", 48, 640, 480) == pytest.approx(2.1)
    assert estimated_seconds("depth", 48, 640, 480, "draft") == pytest.approx(245.8)
    assert estimated_seconds("sfm-mvs", 48, 640, 480, "auto", "gt-align") == pytest.approx(405)
    assert estimated_seconds("sfm-mvs", 24, 320, 240, "auto", "known") == pytest.approx(375 / 8)
    assert estimate_line(bpy.context.scene) == "No cameras: Sample Cameras (Capture) or add your own"
    bpy.context.scene.render.resolution_x, bpy.context.scene.render.resolution_y = 640, 480
    for k in range(48):
        bpy.context.scene.collection.objects.link(bpy.data.objects.new(f"View {k:04d}", bpy.data.cameras.new("c")))
    bpy.context.scene.rebar_synth.export.mode = "sfm-mvs"
    assert estimate_line(bpy.context.scene) == "48 views at 640x480: about 7 min on 2 cores " \
                                               "(costs measured at 1d7f6fc)"
    for camera in (o for o in bpy.context.scene.objects if o.type == "CAMERA"):
        camera["rebar_resolution"] = (320, 240)  # the resolution the export renders them at
    assert estimate_line(bpy.context.scene).startswith("48 views at 320x240: about 101 s")
    bpy.data.objects["View 0007"].hide_render = True  # disabled in renders: no view
    assert estimate_line(bpy.context.scene).startswith("47 views at 320x240")
    bpy.data.objects["View 0008"].data.lens = 30.0  # a camera of its own: sfm-mvs takes it as well
    assert estimate_line(bpy.context.scene).startswith("47 views at 320x240: about 99 s")
    bpy.context.scene.rebar_synth.export.mode = "depth"  # each camera with its own lens and resolution
    bpy.data.objects["View 0009"]["rebar_resolution"] = (640, 480)
    assert estimate_line(bpy.context.scene).startswith("47 views at 320x240 and 640x480: about ")



def test_registering_imports_neither_scipy_nor_cv2():
    """The add-on registers fast: the generators' modules defer what only a rebuild or an export needs."""
    import subprocess
    import sys

    code = ("import sys, bpy, rebar_synth; rebar_synth.register(); "
            "print(sorted(m for m in ('scipy', 'cv2') if m in sys.modules))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "[]"
