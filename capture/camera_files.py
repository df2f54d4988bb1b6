"""Exact camera poses on disk: cameras.json (both conventions) and a COLMAP text model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .cameras import Intrinsics, to_blender


def write_cameras_json(path: Path, intrinsics: Intrinsics, poses: list[np.ndarray], images: list[str]) -> None:
    frames = [{"image": name,
               "camera_to_world_opencv": np.round(pose, 12).tolist(),
               "camera_to_world_blender": np.round(to_blender(pose), 12).tolist()}
              for name, pose in zip(images, poses)]
    document = {
        "intrinsics": intrinsics.to_dict(),
        "conventions": {
            "world": "right-handed, Z up, meters",
            "camera_to_world_opencv": "camera axes x right, y down, z forward",
            "camera_to_world_blender": "camera axes x right, y up, -z forward",
            "pixels": "pixel (i, j) has its centre at (i + 0.5, j + 0.5); cx = width / 2 is the image centre",
        },
        "frames": frames,
    }
    Path(path).write_text(json.dumps(document, indent=1) + "\n", encoding="utf-8")


def read_cameras_json(path: Path) -> tuple[Intrinsics, list[np.ndarray], list[str]]:
    document = json.loads(Path(path).read_text(encoding="utf-8"))
    intrinsics = Intrinsics(**document["intrinsics"])
    frames = document["frames"]
    return intrinsics, [np.array(f["camera_to_world_opencv"]) for f in frames], [f["image"] for f in frames]


def write_colmap_text(folder: Path, intrinsics: Intrinsics, poses: list[np.ndarray], images: list[str]) -> None:
    """cameras.txt (one PINHOLE camera), images.txt (world-to-camera poses), an empty points3D.txt."""
    from scipy.spatial.transform import Rotation  # half a second to import: only when writing
    folder.mkdir(parents=True, exist_ok=True)
    k = intrinsics
    (folder / "cameras.txt").write_text(
        "# CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        f"1 PINHOLE {k.width} {k.height} {k.fx!r} {k.fy!r} {k.cx!r} {k.cy!r}\n", encoding="utf-8")
    lines = ["# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME", "# (world to camera; an empty line of 2D points follows each image)"]
    for index, (pose, name) in enumerate(zip(poses, images), start=1):
        world_to_camera = np.linalg.inv(pose)
        x, y, z, w = Rotation.from_matrix(world_to_camera[:3, :3]).as_quat()
        t = world_to_camera[:3, 3]
        lines.append(f"{index} {w!r} {x!r} {y!r} {z!r} {t[0]!r} {t[1]!r} {t[2]!r} 1 {Path(name).name}")
        lines.append("")
    (folder / "images.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    (folder / "points3D.txt").write_text("# 3D point list: empty (poses are known)\n", encoding="utf-8")
