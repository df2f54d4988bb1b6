"""One way to run a ``sample`` in its own process, for the sweeps and every benchmark suite.

Each run is a fresh process (its own Blender, its own memory peak), as the dataset's workers are
(``worker_command``).  A run either leaves a sample folder with its
metrics.json, whose ``usable`` block says whether its cloud can be used (truth/usability.py), or
fails with one line that says why.  Exit 3 is a failed reconstruction: a complete sample folder
too, with its reason.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

EXIT_RECONSTRUCTION_FAILED = 3  # the CLI's exit for a sample whose reconstruction failed (a result)
GRACE_S = 20.0  # a process stopped for its timeout has this long to clean up before it is killed


def worker_command() -> list[str]:
    """How to start a ``sample`` process: the bpy module's Python, or a background Blender."""
    bpy = sys.modules.get("bpy")  # only look when Blender is loaded already: importing bpy here costs
    binary = bpy.app.binary_path if bpy is not None else ""  # a second and crashes at exit beside threads
    if binary:  # inside real Blender: sys.executable is its bundled Python, which has no bpy
        entry = Path(__file__).resolve().parent.parent / "scripts" / "blender_entry.py"
        return [binary, "--background", "--factory-startup", "--python", str(entry), "--"]
    return [sys.executable, "-m", __package__.rsplit(".", 1)[0]]


@dataclass(frozen=True)
class Finished:
    """A process that ran to its end: its exit status, its standard output, and its last error line."""
    returncode: int
    stdout: str
    error: str


def run_process(command: list[str], timeout: float | None = None, env: dict | None = None) -> Finished:
    """Run ``command`` with progress bars off; a process past ``timeout`` seconds is stopped and
    reported as such.  The process is listed while it runs (``stop_running``), and on Linux it
    dies with the thread that started it: a Dask worker killed mid-sample leaves no Blender behind.
    ``env``: the process's environment (default: this one's)."""
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env=dict(env or os.environ, TQDM_DISABLE="1"), preexec_fn=_die_with_parent())
    with _LOCK:
        _RUNNING.add(process)
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.terminate()  # as Ctrl-C: the sample removes its staging folder
        try:
            process.communicate(timeout=GRACE_S)
        except subprocess.TimeoutExpired:
            process.kill()
            process.communicate()
        return Finished(-1, "", f"stopped after {timeout:g} s (timeout)")
    finally:
        with _LOCK:
            _RUNNING.discard(process)
    lines = [line for line in stderr.splitlines() if line.strip()]
    return Finished(process.returncode, stdout, lines[-1] if lines else f"exit {process.returncode}")


_RUNNING: set[subprocess.Popen] = set()
_LOCK = threading.Lock()


def stop_running() -> None:
    """Ask every process started here to stop as Ctrl-C would (a sample removes its staging folder)."""
    with _LOCK:
        for process in _RUNNING:
            process.terminate()


def _die_with_parent():
    """Linux: the child gets SIGTERM when the thread that started it ends (prctl PR_SET_PDEATHSIG);
    elsewhere nothing (a killed worker's sample then runs to its end, in its own staging folder)."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes  # resolved before the fork: the child only calls it

    prctl = ctypes.CDLL(None, use_errno=True).prctl
    return lambda: prctl(1, signal.SIGTERM)  # 1: PR_SET_PDEATHSIG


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
