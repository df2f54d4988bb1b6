"""Headless scene files: build a spec into a fresh file and save it."""

from __future__ import annotations

from pathlib import Path

import bpy

from . import interrupts
from .build import build
from .quiet import blender_log_hidden


def build_and_save(spec: dict, blend_path: Path, assets_dir: Path, show_progress: bool = True) -> None:
    """Start from an empty file, build the spec, save ``blend_path``."""
    from tqdm import tqdm

    with interrupts.deferred():
        bpy.ops.wm.read_factory_settings(use_empty=True)
    with tqdm(total=len(spec["bars"]), desc="building bars", unit="bar", disable=None if show_progress else True,
              leave=False) as bar:
        def progress(fraction: float) -> None:
            bar.update(round(fraction * bar.total) - bar.n)

        build(spec, assets_dir=assets_dir, progress=progress)
        bpy.context.evaluated_depsgraph_get().update()
    with blender_log_hidden():
        bpy.ops.wm.save_as_mainfile(filepath=str(blend_path), check_existing=False)
