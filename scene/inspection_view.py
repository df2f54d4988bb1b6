"""The inspection's result in the viewport: the scan as a point mesh coloured by point status."""

from __future__ import annotations

import json
from pathlib import Path

import bpy
import numpy as np

from ..formats import scans
from .point_objects import kept_indices, point_object

OBJECT_NAME = "Rebar Inspection"
MAX_POINTS = 300_000  # a viewport cloud: enough to read every bar, light enough to orbit
# POINT_NOT_REBAR, POINT_OK, POINT_ISSUE, POINT_UNMATCHED (inspection.design_check)
STATUS_COLOURS = np.array([[0.55, 0.55, 0.55, 1], [0.1, 0.75, 0.2, 1], [0.9, 0.1, 0.1, 1], [0.2, 0.4, 0.9, 1]],
                          dtype=np.float32)


def show_report(report_dir: Path, scan: Path, units: str | None = None, up: str | None = None) -> dict:
    """Show the scan coloured by the report in ``report_dir``; returns the report.  The scan is
    read as the inspect command read it (the same units and up axis), so its points and statuses align."""
    report = json.loads((report_dir / "report.json").read_text(encoding="utf-8"))
    points = scans.read_scan(scans.points_file(scan), units, up).points
    status = np.load(report_dir / "point_status.npy")
    if report["registration"].get("registered"):
        matrix = np.asarray(report["registration"]["scan_to_design"])
        points = points @ matrix[:, :3].T + matrix[:, 3]
    show_points(points.astype(np.float32), status)
    return report


def show_points(points: np.ndarray, status: np.ndarray, seed: int = 0) -> bpy.types.Object:
    """(Re)create the point object: one vertex per point, a "status" colour attribute the
    viewport's Attribute colour mode shows."""
    keep = kept_indices(len(points), MAX_POINTS, seed)
    obj = point_object(OBJECT_NAME, points[keep])
    colours = obj.data.color_attributes.new("status", "FLOAT_COLOR", "POINT")
    colours.data.foreach_set("color", STATUS_COLOURS[status[keep]].ravel())
    obj.data.color_attributes.active_color = colours
    obj.data.update()
    return obj
