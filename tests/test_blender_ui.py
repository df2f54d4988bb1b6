"""The sidebar through the real bpy module: the modal operators driven event by event, and every panel's draw().

The panel's buttons invoke an operator, and invoke runs it with ``wait=False``: it returns at once,
with a real timer and modal handler.  The bpy module cannot invoke (its windows have no event state,
so ``INVOKE_DEFAULT`` falls back to execute), so the tests call the operator with ``wait=False`` in a
window context, which is the same path, and take the instance Blender holds
(``Window.modal_operators``: the real operator).  Events: bpy cannot make a ``bpy.types.Event``
(``bpy_struct.__new__`` wants an existing struct), and ``Window.event_simulate`` needs
``--enable-event-simulate``, which the bpy module cannot set (``bpy.app.use_event_simulate`` can only
be disabled); so ``modal(context, event)`` gets an ``Event`` with the ``type`` and ``value`` a real
one has.  The children are the real command line on tiny inputs.
"""

from __future__ import annotations

import inspect
import json
import re
import time
from collections import namedtuple
from pathlib import Path

import pytest

from conftest import run_cli

Event = namedtuple("Event", "type value")
TIMER, ESC, MOUSE_MOVE = Event("TIMER", "NOTHING"), Event("ESC", "PRESS"), Event("MOUSEMOVE", "NOTHING")


@pytest.fixture
def ui(empty_blend):
    import rebar_synth

    rebar_synth.register()
    yield empty_blend
    rebar_synth.unregister()


