"""One way to run a ``sample`` in its own process, for the sweeps and every benchmark suite.

Each run is a fresh process (its own Blender, its own memory peak), as the dataset's workers are
(pipeline/dataset.py ``worker_command``).  A run either leaves a sample folder with its
metrics.json, whose ``usable`` block says whether its cloud can be used (truth/usability.py), or
fails with one line that says why.  Exit 3 is a failed reconstruction: a complete sample folder
too, with its reason.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from .dataset import worker_command

EXIT_RECONSTRUCTION_FAILED = 3  # the CLI's exit for a sample whose reconstruction failed (a result)


@dataclass(frozen=True)
class Finished:
    """A process that ran to its end: its exit status, its standard output, and its last error line."""
    returncode: int
    stdout: str
    error: str


def run_process(command: list[str], timeout: float | None = None) -> Finished:
    """Run ``command`` with progress bars off; a process past ``timeout`` seconds is stopped and
    reported as such."""
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                              env=dict(os.environ, TQDM_DISABLE="1"))
    except subprocess.TimeoutExpired:
        return Finished(-1, "", f"stopped after {timeout:g} s (timeout)")
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    return Finished(done.returncode, done.stdout, lines[-1] if lines else f"exit {done.returncode}")


def finished_sample(out: Path) -> dict | None:
    """The metrics of a complete sample folder judged by the usable-output rule, else None."""
    try:
        metrics = json.loads((Path(out) / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return metrics if "usable" in metrics else None


def run_sample(args: list[str], out: Path, timeout: float | None = None, reuse: bool = False) -> dict | str:
    """``sample ARGS --out OUT`` in its own process: its metrics, or the line that says why it made none.

    With ``reuse``, a complete sample already in ``out`` is returned as it is.  A folder from before
    the usable-output rule (a metrics.json without its ``usable`` block) is made again, whole: what
    was cached beside it was measured on the old run.
    """
    out = Path(out)
    if reuse:
        metrics = finished_sample(out)
        if metrics is not None:
            return metrics
        if (out / "metrics.json").is_file():
            shutil.rmtree(out)
    done = run_process([*worker_command(), "sample", *args, "--out", str(out)], timeout)
    if done.returncode not in (0, EXIT_RECONSTRUCTION_FAILED):
        return done.error
    metrics = finished_sample(out)
    return metrics if metrics is not None else f"the sample wrote no judged metrics.json ({done.error})"
