"""Inspect: run the inspect command in a background process, then show the report's colours on the scan."""

from __future__ import annotations

import json
import signal
import subprocess
import tempfile
from pathlib import Path

import bpy

from ..common.errors import UserError
from .dataset import interrupt, last_error_line

_RUNNING: dict = {}


def inspect_command(settings, progress_file: Path) -> list[str]:
    from ..pipeline.dataset import worker_command

    for value, field in ((settings.design_path, "Design"), (settings.scan_path, "Scan"),
                         (settings.report_dir, "Report Folder")):
        if not value:
            raise UserError("choose a path", field=field)
    return [*worker_command(), "inspect", "--design", bpy.path.abspath(settings.design_path),
            "--scan", bpy.path.abspath(settings.scan_path), "--out", bpy.path.abspath(settings.report_dir),
            "--spacing-tolerance-mm", str(settings.spacing_tolerance_mm),
            "--spacing-tolerance-ratio", str(settings.spacing_tolerance_ratio),
            "--tie-tolerance-share", str(settings.tie_tolerance_share), "--progress-file", str(progress_file)]


class REBAR_OT_inspect_scan(bpy.types.Operator):
    """Inspect the scan against the design in a background process (Esc or Cancel stops it); the
    scan's points are then shown green within tolerance, red with an issue"""

    bl_idname = "rebar_synth.inspect_scan"
    bl_label = "Inspect Scan"

    def invoke(self, context, event):
        settings = context.scene.rebar_synth
        if _RUNNING:
            self.report({"ERROR"}, "an inspection is already running")
            return {"CANCELLED"}
        self.progress_file = Path(tempfile.mkdtemp(prefix="rebar_synth_")) / "progress.json"
        try:
            command = inspect_command(settings, self.progress_file)
        except UserError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        _RUNNING["process"] = self.process
        settings.inspect_running = True
        settings.inspect_status = "starting"
        context.window_manager.progress_begin(0, 100)
        self._timer = context.window_manager.event_timer_add(0.5, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        settings = context.scene.rebar_synth
        if event.type == "ESC":
            cancel_inspection()
        elif event.type != "TIMER":
            return {"PASS_THROUGH"}
        if self.progress_file.is_file():
            try:
                state = json.loads(self.progress_file.read_text())
                context.window_manager.progress_update(int(state["share"] * 100))
                settings.inspect_status = f"{state['stage']} ({state['share']:.0%})"
            except (json.JSONDecodeError, KeyError):
                pass  # caught mid-write: the next tick reads it
        if self.process.poll() is None:
            return {"RUNNING_MODAL"}
        context.window_manager.event_timer_remove(self._timer)
        context.window_manager.progress_end()
        settings.inspect_running = False
        _RUNNING.clear()
        if self.process.returncode in (130, -signal.SIGINT, -signal.SIGTERM):
            settings.inspect_status = "cancelled: nothing was written"
            return {"CANCELLED"}
        if self.process.returncode != 0:
            message = last_error_line(self.process)
            settings.inspect_status = f"Error: {message}"
            self.report({"ERROR"}, message)
            return {"CANCELLED"}
        from ..scene.inspection_view import show_report

        issues = show_report(Path(bpy.path.abspath(settings.report_dir)), Path(bpy.path.abspath(settings.scan_path)))
        settings.inspect_status = f"{issues} issue{'s' if issues != 1 else ''}; see report.json and plan.png"
        self.report({"INFO"}, f"Rebar Synth inspection: {settings.inspect_status}")
        return {"FINISHED"}


def cancel_inspection() -> None:
    interrupt(_RUNNING.get("process"))


class REBAR_OT_cancel_inspection(bpy.types.Operator):
    """Stop the background inspection (nothing is written)"""

    bl_idname = "rebar_synth.cancel_inspection"
    bl_label = "Cancel Inspection"

    def execute(self, context):
        cancel_inspection()
        return {"FINISHED"}
