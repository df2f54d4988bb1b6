"""The trade-off report: Pareto fronts, recommendations and tradeoffs.md from the suite's rows (bench/tradeoffs.py).

Tables print CSV cells verbatim and name their row in the first column, so every number can be
found in runs.csv, inspection.csv or lod.csv.  Every sentence is computed from the rows.
"""

from __future__ import annotations

from ..pipeline.quality_presets import QUALITIES
from ..truth.usability import MAX_CAMERA_RMSE_MM, MIN_BAR_COMPLETENESS
from .sections import Stamp

WITHIN_POINTS = 1.0  # "as good as the best": within one percentage point of bar completeness


def pareto(rows: list[dict], cost: str, benefit: str) -> set[str]:
    """Runs no other run beats on both: cheaper or as cheap, and better or as good (one strictly)."""
    usable_rows = [r for r in rows if r.get(cost) is not None and r.get(benefit) is not None]
    front = set()
    for r in usable_rows:
        beaten = any(o[cost] <= r[cost] and o[benefit] >= r[benefit] and (o[cost] < r[cost] or o[benefit] > r[benefit])
                     for o in usable_rows)
        if not beaten:
            front.add(r["run"])
    return front


def captures_of(rows: list[dict]) -> list[dict]:
    """The configurations that model a capture: ``mesh`` is the truth itself, on every front by construction."""
    return [r for r in rows
            if r.get("status") == "ok" and r["mode"] != "mesh" and r["group"] in ("reconstruction", "lod")]


def usable(rows: list[dict]) -> list[dict]:
    """The rows whose output can be used (truth/usability.py): the only ones a front or a recommendation holds."""
    return [r for r in rows if r.get("usable") == "yes"]


def recommendations(rows: list[dict]) -> dict:
    captures = usable([r for r in captures_of(rows) if r["group"] == "reconstruction"])
    if not captures:
        return {}
    front = pareto(captures, "total_s", "completeness_bars_pct")
    on_front = sorted((r for r in captures if r["run"] in front), key=lambda r: r["total_s"])
    best = max(captures, key=lambda r: r["completeness_bars_pct"])
    near_best = [r for r in captures if r["completeness_bars_pct"] >= best["completeness_bars_pct"] - WITHIN_POINTS]
    return {"cheapest": on_front[0], "best": best, "cheapest_near_best": min(near_best, key=lambda r: r["total_s"]),
            "front": front}


def sfm_view_rows(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r["mode"] == "sfm-mvs" and r["pose_source"] == "gt-align" and r["lod"] == "auto"
            and r["ground"] == "seeded" and r["preset"] == "draft"]


def lod_runs(rows: list[dict]) -> list[dict]:
    """The base configuration of the lod group at every level (auto = the same run at the default)."""
    lod_group = [r for r in rows if r["group"] == "lod"]
    if not lod_group:
        return []
    like = lod_group[0]
    base = [r for r in rows if r["group"] == "reconstruction" and r["lod"] == "auto" and r["mode"] == like["mode"]
            and r["views"] == like["views"] and r["pose_source"] == like["pose_source"]
            and r["preset"] == "draft" and r.get("beauty_images", "yes") == like.get("beauty_images", "yes")]
    return base[:1] + lod_group


def _cell(value) -> str:
    return "-" if value is None or value == "" else str(value)


def _table(columns: list[tuple[str, str]], rows: list[dict], extra=None) -> list[str]:
    heads = [title for title, _ in columns] + ([extra[0]] if extra else [])
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for r in rows:
        cells = [_cell(r.get(key)) for _, key in columns] + ([extra[1](r)] if extra else [])
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _span(rows: list[dict], key: str) -> str:
    values = sorted(r[key] for r in rows if r.get(key) is not None)
    if not values:
        return "-"
    return f"{values[0]:g}" if values[0] == values[-1] else f"{values[0]:g} to {values[-1]:g}"


def mode_comparison(rows: list[dict]) -> str:
    """What the grid shows of each capture mode: its seconds, bar completeness and usable runs."""
    captures = [r for r in captures_of(rows) if r["group"] == "reconstruction"]
    parts = []
    for mode in ("depth", "sfm-mvs"):
        mine = [r for r in captures if r["mode"] == mode]
        if mine:
            parts.append(f"the `{mode}` runs take {_span(mine, 'total_s')} s a sample and keep "
                         f"{_span(mine, 'completeness_bars_pct')} % of the bars, {len(usable(mine))} of "
                         f"{len(mine)} usable")
    return ("In this grid " + "; ".join(parts) + ".") if parts else "No capture of this grid reconstructed."


