"""The one sample runner of the sweeps and benchmarks (pipeline/runner.py): a real ``sample``
process, its metrics or the line that says why it made none, and reuse of judged samples only."""

from __future__ import annotations

import json
import sys

from rebar_synth.pipeline.runner import run_process, run_sample

MESH = ["--layout", "slab", "--param", "bars_x=2", "--param", "bars_y=2", "--mode", "mesh", "--views", "2",
        "--resolution", "160x120", "--seed", "0"]


def test_a_sample_that_cannot_run_gives_its_error_line(tmp_path):
    reason = run_sample([*MESH, "--views", "0"], tmp_path / "s")
    assert reason.startswith("error: --views: 0 is not allowed"), reason
    assert not (tmp_path / "s").exists()


def test_a_process_past_its_timeout_is_stopped_and_says_so():
    done = run_process([sys.executable, "-c", "import time; time.sleep(30)"], timeout=0.5)
    assert done.returncode == -1 and done.error == "stopped after 0.5 s (timeout)"


def test_a_judged_sample_is_reused_and_one_from_before_the_rule_is_made_again(tmp_path):
    out = tmp_path / "s"
    metrics = run_sample(MESH, out, reuse=True)
    assert metrics["status"] == "ok" and metrics["usable"]["ok"]
    written = (out / "metrics.json").stat().st_mtime_ns
    assert run_sample(MESH, out, reuse=True) == metrics
    assert (out / "metrics.json").stat().st_mtime_ns == written  # no second process
    old = dict(metrics)
    old.pop("usable")
    (out / "metrics.json").write_text(json.dumps(old))
    (out / "downstream.json").write_text("{}")  # measured on the old run: it must go with it
    again = run_sample(MESH, out, reuse=True)
    assert "usable" in again and not (out / "downstream.json").exists()
