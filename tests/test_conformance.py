"""Each output read by the third-party tool it is for: pycocotools, plyfile, pycolmap, ifcopenshell.validate.

(mmdet3d's own dataset class needs torch and mmcv with compiled ops beside another numpy: `make interop`
runs it.  Here the infos are checked against the keys and values its S3DIS classes read.)
"""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import plyfile
import pycolmap
import pytest
from pycocotools.coco import COCO

from conftest import run_cli
from rebar_synth.formats import coco, oneformer3d
from rebar_synth.model import layouts

SMALL = ["--layout", "slab", "--param", "bars_x=3", "--param", "bars_y=3", "--mode", "depth",
         "--views", "4", "--resolution", "160x120", "--distance", "0.45-0.55", "--preset", "draft"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("conformance") / "d"
    result = run_cli("dataset", *SMALL, "--count", "2", "--seed", "3", "--split", "0.5", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_pycocotools_decodes_every_annotation_to_its_mask(dataset):
    for split in ("train", "val"):
        api = COCO(str(dataset / f"coco_{split}.json"))
        assert {"info", "licenses", "images", "annotations", "categories"} <= set(api.dataset)
        for image in api.dataset["images"]:
            mask = cv2.imread(str(dataset / image["mask"]), cv2.IMREAD_UNCHANGED)
            annotations = api.loadAnns(api.getAnnIds(imgIds=image["id"]))
            # Every bar with a pixel in the mask has exactly one annotation, however thin.
            assert sorted(a["bar_id"] for a in annotations) == sorted(set(np.unique(mask)) - {0})
            for annotation in annotations:
                truth = mask == annotation["bar_id"]
                # RLE decodes exactly (measured IoU 1.0 on every annotation); the issue asks >= 0.99.
                assert _iou(api.annToMask(annotation).astype(bool), truth) == 1.0
                assert annotation["area"] == int(truth.sum())


def test_a_one_pixel_bar_is_annotated_and_decodes_exactly(tmp_path):
    mask = np.zeros((40, 60), dtype=np.uint16)
    mask[10, 5:50] = 1  # one pixel wide
    mask[20:23, 30] = 2  # three pixels in all
    mask[30:38, 2:40] = 3
    mask[33, 10:20] = 0  # a hole: RLE keeps it, a polygon list could not
    annotations = coco.annotations(mask, 1, {1: "main", 2: "tie", 3: "distribution"}, 1)
    document = coco.document([{"id": 1, "file_name": "0000.png", "width": 60, "height": 40}], annotations)
    path = tmp_path / "coco.json"
    path.write_text(json.dumps(document))
    api = COCO(str(path))
    for annotation in api.dataset["annotations"]:
        assert _iou(api.annToMask(annotation).astype(bool), mask == annotation["bar_id"]) == 1.0
    assert [a["area"] for a in api.dataset["annotations"]] == [45, 3, 294]


def test_plyfile_reads_the_documented_fields_and_counts(dataset):
    folder = dataset / "samples" / "000003"
    metrics = json.loads((folder / "metrics.json").read_text())
    types = {"x": "float", "y": "float", "z": "float", "red": "uchar", "green": "uchar", "blue": "uchar",
             "instance": "int", "semantic": "int", "distance": "float"}
    for name, count in (("points.ply", metrics["points"]), ("gt_points.ply", metrics["gt_points"])):
        vertex = plyfile.PlyData.read(str(folder / name))["vertex"]
        assert {p.name: p.val_dtype for p in vertex.properties} == {
            k: {"float": "f4", "uchar": "u1", "int": "i4"}[v] for k, v in types.items()}
        assert vertex.count == count


def test_pycolmap_reads_the_poses_of_cameras_json(dataset):
    folder = dataset / "samples" / "000003"
    model = pycolmap.Reconstruction()
    model.read_text(str(folder / "colmap"))
    frames = {Path(f["image"]).name: np.array(f["camera_to_world_opencv"])
              for f in json.loads((folder / "cameras.json").read_text())["frames"]}
    assert model.num_images() == len(frames) == 4
    for image in model.images.values():
        world_to_camera = image.cam_from_world().matrix()
        camera_to_world = np.linalg.inv(np.vstack([world_to_camera, [0, 0, 0, 1]]))
        assert np.abs(camera_to_world - frames[image.name]).max() < 1e-9  # text written to 17 digits


def test_the_infos_carry_what_mmdet3d_s3dis_reads(dataset):
    instance = np.fromfile(dataset / "instance_mask" / "000003.bin", dtype=np.int64)
    points = np.fromfile(dataset / "points" / "000003.bin", dtype=np.float32).reshape(-1, 6)
    for split in ("train", "val"):
        infos = pickle.loads((dataset / f"rebar_infos_{split}.pkl").read_bytes())
        assert infos["metainfo"]["classes"] == oneformer3d.CLASSES == ("main", "distribution", "tie", "splice", "chair")
        for entry in infos["data_list"]:
            assert entry["instances"], "OneFormer3D's filter_empty_gt would drop this sample"
            labels = [i["bbox_label_3d"] for i in entry["instances"]]
            assert all(0 <= k < len(oneformer3d.CLASSES) for k in labels)  # 0-based, as mmdet3d indexes
    entry = next(e for split in ("train", "val")
                 for e in pickle.loads((dataset / f"rebar_infos_{split}.pkl").read_bytes())["data_list"]
                 if e["sample_idx"] == "000003")
    assert len(entry["instances"]) == len(np.unique(instance[instance > 0]))
    for box, bar_id in zip(entry["instances"], np.unique(instance[instance > 0])):
        mine = points[instance == bar_id, :3]
        centre, size = np.array(box["bbox_3d"][:3]), np.array(box["bbox_3d"][3:])
        assert np.allclose(centre - size / 2, mine.min(axis=0), atol=1e-6)
        assert np.allclose(centre + size / 2, mine.max(axis=0), atol=1e-6)


@pytest.mark.parametrize("layout", ["slab", "column", "beam", "wall"])
def test_ifcopenshell_validate_finds_no_error_in_an_exported_design(tmp_path, layout):
    spec_path, ifc_path = tmp_path / "design.json", tmp_path / "design.ifc"
    spec_path.write_text(json.dumps(layouts.make_spec(layout, 0)))
    assert run_cli("export-ifc", "--spec", str(spec_path), "--out", str(ifc_path)).returncode == 0
    check = subprocess.run([sys.executable, "-m", "ifcopenshell.validate", str(ifc_path)],
                           capture_output=True, text=True, timeout=300)
    output = check.stdout + check.stderr
    assert check.returncode == 0 and "No validation issues found" in output, output[-2000:]
