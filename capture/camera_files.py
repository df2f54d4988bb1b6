"""Exact camera poses on disk: cameras.json (both conventions) and a COLMAP text model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .cameras import Intrinsics, per_view, to_blender


def write_cameras_json(path: Path, intrinsics: Intrinsics | list[Intrinsics], poses: list[np.ndarray],
                       images: list[str]) -> None:
    """``intrinsics``: one camera model for every view, or one per view.  Each frame carries its own; the
    top-level ``intrinsics`` is there when every frame shares one."""
    models = per_view(intrinsics, len(poses))
    frames = [{"image": name, "intrinsics": model.to_dict(),
               "camera_to_world_opencv": np.round(pose, 12).tolist(),
               "camera_to_world_blender": np.round(to_blender(pose), 12).tolist()}
              for name, model, pose in zip(images, models, poses)]
    shared = {"intrinsics": models[0].to_dict()} if models and len(set(models)) == 1 else {}
    document = {
        **shared,
        "conventions": {
            "world": "right-handed, Z up, meters",
            "camera_to_world_opencv": "camera axes x right, y down, z forward",
            "camera_to_world_blender": "camera axes x right, y up, -z forward",
            "pixels": "pixel (i, j) has its centre at (i + 0.5, j + 0.5); cx = width / 2 is the image centre",
            "intrinsics": "each frame's own camera model; the top-level one only when all frames share it",
        },
        "frames": frames,
    }
    Path(path).write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")


def read_cameras_json(path: Path) -> tuple[Intrinsics, list[np.ndarray], list[str]]:
    """The shared camera model, poses and image names; a file whose frames differ in camera model is
    refused (read_views gives each frame's)."""
    document = json.loads(Path(path).read_text(encoding="utf-8"))
    if "intrinsics" not in document:
        raise ValueError(f"{path}: its frames have different camera models; read each frame's own")
    _, poses, names = read_views(path)
    return Intrinsics(**document["intrinsics"]), poses, names


def read_views(path: Path) -> tuple[list[Intrinsics], list[np.ndarray], list[str]]:
    """Each frame's camera model (files without per-frame models: the shared one), pose and image name."""
    document = json.loads(Path(path).read_text(encoding="utf-8"))
    frames = document["frames"]
    return ([Intrinsics(**frame.get("intrinsics", document.get("intrinsics"))) for frame in frames],
            [np.array(f["camera_to_world_opencv"]) for f in frames], [f["image"] for f in frames])


def write_colmap_text(folder: Path, intrinsics: Intrinsics | list[Intrinsics], poses: list[np.ndarray],
                      images: list[str]) -> None:
    """cameras.txt (a PINHOLE camera per distinct camera model), images.txt (world-to-camera poses), an
    empty points3D.txt."""
    from scipy.spatial.transform import Rotation  # half a second to import: only when writing
    folder.mkdir(parents=True, exist_ok=True)
    models = per_view(intrinsics, len(poses))
    camera_ids = {model: number for number, model in enumerate(dict.fromkeys(models), start=1)}
    (folder / "cameras.txt").write_text(
        "# CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        + "".join(f"{number} PINHOLE {k.width} {k.height} {k.fx!r} {k.fy!r} {k.cx!r} {k.cy!r}\n"
                  for k, number in camera_ids.items()), encoding="utf-8")
    lines = ["# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME", "# (world to camera; an empty line of 2D points follows each image)"]
    for index, (pose, model, name) in enumerate(zip(poses, models, images), start=1):
        world_to_camera = np.linalg.inv(pose)
        x, y, z, w = Rotation.from_matrix(world_to_camera[:3, :3]).as_quat()
        t = world_to_camera[:3, 3]
        lines.append(f"{index} {w!r} {x!r} {y!r} {z!r} {t[0]!r} {t[1]!r} {t[2]!r} {camera_ids[model]} "
                     f"{Path(name).name}")
        lines.append("")
    (folder / "images.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (folder / "points3D.txt").write_text("# 3D point list: empty (poses are known)\n", encoding="utf-8")