@pytest.fixture(scope="module")
def small_scan(tmp_path_factory) -> Path:
    """A sample with exact surface points (mesh mode) of a 4 x 4 slab, to inspect against its own spec."""
    out = tmp_path_factory.mktemp("scan") / "sample"
    result = run_cli("sample", "--layout", "slab", "--seed", "3", "--mode", "mesh", "--param", "bars_x=4",
                     "--param", "bars_y=4", "--param", "chairs=false", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


def in_window(bpy):
    return bpy.context.temp_override(window=bpy.context.window_manager.windows[0])


def start_modal(bpy, idname: str):
    """Run the operator as the panel's button does; returns the modal instance Blender now holds."""
    window = bpy.context.window_manager.windows[0]
    before = set(map(id, window.modal_operators))
    module, name = idname.split(".")
    with in_window(bpy):
        assert getattr(getattr(bpy.ops, module), name)(wait=False) == {"RUNNING_MODAL"}
    (operator,) = [o for o in window.modal_operators if id(o) not in before]
    assert type(operator).bl_idname == idname
    return operator


def running(bpy, idname: str):
    """``start_modal``, then wait until the child wrote its first progress."""
    operator = start_modal(bpy, idname)
    wait_for(operator.child.progress_file.is_file, 60, "progress file")
    return operator


def send(bpy, operator, event: Event) -> set[str]:
    with in_window(bpy):
        return operator.modal(bpy.context, event)


def wait_for(condition, timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < end, f"no {what} after {timeout_s} s"
        time.sleep(0.1)


def dataset_settings(bpy, out: Path, count: int):
    settings = bpy.context.scene.rebar_synth
    settings.generate.layout, settings.generate.seed = "slab", 0
    settings.capture.views = 4
    settings.capture.views_auto = False  # the count asked for, not as many as cover the mat
    settings.capture.resolution_x, settings.capture.resolution_y = 160, 120
    settings.dataset.mode, settings.dataset.count, settings.dataset.out_dir = "mesh", count, str(out)
    return settings.dataset


def test_dataset_shows_the_progress_file_while_running_and_finishes(ui, tmp_path):
    bpy = ui
    from rebar_synth.operators import background

    settings = dataset_settings(bpy, tmp_path / "dataset", count=1)
    operator = start_modal(bpy, "rebar_synth.generate_dataset")
    assert settings.status == "starting" and background.is_running("dataset")
    assert send(bpy, operator, MOUSE_MOVE) == {"PASS_THROUGH"}
    wait_for(operator.child.progress_file.is_file, 60, "progress file")
    assert send(bpy, operator, TIMER) == {"RUNNING_MODAL"}
    assert settings.status == "0 of 1 samples"  # a sample takes seconds: it is still being made
    operator.child.process.wait(timeout=300)
    assert send(bpy, operator, TIMER) == {"FINISHED"}
    assert settings.status == f"1 of 1 samples in {tmp_path / 'dataset'}"
    assert json.loads((tmp_path / "dataset" / "dataset.json").read_text())["samples"]
    assert not background.is_running("dataset") and not operator.child.folder.exists()


def test_esc_interrupts_the_dataset_and_the_next_tick_ends_it_cancelled(ui, tmp_path):
    bpy = ui
    from rebar_synth.operators import background

    settings = dataset_settings(bpy, tmp_path / "dataset", count=1)
    operator = running(bpy, "rebar_synth.generate_dataset")
    assert send(bpy, operator, ESC) == {"RUNNING_MODAL"}  # the child is cleaning up
    assert operator.child.interrupted and settings.status.startswith("cancelling")
    operator.child.process.wait(timeout=60)
    assert operator.child.process.returncode == 130  # the CLI's Ctrl-C exit
    assert send(bpy, operator, TIMER) == {"CANCELLED"}
    assert settings.status == "cancelled: finished samples are kept; run again to resume"
    assert not background.is_running("dataset")
    assert not list((tmp_path / "dataset" / "samples").glob(".*partial*"))  # no half sample left


def test_a_failing_dataset_reports_the_last_line_of_its_stderr(ui, tmp_path):
    bpy = ui
    (tmp_path / "a_file").write_text("")
    settings = dataset_settings(bpy, tmp_path / "a_file" / "dataset", count=1)
    operator = start_modal(bpy, "rebar_synth.generate_dataset")
    operator.child.process.wait(timeout=60)
    assert send(bpy, operator, TIMER) == {"CANCELLED"}
    assert settings.status.startswith(f"Error: --out: cannot write to '{tmp_path / 'a_file' / 'dataset'}'")


def inspect_settings(bpy, design: Path, scan: Path, report: Path):
    settings = bpy.context.scene.rebar_synth.inspect
    settings.design_path, settings.scan_path, settings.report_dir = str(design), str(scan), str(report)
    return settings


@pytest.fixture
def own_design(ui, tmp_path, small_scan):
    """The Inspect settings of the small scan against its own spec."""
    return inspect_settings(ui, small_scan / "spec.json", small_scan, tmp_path / "report")


def test_inspect_shows_its_stage_then_colours_the_scan(ui, own_design):
    bpy, settings = ui, own_design
    from rebar_synth.scene.inspection_view import OBJECT_NAME

    operator = running(bpy, "rebar_synth.inspect_scan")
    assert send(bpy, operator, TIMER) == {"RUNNING_MODAL"}
    assert re.fullmatch(r"[a-z ,]+ \(\d{1,3}%\)", settings.status), settings.status
    operator.child.process.wait(timeout=300)
    assert send(bpy, operator, TIMER) == {"FINISHED"}
    assert settings.status == "0 issues; see report.json and plan.png"  # the scan is its own design
    assert len(bpy.data.objects[OBJECT_NAME].data.vertices) > 1000


def test_the_inspect_status_names_the_reports_warnings(ui):
    from rebar_synth.operators.inspect import report_status

    thin = "5 of 8 bars are under 5 px wide in the photographs"
    assert report_status({"issues": [{}], "warnings": [thin, "registration is poor"]}) == (
        f"1 issue, 2 warnings (first: {thin}); see report.json and plan.png")


def test_esc_cancels_the_inspection_and_the_panel_button_cancels_the_next(ui, tmp_path, own_design):
    bpy, settings = ui, own_design
    from rebar_synth.operators import background

    operator = running(bpy, "rebar_synth.inspect_scan")
    assert send(bpy, operator, ESC) == {"RUNNING_MODAL"}
    operator.child.process.wait(timeout=60)
    assert send(bpy, operator, TIMER) == {"CANCELLED"}
    assert settings.status == "cancelled: nothing was written" and not (tmp_path / "report").exists()

    operator = start_modal(bpy, "rebar_synth.inspect_scan")
    drawn = draw(bpy, "VIEW3D_PT_rebar_synth_inspect")
    assert ("rebar_synth.cancel_job", {"job": "inspect"}) in drawn.operators  # while it runs
    assert bpy.ops.rebar_synth.cancel_job(job="inspect") == {"FINISHED"}
    operator.child.process.wait(timeout=60)
    assert send(bpy, operator, TIMER) == {"CANCELLED"} and not background.is_running("inspect")
    with pytest.raises(RuntimeError, match="job: 'inspect' has no background run"):
        bpy.ops.rebar_synth.cancel_job(job="inspect")


def test_a_failing_inspection_reports_the_cli_error(ui, tmp_path, small_scan):
    bpy = ui
    settings = inspect_settings(bpy, tmp_path / "missing.json", small_scan, tmp_path / "report")
    operator = start_modal(bpy, "rebar_synth.inspect_scan")
    operator.child.process.wait(timeout=60)
    assert send(bpy, operator, TIMER) == {"CANCELLED"}
    assert settings.status == f"Error: spec: no such file '{tmp_path / 'missing.json'}'"


def test_a_second_run_of_a_stage_is_refused_while_the_first_goes(ui, own_design):
    bpy = ui
    operator = start_modal(bpy, "rebar_synth.inspect_scan")
    with in_window(bpy), pytest.raises(RuntimeError, match="Inspect Scan: already running"):
        bpy.ops.rebar_synth.inspect_scan(wait=False)
    operator.cancel(bpy.context)  # what Blender calls when it drops the modal run (a new file)
    operator.child.process.wait(timeout=60)
    assert operator.child.was_cancelled()


def test_render_views_renders_one_view_a_tick_and_esc_stops_it(ui, tmp_path):
    bpy = ui
    settings = bpy.context.scene.rebar_synth
    settings.generate.params_from_seed, settings.generate.bars_x, settings.generate.bars_y = False, 3, 3
    assert bpy.ops.rebar_synth.generate_scene() == {"FINISHED"}
    settings.capture.views, settings.capture.resolution_x, settings.capture.resolution_y = 2, 32, 24
    settings.capture.views_auto = False  # the count asked for, not as many as cover the mat
    settings.capture.render_dir = str(tmp_path / "renders")
    assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
    operator = start_modal(bpy, "rebar_synth.render_views")
    assert send(bpy, operator, TIMER) == {"RUNNING_MODAL"}
    assert settings.capture.status == "rendered 1 of 2"
    assert send(bpy, operator, ESC) == {"CANCELLED"}
    assert settings.capture.status == "cancelled after 1 of 2 views"
    assert [p.name for p in (tmp_path / "renders" / "images").iterdir()] == ["0000.png"]
    operator = start_modal(bpy, "rebar_synth.render_views")
    assert [send(bpy, operator, TIMER) for _ in range(2)] == [{"RUNNING_MODAL"}, {"FINISHED"}]
    assert settings.capture.status == f"2 views in {tmp_path / 'renders'}"
    assert len(json.loads((tmp_path / "renders" / "cameras.json").read_text())["frames"]) == 2


# -- panels ------------------------------------------------------------------------------------------

class Drawn:
    """What a panel drew: (data, property path) pairs, (operator idname, properties set) pairs, labels."""

    def __init__(self):
        self.props, self.operators, self.labels = [], [], []


class RecordingLayout:
    """A stand-in for bpy.types.UILayout that records each call and checks it against the real
    UILayout's RNA: the function exists, its keywords are parameters, an icon is a real icon, an
    attribute set is a layout property, a property path is in the data's RNA, an operator is registered."""

    def __init__(self, bpy, drawn: Drawn):
        object.__setattr__(self, "_bpy", bpy)
        object.__setattr__(self, "_drawn", drawn)

    def __setattr__(self, name, value):
        assert name in self._bpy.types.UILayout.bl_rna.properties, f"UILayout has no attribute {name!r}"

    def _check(self, function: str, options: dict) -> None:
        parameters = self._bpy.types.UILayout.bl_rna.functions[function].parameters
        assert set(options) <= set(parameters.keys()), (function, options)
        if "icon" in options:
            assert options["icon"] in parameters["icon"].enum_items.keys(), options["icon"]

    def prop(self, data, path, **options):
        self._check("prop", options)
        assert path in data.bl_rna.properties, f"{data.bl_rna.identifier} has no property {path!r}"
        self._drawn.props.append((data, path))

    def operator(self, idname, **options):
        self._check("operator", options)
        module, name = idname.split(".")
        rna = getattr(getattr(self._bpy.ops, module), name).get_rna_type()  # KeyError: not registered
        self._drawn.operators.append((idname, {}))
        return OperatorProperties(rna, self._drawn.operators[-1][1])

    def label(self, **options):
        self._check("label", options)
        self._drawn.labels.append(options.get("text", ""))

    def column(self, **options):
        self._check("column", options)
        return RecordingLayout(self._bpy, self._drawn)

    def row(self, **options):
        self._check("row", options)
        return RecordingLayout(self._bpy, self._drawn)


class OperatorProperties:
    """What ``layout.operator()`` returns: setting a property the operator lacks fails, as in Blender."""

    def __init__(self, rna, values: dict):
        object.__setattr__(self, "_rna", rna)
        object.__setattr__(self, "_values", values)

    def __setattr__(self, name, value):
        assert name in self._rna.properties, f"{self._rna.identifier} has no property {name!r}"
        self._values[name] = value


class PanelOn:
    """A panel class's own methods bound to a recording layout: bpy makes Panel instances only while
    a real UI region draws, which the bpy module has none of."""

    def __init__(self, panel_class, layout):
        self.layout, self._class = layout, panel_class

    def __getattr__(self, name):
        value = getattr(self._class, name)
        return value.__get__(self) if inspect.isfunction(value) else value


def draw(bpy, panel_name: str) -> Drawn:
    from rebar_synth import panels

    (panel_class,) = [p for p in panels.PANELS if p.__name__ == panel_name]
    drawn = Drawn()
    PanelOn(panel_class, RecordingLayout(bpy, drawn)).draw(bpy.context)
    return drawn


def settable(group) -> set[str]:
    return {p.identifier for p in group.bl_rna.properties} - {"rna_type", "name", "status", "problems"}


def states_of_generate(settings):
    """Every branch of the Generate panel: a spec file, each layout rule, HDRI lighting."""
    settings.source = "SPEC"
    yield
    settings.source, settings.lighting = "LAYOUT", "HDRI"
    for layout in ("slab", "column", "wall", "beam"):
        settings.layout = layout
        yield


def states_of_dataset(settings):
    for mode in ("sfm-mvs", "depth", "mesh"):
        settings.mode = mode
        yield


def states_of_capture(settings):
    """Auto, then a walk with its step, then a walk round the whole loop."""
    yield
    settings.sampler = "walk"
    yield
    settings.walk_loop = True
    yield
    settings.sampler, settings.walk_loop = "auto", False


def one_state(settings):
    yield


PANEL_STATES = {"VIEW3D_PT_rebar_synth_generate": ("generate", states_of_generate),
                "VIEW3D_PT_rebar_synth_capture": ("capture", states_of_capture),
                "VIEW3D_PT_rebar_synth_dataset": ("dataset", states_of_dataset),
                "VIEW3D_PT_rebar_synth_export": ("export", states_of_dataset),  # the same modes
                "VIEW3D_PT_rebar_synth_inspect": ("inspect", one_state)}
RUN_BUTTONS = {"generate": "rebar_synth.generate_scene", "capture": "rebar_synth.render_views",
               "dataset": "rebar_synth.generate_dataset", "inspect": "rebar_synth.inspect_scan",
               "export": "rebar_synth.export_labelled_sample"}
OTHER_PANELS = {"VIEW3D_PT_rebar_synth_generators": "generators"}  # test_blender_generator_panels.py


@pytest.mark.parametrize("panel_name", PANEL_STATES)
def test_each_panel_draws_real_properties_and_operators_and_every_setting_is_reachable(ui, panel_name):
    bpy = ui
    stage, states = PANEL_STATES[panel_name]
    settings = getattr(bpy.context.scene.rebar_synth, stage)
    drawn_paths = set()
    for _ in states(settings):
        drawn = draw(bpy, panel_name)
        assert all(data == settings for data, _ in drawn.props)
        drawn_paths |= {path for _, path in drawn.props}
        assert (RUN_BUTTONS[stage], {}) in drawn.operators
    assert drawn_paths == settable(settings)
    settings.status = "Error: Design: choose a path"
    assert draw(bpy, panel_name).labels[-1] == "Error: Design: choose a path"  # the status line comes last


def test_the_panels_are_the_registered_ones_each_on_its_own_stage(ui):
    bpy = ui
    from rebar_synth import panels

    assert sorted(p.__name__ for p in panels.PANELS) == sorted(PANEL_STATES | OTHER_PANELS)
    for panel in panels.PANELS:
        assert bpy.types.Panel.bl_rna_get_subclass_py(panel.__name__) is panel
        assert panel.stage == (PANEL_STATES[panel.__name__][0] if panel.__name__ in PANEL_STATES
                               else OTHER_PANELS[panel.__name__])


def test_the_recording_layout_rejects_what_blender_would(ui):
    bpy = ui
    layout, settings = RecordingLayout(bpy, Drawn()), bpy.context.scene.rebar_synth.capture
    with pytest.raises(AssertionError, match="has no property 'no_such_setting'"):
        layout.prop(settings, "no_such_setting")
    with pytest.raises(KeyError):
        layout.operator("rebar_synth.no_such_operator")
    with pytest.raises(AssertionError, match="NO_SUCH_ICON"):
        layout.operator("rebar_synth.render_views", icon="NO_SUCH_ICON")
    with pytest.raises(AssertionError, match="has no property 'nope'"):
        layout.operator("rebar_synth.cancel_job").nope = 1
    with pytest.raises(AssertionError, match="UILayout has no attribute 'use_split'"):
        layout.use_split = True
