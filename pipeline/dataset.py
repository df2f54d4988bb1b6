"""Many samples from consecutive seeds, resumable, in the formats segmentation networks read.

Each sample is a job (pipeline/sample_task.py) that runs ``sample`` in its own process (its own
Blender) on this machine's pool or a Dask cluster (pipeline/executors.py), stages it locally and
moves it into ``DIR/samples/<name>`` whole, then writes its marker ``DIR/markers/<name>.json``.
DIR is a folder (shared, for a cluster) or an fsspec URL (pipeline/storage.py).  A rerun scans
the markers and makes only the samples without one, whatever machines ran the first; a killed
run loses only the samples in flight.  Afterwards the client derives the dataset files from the
marked samples, once:

- ``dataset.json``: samples, seeds, status (a failure keeps its reason; a failed reconstruction is a
  complete sample folder without points, kept and not retried on resume), spec hashes, splits, classes
  and software versions.  Timings stay in each sample's metrics.json, so two runs of the same
  command write the same dataset.json, on one machine or many.
- OneFormer3D / mmdet3d (S3DIS-style): ``points/<name>.bin`` float32 (N, 6) x y z r g b (colours 0-255),
  ``instance_mask/<name>.bin`` int64 (bar id, 0 = not rebar), ``semantic_mask/<name>.bin`` int64
  (truth/labels.py SEMANTIC_CLASSES), and ``rebar_infos_<split>.pkl`` in the mmdet3d v2 layout.
- COCO: ``coco_<split>.json`` with every view's instance annotations.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .executors import ExecutorOptions, open_executor
from .markers import MARKERS, marker_document, marker_name
from .runner import worker_command  # noqa: F401 - the operators start their background jobs with it
from .sample import software_versions
from .sample_task import SampleTask, make_sample, sample_name, task_key
from .storage import SAMPLES, Storage
from ..common.errors import UserError
from ..formats import coco, oneformer3d, ply
from ..formats.staged import write_text
from ..truth.labels import SEMANTIC_CLASSES

SCHEMA = "rebar_synth/dataset"


def run_dataset(out: Path | str, count: int, seed: int, sample_args: list[str], workers: int = 1,
                split: float = 0.8, progress_file: Path | None = None, show_progress: bool = True,
                executor: ExecutorOptions | None = None) -> dict:
    """Make (or complete) the dataset at ``out`` (a folder or an fsspec URL); returns the dataset.json document."""
    if not 1 <= count <= 100_000:
        raise UserError(f"{count} is not allowed; allowed: 1 to 100000 samples", field="--count")
    if not 0.0 < split <= 1.0:
        raise UserError(f"{split} is not allowed; allowed: a share in (0, 1]", field="--split")
    executor = executor or ExecutorOptions.from_arguments(workers=workers)
    storage = Storage(out)
    storage.prepare()
    seeds = [seed + i for i in range(count)]
    _adopt_unmarked_samples(storage, seeds)
    marked = storage.markers()
    todo = [s for s in seeds if sample_name(s) not in marked]
    storage.remove_incomplete([sample_name(s) for s in todo])
    tasks = [SampleTask(s, tuple(sample_args), storage, executor.sample_timeout_s()) for s in todo]
    failures = _make_samples(tasks, count, executor, progress_file, show_progress)
    storage.remove_incomplete([])  # the staging folders of jobs whose worker died
    document = _finish(storage, seeds, failures, split, seed, sample_args)
    _write_progress(progress_file, count, count, sum(e["status"] != "ok" for e in document["samples"]), "finished")
    return document


def _make_samples(tasks: list[SampleTask], count: int, executor: ExecutorOptions, progress_file: Path | None,
                  show_progress: bool) -> dict[int, str]:
    """Run the jobs with a progress bar (ETA, failures); the seeds that made no sample, with why (a
    failed reconstruction is a complete sample: its marker keeps its reason)."""
    failures: dict[int, str] = {}
    failed = 0
    done = count - len(tasks)
    bar = tqdm(total=count, initial=done, desc="dataset", unit="sample", disable=None if show_progress else True)

    def say(line: str) -> None:  # beside the bar, on stderr: stdout carries the result line only
        bar.write(line, file=sys.stderr)

    if done and tasks:
        say(f"resuming: {done} of {count} samples are complete (marked); making the other {len(tasks)}")
    _write_progress(progress_file, done, count, 0, "running")
    try:
        with open_executor(executor, say=say) as pool:
            dashboard = {"dashboard": pool.dashboard} if pool.dashboard else {}
            _write_progress(progress_file, done, count, 0, "running", dashboard)
            for task, outcome, error in pool.run(make_sample, tasks, key=task_key):
                reason = error or (outcome.reason if outcome.status != "ok" else None)
                if error or outcome.status == "error":
                    failures[task.seed] = reason
                if reason:
                    failed += 1
                    say(f"sample {task.name} failed: {reason}")
                done += 1
                bar.update(1)
                bar.set_postfix(failed=failed, refresh=False)
                _write_progress(progress_file, done, count, failed, "running", dashboard)
    except KeyboardInterrupt:
        bar.close()
        _write_progress(progress_file, done, count, failed, "cancelled")
        raise
    bar.close()
    return failures


def _adopt_unmarked_samples(storage: Storage, seeds: list[int]) -> None:
    """A folder dataset made before markers: its complete sample folders (made whole, with their
    metrics.json) get their marker instead of being made again."""
    if storage.folder is None:
        return
    for s in seeds:
        folder = storage.folder / SAMPLES / sample_name(s)
        if (folder / "metrics.json").is_file() and not (storage.folder / MARKERS / marker_name(sample_name(s))).is_file():
            storage.write_marker(sample_name(s), marker_document(sample_name(s), s, folder))


def _write_progress(path: Path | None, done: int, total: int, failed: int, state: str, extra: dict | None = None):
    if path is None:
        return
    write_text(path, json.dumps({"done": done, "total": total, "failed": failed, "state": state} | (extra or {})))


INDEX_SAMPLE_FILES = ("spec.json", "metrics.json", "points.ply", "coco.json")  # what the index files are made of


def _finish(storage: Storage, seeds: list[int], failures: dict[int, str], split: float, seed: int,
            sample_args: list[str]) -> dict:
    """The index files, from the marked samples: in place on a folder; on a URL, made in a local
    folder from the samples' files and uploaded, dataset.json last."""
    markers = storage.markers()
    if storage.folder is not None:
        return _write_index(storage.folder, seeds, markers, failures, split, seed, sample_args)
    with tempfile.TemporaryDirectory(prefix="rebar_synth_index_") as tmp:
        local = Path(tmp)
        for s in seeds:
            marker = markers.get(sample_name(s))
            if marker is None or marker["status"] != "ok":
                continue
            for file in INDEX_SAMPLE_FILES:
                if file == "points.ply" and "oneformer3d" in marker:
                    continue  # its training files are in the dataset already
                if file == "metrics.json" or file in marker["files"]:
                    storage.fetch(f"{SAMPLES}/{sample_name(s)}/{file}", local)
        document = _write_index(local, seeds, markers, failures, split, seed, sample_args)
        made = sorted(p for p in local.rglob("*") if p.is_file() and p.relative_to(local).parts[0] != SAMPLES)
        for path in sorted(made, key=lambda p: p.name == "dataset.json"):
            storage.upload(path, path.relative_to(local).as_posix())
    return document


