"""Where photogrammetry fails: vary one factor at a time, several seeds each, chart the outcome.

``python -m rebar_synth sweep --factor views --values 8,16,32,48 --seeds 3 --out DIR`` runs
``sample`` (``--mode sfm-mvs`` unless told otherwise) for every value and seed (each in its own process, as the dataset does)
into ``DIR/runs/<factor>-<value>/<seed>``, reusing finished runs, on this machine or a Dask
cluster (``--executor``, pipeline/executors.py), then writes
``DIR/sweep_<factor>.csv`` (one row per run) and ``DIR/sweep_<factor>.png`` (success rate and
accuracy against the factor).  A run counts as a success when its output can be used: the
sample's ``usable`` judgement (truth/usability.py), not merely a reconstruction that finished.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from ..common.errors import UserError
from ..formats.csv_table import write_rows
from ..formats.staged import staged_file
from ..truth.usability import usable_of
from .executors import ExecutorOptions, run_samples

# factor -> (sample arguments for one value, default values)
FACTORS = {
    "views": (lambda v: ["--views", v], "8,12,16,24,48,80"),
    "resolution": (lambda v: ["--resolution", v], "320x240,480x360,640x480"),
    "preset": (lambda v: ["--preset", v], "draft,standard"),
    "samples": (lambda v: ["--samples", v], "2,4,8,16"),
    "distance": (lambda v: ["--distance", v], "0.4,0.6,0.8,1.0"),
    "spacing": (lambda v: ["--param", f"spacing_x_m={v}", "--param", f"spacing_y_m={v}"], "0.05,0.1,0.15,0.2,0.25"),
    "diameter": (lambda v: ["--param", f"designation_x={v}", "--param", f"designation_y={v}"], "D10,D16,D22,D32"),
    "ground": (lambda v: ["--ground", v], "none,soil,concrete,plywood"),
    "steel": (lambda v: ["--steel", v], "rusty,mixed,bright"),
    "lighting": (lambda v: ["--lighting", v], "hdri,sky"),
}
COLUMNS = ("factor", "value", "seed", "status", "reason", "usable", "usable_failures", "registration_ratio",
           "camera_rmse_mm", "accuracy_median_mm", "accuracy_p95_mm", "completeness", "completeness_bars", "f_score",
           "fattened_share", "fattened_in_air_share", "fattened_in_steel_share", "rebar_median_mm", "points",
           "total_seconds")


def run_sweep(out: Path, factor: str, values: list[str], seeds: int, first_seed: int, sample_args: list[str],
              show_progress: bool = True, executor: ExecutorOptions | None = None,
              also: Callable[[str], list[str]] | None = None) -> list[dict]:
    """One ``sample`` per value and seed; ``also(value)`` gives more arguments that follow the value (a
    benchmark that keeps the mat's width while the spacing changes adds the bar counts)."""
    if factor not in FACTORS:
        raise UserError(f"{factor!r} is not a factor; allowed: {', '.join(FACTORS)}", field="--factor")
    if not 1 <= seeds <= 100:
        raise UserError(f"{seeds} is not allowed; allowed: 1 to 100 seeds", field="--seeds")
    arguments, _ = FACTORS[factor]
    runs = [(value, first_seed + k) for value in values for k in range(seeds)]
    results = run_samples([([*sample_args, *arguments(value), *(also(value) if also else []), "--seed", str(seed)],
                            out / "runs" / f"{factor}-{value}" / f"{seed:06d}") for value, seed in runs],
                          executor or ExecutorOptions(), f"sweep {factor}", show_progress)
    rows = [_row(factor, value, seed, metrics) for (value, seed), metrics in zip(runs, results)]
    write_rows(out / f"sweep_{factor}.csv", COLUMNS, rows)
    chart(out / f"sweep_{factor}.png", factor, values, rows)
    return rows


def _row(factor: str, value: str, seed: int, metrics: dict | str) -> dict:
    """One run's CSV row; ``metrics`` is the line that says why a run that made no sample failed."""
    row = {"factor": factor, "value": value, "seed": seed}
    if isinstance(metrics, str):
        return row | {"status": "error", "reason": metrics, "usable": False, "usable_failures": metrics}
    photo = metrics.get("photogrammetry", {})
    quality = metrics.get("quality", {})
    usable = usable_of(metrics)
    return row | {
        "status": metrics["status"], "reason": metrics.get("reason", ""),
        "usable": usable["ok"], "usable_failures": "; ".join(usable["failures"]),
        "registration_ratio": photo.get("sfm", {}).get("registration_ratio"),
        "camera_rmse_mm": photo.get("alignment", {}).get("camera_rmse_mm"),
        "accuracy_median_mm": quality.get("accuracy_median_mm"), "accuracy_p95_mm": quality.get("accuracy_p95_mm"),
        "completeness": quality.get("completeness"), "completeness_bars": quality.get("completeness_bars"),
        "f_score": quality.get("f_score"), "fattened_share": quality.get("fattened_share"),
        "fattened_in_air_share": quality.get("fattened_in_air_share"),
        "fattened_in_steel_share": quality.get("fattened_in_steel_share"),
        "rebar_median_mm": quality.get("rebar_median_mm"), "points": metrics.get("points"),
        "total_seconds": metrics.get("total_seconds")}


def _mean(rows: list[dict], key: str) -> float | None:
    values = [r[key] for r in rows if r.get(key) is not None]
    return sum(values) / len(values) if values else None


def summary(values: list[str], rows: list[dict]) -> list[dict]:
    """Per value: runs, success rate (usable output), the mean accuracy, completeness and camera
    error of the runs that reconstructed (usable or not, so a value that fails shows why), the worst
    seed (the lowest bar completeness; a run that made no cloud is worse than any), and the reasons
    of the runs that are not usable."""
    out = []
    for value in values:
        mine = [r for r in rows if r["value"] == value]
        usable = [r for r in mine if r.get("usable") is True]
        reconstructed = [r for r in mine if r["status"] == "ok"]
        reasons = sorted({reason for r in mine if r.get("usable") is not True
                          for reason in (r.get("usable_failures") or r.get("reason") or "").split("; ") if reason})
        out.append({"value": value, "runs": len(mine), "success_rate": len(usable) / len(mine) if mine else 0.0,
                    "reconstructed": len(reconstructed),
                    "accuracy_median_mm": _mean(reconstructed, "accuracy_median_mm"),
                    "completeness": _mean(reconstructed, "completeness"),
                    "completeness_bars": _mean(reconstructed, "completeness_bars"),
                    **{key: _mean(reconstructed, key) for key in ("fattened_share", "fattened_in_air_share",
                                                                   "fattened_in_steel_share", "rebar_median_mm")},
                    "camera_rmse_mm": _mean(reconstructed, "camera_rmse_mm"), "worst": _worst(mine),
                    "reasons": reasons})
    return out


def _worst(rows: list[dict]) -> dict | None:
    """The run with the lowest bar completeness, one that made no cloud first."""
    if not rows:
        return None
    return min(rows, key=lambda r: (r["status"] == "ok", r.get("completeness_bars") or 0.0))


def chart(path: Path, factor: str, values: list[str], rows: list[dict]) -> None:
    import matplotlib  # deferred: matplotlib costs a second of CLI start-up, and only charts need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = summary(values, rows)
    x = list(range(len(values)))
    fig, left = plt.subplots(figsize=(7, 4), dpi=110)
    left.bar(x, [t["success_rate"] * 100 for t in table], color="#8fb3d9", label="usable output")
    left.set_ylabel("runs with usable output (%)")
    left.set_ylim(0, 105)
    left.set_xticks(x, values)
    left.set_xlabel(factor)
    right = left.twinx()
    accuracy = [t["accuracy_median_mm"] for t in table]
    right.plot([i for i, a in zip(x, accuracy) if a is not None], [a for a in accuracy if a is not None], "o-",
               color="#c0392b", label="median accuracy of reconstructed runs")
    right.set_ylabel("median distance to the true surface (mm)")
    right.set_ylim(bottom=0)
    left.set_title(f"sfm-mvs against {factor} ({table[0]['runs'] if table else 0} seeds per value)")
    handles = left.get_legend_handles_labels()[0] + right.get_legend_handles_labels()[0]
    left.legend(handles, [h.get_label() for h in handles], loc="lower right", fontsize=8)
    fig.tight_layout()
    with staged_file(path, suffix=".png") as temporary:
        fig.savefig(temporary)
    plt.close(fig)
