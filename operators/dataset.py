"""Dataset: the dataset command with the Generate, Capture and Dataset settings, in a background process
(its samples on this computer or, with a scheduler address, on a Dask cluster's workers)."""

from __future__ import annotations

from pathlib import Path

import bpy

from ..common.errors import UserError
from .background import BackgroundOperator
from .capture import chosen_views


def dataset_command(settings, progress_file: Path) -> list[str]:
    """The command line for ``settings`` (``scene.rebar_synth``: every stage's settings)."""
    from ..pipeline.dataset import worker_command  # pulls in scipy: imported on use, not at register time

    generate, capture, dataset = settings.generate, settings.capture, settings.dataset
    if not dataset.out_dir:
        raise UserError("choose an output folder", field="Output Folder")
    return [*worker_command(), "dataset", "--layout", generate.layout, "--count", str(dataset.count),
            "--seed", str(generate.seed), "--mode", dataset.mode, "--views", str(chosen_views(capture)),
            "--resolution", f"{capture.resolution_x}x{capture.resolution_y}", "--preset", capture.preset,
            "--sampler", capture.sampler, "--distance", f"{capture.distance_near_m}-{capture.distance_far_m}",
            "--pose-source", dataset.pose_source, *_executor_arguments(dataset),
            "--out", bpy.path.abspath(dataset.out_dir), "--progress-file", str(progress_file)]


def _executor_arguments(dataset) -> list[str]:
    if dataset.executor == "local":
        return ["--workers", str(dataset.workers)]
    if not dataset.scheduler.strip():
        raise UserError("enter the Dask scheduler's address, e.g. tcp://head:8786", field="Scheduler")
    return ["--executor", "dask", "--scheduler", dataset.scheduler.strip()]


def samples_done(state: dict) -> str:
    failed = f", {state['failed']} failed" if state["failed"] else ""
    dashboard = f" (dashboard {state['dashboard']})" if state.get("dashboard") else ""
    return f"{state['done']} of {state['total']} samples{failed}{dashboard}"


class REBAR_OT_generate_dataset(BackgroundOperator, stage="dataset"):
    """Generate a dataset in a background process (progress in the status bar; Esc or Cancel stops it)"""

    bl_idname = "rebar_synth.generate_dataset"
    bl_label = "Generate Dataset"
    ok_returncodes = (0, 1)  # 1: some samples failed, recorded in dataset.json
    cancelled_status = "cancelled: finished samples are kept; run again to resume"

    def command(self, context, progress_file: Path) -> list[str]:
        return dataset_command(context.scene.rebar_synth, progress_file)

    def progress(self, state: dict) -> tuple[float, str]:
        return state["done"] / state["total"], samples_done(state)

    def finished(self, context) -> str:
        return f"{samples_done(self.child.state())} in {bpy.path.abspath(context.scene.rebar_synth.dataset.out_dir)}"
