"""The extension: clean register/unregister, the operator, and the built zip installed into Blender."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _registered(bpy) -> dict:
    def operator_exists():
        try:
            bpy.ops.rebar_synth.generate_scene.get_rna_type()
            return True
        except KeyError:
            return False

    return {
        "operator": operator_exists(),
        "panel": bpy.types.Panel.bl_rna_get_subclass_py("VIEW3D_PT_rebar_synth_generate") is not None,
        "settings": all(bpy.types.PropertyGroup.bl_rna_get_subclass_py(f"RebarSynth{stage}Settings") is not None
                        for stage in ("", "Generate", "Capture", "Dataset", "Inspect")),
        "scene property": hasattr(bpy.types.Scene, "rebar_synth"),
    }


def _handler_counts(bpy) -> dict:
    return {name: len(getattr(bpy.app.handlers, name)) for name in dir(bpy.app.handlers)
            if isinstance(getattr(bpy.app.handlers, name), list)}


def test_register_and_unregister_twice_leave_nothing_behind(empty_blend):
    bpy = empty_blend
    import rebar_synth

    handlers = _handler_counts(bpy)
    assert not any(_registered(bpy).values())
    for _ in range(2):
        rebar_synth.register()
        assert all(_registered(bpy).values())
        rebar_synth.unregister()
        assert not any(_registered(bpy).values()), _registered(bpy)
        assert _handler_counts(bpy) == handlers


def test_the_operator_builds_and_rebuilds_from_the_panel_settings(empty_blend):
    bpy = empty_blend
    import rebar_synth

    rebar_synth.register()
    try:
        settings = bpy.context.scene.rebar_synth.generate
        settings.layout = "column"
        settings.params_from_seed = False
        settings.bars_per_side = 4
        settings.height_m = 0.8
        assert bpy.ops.rebar_synth.generate_scene() == {"FINISHED"}
        first = len(bpy.data.collections["Rebar Synth Bars"].objects)
        assert sum(o["rebar_role"] == "main" for o in bpy.data.collections["Rebar Synth Bars"].objects) == 12
        settings.bars_per_side = 3
        assert bpy.ops.rebar_synth.generate_scene() == {"FINISHED"}
        assert len(bpy.data.collections["Rebar Synth Bars"].objects) < first
        assert "bars, column seed 0" in settings.status
        settings.source = "SPEC"
        settings.spec_path = "/nonexistent/spec.json"
        with pytest.raises(RuntimeError, match="spec: no such file"):  # bpy raises an operator's ERROR report
            bpy.ops.rebar_synth.generate_scene()
        assert settings.status.startswith("Error: spec: no such file")
    finally:
        rebar_synth.unregister()


INSTALLED_CHECK = textwrap.dedent("""
    import sys, bpy
    zip_path, user_dir = sys.argv[-2:]
    assert bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default",
                                                    enable_on_install=True) == {"FINISHED"}
    module = sys.modules["bl_ext.user_default.rebar_synth"]
    assert module.__file__.startswith(user_dir), module.__file__
    bpy.context.scene.rebar_synth.generate.layout = "wall"
    assert bpy.ops.rebar_synth.generate_scene() == {"FINISHED"}
    operator_module = type(bpy.context.scene.rebar_synth).__module__
    assert operator_module.startswith("bl_ext.user_default.rebar_synth"), operator_module
    bars = bpy.data.collections["Rebar Synth Bars"].objects
    print("INSTALLED-OK", len(bars), bpy.context.scene.rebar_synth.generate.status)
""")


def test_the_built_zip_installs_as_an_extension_and_its_operator_runs(tmp_path):
    """Blender's own extension tool builds and validates the zip; the installed copy runs."""
    build = subprocess.run([sys.executable, str(REPO / "scripts" / "build_extension.py"), "--out", str(tmp_path)],
                           capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stdout + build.stderr
    zip_path = Path(build.stdout.strip().splitlines()[-1])
    assert zip_path.is_file() and zip_path.name == "rebar_synth-0.1.0.zip"
    user_dir = tmp_path / "blender_user"
    script = tmp_path / "check_installed.py"
    script.write_text(INSTALLED_CHECK)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user_dir))
    run = subprocess.run([sys.executable, str(script), str(zip_path), str(user_dir)], capture_output=True,
                         text=True, timeout=600, env=env, cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "INSTALLED-OK" in run.stdout
    site = user_dir / "extensions" / ".local" / "lib" / "python3.11" / "site-packages"
    assert all((site / name).is_dir() for name in ("scipy", "cv2", "tqdm", "pycolmap", "sklearn", "ifcopenshell",
                                                   "shapely", "joblib", "trimesh", "laspy", "lazrs",
                                                   "pycocotools", "dask", "distributed", "dask_jobqueue", "fsspec",
                                                   "asyncssh", "bokeh", "PIL", "pillow_heif", "psutil"))  # the wheels came


def test_capture_operators_place_and_render_the_cameras(empty_blend, tmp_path):
    bpy = empty_blend
    import numpy as np
    import rebar_synth

    rebar_synth.register()
    try:
        generate, capture = bpy.context.scene.rebar_synth.generate, bpy.context.scene.rebar_synth.capture
        generate.params_from_seed, generate.bars_x, generate.bars_y = False, 3, 3
        assert bpy.ops.rebar_synth.generate_scene() == {"FINISHED"}
        capture.views, capture.resolution_x, capture.resolution_y = 3, 160, 120
        capture.views_auto = False  # the count asked for, not as many as cover the mat
        capture.distance_near_m, capture.distance_far_m = 0.5, 0.6
        assert bpy.ops.rebar_synth.sample_cameras() == {"FINISHED"}
        cameras = sorted(bpy.data.collections["Rebar Synth Cameras"].objects, key=lambda o: o.name)
        assert len(cameras) == 3 and capture.status.startswith("3 cameras placed (lanes)")  # auto over a flat mat
        capture.render_dir = str(tmp_path / "renders")
        assert bpy.ops.rebar_synth.render_views() == {"FINISHED"}
        assert sorted(p.name for p in (tmp_path / "renders" / "images").iterdir()) == ["0000.png", "0001.png", "0002.png"]
        frames = json.loads((tmp_path / "renders" / "cameras.json").read_text())["frames"]
        assert all(np.allclose(f["camera_to_world_blender"], np.array(c.matrix_world), atol=1e-6)
                   for f, c in zip(frames, cameras))
    finally:
        rebar_synth.unregister()


def test_headless_the_dataset_operator_waits_for_its_background_run(empty_blend, tmp_path):
    """No window delivers timer events in a headless Blender: execute runs the child to its end."""
    bpy = empty_blend
    import rebar_synth

    rebar_synth.register()
    try:
        settings = bpy.context.scene.rebar_synth
        settings.dataset.mode, settings.dataset.count, settings.capture.views = "mesh", 2, 4
        settings.capture.views_auto = False  # the count asked for, not as many as cover the mat
        settings.capture.resolution_x, settings.capture.resolution_y = 160, 120
        settings.dataset.out_dir = str(tmp_path / "dataset")
        assert bpy.ops.rebar_synth.generate_dataset() == {"FINISHED"}
        assert settings.dataset.status == f"2 of 2 samples in {tmp_path / 'dataset'}"
    finally:
        rebar_synth.unregister()
    document = json.loads((tmp_path / "dataset" / "dataset.json").read_text())
    assert [s["status"] for s in document["samples"]] == ["ok", "ok"]
