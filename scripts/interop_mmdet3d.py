"""Load a Rebar Synth dataset through mmdet3d's own S3DISDataset, as OneFormer3D's S3DIS config does.

    .venv-interop/bin/python scripts/interop_mmdet3d.py DATASET_FOLDER

Runs in its own environment (``make interop``): mmdet3d 1.4 needs mmcv with its compiled ops and
torch, which do not sit beside bpy's numpy.  Nothing of Rebar Synth is imported here: the check is
that mmdet3d's code, and only it, reads the files.  Prints one line per check and exits 1 if any fails.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from mmdet3d.datasets import S3DISDataset  # registers mmdet3d's datasets and transforms
from mmdet3d.registry import DATASETS
from mmengine.registry import init_default_scope

# The classes and semantic ids the README tells a OneFormer3D user to configure.
REBAR_METAINFO = {
    "classes": ("main", "distribution", "tie", "splice", "chair"),
    "seg_valid_class_ids": (2, 3, 4, 5, 6),
    "seg_all_class_ids": tuple(range(7)),
    "palette": [(230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48)],
}

# OneFormer3D's S3DIS pipelines up to its own (non-mmdet3d) transforms: training loads the boxes and
# labels of ``instances`` and both masks; testing loads the masks, and the metric reads eval_ann_info.
LOAD_POINTS = dict(type="LoadPointsFromFile", coord_type="DEPTH", shift_height=False, use_color=True, load_dim=6,
                   use_dim=[0, 1, 2, 3, 4, 5])
TRAIN_PIPELINE = [
    LOAD_POINTS,
    dict(type="LoadAnnotations3D", with_bbox_3d=True, with_label_3d=True, with_mask_3d=True, with_seg_3d=True),
    dict(type="PointSegClassMapping"),
    dict(type="Pack3DDetInputs", keys=["points", "gt_bboxes_3d", "gt_labels_3d", "pts_semantic_mask",
                                       "pts_instance_mask"]),
]
TEST_PIPELINE = [
    LOAD_POINTS,
    dict(type="LoadAnnotations3D", with_bbox_3d=False, with_label_3d=False, with_mask_3d=True, with_seg_3d=True),
    dict(type="PointSegClassMapping"),
    dict(type="Pack3DDetInputs", keys=["points", "pts_semantic_mask", "pts_instance_mask"]),
]


@DATASETS.register_module()
class RebarSynthDataset(S3DISDataset):
    METAINFO = REBAR_METAINFO


def check(name: str, ok: bool, detail: str) -> bool:
    print(f"{'ok  ' if ok else 'FAIL'} {name}: {detail}")
    return ok


def check_split(root: Path, split: str, test_mode: bool) -> bool:
    ann_file = f"rebar_infos_{split}.pkl"
    if not (root / ann_file).is_file():
        return check(f"{split}", False, f"no {ann_file}")
    dataset = RebarSynthDataset(data_root=str(root), ann_file=ann_file, test_mode=test_mode, filter_empty_gt=True,
                                pipeline=TEST_PIPELINE if test_mode else TRAIN_PIPELINE)
    mode = "test" if test_mode else "train"
    kept = "samples" if test_mode else "samples after filter_empty_gt"
    passed = check(f"{split} {mode} dataset", len(dataset) > 0, f"{len(dataset)} {kept}")
    for index in range(len(dataset)):
        info = dataset.get_data_info(index)
        item = dataset[index]
        sample = item["data_samples"]
        points = item["inputs"]["points"]
        instance = sample.gt_pts_seg.pts_instance_mask
        semantic = sample.gt_pts_seg.pts_semantic_mask
        annotations = info["eval_ann_info"] if test_mode else info["ann_info"]
        labels = np.asarray(annotations["gt_labels_3d"])
        bars = np.unique(np.asarray(instance)[np.asarray(instance) > 0])
        name = Path(info["lidar_points"]["lidar_path"]).stem
        passed &= check(f"{split} {mode} {name}",
                        points.shape[1] == 6 and len(instance) == len(semantic) == points.shape[0]
                        and len(labels) > 0 and labels.min() >= 0
                        and labels.max() < len(REBAR_METAINFO["classes"])
                        and int(np.asarray(semantic).max()) <= len(REBAR_METAINFO["classes"])
                        and len(bars) == len(labels),
                        f"{points.shape[0]:,} points x {points.shape[1]}, {len(bars)} bars in the instance mask, "
                        f"{len(labels)} instances with labels {sorted(set(labels.tolist()))}, semantic "
                        f"{sorted(set(np.asarray(semantic).tolist()))}")
    return passed


def main(root: Path) -> int:
    init_default_scope("mmdet3d")  # the transforms' registry, without mmdet3d's evaluation extras
    passed = True
    for split in ("train", "val"):
        for test_mode in (False, True):
            passed &= check_split(root, split, test_mode)
    print("all checks passed" if passed else "some checks failed")
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
