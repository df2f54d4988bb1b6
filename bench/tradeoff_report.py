"""The trade-off report: Pareto fronts, charts and tradeoffs.md from the suite's rows (tradeoffs.py).

Tables print CSV cells verbatim and name their row in the first column, so every number can be
found in runs.csv, inspection.csv or lod.csv.
"""

from __future__ import annotations

import datetime
import os
from pathlib import Path

from ..pipeline.quality_presets import QUALITIES

WITHIN_POINTS = 1.0  # "as good as the best": within one percentage point of bar completeness


def pareto(rows: list[dict], cost: str, benefit: str) -> set[str]:
    """Runs no other run beats on both: cheaper or as cheap, and better or as good (one strictly)."""
    usable = [r for r in rows if r.get(cost) is not None and r.get(benefit) is not None]
    front = set()
    for r in usable:
        beaten = any(o[cost] <= r[cost] and o[benefit] >= r[benefit] and (o[cost] < r[cost] or o[benefit] > r[benefit])
                     for o in usable)
        if not beaten:
            front.add(r["run"])
    return front


def _captures(rows: list[dict]) -> list[dict]:
    """The configurations that model a capture: ``mesh`` is the truth itself, on every front by construction."""
    return [r for r in rows
            if r.get("status") == "ok" and r["mode"] != "mesh" and r["group"] in ("reconstruction", "lod")]


def recommendations(rows: list[dict]) -> dict:
    captures = [r for r in _captures(rows) if r["group"] == "reconstruction"]
    if not captures:
        return {}
    front = pareto(captures, "total_s", "completeness_bars_pct")
    on_front = sorted((r for r in captures if r["run"] in front), key=lambda r: r["total_s"])
    best = max(captures, key=lambda r: r["completeness_bars_pct"])
    near_best = [r for r in captures if r["completeness_bars_pct"] >= best["completeness_bars_pct"] - WITHIN_POINTS]
    return {"cheapest": on_front[0], "best": best, "cheapest_near_best": min(near_best, key=lambda r: r["total_s"]),
            "front": front}


# ------------------------------------------------------------------ charts

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.tight_layout()
    fig.savefig(tmp)
    _plt().close(fig)
    os.replace(tmp, path)


def front_chart(path: Path, rows: list[dict]) -> None:
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    captures = _captures(rows)
    exact = [r for r in rows if r.get("status") == "ok" and r["mode"] == "mesh"]
    for ax, benefit, label in ((axes[0], "completeness_bars_pct", "bar completeness at 2 mm (%)"),
                               (axes[1], "ap50", "baseline segmenter AP50")):
        front = pareto(captures, "total_s", benefit)
        for r in captures:
            if r.get(benefit) is None:
                continue
            marker = {"depth": "s", "sfm-mvs": "o"}[r["mode"]]
            ax.scatter(r["total_s"], r[benefit], marker=marker, s=40,
                       color="#c0392b" if r["run"] in front else "#7f8c8d", zorder=3)
            ax.annotate(r["id"], (r["total_s"], r[benefit]), fontsize=6, xytext=(3, 3), textcoords="offset points")
        line = sorted((r for r in captures if r["run"] in front), key=lambda r: r["total_s"])
        ax.step([r["total_s"] for r in line], [r[benefit] for r in line], where="post", color="#c0392b",
                lw=1, label="Pareto front (captures)")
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
    sfm = sorted(_sfm_view_rows(rows), key=lambda r: r["views"])
    views = sorted({r["views"] for r in sfm})
    success = [100 * sum(r["status"] == "ok" for r in sfm if r["views"] == v) / sum(r["views"] == v for r in sfm)
               for v in views]
    left.plot(views, success, "o-", color="#2980b9", label="success rate (sfm-mvs, gt-align)")
    left.set_ylim(0, 105)
    left.set_xlabel("views")
    left.set_ylabel("success rate (%)")
    right = left.twinx()
    rmse = [(r["views"], r["camera_rmse_mm"]) for r in sfm if r.get("camera_rmse_mm") is not None]
    right.plot([v for v, _ in rmse], [e for _, e in rmse], "s--", color="#c0392b", label="camera RMSE (mm)")
    right.set_ylabel("aligned camera centres, RMSE (mm)")
    right.set_ylim(bottom=0)
    handles = left.get_legend_handles_labels()[0] + right.get_legend_handles_labels()[0]
    left.legend(handles, [h.get_label() for h in handles], loc="lower right", fontsize=8)
    left.set_title("where SfM fails: success and camera error against the view count")
    _save(fig, path)


