"""``bench --suite scaleout``: samples per hour on this machine, local pool against Dask, 1 and 2
workers; Dask's own cost per task; and what that projects to for 10, 100 and 1000 workers.

Each configuration makes the same dataset (``dataset`` on consecutive seeds) into a fresh folder,
timed whole: pool or cluster start, the samples, the index files.  Dask runs on a LocalCluster of
worker processes, as a cluster's workers are.  The scheduler's cost is measured on tasks that do
nothing: one at a time (the round trip a sample pays once) and a thousand at once (how many tasks
a second one scheduler hands out, which bounds how many workers it can keep busy).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from ..pipeline.dataset import run_dataset
from ..pipeline.executors import ExecutorOptions

_TINY_SCENE = ("--layout", "slab", "--param", "bars_x=3", "--param", "bars_y=3", "--param", "chairs=false",
               "--mode", "depth", "--no-images", "--views", "4", "--resolution", "160x120", "--distance", "0.45-0.55")


@dataclass(frozen=True)
class Size:
    samples: int  # per configuration
    scene: tuple  # the dataset's sample arguments
    round_trips: int  # no-op tasks one at a time
    batch: int  # no-op tasks at once


SIZES = {
    "tiny": Size(2, _TINY_SCENE, 20, 100),  # checks the suite runs
    "quick": Size(4, _TINY_SCENE, 100, 500),
    # The sample suite's depth sample (slab 10x10, 48 views, 640x480, no beauty images).
    "full": Size(6, ("--layout", "slab", "--param", "bars_x=10", "--param", "bars_y=10", "--mode", "depth",
                     "--no-images", "--views", "48", "--resolution", "640x480"), 200, 1000),
}
CONFIGS = (("local", 1), ("local", 2), ("dask", 1), ("dask", 2))
PROJECTED_WORKERS = (10, 100, 1000)
PROJECTED_SAMPLES = 10_000


def run_scaleout_suite(size_name: str = "full") -> dict:
    size = SIZES[size_name]
    rows = []
    for kind, workers in tqdm(CONFIGS, desc="bench scaleout", unit="config", disable=None):
        options = ExecutorOptions.from_arguments(kind, workers, cluster="local" if kind == "dask" else None)
        with tempfile.TemporaryDirectory(prefix="rebar_synth_scaleout_") as tmp:
            started = time.perf_counter()
            document = run_dataset(Path(tmp) / "d", size.samples, 0, list(size.scene), executor=options,
                                   show_progress=False)
            seconds = time.perf_counter() - started
            index_s = _index_seconds(Path(tmp) / "d", size, options)
        ok = sum(s["status"] == "ok" for s in document["samples"])
        rows.append({"executor": kind, "workers": workers, "samples": size.samples, "ok": ok, "seconds": seconds,
                     "per_hour": size.samples * 3600 / seconds, "index_s": index_s})
    return {"size": size_name, "rows": rows, **scheduler_overhead(size.round_trips, size.batch)}


def _index_seconds(folder: Path, size: Size, options: ExecutorOptions) -> float:
    """The client's own part: a rerun of the complete dataset finds every marker and writes the index only."""
    started = time.perf_counter()
    run_dataset(folder, size.samples, 0, list(size.scene), executor=ExecutorOptions(), show_progress=False)
    return time.perf_counter() - started


def noop(x):
    return x


def scheduler_overhead(round_trips: int, batch: int) -> dict:
    """Seconds per task one at a time (submit to result), and tasks per second at once, on a
    LocalCluster of one worker process."""
    from distributed import Client, LocalCluster, wait  # deferred: only this suite needs it at bench time

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        client.submit(noop, -1, pure=False).result()  # the worker's first task imports this module
        trips = []
        for k in range(round_trips):
            started = time.perf_counter()
            client.submit(noop, k, pure=False).result()
            trips.append(time.perf_counter() - started)
        started = time.perf_counter()
        wait(client.map(noop, range(batch), pure=False))
        batch_s = time.perf_counter() - started
    return {"round_trip_s": statistics.median(trips), "tasks_per_s": batch / batch_s, "round_trips": round_trips,
            "batch": batch}


def projection(result: dict) -> list[dict]:
    """Samples per hour and hours for PROJECTED_SAMPLES at each worker count, from the measured
    one-worker Dask sample time, the round trip and the index time per sample."""
    one = next(r for r in result["rows"] if r["executor"] == "dask" and r["workers"] == 1)
    sample_s = (one["seconds"] - one["index_s"]) / one["samples"]  # start-up spread over the samples: pessimistic
    index_per_sample_s = one["index_s"] / one["samples"]
    out = []
    for workers in PROJECTED_WORKERS:
        demand = workers / sample_s  # tasks per second the workers finish
        per_hour = workers * 3600 / (sample_s + result["round_trip_s"])
        hours = PROJECTED_SAMPLES / per_hour + PROJECTED_SAMPLES * index_per_sample_s / 3600
        out.append({"workers": workers, "per_hour": per_hour, "hours": hours,
                    "scheduler_load": demand / result["tasks_per_s"]})
    return out


def scaleout_report(result: dict) -> str:
    rows = result["rows"]
    local1 = next(r for r in rows if r["executor"] == "local" and r["workers"] == 1)
    lines = ["", f"## More than one machine: samples per hour, local against Dask (scaleout, size {result['size']})", "",
             f"Each row makes the same {local1['samples']}-sample dataset into a fresh folder, timed whole (pool or "
             "LocalCluster start, samples, index files). Index s: a rerun of the complete dataset, which finds "
             "every marker and writes the index files only (the client's serial part).", "",
             "| executor | workers | samples ok | seconds | samples per hour | index s | vs local, 1 worker |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['executor']} | {r['workers']} | {r['ok']} of {r['samples']} | {r['seconds']:.1f} | "
                     f"{r['per_hour']:.0f} | {r['index_s']:.2f} | {r['per_hour'] / local1['per_hour']:.2f}x |")
    lines += ["", f"Dask's own cost per task (LocalCluster, one worker process): a round trip of "
                  f"{result['round_trip_s'] * 1000:.1f} ms (median of {result['round_trips']} no-op tasks one at a "
                  f"time), and {result['tasks_per_s']:.0f} tasks per second handed out ({result['batch']} no-op "
                  "tasks at once).", "",
              f"### Projection to {', '.join(map(str, PROJECTED_WORKERS))} workers ({PROJECTED_SAMPLES:,} samples)", "",
              "| workers | samples per hour | hours for the dataset | scheduler load |", "|---|---|---|---|"]
    for p in projection(result):
        lines.append(f"| {p['workers']} | {p['per_hour']:,.0f} | {p['hours']:.2f} | {p['scheduler_load']:.1%} |")
    lines += ["", "Assumptions: each worker runs one sample at a time and is as fast as one worker here (the "
                  "one-worker Dask row's seconds per sample, its start-up spread over its samples); each sample "
                  "pays the measured round trip once; the dataset's storage takes every worker's samples at once "
                  "(no bandwidth limit); the index files are written by the client alone, at the measured index "
                  "seconds per sample, after the last sample. Scheduler load is the workers' tasks per second over "
                  "the measured tasks per second: far below 100 %, one scheduler keeps them all busy. Not modelled: "
                  "queue waits for SLURM jobs, nodes' start-up (Blender's first import on a cold filesystem), and "
                  "workers lost to expired allocations (replaced by the adaptive SLURM cluster).", ""]
    return "\n".join(lines)
