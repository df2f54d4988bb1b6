"""The inspection report's picture: the design seen along its thinnest axis (a slab from above,
a column from the side), bars green within tolerance and red outside, spacings in mm."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..formats.staged import staged_file
from ..model.bar_geometry import polyline
from ..model.spec import bar_models

OK, BAD, UNSEEN = "#2e9d3a", "#d62728", "#9a9a9a"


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
        colour = BAD if model.id in bad_bars else (UNSEEN if status.get(model.id) == "not_inspected" else OK)
        style = "--" if status.get(model.id) == "missing" else "-"
        ax.plot(xy[:, 0], xy[:, 1], style, color=colour, linewidth=max(1.0, model.radius * 2000 / 6))
        label = _bar_label(next(b for b in report["bars"] if b["id"] == model.id))
        ax.annotate(label, xy[0], fontsize=6, color=colour, ha="right", va="bottom")
    for item in report["spacings"]:
        if item["measured_mm"] is None:
            continue
        a, b = (curves[i].mean(0) @ axes_2d.T for i in item["bars"])
        colour = BAD if item["status"] == "out_of_tolerance" else OK
        ax.annotate(f"{item['measured_mm']:.0f}", (a + b) / 2, fontsize=6, color=colour, ha="center",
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


def _bar_label(bar: dict) -> str:
    if bar["measured"] is None:
        return f"{bar['id']}: missing"
    return f"{bar['id']}: {bar['measured']['hough']}"
