"""Where photogrammetry fails: vary one factor at a time, several seeds each, chart the outcome.

``python -m rebar_synth sweep --factor views --values 8,16,32,48 --seeds 3 --out DIR`` runs
``sample`` (``--mode sfm-mvs`` unless told otherwise) for every value and seed (each in its own process, as the dataset does)
into ``DIR/runs/<factor>-<value>/<seed>``, reusing finished runs, then writes
``DIR/sweep_<factor>.csv`` (one row per run) and ``DIR/sweep_<factor>.png`` (success rate and
accuracy against the factor).  A run counts as a success when the sample's status is ``ok``.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
from pathlib import Path

from ..common.errors import UserError

# factor -> (sample arguments for one value, default values)
FACTORS = {
    "views": (lambda v: ["--views", v], "8,12,16,24,48,80"),
    "resolution": (lambda v: ["--resolution", v], "320x240,480x360,640x480"),
    "preset": (lambda v: ["--preset", v], "draft,standard"),
    "distance": (lambda v: ["--distance", v], "0.4,0.6,0.8,1.0"),
    "spacing": (lambda v: ["--param", f"spacing_x_m={v}", "--param", f"spacing_y_m={v}"], "0.05,0.1,0.15,0.2,0.25"),
    "diameter": (lambda v: ["--param", f"designation_x={v}", "--param", f"designation_y={v}"], "D10,D16,D22,D32"),
    "ground": (lambda v: ["--ground", v], "none,soil,concrete,plywood"),
}
COLUMNS = ("factor", "value", "seed", "status", "reason", "registration_ratio", "camera_rmse_mm",
           "accuracy_median_mm", "accuracy_p95_mm", "completeness", "completeness_bars", "f_score", "points",
           "total_seconds")


def run_sweep(out: Path, factor: str, values: list[str], seeds: int, first_seed: int, sample_args: list[str],
              show_progress: bool = True) -> list[dict]:
    from tqdm import tqdm

    from .dataset import worker_command

    if factor not in FACTORS:
        raise UserError(f"{factor!r} is not a factor; allowed: {', '.join(FACTORS)}", field="--factor")
    if not 1 <= seeds <= 100:
        raise UserError(f"{seeds} is not allowed; allowed: 1 to 100 seeds", field="--seeds")
    arguments, _ = FACTORS[factor]
    runs = [(value, first_seed + k) for value in values for k in range(seeds)]
    rows = []
    for value, seed in tqdm(runs, desc=f"sweep {factor}", unit="run", disable=None if show_progress else True):
        folder = out / "runs" / f"{factor}-{value}" / f"{seed:06d}"
        if not (folder / "metrics.json").is_file():
            command = [*worker_command(), "sample", *sample_args, *arguments(value),
                       "--seed", str(seed), "--out", str(folder)]
            done = subprocess.run(command, capture_output=True, text=True, env=dict(os.environ, TQDM_DISABLE="1"))
            if done.returncode not in (0, 3):  # 3: a failed reconstruction, still a complete run
                lines = [line for line in done.stderr.splitlines() if line.strip()]
                rows.append(_row(factor, value, seed, None, lines[-1] if lines else f"exit {done.returncode}"))
                continue
        rows.append(_row(factor, value, seed, json.loads((folder / "metrics.json").read_text(encoding="utf-8"))))
    _write_csv(out / f"sweep_{factor}.csv", rows)
    chart(out / f"sweep_{factor}.png", factor, values, rows)
    return rows


def _row(factor: str, value: str, seed: int, metrics: dict | None, error: str | None = None) -> dict:
    row = {"factor": factor, "value": value, "seed": seed}
    if metrics is None:
        return row | {"status": "error", "reason": error}
    photo = metrics.get("photogrammetry", {})
    quality = metrics.get("quality", {})
    return row | {
        "status": metrics["status"], "reason": metrics.get("reason", ""),
        "registration_ratio": photo.get("sfm", {}).get("registration_ratio"),
        "camera_rmse_mm": photo.get("alignment", {}).get("camera_rmse_mm"),
        "accuracy_median_mm": quality.get("accuracy_median_mm"), "accuracy_p95_mm": quality.get("accuracy_p95_mm"),
        "completeness": quality.get("completeness"), "completeness_bars": quality.get("completeness_bars"),
        "f_score": quality.get("f_score"), "points": metrics.get("points"),
        "total_seconds": metrics.get("total_seconds")}


def _write_csv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({key: ("" if row.get(key) is None else row.get(key)) for key in COLUMNS})
    os.replace(tmp, path)


def summary(values: list[str], rows: list[dict]) -> list[dict]:
    """Per value: runs, success rate, and the mean accuracy and completeness of the successes."""
    out = []
    for value in values:
        mine = [r for r in rows if r["value"] == value]
        ok = [r for r in mine if r["status"] == "ok"]
        def mean(key):
            values = [r[key] for r in ok if r.get(key) is not None]
            return sum(values) / len(values) if values else None

        out.append({"value": value, "runs": len(mine), "success_rate": len(ok) / len(mine) if mine else 0.0,
                    "accuracy_median_mm": mean("accuracy_median_mm"), "completeness": mean("completeness"),
                    "camera_rmse_mm": mean("camera_rmse_mm"),
                    "reasons": sorted({r["reason"] for r in mine if r["status"] != "ok" and r.get("reason")})})
    return out


def chart(path: Path, factor: str, values: list[str], rows: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = summary(values, rows)
    x = list(range(len(values)))
    fig, left = plt.subplots(figsize=(7, 4), dpi=110)
    left.bar(x, [t["success_rate"] * 100 for t in table], color="#8fb3d9", label="success rate")
    left.set_ylabel("success rate (%)")
    left.set_ylim(0, 105)
    left.set_xticks(x, values)
    left.set_xlabel(factor)
    right = left.twinx()
    accuracy = [t["accuracy_median_mm"] for t in table]
    right.plot([i for i, a in zip(x, accuracy) if a is not None], [a for a in accuracy if a is not None], "o-",
               color="#c0392b", label="median accuracy of successes")
    right.set_ylabel("median distance to the true surface (mm)")
    right.set_ylim(bottom=0)
    left.set_title(f"sfm-mvs against {factor} ({table[0]['runs'] if table else 0} seeds per value)")
    handles = left.get_legend_handles_labels()[0] + right.get_legend_handles_labels()[0]
    left.legend(handles, [h.get_label() for h in handles], loc="lower right", fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)