def _reconstruction(rows: list[dict], front: set[str]) -> list[str]:
    out = ["## Reconstruction: time against accuracy", "", "![front](tradeoff_front.png)", "",
           "Accuracy is the median distance of the points to the nearest true surface; bar completeness the share "
           "of the whole true bar surface (seen or not) with a point within 2 mm, the same definition for every "
           "mode; visible bars covered: of the bar surface the cameras saw, what the usable judgement reads.  "
           "`mesh` samples the truth itself, so it is exact by construction and models no capture: the front is "
           "drawn over the usable captures (`depth`, `sfm-mvs`; usable: truth/usability.py).", ""]
    columns = [("run", "run"), ("mode", "mode"), ("pose", "pose_source"), ("preset", "preset"), ("views", "views"),
               ("beauty images", "beauty_images"), ("status", "status"), ("usable", "usable"),
               ("total s", "total_s"), ("render s", "render_s"),
               ("reconstruction s", "reconstruction_s"), ("labels s", "labels_s"), ("peak MB", "peak_rss_mb"),
               ("points", "points"), ("accuracy mm", "accuracy_median_mm"),
               ("visible bars covered %", "visible_bars_pct"), ("bar completeness %", "completeness_bars_pct"),
               ("label agreement %", "label_agreement_pct"), ("AP50", "ap50"), ("AP", "ap"),
               ("spacing MAE mm", "spacing_mae_mm"), ("Hough %", "diameter_hough_pct"), ("LSQ %", "diameter_lsq_pct")]
    out += _table(columns, [r for r in rows if r["group"] == "reconstruction"],
                  ("on the front", lambda r: "yes" if r["run"] in front else ""))
    return out + ["", mode_comparison(rows)]


def _recommended(rec: dict) -> list[str]:
    out = ["", "## Recommended settings", ""]
    if not rec:
        return out + ["- No capture of this grid is usable: nothing to recommend."]
    for title, key in (("Cheapest usable capture on the front", "cheapest"),
                       ("Best bar completeness", "best"),
                       (f"Cheapest within {WITHIN_POINTS:g} point of the best completeness", "cheapest_near_best")):
        r = rec[key]
        out.append(f"- {title}: `{r['run']}` ({r['total_s']} s, bar completeness {r['completeness_bars_pct']} %, "
                   f"AP50 {_cell(r['ap50'])}).")
    return out


def preset_twin(rows: list[dict], quality: dict) -> dict | None:
    """The grid's run that does what a ``--quality`` preset does: its mode, views, render preset and
    beauty images, on the exact cameras or camera-centre alignment, at the automatic level of detail."""
    images = "yes" if quality["images"] or quality["mode"] == "sfm-mvs" else "no"
    return next((r for r in rows if r["group"] == "reconstruction" and r["mode"] == quality["mode"]
                 and r["views"] == quality["views"] and r["lod"] == "auto" and r["ground"] == "seeded"
                 and r["pose_source"] in ("", "gt-align") and r.get("preset_asked") == quality["preset"]
                 and r.get("beauty_images") == images), None)


