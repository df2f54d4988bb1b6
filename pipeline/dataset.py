"""Many samples from consecutive seeds, resumable, in the formats segmentation networks read.

Each sample is made by a worker process running ``sample`` (its own Blender)
into ``DIR/samples/<name>``; a sample folder appears only when complete, so a
rerun skips what exists and a killed run loses only the samples in flight.
Afterwards the dataset files are derived from the samples:

- ``dataset.json``: samples, seeds, status (a failure keeps its reason; a failed reconstruction is a
  complete sample folder without points, kept and not retried on resume), spec hashes, splits, classes
  and software versions.  Timings stay in each sample's metrics.json, so two runs of the same
  command write the same dataset.json.
- OneFormer3D / mmdet3d (S3DIS-style): ``points/<name>.bin`` float32 (N, 6) x y z r g b (colours 0-255),
  ``instance_mask/<name>.bin`` int64 (bar id, 0 = not rebar), ``semantic_mask/<name>.bin`` int64
  (truth/labels.py SEMANTIC_CLASSES), and ``rebar_infos_<split>.pkl`` in the mmdet3d v2 layout.
- COCO: ``coco_<split>.json`` with every view's instance annotations.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .sample import software_versions
from ..common.errors import UserError
from ..formats import coco, oneformer3d, ply
from ..formats.staged import write_text
from ..truth.labels import SEMANTIC_CLASSES

SCHEMA = "rebar_synth/dataset"


def worker_command() -> list[str]:
    """How to start a ``sample`` process: the bpy module's Python, or a background Blender."""
    bpy = sys.modules.get("bpy")  # only look when Blender is loaded already: importing bpy here costs
    binary = bpy.app.binary_path if bpy is not None else ""  # a second and crashes at exit beside threads
    if binary:  # inside real Blender: sys.executable is its bundled Python, which has no bpy
        entry = Path(__file__).resolve().parent.parent / "scripts" / "blender_entry.py"
        return [binary, "--background", "--factory-startup", "--python", str(entry), "--"]
    return [sys.executable, "-m", __package__.rsplit(".", 1)[0]]


def sample_name(seed: int) -> str:
    return f"{seed:06d}"


def run_dataset(out: Path, count: int, seed: int, sample_args: list[str], workers: int = 1, split: float = 0.8,
                progress_file: Path | None = None, show_progress: bool = True) -> dict:
    """Make (or complete) the dataset; returns the dataset.json document."""
    if not 1 <= count <= 100_000:
        raise UserError(f"{count} is not allowed; allowed: 1 to 100000 samples", field="--count")
    if not 1 <= workers <= 64:
        raise UserError(f"{workers} is not allowed; allowed: 1 to 64 workers", field="--workers")
    if not 0.0 < split <= 1.0:
        raise UserError(f"{split} is not allowed; allowed: a share in (0, 1]", field="--split")
    samples_dir = out / "samples"
    try:
        samples_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"cannot write to '{out}' ({exc.strerror})", field="--out") from None
    _remove_stale_staging(samples_dir)
    seeds = [seed + i for i in range(count)]
    todo = [s for s in seeds if not (samples_dir / sample_name(s) / "metrics.json").is_file()]
    failures: dict[int, str] = {}
    lock = threading.Lock()
    processes: set[subprocess.Popen] = set()
    done = count - len(todo)

    def work(s: int) -> tuple[int, str | None]:
        command = [*worker_command(), "sample", *sample_args, "--seed", str(s),
                   "--out", str(samples_dir / sample_name(s))]
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   env=dict(os.environ, TQDM_DISABLE="1"))
        with lock:
            processes.add(process)
        _, stderr = process.communicate()
        with lock:
            processes.discard(process)
        if process.returncode == 0:
            return s, None
        lines = [line for line in stderr.strip().splitlines() if line.strip()]
        return s, lines[-1] if lines else f"exit code {process.returncode}"

    _write_progress(progress_file, done, count, 0, "running")
    bar = tqdm(total=count, initial=done, desc="dataset", unit="sample", disable=None if show_progress else True)
    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        futures = [pool.submit(work, s) for s in todo]
        for future in as_completed(futures):
            s, reason = future.result()
            if reason:
                failures[s] = reason
                bar.write(f"sample {sample_name(s)} failed: {reason}")
            done += 1
            bar.update(1)
            _write_progress(progress_file, done, count, len(failures), "running")
    except KeyboardInterrupt:
        for future in futures:
            future.cancel()
        with lock:
            for process in processes:
                process.terminate()  # the worker removes its staging folder on SIGTERM
        pool.shutdown(wait=True)
        bar.close()
        _write_progress(progress_file, done, count, len(failures), "cancelled")
        raise
    pool.shutdown(wait=True)
    bar.close()
    document = _finish(out, seeds, failures, split, seed, sample_args)
    _write_progress(progress_file, count, count, len(failures), "finished")
    return document


