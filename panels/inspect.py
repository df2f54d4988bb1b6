"""Inspect: design, scan, tolerances, run in a background process; the result is coloured on the scan."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty

from ..formats.scans import UNITS, UP_AXES

from .base import RebarPanel, StageSettings, draw_props, draw_run_button


class RebarSynthInspectSettings(StageSettings, bpy.types.PropertyGroup):
    design_path: StringProperty(name="Design", subtype="FILE_PATH",
                                description="As-designed spec (.json, a sample's design.json) or IFC (.ifc)")
    scan_path: StringProperty(name="Scan", subtype="FILE_PATH",
                              description="A sample folder with points.ply, or a scan file: PLY, OBJ, GLB/glTF, "
                                          "OFF, STL, XYZ, TXT, PTS, LAS or LAZ")
    scan_units: EnumProperty(name="Scan Units", default="file",
                             items=[("file", "From File", "The file's own unit where it has one, else metres")]
                             + [(u, u, f"The scan's coordinates are in {u}") for u in UNITS])
    scan_up: EnumProperty(name="Scan Up", default="file",
                          items=[("file", "From File", "Y for glTF, else Z")]
                          + [(a, a.upper(), f"{a.upper()} is up in the scan") for a in UP_AXES])
    report_dir: StringProperty(name="Report Folder", subtype="DIR_PATH", default="//inspection/")
    spacing_tolerance_mm: FloatProperty(name="Spacing Tolerance (mm)", min=0.0, max=1000.0, default=15.0,
                                        description="Bar spacing tolerance: the larger of this and the ratio")
    spacing_tolerance_ratio: FloatProperty(name="Spacing Tolerance Ratio", min=0.0, max=1.0, default=0.10)
    tie_tolerance_share: FloatProperty(name="Tie Tolerance (share of member)", min=0.0, max=1.0, default=1 / 12,
                                       description="Tie and stirrup spacing tolerance (ACI 117: 1/12)")
    silhouettes: BoolProperty(name="Size Bars by Their Outlines", default=True,
                              description="Where the scan folder keeps its sparse model and photographs (a sample, "
                                          "a reconstruct scan), size each bar by its outlines in them")


class VIEW3D_PT_rebar_synth_inspect(RebarPanel, stage="inspect"):
    bl_label = "Inspect"

    def draw_settings(self, layout, settings):
        draw_props(layout, settings, ("design_path", "scan_path"))
        draw_props(layout, settings, ("scan_units", "scan_up"), align=True)
        draw_props(layout, settings, ("report_dir",))
        draw_props(layout, settings, ("spacing_tolerance_mm", "spacing_tolerance_ratio", "tie_tolerance_share"),
                   align=True)
        draw_props(layout, settings, ("silhouettes",))
        draw_run_button(layout, "rebar_synth.inspect_scan", self.stage, icon="VIEWZOOM")
        layout.label(text="Points: green within tolerance, red issue, blue unmatched (Attribute colour)")