def _write_index(out: Path, seeds: list[int], markers: dict[str, dict], failures: dict[int, str], split: float,
                 seed: int, sample_args: list[str]) -> dict:
    status = {s: _marked_status(markers.get(sample_name(s))) for s in seeds}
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
    _write_oneformer3d(out, ok, splits, markers)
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


def _marked_status(marker: dict | None) -> tuple[str | None, str | None]:
    """("ok" | "failed" | None, reason): a failed reconstruction is a complete sample with no points."""
    if marker is None:
        return None, None
    return marker["status"], marker.get("reason")


def _sample_software(out: Path, ok: list[int]) -> dict | None:
    """The versions the samples were made with (the workers ran Blender; this process did not)."""
    for s in ok:
        metrics = json.loads((out / "samples" / sample_name(s) / "metrics.json").read_text(encoding="utf-8"))
        return metrics["software"]
    return None


def _write_oneformer3d(out: Path, ok: list[int], splits: dict[str, list[str]], markers: dict[str, dict]) -> None:
    """The infos from the markers' entries (the workers wrote each sample's files); a sample marked by
    an earlier version, without one, is converted here."""
    for sub in oneformer3d.FOLDERS:
        (out / sub).mkdir(exist_ok=True)
    entries = {}
    for s in ok:
        name = sample_name(s)
        entry = markers.get(name, {}).get("oneformer3d")
        entries[name] = entry or oneformer3d.write_sample(out, name, ply.read(out / SAMPLES / name / "points.ply"))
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
