"""A dataset's points and labels as OneFormer3D reads them: mmdet3d 1.4's S3DIS layout (infos v2).

- ``points/<name>.bin``: float32 (N, 6) x y z r g b; ``instance_mask/<name>.bin`` and
  ``semantic_mask/<name>.bin``: int64 (N,), read with ``np.fromfile``.
- ``rebar_infos_<split>.pkl``: ``{"metainfo", "data_list"}``; each entry has ``lidar_points``, the two
  mask paths and ``instances``: one ``{"bbox_3d": [x, y, z, dx, dy, dz], "bbox_label_3d": k}`` per bar,
  its axis-aligned box round its points (as mmdet3d's S3DIS converter makes them) and ``k`` the
  0-based index of its class in ``CLASSES``.  mmdet3d's ``Det3DDataset.parse_ann_info`` reads
  ``instances`` unconditionally, and OneFormer3D's ``filter_empty_gt`` drops entries without any.
- The semantic mask keeps the product's class ids (``truth.labels.SEMANTIC_CLASSES``, 0-6); a
  dataset config maps them with ``seg_valid_class_ids`` (the rebar classes, 2-6) as the metainfo says,
  so ground and unlabelled points become mmdet3d's ignore label.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from ..truth.labels import SEMANTIC_CLASSES
from .staged import staged_file

REBAR_CLASS_IDS = tuple(c for c in sorted(SEMANTIC_CLASSES) if c >= 2)
CLASSES = tuple(SEMANTIC_CLASSES[c] for c in REBAR_CLASS_IDS)
FOLDERS = ("points", "instance_mask", "semantic_mask")


def metainfo() -> dict:
    return {"dataset": "rebar_synth", "info_version": "1.1", "classes": CLASSES,
            "categories": {name: index for index, name in enumerate(CLASSES)},
            "seg_valid_class_ids": REBAR_CLASS_IDS, "seg_all_class_ids": tuple(sorted(SEMANTIC_CLASSES))}


def write_sample(out: Path, name: str, data: np.ndarray) -> dict:
    """Write one sample's three ``.bin`` files from its labelled points; returns its infos entry."""
    xyzrgb = np.stack([data[k].astype(np.float32) for k in ("x", "y", "z", "red", "green", "blue")], axis=1)
    for folder, array in (("points", xyzrgb), ("instance_mask", data["instance"].astype(np.int64)),
                          ("semantic_mask", data["semantic"].astype(np.int64))):
        with staged_file(out / folder / f"{name}.bin") as temporary:
            array.tofile(temporary)
    return {"sample_idx": name, "lidar_points": {"num_pts_feats": 6, "lidar_path": f"{name}.bin"},
            "pts_instance_mask_path": f"{name}.bin", "pts_semantic_mask_path": f"{name}.bin",
            "instances": instances(xyzrgb[:, :3], data["instance"], data["semantic"])}


def instances(xyz: np.ndarray, instance: np.ndarray, semantic: np.ndarray) -> list[dict]:
    """One box and 0-based class label per bar id > 0 with a rebar class (its points' majority)."""
    out = []
    for bar_id in np.unique(instance[instance > 0]):
        mine = instance == bar_id
        classes, counts = np.unique(semantic[mine], return_counts=True)
        majority = int(classes[np.argmax(counts)])
        if majority not in REBAR_CLASS_IDS:
            continue
        low, high = xyz[mine].min(axis=0), xyz[mine].max(axis=0)
        out.append({"bbox_3d": [float(v) for v in (*((low + high) / 2), *(high - low))],
                    "bbox_label_3d": REBAR_CLASS_IDS.index(majority)})
    return out


def write_infos(path: Path, entries: list[dict]) -> None:
    with staged_file(path) as temporary, open(temporary, "wb") as f:
        pickle.dump({"metainfo": metainfo(), "data_list": entries}, f, protocol=4)
