"""BENCHMARKS.md's sections (bench/sections.py): each stamped with its own commit, date, command and
machine; a rerun keeps the other sections with their stamps; an old unstamped section says so."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

from rebar_synth.bench import sections
from rebar_synth.bench.sections import NO_STAMP, Stamp

OLD = Stamp("1111111", "2026-01-01", "python -m rebar_synth bench --suite build", "old machine", "4.5.0")
NEW = Stamp("2222222+dirty", "2026-02-02", "python -m rebar_synth bench --suite sfm", "new machine", "5.0.1")


def _git(folder: Path, *args: str) -> str:
    return subprocess.run(["git", *args], cwd=folder, capture_output=True, text=True, check=True).stdout.strip()


def test_the_commit_is_heads_short_hash_and_dirty_when_the_tree_differs(tmp_path):
    _git(tmp_path, "init", "-q")
    (tmp_path / "a.txt").write_text("a\n")
    _git(tmp_path, "add", "a.txt")
    _git(tmp_path, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "a")
    head = _git(tmp_path, "rev-parse", "--short", "HEAD")
    assert sections.commit(tmp_path) == head
    (tmp_path / "BENCHMARKS.md").write_text("a report\n")  # the benchmarks' own output is not dirt
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "sweep_views.csv").write_text("value\n")
    assert sections.commit(tmp_path) == head
    (tmp_path / "a.txt").write_text("b\n")
    assert sections.commit(tmp_path) == head + "+dirty"


def test_outside_a_git_checkout_the_commit_says_it_is_unknown(tmp_path):
    assert sections.commit(tmp_path) == "unknown (not a git checkout)"


def test_a_stamp_names_commit_date_command_machine_and_blender():
    line = NEW.line()
    assert line == ("_Measured at commit `2222222+dirty` on 2026-02-02 by `python -m rebar_synth bench --suite sfm`; "
                    "machine: new machine, bpy 5.0.1._")
    now = sections.stamp_now("python -m rebar_synth bench --suite build")
    assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", now.date) and "cores" in now.machine
    assert re.fullmatch(r"([0-9a-f]{7,}(\+dirty)?|unknown \(not a git checkout\))", now.commit)


def _report(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "BENCHMARKS.md"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_rerun_keeps_the_other_sections_with_their_own_stamps(tmp_path):
    build = sections.stamped("\n## Scene build\n\n| a | b |\n", OLD)
    sfm_old = sections.stamped("\n## Photogrammetry\n\nold numbers\n", OLD)
    path = _report(tmp_path, sections.document({"build": build, "sfm": sfm_old}))
    rerun = sections.document(sections.kept_sections(path) | {"sfm": sections.stamped("\n## Photogrammetry\n\nnew\n", NEW)})
    build_part = rerun[rerun.index("<!-- section:build -->"):rerun.index("<!-- /section:build -->")]
    sfm_part = rerun[rerun.index("<!-- section:sfm -->"):rerun.index("<!-- /section:sfm -->")]
    assert OLD.line() in build_part and NEW.line() not in build_part
    assert NEW.line() in sfm_part and "new" in sfm_part and "old numbers" not in sfm_part
    assert rerun.index("section:build") < rerun.index("section:sfm")  # suite order
    assert "Date:" not in rerun.split("<!--")[0]  # the header claims no date for all


def test_a_kept_section_from_before_stamping_says_it_has_no_stamp_once(tmp_path):
    legacy = "# Benchmarks\n\n- Date: 2026-12-15\n\n<!-- section:inspect -->\n## Inspection\n\nrows\n<!-- /section:inspect -->\n"
    path = _report(tmp_path, legacy)
    kept = sections.kept_sections(path)["inspect"]
    assert kept.split("\n")[:4] == ["", "## Inspection", "", NO_STAMP]
    assert "Measured at commit" not in kept  # no commit invented for it
    path.write_text(sections.document({"inspect": kept}), encoding="utf-8")
    assert sections.kept_sections(path)["inspect"].count(NO_STAMP) == 1


def test_a_report_that_stamped_itself_is_not_stamped_twice():
    text = sections.stamped("\n## Speed against accuracy\n\n" + NEW.line() + "\n\nrows\n", OLD)
    assert NEW.line() in text and OLD.line() not in text


def test_a_rerun_of_one_sweep_factor_keeps_the_other_factors_sections(tmp_path):
    path = _report(tmp_path, sections.document({
        "sweep": sections.stamped("\n## Stability\n", OLD),
        "sweep-diameter": sections.stamped("\n### diameter\n\nold diameter table\n", OLD),
        "sweep-spacing": sections.stamped("\n### spacing\n\nold spacing table\n", OLD)}))
    rerun = sections.document(sections.kept_sections(path) | {
        "sweep": sections.stamped("\n## Stability\n", NEW),
        "sweep-spacing": sections.stamped("\n### spacing\n\nnew spacing table\n", NEW)})
    assert "old diameter table" in rerun and "new spacing table" in rerun and "old spacing table" not in rerun
    assert rerun.count("`1111111`") == 1 and rerun.count("`2222222+dirty`") == 2
    assert rerun.index("section:sweep-diameter") < rerun.index("section:sweep-spacing")
