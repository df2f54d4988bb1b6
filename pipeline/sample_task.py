"""One dataset sample as a job: made in a local staging folder by a fresh ``sample`` process, moved
into the dataset whole, then marked complete.  It runs on whichever machine the executor picks.

A sample that fails (the process exits with an error, or runs past its timeout) is a result with
its reason, not an exception: it is recorded once and not retried.  Only what is not the
sample's doing raises (the dataset's storage unreachable), so that the executor runs it again.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass

from ..formats import oneformer3d, ply
from .markers import marker_document
from .runner import EXIT_RECONSTRUCTION_FAILED, run_process, worker_command
from .storage import Storage


def sample_name(seed: int) -> str:
    return f"{seed:06d}"


@dataclass(frozen=True)
class SampleTask:
    seed: int
    arguments: tuple[str, ...]  # the ``sample`` arguments but --seed and --out
    storage: Storage
    timeout_s: float

    @property
    def name(self) -> str:
        return sample_name(self.seed)


@dataclass(frozen=True)
class Outcome:
    seed: int
    status: str  # ok | failed (a complete sample whose reconstruction failed) | error (no sample)
    reason: str | None = None


def task_key(task: SampleTask) -> str:
    return f"sample-{task.name}"


def sample_environment() -> dict:
    """This process's environment for a sample process, less what a Dask worker's nanny sets for the
    worker's own tasks (``distributed.nanny.pre-spawn-environ``: one thread for OpenMP, MKL and OpenBLAS,
    and glibc returning freed memory to the kernel at once).  A sample is a process of its own, with the
    cores its task was given, as under the local pool."""
    environment = dict(os.environ)
    try:
        import dask
        from distributed import get_worker

        get_worker()  # raises ValueError outside a Dask task
    except (ImportError, ValueError):
        return environment
    nanny = {name: str(value) for name, value in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()}
    return {name: value for name, value in environment.items() if nanny.get(name) != value}


def make_sample(task: SampleTask) -> Outcome:
    staging = task.storage.staging_folder(task.name)
    try:
        made = staging / task.name
        done = run_process([*worker_command(), "sample", *task.arguments, "--seed", str(task.seed),
                            "--out", str(made)], task.timeout_s, sample_environment())
        if done.returncode not in (0, EXIT_RECONSTRUCTION_FAILED) or not (made / "metrics.json").is_file():
            return Outcome(task.seed, "error", done.error)
        marker = marker_document(task.name, task.seed, made)
        if (made / "points.ply").is_file():
            marker["oneformer3d"] = _training_files(made, staging / "oneformer3d", task)
        task.storage.put_sample(made, task.name)
        task.storage.write_marker(task.name, marker)
        return Outcome(task.seed, marker["status"], marker.get("reason"))
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def read_metrics(folder) -> dict:
    return json.loads((folder / "metrics.json").read_text(encoding="utf-8"))


def _training_files(made, into, task: SampleTask) -> dict:
    """The sample's OneFormer3D files, made here on the worker and put in the dataset beside the others'
    (``points/<name>.bin``, ...): reading a sample's points is the costly part of the index, and a
    client doing it for every sample would be the run's serial bottleneck.  Returns its infos entry."""
    for folder in oneformer3d.FOLDERS:
        (into / folder).mkdir(parents=True, exist_ok=True)
    entry = oneformer3d.write_sample(into, task.name, ply.read(made / "points.ply"))
    for folder in oneformer3d.FOLDERS:
        task.storage.put_file(into / folder / f"{task.name}.bin", f"{folder}/{task.name}.bin")
    return entry
