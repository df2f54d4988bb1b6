"""The ``bench`` command: run the chosen suites and write their sections of BENCHMARKS.md.

Each suite lives in its own module (build_suite, sample_suite, photogrammetry, inspection,
tradeoffs, scaleout); this one runs them, stamps each fresh section with the commit, date, command and
machine (bench/sections.py), and keeps the sections of the suites not rerun as they were.
"""

from __future__ import annotations

import os
from pathlib import Path

from ..formats.staged import write_text
from . import (build_suite, dense_size_suite, front_suite, inspection, photogrammetry, photos_suite, sample_suite, scaleout,
               site_suite, tradeoffs)
from .sections import SUITES, Stamp, document, kept_sections, stamp_now, stamped

ALL = tuple(s for s in SUITES if s not in ("tradeoffs", "scaleout", "front", "front-seeds", "photos", "site")
            and not s.startswith(("sweep-", "photos-")))  # `--suite all`: these are their own runs
SIZES_OF = {"tradeoffs": tradeoffs.SIZES, "scaleout": scaleout.SIZES, "front": front_suite.SIZES,
            "photos": photos_suite.SIZES, "site": site_suite.SIZES, "inspect": inspection.SIZES}  # --size's


def run(out: Path, repeats: int = 3, command: str = "python -m rebar_synth bench", suites=ALL,
        tradeoffs_dir: Path | None = None, tradeoffs_size: str = "full", executor=None,
        scaleout_size: str = "full", photos_size: str = "full", site_size: str = "full",
        front_size: str = "full", inspect_size: str = "full", sweep_factors=tuple(photogrammetry.SWEEPS),
        measure_at_most: int | None = None, keep_scans: Path | None = None,
        reinspect: Path | None = None) -> None:
    """Rerun the chosen suites; the other suites' sections of ``out`` are kept as they were.
    ``measure_at_most``: the photos suite's cap on scenes measured in this run (None: every missing one);
    ``keep_scans``: where the photos suite keeps each measured scene's folders (None: deleted);
    ``reinspect``: scenes kept by an earlier photos run, whose rows are inspected again on their scans (photos)
    or whose clouds are made again at smaller dense sizes (photos-dense)."""
    stamp = stamp_now(command)  # before any suite runs: the commit and tree that measured them
    sections = {}
    if "build" in suites:
        sections["build"] = build_suite.build_report(build_suite.run_build_suite(repeats))
    if "sample" in suites:
        sections["sample"] = sample_suite.sample_report(sample_suite.run_sample_suite())
    if "sfm" in suites:
        sections["sfm"] = photogrammetry.sfm_report(photogrammetry.run_sfm_suite())
    if "front" in suites:
        result = front_suite.run_front_suite(front_size, out.parent / "benchmarks",
                                             out.parent / "benchmarks" / "front" / front_size, stamp)
        sections[result["section"]] = front_suite.front_report(result)
    if "sweep" in suites:
        sections |= photogrammetry.run_sweep_suite(out.parent / "benchmarks", sweep_factors)
    if "inspect" in suites:
        sections["inspect"] = inspection.inspect_report(inspection.run_inspect_suite(inspect_size))
    if "photos" in suites:
        rows = out.parent / "benchmarks" / "photos" / photos_size
        result = photos_suite.run_photos_suite(photos_size, rows, stamp, measure_at_most, keep_scans, reinspect)
        sections[photos_suite.section_of(photos_size)] = photos_suite.photos_report(result)
    if "photos-dense" in suites:
        sections["photos-dense"] = dense_size_suite.dense_size_report(dense_size_suite.run_dense_size_suite(reinspect))
    if "site" in suites:
        sections["site"] = site_suite.site_report(site_suite.run_site_suite(site_size))
    if "tradeoffs" in suites:
        sections["tradeoffs"] = tradeoffs_section(out, tradeoffs_dir, tradeoffs_size, stamp, executor)
    if "scaleout" in suites:
        sections["scaleout"] = scaleout.scaleout_report(scaleout.run_scaleout_suite(scaleout_size))
    fresh = {name: stamped(text, stamp) for name, text in sections.items()}
    write_text(out, document(kept_sections(out) | fresh))  # read last: what changed in the file meanwhile is kept


def tradeoffs_section(benchmarks: Path, folder: Path, size: str, stamp: Stamp, executor=None) -> str:
    """Run the trade-off suite into ``folder`` (its runs on ``executor``, default here one at a time);
    its report, charts linked from BENCHMARKS.md's folder."""
    tradeoffs.run_suite(folder, size, stamp=stamp, executor=executor)
    text = (folder / "tradeoffs.md").read_text(encoding="utf-8")
    prefix = Path(os.path.relpath(folder, benchmarks.resolve().parent)).as_posix()
    text = text.replace("](", f"]({prefix}/").replace("# Speed against accuracy", "## Speed against accuracy", 1)
    body = "\n".join("#" + line if line.startswith("## ") and not line.startswith("## Speed") else line
                     for line in text.splitlines())
    return "\n" + body.replace("beside this file", f"in {prefix}/") + "\n"
