"""Inspect: the inspect command in a background process, then the report's colours on the scan."""

from __future__ import annotations

from pathlib import Path

import bpy

from ..common.errors import UserError
from ..scene.inspection_view import show_report
from .background import BackgroundOperator


def inspect_command(settings, progress_file: Path) -> list[str]:
    """The command line for ``settings`` (``scene.rebar_synth.inspect``)."""
    from ..pipeline.dataset import worker_command  # pulls in scipy: imported on use, not at register time

    for value, field in ((settings.design_path, "Design"), (settings.scan_path, "Scan"),
                         (settings.report_dir, "Report Folder")):
        if not value:
            raise UserError("choose a path", field=field)
    return [*worker_command(), "inspect", "--design", bpy.path.abspath(settings.design_path),
            "--scan", bpy.path.abspath(settings.scan_path), "--out", bpy.path.abspath(settings.report_dir),
            "--spacing-tolerance-mm", str(settings.spacing_tolerance_mm),
            "--spacing-tolerance-ratio", str(settings.spacing_tolerance_ratio),
            "--tie-tolerance-share", str(settings.tie_tolerance_share), "--progress-file", str(progress_file),
            "--silhouettes", "auto" if settings.silhouettes else "off", *scan_options(settings)]


def scan_options(settings) -> list[str]:
    """``--units`` and ``--up`` where the panel overrides what the scan file says."""
    return [arg for flag, value in (("--units", settings.scan_units), ("--up", settings.scan_up))
            if value != "file" for arg in (flag, value)]


class REBAR_OT_inspect_scan(BackgroundOperator, stage="inspect"):
    """Inspect the scan against the design in a background process (Esc or Cancel stops it); the
    scan's points are then shown green within tolerance, red with an issue"""

    bl_idname = "rebar_synth.inspect_scan"
    bl_label = "Inspect Scan"
    cancelled_status = "cancelled: nothing was written"

    def command(self, context, progress_file: Path) -> list[str]:
        return inspect_command(context.scene.rebar_synth.inspect, progress_file)

    def progress(self, state: dict) -> tuple[float, str]:
        return state["share"], f"{state['stage']} ({state['share']:.0%})"

    def finished(self, context) -> str:
        settings = context.scene.rebar_synth.inspect
        report = show_report(Path(bpy.path.abspath(settings.report_dir)), Path(bpy.path.abspath(settings.scan_path)),
                             *(None if value == "file" else value for value in (settings.scan_units, settings.scan_up)))
        return report_status(report)


def report_status(report: dict) -> str:
    """The panel's one line on a report: its issues, and its warnings, which say what its issues cannot."""
    issues, warnings = len(report["issues"]), report.get("warnings", [])
    status = f"{issues} issue{'s' if issues != 1 else ''}"
    if warnings:
        status += f", {len(warnings)} warning{'s' if len(warnings) != 1 else ''} (first: {warnings[0]})"
    return status + "; see report.json and plan.png"
