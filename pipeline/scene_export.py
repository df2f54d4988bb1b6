"""Export Labelled Sample: a sample folder (the contract of ``sample``'s) of a scene made in Blender, with
the scene's own cameras.

The spec is the scene read back (scene/read_back.py) and the views are the scene's cameras; the rest is
``sample.run_sample``.  Three ways in, one path:

    blender --background scene.blend --python scripts/blender_entry.py -- export --out DIR
    python -m rebar_synth.pipeline.scene_export --blend scene.blend --out DIR     (the bpy module)
    python -m rebar_synth.pipeline.scene_export --job job.json --out DIR          (the panel's background run)

``--job`` is the spec and cameras the Export panel read from the scene on screen (its own .blend may be
unsaved).  Exit codes are the command line's: 2 a user mistake in one line, 3 a reconstruction that
failed (the folder keeps the capture and the reason), 130 cancelled with nothing written.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path

import numpy as np

from ..capture import cameras as cam, render_presets
from ..common.errors import UserError
from ..formats.staged import write_text
from ..recon.photogrammetry import PhotogrammetryOptions
from .sample import MODES, SampleOptions, run_sample

POSE_SOURCES = ("gt-align", "apriltag", "known")
EXIT_USER_ERROR, EXIT_UNUSABLE, EXIT_CANCELLED = 2, 3, 130
# Measured seconds of a sample on 2 cores at 640x480 (BENCHMARKS.md, sections "sample" and "sfm", measured
# at commit 1d7f6fc, slab 10x10, 48 views): (fixed, per view).  A view's cost scales with its pixels.
MEASURED_AT_COMMIT = "1d7f6fc"
MEASURED_PIXELS = 640 * 480
COST_S = {
    ("mesh", None): (2.1, 0.0),
    ("depth", "none"): (0.0, 17.0 / 48),
    ("depth", "draft"): (0.0, 245.8 / 48),
    ("depth", "standard"): (0.0, 528.9 / 48),
    ("depth", "final"): (0.0, 1760.5 / 48),
    ("sfm-mvs", "gt-align"): (0.0, 405 / 48),
    ("sfm-mvs", "known"): (0.0, 375 / 48),
}


def estimated_seconds(mode: str, views: int, width: int, height: int, preset: str = "draft",
                      pose_source: str = "gt-align") -> float:
    """What a sample of this capture should take on 2 cores, from the measured per-view costs."""
    return estimated_seconds_of_views(mode, [(width, height)] * views, preset, pose_source)


def estimated_seconds_of_views(mode: str, sizes: list[tuple[int, int]], preset: str = "draft",
                               pose_source: str = "gt-align") -> float:
    """The same for views of their own sizes (width, height): each view costs by its pixels."""
    if mode == "mesh":
        key = ("mesh", None)
    elif mode == "depth":
        key = ("depth", "draft" if preset == "auto" else preset)
    else:
        key = ("sfm-mvs", "known" if pose_source == "known" else "gt-align")
    fixed, per_view = COST_S[key]
    return fixed + per_view * sum(width * height for width, height in sizes) / MEASURED_PIXELS


def export(spec: dict, intrinsics: list[cam.Intrinsics], poses: list, out: Path, mode: str = "depth",
           pose_source: str = "gt-align", preset: str = "auto", progress=None) -> dict:
    """The sample folder of ``spec`` seen by these cameras (``intrinsics``: each one's own); returns its metrics."""
    options = SampleOptions(mode=mode, views=len(poses), resolution=(intrinsics[0].width, intrinsics[0].height),
                            preset=preset, gsd_mm=spec["geometry"]["target_gsd_mm"],
                            photogrammetry=PhotogrammetryOptions(pose_source=pose_source))
    return run_sample(spec, options, out, progress, cameras=(intrinsics, [np.asarray(p) for p in poses]))


def job(spec: dict, intrinsics: list[cam.Intrinsics], poses: list, names: list[str]) -> dict:
    return {"spec": spec, "intrinsics": [k.to_dict() for k in intrinsics],
            "poses": [np.asarray(p).tolist() for p in poses], "camera_names": names}


def read_job(path: Path) -> tuple[dict, list[cam.Intrinsics], list]:
    document = json.loads(path.read_text(encoding="utf-8"))
    return (document["spec"], [cam.Intrinsics(**k) for k in document["intrinsics"]],
            [np.asarray(p) for p in document["poses"]])


def from_blend(blend: Path | None) -> tuple[dict, list[cam.Intrinsics], list]:
    """The spec and cameras of a saved scene (``blend``), or of the scene Blender has open (None)."""
    from ..scene import interrupts  # the bpy side, only for this way in

    with interrupts.deferred():
        import bpy

        from ..scene import read_back
    if blend is not None:
        if not blend.is_file():
            raise UserError(f"no such file '{blend}'", field="--blend")
        with interrupts.deferred():
            bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    intrinsics, poses, _ = read_back.scene_cameras(scene)
    return read_back.scene_spec(scene), intrinsics, poses


def command(job_file: Path, out: Path, mode: str, pose_source: str, preset: str, progress_file: Path) -> list[str]:
    """The background run's command line: this module under the bpy module's Python, or a background Blender."""
    from .dataset import worker_command

    start = worker_command()
    if start[-1] == "--":  # a Blender binary running scripts/blender_entry.py
        start = [*start, "export"]
    else:
        start = [*start[:-1], f"{start[-1]}.pipeline.scene_export"]
    return [*start, "--job", str(job_file), "--out", str(out), "--mode", mode, "--pose-source", pose_source,
            "--preset", preset, "--progress-file", str(progress_file)]


STAGE_SHARES = {"ground_truth": 0.02, "cameras": 0.03, "render": 0.05, "data pass": 0.5, "masks": 0.6,
                "gt_points": 0.62, "reconstruction": 0.65, "labels": 0.85, "labels_nearest_neighbour": 0.9,
                "write_points": 0.93, "quality": 0.96}


def share_of(stage: str) -> float:
    """How far a sample is at ``stage`` ("render 3/8" is three eighths through the renders)."""
    name, _, fraction = stage.rpartition(" ") if "/" in stage else (stage, "", "")
    if fraction:
        done, total = (int(v) for v in fraction.split("/"))
        low = STAGE_SHARES.get(name, 0.05)
        high = STAGE_SHARES["masks"] if name == "data pass" else STAGE_SHARES["data pass"]
        return low + (high - low) * done / max(total, 1)
    return STAGE_SHARES.get(stage, 0.5)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="export", description="Export a labelled sample of a Blender scene")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--blend", type=Path, help="a saved scene; default: the scene Blender has open")
    source.add_argument("--job", type=Path, help=argparse.SUPPRESS)
    p.add_argument("--out", type=Path, required=True, help="the sample folder to write")
    p.add_argument("--mode", choices=MODES, default="depth")
    p.add_argument("--pose-source", choices=POSE_SOURCES, default="gt-align")
    p.add_argument("--preset", choices=render_presets.NAMES, default="auto")
    p.add_argument("--progress-file", type=Path, help=argparse.SUPPRESS)
    return p


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    try:
        args = parser().parse_args(argv)
        signal.signal(signal.SIGTERM, _interrupt)  # the panel's Cancel: clean up like Ctrl-C

        def progress(stage: str) -> None:
            if args.progress_file:
                write_text(args.progress_file, json.dumps({"stage": stage, "share": share_of(stage)}))

        progress("reading the scene")
        spec, intrinsics, poses = read_job(args.job) if args.job else from_blend(args.blend)
        metrics = export(spec, intrinsics, poses, args.out, args.mode, args.pose_source, args.preset, progress)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("cancelled: nothing was written", file=sys.stderr)
        return EXIT_CANCELLED
    if metrics["status"] != "ok":
        print(f"unusable: {metrics['reason']}; the capture is in {args.out}", file=sys.stderr)
        return EXIT_UNUSABLE
    print(f"{args.out}: {metrics['points']} points, {metrics['labels']['instances']} bars")
    return 0


if __name__ == "__main__":
    sys.exit(main())