def _remove_stale_staging(samples_dir: Path) -> None:
    for stale in samples_dir.glob(".*.partial-*"):
        shutil.rmtree(stale, ignore_errors=True)


def _write_progress(path: Path | None, done: int, total: int, failed: int, state: str) -> None:
    if path is None:
        return
    write_text(path, json.dumps({"done": done, "total": total, "failed": failed, "state": state}))


def _finish(out: Path, seeds: list[int], failures: dict[int, str], split: float, seed: int,
            sample_args: list[str]) -> dict:
    status = {s: _sample_status(out / "samples" / sample_name(s)) for s in seeds}
    ok = [s for s in seeds if status[s][0] == "ok"]
    order = np.random.default_rng(seed).permutation(len(ok))
    n_train = int(round(split * len(ok)))
    split_of = {ok[i]: ("train" if rank < n_train else "val") for rank, i in enumerate(order)}
    samples = []
    for s in seeds:
        folder = out / "samples" / sample_name(s)
        entry = {"name": sample_name(s), "seed": s}
        if s in split_of:
            entry |= {"status": "ok", "split": split_of[s],
                      "spec_sha256": hashlib.sha256((folder / "spec.json").read_bytes()).hexdigest()}
        else:
            entry |= {"status": "failed", "reason": status[s][1] or failures.get(s, "no complete sample folder")}
        samples.append(entry)
    splits = {name: [sample_name(s) for s in ok if split_of[s] == name] for name in ("train", "val")}
    software = _sample_software(out, ok) or software_versions()
    _write_oneformer3d(out, ok, splits)
    _write_coco(out, splits, software["rebar_synth"])
    document = {
        "schema": SCHEMA, "version": 1, "sample_arguments": sample_args, "first_seed": seed, "count": len(seeds),
        "samples": samples, "splits": splits, "classes": {str(k): v for k, v in SEMANTIC_CLASSES.items()},
        "formats": {"oneformer3d": {"points": "points/<name>.bin", "instance_mask": "instance_mask/<name>.bin",
                                    "semantic_mask": "semantic_mask/<name>.bin",
                                    "infos": [f"rebar_infos_{k}.pkl" for k in splits]},
                    "coco": [f"coco_{k}.json" for k in splits]},
        "software": software,
    }
    write_text(out / "dataset.json", json.dumps(document, indent=1) + "\n")
    return document


def _sample_status(folder: Path) -> tuple[str | None, str | None]:
    """("ok" | "failed" | None, reason): a failed reconstruction is a complete sample with no points."""
    path = folder / "metrics.json"
    if not path.is_file():
        return None, None
    metrics = json.loads(path.read_text(encoding="utf-8"))
    return metrics.get("status", "ok"), metrics.get("reason")


def _sample_software(out: Path, ok: list[int]) -> dict | None:
    """The versions the samples were made with (the workers ran Blender; this process did not)."""
    for s in ok:
        metrics = json.loads((out / "samples" / sample_name(s) / "metrics.json").read_text(encoding="utf-8"))
        return metrics["software"]
    return None


def _write_oneformer3d(out: Path, ok: list[int], splits: dict[str, list[str]]) -> None:
    for sub in oneformer3d.FOLDERS:
        (out / sub).mkdir(exist_ok=True)
    entries = {sample_name(s): oneformer3d.write_sample(out, sample_name(s),
                                                        ply.read(out / "samples" / sample_name(s) / "points.ply"))
               for s in ok}
    for split_name, names in splits.items():
        oneformer3d.write_infos(out / f"rebar_infos_{split_name}.pkl", [entries[name] for name in names])


def _write_coco(out: Path, splits: dict[str, list[str]], version: str) -> None:
    for split_name, names in splits.items():
        images, anns = [], []
        for name in names:
            path = out / "samples" / name / "coco.json"
            if not path.is_file():
                continue
            sample = json.loads(path.read_text(encoding="utf-8"))
            remap = {}
            for image in sample["images"]:
                remap[image["id"]] = len(images) + 1
                images.append(image | {"id": len(images) + 1, "file_name": f"samples/{name}/{image['file_name']}",
                                       "mask": f"samples/{name}/{image['mask']}"})
            for ann in sample["annotations"]:
                anns.append(ann | {"id": len(anns) + 1, "image_id": remap[ann["image_id"]]})
        document = coco.document(images, anns, f"Rebar Synth {split_name} split", version)
        write_text(out / f"coco_{split_name}.json", json.dumps(document) + "\n")
