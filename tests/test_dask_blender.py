"""The Dataset panel submits to a Dask scheduler (issue 18): the real operator, a real LocalCluster."""

from __future__ import annotations

import json

import pytest

from test_blender_ui import TIMER, dataset_settings, send, start_modal, ui, wait_for  # noqa: F401 - ui: a fixture

distributed = pytest.importorskip("distributed")


def test_the_dataset_panel_runs_on_a_scheduler_and_shows_its_dashboard(ui, tmp_path):
    bpy = ui
    settings = dataset_settings(bpy, tmp_path / "dataset", count=2)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=":0") as c:
        settings.executor, settings.scheduler = "dask", c.scheduler_address
        operator = start_modal(bpy, "rebar_synth.generate_dataset")
        wait_for(lambda: "dashboard" in (operator.child.state() or {}), 120, "dashboard in the progress file")
        assert send(bpy, operator, TIMER) == {"RUNNING_MODAL"}
        assert "samples" in settings.status and f"(dashboard {c.dashboard_link})" in settings.status
        operator.child.process.wait(timeout=300)
        assert send(bpy, operator, TIMER) == {"FINISHED"}
    assert settings.status == f"2 of 2 samples in {tmp_path / 'dataset'}"
    document = json.loads((tmp_path / "dataset" / "dataset.json").read_text())
    assert [s["status"] for s in document["samples"]] == ["ok", "ok"]


def test_dask_without_a_scheduler_address_is_a_one_line_error(ui, tmp_path):
    bpy = ui
    settings = dataset_settings(bpy, tmp_path / "dataset", count=1)
    settings.executor = "dask"
    with bpy.context.temp_override(window=bpy.context.window_manager.windows[0]), \
            pytest.raises(RuntimeError, match="Scheduler: enter the Dask"):  # bpy raises an operator's error report
        bpy.ops.rebar_synth.generate_dataset(wait=True)
    assert settings.status == "Error: Scheduler: enter the Dask scheduler's address, e.g. tcp://head:8786"
    assert not (tmp_path / "dataset").exists()
