"""The inspection report's picture: the design seen along its thinnest axis (a slab from above,
a column from the side), bars green within tolerance and red outside, grey where not inspected or
never in view, dashed where missing; spacings in mm.

Labels keep clear of each other on a dense grid: a bar's label sits at its end, turned along the
bar, and says only what is not plain (its id, and its size or state where that is the news);
spacings of the two directions sit at different stations along their bars."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..formats.staged import staged_file
from ..model.bar_geometry import polyline
from ..model.spec import bar_models

OK, BAD, UNSEEN = "#2e9d3a", "#d62728", "#9a9a9a"
GREY_STATES = ("not_inspected", "not_seen", "unresolved")


def plan_view(design: dict, report: dict, path: Path) -> None:
    import matplotlib  # half a second to import: only when a report is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = bar_models(design)
    curves = {m.id: polyline(list(m.pieces), 0.01, 1e-4) for m in models}
    axes_2d = _view_axes(np.vstack(list(curves.values())))
    status = {bar["id"]: bar["status"] for bar in report["bars"]}
    bad_bars = {b for issue in report["issues"] for b in issue["bars"]}
    fig, ax = plt.subplots(figsize=(8, 8), dpi=120)
    for model in models:
        xy = curves[model.id] @ axes_2d.T
        colour = BAD if model.id in bad_bars else (UNSEEN if status.get(model.id) in GREY_STATES else OK)
        style = "--" if status.get(model.id) in ("missing", "not_seen") else "-"
        ax.plot(xy[:, 0], xy[:, 1], style, color=colour, linewidth=max(1.0, model.radius * 2000 / 6))
        bar = next(b for b in report["bars"] if b["id"] == model.id)
        _label_bar_end(ax, xy, _bar_label(bar, model.id in bad_bars), colour)
    for item in report["spacings"]:
        if item["measured_mm"] is None:
            continue
        a, b = (curves[i] @ axes_2d.T for i in item["bars"])
        colour = BAD if item["status"] == "out_of_tolerance" else OK
        # One direction's spacings a third of the way along, the other's two thirds: never on one spot.
        along = 1 / 3 if abs(a[-1, 0] - a[0, 0]) >= abs(a[-1, 1] - a[0, 1]) else 2 / 3
        at = (_point_along(a, along) + _point_along(b, along)) / 2
        ax.annotate(f"{item['measured_mm']:.0f}", at, fontsize=5, color=colour, ha="center", va="center",
                    bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": colour, "lw": 0.5})
    ax.set_aspect("equal")
    ax.set_xlabel("m")
    issues = len(report["issues"])
    ax.set_title(f"{issues} issue{'s' if issues != 1 else ''}: green within tolerance, red outside; spacings in mm",
                 fontsize=9)
    fig.tight_layout()
    try:
        with staged_file(path, suffix=".png") as temporary:
            fig.savefig(temporary)
    finally:
        plt.close(fig)


def _view_axes(points: np.ndarray) -> np.ndarray:
    """The two world axes the design spreads along most (drops the thinnest one)."""
    spread = np.ptp(points, axis=0)
    keep = sorted(np.argsort(spread)[1:])
    return np.eye(3)[keep]


def _point_along(xy: np.ndarray, share: float) -> np.ndarray:
    return xy[min(len(xy) - 1, int(share * (len(xy) - 1)))]


def _label_bar_end(ax, xy: np.ndarray, label: str, colour: str) -> None:
    """At the bar's first end, outside it, turned along the bar (a column of labels never overlaps)."""
    direction = xy[min(len(xy) - 1, 1)] - xy[0]
    angle = float(np.degrees(np.arctan2(direction[1], direction[0])))
    if angle > 90 or angle < -90:  # read left to right, as text should
        angle -= 180 * np.sign(angle)
    ax.annotate(label, xy[0], fontsize=5, color=colour, rotation=angle, rotation_mode="anchor",
                ha="right", va="center", xytext=(-2, 0), textcoords="offset points")


def _bar_label(bar: dict, flagged: bool) -> str:
    """The id, and the news: missing, not seen, not inspected, or a size measured other than designed."""
    words = {"missing": "missing", "not_seen": "not seen", "not_inspected": "not inspected", "unresolved": "unresolved"}
    if bar["status"] in words:
        return f"{bar['id']} {words[bar['status']]}"
    if flagged and bar["measured"] is not None and bar["status"] == "wrong_diameter":
        return f"{bar['id']} {bar['measured']['designation']}"
    return str(bar["id"])
