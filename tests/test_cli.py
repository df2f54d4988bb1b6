"""The command line as a user runs it: outputs, determinism, errors, cancelling, the Blender entry script."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import REPO, run_cli, sigint_as_in_a_terminal


def _bars_in_blend(blend: Path) -> list[tuple[str, int]]:
    """Open the saved file in a fresh Blender and list its bars (name, stored id).

    Also checks the file carries the spec it was built from.
    """
    code = ("import bpy, json, sys; bpy.ops.wm.open_mainfile(filepath=sys.argv[1]); "
            "print(json.dumps([bpy.context.scene['rebar_synth_spec'], sorted((o.name, o['rebar_id']) for o in "
            "bpy.data.collections['Rebar Synth Bars'].objects)]))")
    out = subprocess.run([sys.executable, "-c", code, str(blend)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    spec_text, bars = json.loads(out.stdout.strip().splitlines()[-1])
    assert spec_text == (blend.parent / "spec.json").read_text()
    return [tuple(x) for x in bars]


def test_generate_writes_the_spec_and_the_blend(tmp_path):
    out = tmp_path / "scene"
    result = run_cli("generate", "--layout", "column", "--seed", "3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    spec = json.loads((out / "spec.json").read_text())
    assert spec["layout"]["rule"] == "column" and spec["seed"] == 3
    bars = _bars_in_blend(out / "scene.blend")
    assert bars == [(f"Bar {b['id']:05d}", b["id"]) for b in spec["bars"]]
    assert run_cli("validate", str(out / "spec.json")).returncode == 0
    assert not list(tmp_path.glob(".*partial*"))


def test_the_same_seed_writes_the_same_spec_byte_for_byte(tmp_path):
    for name in ("a", "b"):
        assert run_cli("generate", "--layout", "slab", "--seed", "9", "--no-blend", "--out",
                       str(tmp_path / name)).returncode == 0
    assert (tmp_path / "a" / "spec.json").read_bytes() == (tmp_path / "b" / "spec.json").read_bytes()


def test_generate_from_a_spec_file_and_with_an_hdri_folder(tmp_path, valid_spec):
    spec_path = tmp_path / "mine.json"
    spec_path.write_text(json.dumps(valid_spec))
    result = run_cli("generate", "--spec", str(spec_path), "--level-of-detail", "full", "--out", str(tmp_path / "o"))
    assert result.returncode == 0, result.stderr
    written = json.loads((tmp_path / "o" / "spec.json").read_text())
    assert [b["id"] for b in written["bars"]] == [1, 2, 3] and written["geometry"]["level_of_detail"] == "full"
    assert len(_bars_in_blend(tmp_path / "o" / "scene.blend")) == 3
    hdri = run_cli("generate", "--layout", "wall", "--hdri-dir", str(REPO / "assets" / "hdri"), "--no-blend",
                   "--out", str(tmp_path / "h"))
    assert hdri.returncode == 0, hdri.stderr
    lighting = json.loads((tmp_path / "h" / "spec.json").read_text())["lighting"]
    assert lighting["type"] == "hdri" and Path(lighting["file"]).parent == REPO / "assets" / "hdri"


@pytest.mark.parametrize("args, field", [
    (["generate", "--layout", "bogus"], "arguments: argument --layout"),
    (["generate", "--layout", "slab", "--param", "bars_x=100"], "layout.params.bars_x"),
    (["generate", "--layout", "slab", "--param", "junk"], "--param"),
    (["generate", "--layout", "slab", "--param", "towers=3"], "layout.params.towers"),
    (["generate", "--layout", "slab", "--seed", "-1"], "--seed"),
    (["generate", "--layout", "slab", "--gsd-mm", "0"], "geometry.target_gsd_mm"),
    (["generate", "--spec", "missing.json"], "spec: no such file"),
    (["generate", "--layout", "slab", "--steel", "chrome"], "argument --steel: invalid choice: 'chrome'"),
    (["generate", "--spec", "s.json", "--steel", "rusty"], "--steel: 'rusty' applies to --layout"),
    (["generate", "--layout", "slab", "--hdri-dir", "no/such/folder"], "--hdri-dir"),
    (["generate", "--layout", "slab"], "arguments: the following arguments are required: --out"),
    (["frobnicate"], "arguments: argument command"),
    (["sample", "--layout", "slab", "--walk-step-mm", "5"], "--walk-step-mm: 5.0 is not allowed; allowed: 10 to 1000"),
    (["sample", "--layout", "slab", "--walk-step-mm", "far"], "--walk-step-mm: 'far' is not allowed"),
    (["sample", "--layout", "slab", "--views", "many"], "--views: 'many' is not a view count; allowed: 1 to 2000, or auto"),
    (["sample", "--layout", "slab", "--views", "0"], "--views: 0 is not allowed; allowed: 1 to 2000 views, or auto"),
    (["bench", "--suite", "sweep", "--factor", "views"],
     "--factor: 'views' is not a factor of the sweep suite; allowed: diameter, resolution, spacing, distance"),
    (["bench", "--suite", "sfm", "--factor", "spacing"], "--factor: --factor applies to --suite sweep"),
    (["bench", "--suite", "sfm", "--keep-scans", "kept"], "--keep-scans: --keep-scans applies to --suite photos"),
    (["bench", "--suite", "photos", "--reinspect", "no-such-folder"],
     "--reinspect: no-such-folder is not allowed with --suite photos; allowed: a folder of scenes kept by --keep-scans"),
    (["bench", "--suite", "photos-dense"], "--reinspect: --suite photos-dense makes kept scans again; allowed: "
     "--reinspect DIR"),
    (["bench", "--suite", "photos", "--keep-scans", str(REPO / "tests")],
     f"--keep-scans: {REPO / 'tests'} already holds something; allowed: a new or empty folder"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, args, field):
    if "--out" not in args and args[0] in ("generate", "sample") and "required" not in field:
        args = args + ["--out", str(tmp_path / "o")]
    result = run_cli(*args, cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and field in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "o").exists()


def test_sample_says_when_its_walk_does_not_go_all_the_way_round(tmp_path):
    short = run_cli("sample", "--layout", "slab", "--mode", "mesh", "--sampler", "walk", "--views", "12",
                    "--out", str(tmp_path / "short"))
    assert short.returncode == 0, short.stderr
    # The slab default's loop is 9.6 m: 129 frames 75 mm apart.
    assert ("note: 12 views cover 9% of the 9.6 m walk round it at a frame every 75 mm; --views 129 (or auto) covers "
            "it all, or --walk-step-mm loop spreads these round it") in short.stderr
    loop = run_cli("sample", "--layout", "slab", "--mode", "mesh", "--sampler", "walk", "--views", "12",
                   "--walk-step-mm", "loop", "--out", str(tmp_path / "loop"))
    assert loop.returncode == 0 and "note:" not in loop.stderr
    assert json.loads((tmp_path / "loop" / "metrics.json").read_text())["capture_coverage"]["covered_share"] == 1.0


def test_by_default_the_views_cover_the_mat_however_wide_it_is(tmp_path):
    """Auto views: a lanes capture of the slab default (seed 0, 2.6 x 1.5 m) takes the 88 views that
    cover it, where 48 would cover 55 %; a narrower mat takes fewer."""
    counts = {}
    for name, extra in (("wide", []), ("narrow", ["--param", "bars_x=4", "--param", "bars_y=4"])):
        result = run_cli("sample", "--layout", "slab", "--mode", "mesh", *extra, "--out", str(tmp_path / name))
        assert result.returncode == 0 and "note:" not in result.stderr, result.stderr
        metrics = json.loads((tmp_path / name / "metrics.json").read_text())
        assert metrics["capture_coverage"]["covered_share"] == 1.0
        counts[name] = metrics["capture"]["views"]
        assert f"{counts[name]} views, mode mesh" in result.stdout
    assert counts == {"wide": 88, "narrow": 24}  # the narrow mat needs 12: at least MIN_AUTO_VIEWS


def test_a_failed_run_keeps_what_was_already_written(tmp_path):
    out = tmp_path / "scene"
    assert run_cli("generate", "--layout", "beam", "--no-blend", "--out", str(out)).returncode == 0
    before = (out / "spec.json").read_bytes()
    (out / "notes.txt").write_text("mine")
    failed = run_cli("generate", "--layout", "beam", "--param", "length_m=-1", "--out", str(out))
    assert failed.returncode == 2
    assert (out / "spec.json").read_bytes() == before and (out / "notes.txt").read_text() == "mine"
    blocked = tmp_path / "file"
    blocked.write_text("x")
    assert "is not a folder" in run_cli("generate", "--layout", "beam", "--out", str(blocked)).stderr


def test_ctrl_c_cancels_without_leaving_output(tmp_path):
    out = tmp_path / "big"
    process = subprocess.Popen([sys.executable, "-m", "rebar_synth", "generate", "--layout", "slab",
                                "--param", "bars_x=60", "--param", "bars_y=60", "--level-of-detail", "full",
                                "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=sigint_as_in_a_terminal)
    deadline = time.time() + 120
    while not list(tmp_path.glob(".big.partial-*")) and time.time() < deadline and process.poll() is None:
        time.sleep(0.05)
    time.sleep(0.5)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=300)
    assert process.returncode == 130, stderr
    assert "cancelled" in stderr and "Traceback" not in stderr
    assert not out.exists() and not list(tmp_path.glob(".big.partial-*"))


@pytest.mark.parametrize("command", [[], ["generate"], ["validate"], ["bench"]])
def test_help_everywhere(command):
    result = run_cli(*command, "--help")
    assert result.returncode == 0 and "usage:" in result.stdout


def test_the_blender_entry_script_runs_the_same_command_line(tmp_path):
    """As `blender --background --python scripts/blender_entry.py -- ...` runs it, here with the bpy module."""
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "blender_entry.py"), "--", "generate",
                             "--layout", "slab", "--param", "bars_x=3", "--param", "bars_y=3", "--out",
                             str(tmp_path / "o")], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert len(_bars_in_blend(tmp_path / "o" / "scene.blend")) == len(
        json.loads((tmp_path / "o" / "spec.json").read_text())["bars"])


@pytest.mark.parametrize("extra, expected", [
    ([], {"mode": "sfm-mvs", "views": "auto", "resolution": (640, 480), "preset": "auto", "images": None}),
    (["--quality", "fast"], {"mode": "depth", "views": 24, "images": False}),
    (["--quality", "faithful", "--views", "12"], {"mode": "sfm-mvs", "views": 12, "images": True}),
    (["--quality", "balanced", "--mode", "mesh", "--no-images"], {"mode": "mesh", "views": 48, "images": False}),
])
def test_quality_presets_fill_only_what_was_not_given(extra, expected):
    from rebar_synth.cli.parser import build_parser, sample_options

    options = sample_options(build_parser().parse_args(["sample", "--out", "x", *extra]))
    for name, value in expected.items():
        assert getattr(options, name) == value, name