def _sfm_view_rows(rows):
    return [r for r in rows if r["mode"] == "sfm-mvs" and r["pose_source"] == "gt-align" and r["lod"] == "auto"
            and r["ground"] == "seeded" and r["preset"] == "draft"]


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
    runs = _lod_runs(rows)
    right.bar([r["lod"] for r in runs], [r["total_s"] or 0 for r in runs], color="#c9d6a3", label="seconds per sample")
    right.set_ylabel("seconds per sample")
    twin = right.twinx()
    twin.plot([r["lod"] for r in runs], [r.get("completeness_bars_pct") or 0 for r in runs], "o-", color="#c0392b",
              label="bar completeness (%)")
    twin.set_ylabel("bar completeness at 2 mm (%)")
    twin.set_ylim(0, 100)
    right.set_title("what the levels cost and change in a sample")
    _save(fig, path)


def _lod_runs(rows: list[dict]) -> list[dict]:
    """The base configuration of the lod group at every level (auto = the same run at the default)."""
    lod_rows = [r for r in rows if r["group"] == "lod"]
    if not lod_rows:
        return []
    like = lod_rows[0]
    base = [r for r in rows if r["group"] == "reconstruction" and r["lod"] == "auto" and r["mode"] == like["mode"]
            and r["views"] == like["views"] and r["pose_source"] == like["pose_source"]
            and r["preset"] == "draft"]
    return base[:1] + lod_rows


# ------------------------------------------------------------------ report

def _cell(value) -> str:
    return "-" if value is None or value == "" else str(value)


