"""The trade-off suite's four charts, drawn from its rows (bench/tradeoffs.py)."""

from __future__ import annotations

from pathlib import Path

from ..formats.staged import staged_file
from .tradeoff_report import captures_of, lod_runs, pareto, sfm_view_rows, usable


def write_charts(out: Path, rows: list[dict], inspection: list[dict], lod: list[dict]) -> None:
    front_chart(out / "tradeoff_front.png", rows)
    stability_chart(out / "stability.png", rows)
    inspection_chart(out / "inspection_noise.png", inspection)
    lod_chart(out / "lod.png", rows, lod)


def _plt():
    import matplotlib  # deferred: matplotlib costs a second of start-up, and only the charts need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    fig.tight_layout()
    with staged_file(path, suffix=".png") as temporary:
        fig.savefig(temporary)
    _plt().close(fig)


def front_chart(path: Path, rows: list[dict]) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    captures = captures_of(rows)
    exact = [r for r in rows if r.get("status") == "ok" and r["mode"] == "mesh"]
    for ax, benefit, label in ((axes[0], "completeness_bars_pct", "bar completeness at 2 mm (%)"),
                               (axes[1], "ap50", "baseline segmenter AP50")):
        front = pareto(usable(captures), "total_s", benefit)
        for r in captures:
            if r.get(benefit) is None:
                continue
            marker = {"depth": "s", "sfm-mvs": "o"}[r["mode"]]
            ax.scatter(r["total_s"], r[benefit], marker=marker, s=40,
                       color="#c0392b" if r["run"] in front else "#7f8c8d", zorder=3)
            ax.annotate(r["id"], (r["total_s"], r[benefit]), fontsize=6, xytext=(3, 3), textcoords="offset points")
        line = sorted((r for r in captures if r["run"] in front), key=lambda r: r["total_s"])
        ax.step([r["total_s"] for r in line], [r[benefit] for r in line], where="post", color="#c0392b",
                lw=1, label="Pareto front (usable captures)")
        for r in exact:
            ax.scatter(r["total_s"], r[benefit], marker="D", facecolors="none", edgecolors="#2c3e50", s=40,
                       label="mesh (exact, not a capture)")
        ax.set_xscale("log")
        ax.set_xlabel("seconds per sample (2 cores)")
        ax.set_ylabel(label)
        ax.legend(fontsize=7, loc="center right")  # sfm-mvs runs crowd the lower right, depth the top
    axes[0].set_title("time against reconstruction completeness")
    axes[1].set_title("time against downstream segmentation")
    _save(fig, path)


def stability_chart(path: Path, rows: list[dict]) -> None:
    plt = _plt()
    fig, left = plt.subplots(figsize=(7, 4), dpi=110)
    sfm = sorted(sfm_view_rows(rows), key=lambda r: r["views"])
    views = sorted({r["views"] for r in sfm})
    success = [100 * sum(r.get("usable") == "yes" for r in sfm if r["views"] == v) / sum(r["views"] == v for r in sfm)
               for v in views]
    left.plot(views, success, "o-", color="#2980b9", label="usable output (sfm-mvs, gt-align)")
    left.set_ylim(0, 105)
    left.set_xlabel("views")
    left.set_ylabel("runs with usable output (%)")
    right = left.twinx()
    rmse = [(r["views"], r["camera_rmse_mm"]) for r in sfm if r.get("camera_rmse_mm") is not None]
    right.plot([v for v, _ in rmse], [e for _, e in rmse], "s--", color="#c0392b", label="camera RMSE (mm)")
    right.set_ylabel("aligned camera centres, RMSE (mm)")
    right.set_ylim(bottom=0)
    handles = left.get_legend_handles_labels()[0] + right.get_legend_handles_labels()[0]
    left.legend(handles, [h.get_label() for h in handles], loc="lower right", fontsize=8)
    left.set_title("where SfM fails: usable output and camera error against the view count")
    _save(fig, path)


def inspection_chart(path: Path, inspection: list[dict]) -> None:
    plt = _plt()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4), dpi=110)
    for share in sorted({r["keep_share"] for r in inspection}, reverse=True):
        mine = sorted((r for r in inspection if r["keep_share"] == share), key=lambda r: r["noise_mm"])
        noise = [r["noise_mm"] for r in mine]
        for method, style in (("hough", "o-"), ("lsq", "s--")):
            left.plot(noise, [r[f"diameter_{method}_pct"] for r in mine], style,
                      label=f"{'Hough' if method == 'hough' else 'least squares'}, {share:.0%} of points")
        right.plot(noise, [r["spacing_mae_mm"] for r in mine], "o-", label=f"{share:.0%} of points")
    left.set_xlabel("added noise, sigma (mm)")
    left.set_ylabel("bars with the right diameter class (%)")
    left.set_ylim(0, 105)
    left.legend(fontsize=7)
    left.set_title("diameter: Hough vote against least-squares circle")
    right.set_xlabel("added noise, sigma (mm)")
    right.set_ylabel("spacing MAE (mm)")
    right.set_ylim(bottom=0)
    right.legend(fontsize=7)
    right.set_title("spacing")
    _save(fig, path)


def lod_chart(path: Path, rows: list[dict], lod: list[dict]) -> None:
    plt = _plt()
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4), dpi=110)
    left.bar([r["level"] for r in lod], [r["vertices"] for r in lod], color="#8fb3d9")
    left.set_yscale("log")
    left.set_ylabel("evaluated vertices")
    left.set_title(f"geometry per level at {lod[0]['gsd_mm']} mm/px" if lod else "geometry per level")
    runs = lod_runs(rows)
    right.bar([r["lod"] for r in runs], [r["total_s"] or 0 for r in runs], color="#c9d6a3", label="seconds per sample")
    right.set_ylabel("seconds per sample")
    twin = right.twinx()
    twin.plot([r["lod"] for r in runs], [r.get("completeness_bars_pct") or 0 for r in runs], "o-", color="#c0392b",
              label="bar completeness (%)")
    twin.set_ylabel("bar completeness at 2 mm (%)")
    twin.set_ylim(0, 100)
    right.set_title("what the levels cost and change in a sample")
    _save(fig, path)