def _presets(rows: list[dict], front: set[str]) -> list[str]:
    captures = usable([r for r in captures_of(rows) if r["group"] == "reconstruction"])
    mode_front = {mode: pareto([r for r in captures if r["mode"] == mode], "total_s", "completeness_bars_pct")
                  for mode in {r["mode"] for r in captures}}
    out = ["", "The `--quality` presets of `sample` and `dataset` (pipeline/quality_presets.py), each measured by "
           "the run of this grid that does what it does (mode, views, render preset, beauty images) on this grid's "
           "scene; the row prints what that run did.", "",
           "| run | quality | mode | views | resolution | beauty images | total s | bar completeness % | AP50 | "
           "usable | on the front | on its mode's front |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    resolutions = set()
    for name, q in QUALITIES.items():
        twin = preset_twin(rows, q)
        if twin is None:
            out.append(f"| - | {name} | {q['mode']} | {q['views']} | - | {'yes' if q['images'] else 'no'} | "
                       "not in this grid | - | - | - | | |")
            continue
        resolutions.add((twin.get("resolution"), q["resolution"]))
        cells = [twin["run"], name, twin["mode"], str(twin["views"]), _cell(twin.get("resolution")),
                 _cell(twin.get("beauty_images")), _cell(twin.get("total_s")), _cell(twin.get("completeness_bars_pct")),
                 _cell(twin.get("ap50")), _cell(twin.get("usable")), "yes" if twin["run"] in front else "",
                 "yes" if twin["run"] in mode_front.get(q["mode"], set()) else ""]
        out.append("| " + " | ".join(cells) + " |")
    for ran, own in sorted(r for r in resolutions if r[0] != r[1]):
        out += ["", f"The presets capture at {own}; this grid ran them at {ran}, the resolution printed."]
    return out


def _stability(rows: list[dict]) -> list[str]:
    out = ["", "## Stability: where SfM fails", "", "![stability](stability.png)", "",
           f"A run succeeds when its output is usable: at least {MIN_BAR_COMPLETENESS * 100:g} % of the visible bar "
           f"surface covered, cameras under {MAX_CAMERA_RMSE_MM:g} mm RMS from the truth and every bar the cameras "
           "see in the cloud (truth/usability.py); registering is not enough.", ""]
    stability = [r for r in rows if r["mode"] == "sfm-mvs" and (r["group"] == "stability" or r in sfm_view_rows(rows))]
    return out + _table([("run", "run"), ("views", "views"), ("ground", "ground"), ("status", "status"),
                         ("usable", "usable"), ("registered share", "registration_ratio"),
                         ("camera RMSE mm", "camera_rmse_mm"), ("visible bars covered %", "visible_bars_pct"),
                         ("bar completeness %", "completeness_bars_pct"), ("reason", "reason"),
                         ("why not usable", "usable_failures")],
                        sorted(stability, key=lambda r: (r["ground"], r["views"])))


def _levels(rows: list[dict], lod: list[dict]) -> list[str]:
    out = ["", "## Level of detail: what each level costs and changes", "", "![lod](lod.png)", ""]
    out += _table([("run", "run"), ("level", "level"), ("GSD mm/px", "gsd_mm"), ("detail chosen", "detail_chosen"),
                   ("vertices", "vertices"), ("build cold s", "build_cold_s"), ("build warm s", "build_warm_s")], lod)
    runs = lod_runs(rows)
    out += [""]
    out += _table([("run", "run"), ("level", "lod"), ("status", "status"), ("usable", "usable"),
                   ("total s", "total_s"), ("render s", "render_s"), ("registered share", "registration_ratio"),
                   ("accuracy mm", "accuracy_median_mm"), ("bar completeness %", "completeness_bars_pct"),
                   ("Hough %", "diameter_hough_pct"), ("LSQ %", "diameter_lsq_pct")], runs)
    auto_front = pareto([r for r in runs if r.get("status") == "ok"], "total_s", "completeness_bars_pct")
    auto = [r for r in runs if r["lod"] == "auto"]
    if auto:
        verdict = "lies on" if auto[0]["run"] in auto_front else "does not lie on"
        out += ["", f"The automatic level (`{auto[0]['run']}`) {verdict} the front of the levels "
                    "(time against bar completeness)."]
    return out


def _inspection(inspection: list[dict]) -> list[str]:
    out = ["", "## Inspection methods against noise and density", "", "![inspection](inspection_noise.png)", "",
           "The exact (`mesh`) cloud of the first seed, with Gaussian noise added to every coordinate and a "
           "random share of the points kept; the same inspection as `inspect`.", ""]
    return out + _table([("run", "run"), ("noise mm", "noise_mm"), ("kept share", "keep_share"), ("points", "points"),
                         ("Hough %", "diameter_hough_pct"), ("LSQ %", "diameter_lsq_pct"),
                         ("spacing MAE mm", "spacing_mae_mm"),
                         ("spacings measured", "spacings_measured"), ("seconds", "seconds")], inspection)


def report(size_name: str, rows: list[dict], inspection: list[dict], lod: list[dict], stamp: Stamp) -> str:
    rec = recommendations(rows)
    front = rec.get("front", set())
    out = [f"# Speed against accuracy ({size_name})", "", stamp.line(), "",
           "The rows are in runs.csv, inspection.csv and lod.csv beside this file.", ""]
    out += _reconstruction(rows, front) + _recommended(rec) + _presets(rows, front)
    out += _stability(rows) + _levels(rows, lod) + _inspection(inspection)
    return "\n".join(out) + "\n"