def _table(columns: list[tuple[str, str]], rows: list[dict], extra=None) -> list[str]:
    heads = [title for title, _ in columns] + ([extra[0]] if extra else [])
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = [_cell(r.get(key)) for _, key in columns] + ([extra[1](r)] if extra else [])
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def report(size_name: str, rows: list[dict], inspection: list[dict], lod: list[dict], machine: str) -> str:
    rec = recommendations(rows)
    front = rec.get("front", set())
    out = [f"# Speed against accuracy ({size_name})", "",
           f"- Date: {datetime.date.today().isoformat()}; machine: {machine}",
           f"- Command: `python -m rebar_synth bench --suite tradeoffs --size {size_name}`; the rows are in "
           "runs.csv, inspection.csv and lod.csv beside this file.", "",
           "## Reconstruction: time against accuracy", "",
           "![front](tradeoff_front.png)", "",
           "Accuracy is the median distance of the points to the nearest true surface; bar completeness the share "
           "of the true bar surface with a point within 2 mm; the same definition for every mode.  `mesh` samples "
           "the truth itself, so it is exact by construction and models no capture: the front is drawn over the "
           "captures (`depth`, `sfm-mvs`).", ""]
    columns = [("run", "run"), ("mode", "mode"), ("pose", "pose_source"), ("preset", "preset"), ("views", "views"),
               ("status", "status"), ("total s", "total_s"), ("render s", "render_s"),
               ("reconstruction s", "reconstruction_s"), ("labels s", "labels_s"), ("peak MB", "peak_rss_mb"),
               ("points", "points"), ("accuracy mm", "accuracy_median_mm"),
               ("bar completeness %", "completeness_bars_pct"),
               ("label agreement %", "label_agreement_pct"), ("AP50", "ap50"), ("AP", "ap"),
               ("spacing MAE mm", "spacing_mae_mm"), ("Hough %", "diameter_hough_pct"), ("LSQ %", "diameter_lsq_pct")]
    out += _table(columns, [r for r in rows if r["group"] == "reconstruction"],
                  ("on the front", lambda r: "yes" if r["run"] in front else ""))
    out += ["", "## Recommended settings", ""]
    if rec:
        for title, key in (("Cheapest capture on the front", "cheapest"),
                           ("Best bar completeness", "best"),
                           (f"Cheapest within {WITHIN_POINTS:g} point of the best completeness", "cheapest_near_best")):
            r = rec[key]
            out.append(f"- {title}: `{r['run']}` ({r['total_s']} s, bar completeness {r['completeness_bars_pct']} %, "
                       f"AP50 {_cell(r['ap50'])}).")
    else:
        out.append("- No capture finished: nothing to recommend.")
    out += ["", "The `--quality` presets of `sample` and `dataset` (core/capture_quality.py), each beside the run "
            "of this grid with its mode and view count (this grid's scene and resolution).  `balanced` is `depth` "
            "plus the beauty renders, whose cost is the `render s` of the `sfm-mvs` run with as many views.  "
            "`faithful` is chosen on the front of its own mode: photogrammetry is slower and keeps less than "
            "simulated depth, and it is the only mode whose clouds carry the defects a real reconstruction has "
            "(registration, fattened edges, lost thin bars).", "",
            "| run | quality | mode | views | resolution | beauty images | total s | bar completeness % | AP50 | "
            "on the front | on its mode's front |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    captures = [r for r in _captures(rows) if r["group"] == "reconstruction"]
    mode_front = {mode: pareto([r for r in captures if r["mode"] == mode], "total_s", "completeness_bars_pct")
                  for mode in {r["mode"] for r in captures}}
    for name, q in QUALITIES.items():
        images = "no" if q["images"] is False else "yes"
        twin = next((r for r in rows if r["group"] == "reconstruction" and r["mode"] == q["mode"] and r["lod"] == "auto"
                     and r["views"] == q["views"] and r["pose_source"] in ("", "gt-align")), None)
        measured = ([twin["run"], name, q["mode"], str(q["views"]), q["resolution"], images, _cell(twin.get("total_s")),
                     _cell(twin.get("completeness_bars_pct")), _cell(twin.get("ap50")),
                     "yes" if twin["run"] in front else "",
                     "yes" if twin["run"] in mode_front.get(q["mode"], set()) else ""] if twin else
                    ["-", name, q["mode"], str(q["views"]), q["resolution"], images, "-", "-", "-", "", ""])
        out.append("| " + " | ".join(measured) + " |")
    out += ["", "## Stability: where SfM fails", "", "![stability](stability.png)", ""]
    stability = [r for r in rows if r["mode"] == "sfm-mvs" and (r["group"] == "stability" or r in _sfm_view_rows(rows))]
    out += _table([("run", "run"), ("views", "views"), ("ground", "ground"), ("status", "status"),
                   ("registered share", "registration_ratio"), ("camera RMSE mm", "camera_rmse_mm"),
                   ("bar completeness %", "completeness_bars_pct"), ("reason", "reason")],
                  sorted(stability, key=lambda r: (r["ground"], r["views"])))
    out += ["", "## Level of detail: what each level costs and changes", "", "![lod](lod.png)", ""]
    out += _table([("run", "run"), ("level", "level"), ("GSD mm/px", "gsd_mm"), ("detail chosen", "detail_chosen"),
                   ("vertices", "vertices"), ("build cold s", "build_cold_s"), ("build warm s", "build_warm_s")], lod)
    runs = _lod_runs(rows)
    out += [""]
    out += _table([("run", "run"), ("level", "lod"), ("status", "status"), ("total s", "total_s"),
                   ("render s", "render_s"), ("registered share", "registration_ratio"),
                   ("accuracy mm", "accuracy_median_mm"), ("bar completeness %", "completeness_bars_pct"),
                   ("Hough %", "diameter_hough_pct"), ("LSQ %", "diameter_lsq_pct")], runs)
    auto_front = pareto([r for r in runs if r.get("status") == "ok"], "total_s", "completeness_bars_pct")
    auto = [r for r in runs if r["lod"] == "auto"]
    if auto:
        verdict = "lies on" if auto[0]["run"] in auto_front else "does not lie on"
        out += ["", f"The automatic level (`{auto[0]['run']}`) {verdict} the front of the levels "
                    "(time against bar completeness)."]
    out += ["", "## Inspection methods against noise and density", "", "![inspection](inspection_noise.png)", "",
            "The exact (`mesh`) cloud of the first seed, with Gaussian noise added to every coordinate and a "
            "random share of the points kept; the same inspection as `inspect`.", ""]
    out += _table([("run", "run"), ("noise mm", "noise_mm"), ("kept share", "keep_share"), ("points", "points"),
                   ("Hough %", "diameter_hough_pct"), ("LSQ %", "diameter_lsq_pct"),
                   ("spacing MAE mm", "spacing_mae_mm"),
                   ("spacings measured", "spacings_measured"), ("seconds", "seconds")], inspection)
    return "\n".join(out) + "\n"


def write(out: Path, size_name: str, rows: list[dict], inspection: list[dict], lod: list[dict]) -> None:
    from .suites import machine

    front_chart(out / "tradeoff_front.png", rows)
    stability_chart(out / "stability.png", rows)
    inspection_chart(out / "inspection_noise.png", inspection)
    lod_chart(out / "lod.png", rows, lod)
    (out / "tradeoffs.md").write_text(report(size_name, rows, inspection, lod, machine()), encoding="utf-8")
