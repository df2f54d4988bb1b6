"""Shared fixtures.  Tests run real Blender through the bpy module and real files."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent

# A small hand-written spec: two crossing bars in contact and one bent tie.
D16_R, D13_R = 0.0159 / 2, 0.0127 / 2
VALID_SPEC = {
    "seed": 7,
    "bars": [
        {"id": 1, "role": "main", "designation": "D16", "centerline_m": [[0.0, 0.0, 0.05], [1.0, 0.0, 0.05]]},
        {"id": 2, "role": "distribution", "designation": "D13",
         "centerline_m": [[0.5, -0.5, 0.05 + D16_R + D13_R], [0.5, 0.5, 0.05 + D16_R + D13_R]]},
        {"id": 3, "role": "tie", "designation": "D10",
         "centerline_m": [[0.0, 0.3, 0.05], [0.3, 0.3, 0.05], [0.3, 0.6, 0.05]], "bend_radius_m": 0.02},
    ],
}


# The files whose module fixtures render and reconstruct, slowest first.  They are collected first, and
# `make test` keeps that order (--no-loadscope-reorder) instead of xdist's files-with-most-tests first,
# which left the slowest files for last and one worker running them alone at the end.
SLOWEST_FIRST = ("test_photo_scan.py", "test_tradeoffs.py", "test_photogrammetry.py", "test_inspection.py",
                 "test_site_inspection.py", "test_extension.py", "test_dask_dataset.py", "test_bench_front.py",
                 "test_scans.py", "test_dataset.py")


def pytest_collection_modifyitems(items: list) -> None:
    rank = {name: i for i, name in enumerate(SLOWEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: each file keeps its order


@pytest.fixture
def valid_spec() -> dict:
    return copy.deepcopy(VALID_SPEC)


def run_cli(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m rebar_synth ARGS`` as a user runs it."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.run([sys.executable, "-m", "rebar_synth", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=env)


def sigint_as_in_a_terminal() -> None:
    """preexec_fn for a child that a test will Ctrl-C: a shell's background job (how CI may be
    started) inherits SIGINT ignored, and Python then never raises KeyboardInterrupt."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture
def empty_blend():
    """A factory-fresh, empty Blender session for each test that touches bpy."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield bpy
    bpy.ops.wm.read_factory_settings(use_empty=True)
