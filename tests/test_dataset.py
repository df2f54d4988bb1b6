"""Datasets: seeds, workers, resume after a kill, failures recorded, OneFormer3D and COCO files."""

from __future__ import annotations

import json
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from conftest import run_cli, sigint_as_in_a_terminal
from rebar_synth.formats import ply

SMALL = ["--layout", "slab", "--param", "bars_x=3", "--param", "bars_y=3", "--param", "chairs=false",
         "--mode", "depth", "--views", "4", "--resolution", "160x120", "--distance", "0.45-0.55"]


def _data_files(folder: Path) -> dict[str, bytes]:
    """Every file of the dataset but the timings (metrics.json), by relative path."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != "metrics.json"}


def test_a_killed_run_resumes_to_the_same_files_as_an_uninterrupted_one(tmp_path):
    whole = tmp_path / "whole"
    assert run_cli("dataset", *SMALL, "--count", "3", "--seed", "10", "--out", str(whole)).returncode == 0
    resumed = tmp_path / "resumed"
    command = [sys.executable, "-m", "rebar_synth", "dataset", *SMALL, "--count", "3", "--seed", "10",
               "--out", str(resumed)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=sigint_as_in_a_terminal)
    deadline = time.time() + 300
    while time.time() < deadline and not (resumed / "samples" / "000010" / "metrics.json").is_file():
        time.sleep(0.1)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 130, stderr
    finished = sorted(p.name for p in (resumed / "samples").iterdir())
    assert "000010" in finished and len(finished) < 3 and not list((resumed / "samples").glob(".*"))
    again = run_cli("dataset", *SMALL, "--count", "3", "--seed", "10", "--out", str(resumed))
    assert again.returncode == 0, again.stderr
    assert _data_files(resumed) == _data_files(whole)


def test_the_dataset_files_networks_read(tmp_path):
    out = tmp_path / "d"
    result = run_cli("dataset", *SMALL, "--count", "3", "--seed", "0", "--workers", "2", "--split", "0.67",
                     "--out", str(out))
    assert result.returncode == 0, result.stderr
    document = json.loads((out / "dataset.json").read_text())
    assert [s["seed"] for s in document["samples"]] == [0, 1, 2]
    assert all(s["status"] == "ok" and len(s["spec_sha256"]) == 64 for s in document["samples"])
    assert len(document["splits"]["train"]) == 2 and len(document["splits"]["val"]) == 1
    for name in ("000000", "000001", "000002"):
        points = np.fromfile(out / "points" / f"{name}.bin", dtype=np.float32).reshape(-1, 6)
        instance = np.fromfile(out / "instance_mask" / f"{name}.bin", dtype=np.int64)
        semantic = np.fromfile(out / "semantic_mask" / f"{name}.bin", dtype=np.int64)
        source = ply.read(out / "samples" / name / "points.ply")
        assert len(points) == len(instance) == len(semantic) == len(source)
        assert np.array_equal(points[:, 0], source["x"]) and np.array_equal(instance, source["instance"])
    infos = pickle.loads((out / "rebar_infos_train.pkl").read_bytes())
    assert infos["metainfo"]["classes"][0] == "main"
    entry = infos["data_list"][0]
    assert entry["lidar_points"]["num_pts_feats"] == 6 and (out / "points" / entry["lidar_points"]["lidar_path"]).is_file()
    coco = json.loads((out / "coco_train.json").read_text())
    assert len(coco["images"]) == 8 and all((out / image["file_name"]).is_file() for image in coco["images"])
    assert len({a["id"] for a in coco["annotations"]}) == len(coco["annotations"])


def test_failing_samples_are_recorded_and_the_run_goes_on(tmp_path):
    out = tmp_path / "d"
    result = run_cli("dataset", *SMALL, "--count", "2", "--distance", "40", "--out", str(out))
    assert result.returncode == 1
    document = json.loads((out / "dataset.json").read_text())
    assert [s["status"] for s in document["samples"]] == ["failed", "failed"]
    assert all("capture.distance_m: placed only 0 of 4 views" in s["reason"] for s in document["samples"])


def test_bad_dataset_options_stop_before_any_work(tmp_path):
    for args, field in ((["--count", "0"], "--count"), (["--count", "2", "--views", "0"], "--views"),
                        (["--count", "2", "--hdri-dir", str(tmp_path / "none")], "--hdri-dir"),
                        (["--count", "2", "--param", "bars_x=1000"], "layout.params.bars_x")):
        result = run_cli("dataset", "--layout", "slab", *args, "--out", str(tmp_path / "d"))
        assert result.returncode == 2 and field in result.stderr and len(result.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "d").exists()
