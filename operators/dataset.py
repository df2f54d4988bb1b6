"""Dataset: run the dataset command in a background process, poll its progress, cancel it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import tempfile
from pathlib import Path

import bpy

from ..common.errors import UserError

_RUNNING: dict = {}  # the one background dataset run of this Blender session


def dataset_command(settings, progress_file: Path) -> list[str]:
    from ..pipeline.dataset import worker_command

    out = Path(bpy.path.abspath(settings.dataset_dir))
    if not settings.dataset_dir:
        raise UserError("choose an output folder", field="Output Folder")
    return [*worker_command(), "dataset", "--layout", settings.layout, "--count", str(settings.count),
            "--seed", str(settings.seed), "--mode", settings.mode, "--views", str(settings.views),
            "--resolution", f"{settings.resolution_x}x{settings.resolution_y}", "--preset", settings.preset,
            "--sampler", settings.sampler, "--distance", f"{settings.distance_near_m}-{settings.distance_far_m}",
            "--pose-source", settings.pose_source, "--workers", str(settings.workers), "--out", str(out),
            "--progress-file", str(progress_file)]


class REBAR_OT_generate_dataset(bpy.types.Operator):
    """Generate a dataset in a background process (progress in the status bar; Esc or Cancel stops it)"""

    bl_idname = "rebar_synth.generate_dataset"
    bl_label = "Generate Dataset"

    def invoke(self, context, event):
        settings = context.scene.rebar_synth
        if _RUNNING:
            self.report({"ERROR"}, "a dataset is already being generated")
            return {"CANCELLED"}
        self.progress_file = Path(tempfile.mkdtemp(prefix="rebar_synth_")) / "progress.json"
        try:
            command = dataset_command(settings, self.progress_file)
        except UserError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        _RUNNING["process"] = self.process
        settings.dataset_running = True
        settings.dataset_status = "starting"
        context.window_manager.progress_begin(0, settings.count)
        self._timer = context.window_manager.event_timer_add(0.5, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        settings = context.scene.rebar_synth
        if event.type == "ESC":
            cancel_dataset()
        elif event.type != "TIMER":
            return {"PASS_THROUGH"}
        if self.progress_file.is_file():
            state = json.loads(self.progress_file.read_text())
            context.window_manager.progress_update(state["done"])
            settings.dataset_status = f"{state['done']} of {state['total']} samples" + \
                (f", {state['failed']} failed" if state["failed"] else "")
        if self.process.poll() is None:
            return {"RUNNING_MODAL"}
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        settings.dataset_running = False
        _RUNNING.clear()
        if self.process.returncode in (130, -signal.SIGINT, -signal.SIGTERM):
            settings.dataset_status = "cancelled: finished samples are kept; run again to resume"
            return {"CANCELLED"}
        if self.process.returncode not in (0, 1):  # 1: some samples failed, recorded in dataset.json
            message = last_error_line(self.process)
            settings.dataset_status = f"Error: {message}"
            self.report({"ERROR"}, message)
            return {"CANCELLED"}
        self.report({"INFO"}, f"Rebar Synth dataset: {settings.dataset_status}")
        return {"FINISHED"}


def interrupt(process) -> None:
    """Stop a background CLI run as Ctrl-C would: the commands clean up on it (Windows has no
    SIGINT for a child: terminate)."""
    if process is not None and process.poll() is None:
        process.send_signal(signal.SIGINT) if os.name != "nt" else process.terminate()


def last_error_line(process) -> str:
    return (process.stderr.read().strip().splitlines() or ["failed"])[-1]


def cancel_dataset() -> None:
    interrupt(_RUNNING.get("process"))


class REBAR_OT_cancel_dataset(bpy.types.Operator):
    """Stop the background dataset run (finished samples are kept; running it again resumes)"""

    bl_idname = "rebar_synth.cancel_dataset"
    bl_label = "Cancel Dataset"

    def execute(self, context):
        cancel_dataset()
        return {"FINISHED"}
