"""BENCHMARKS.md as sections, each stamped with what measured it, and the stamp itself.

Every suite writes one section between ``<!-- section:NAME -->`` markers.  Its first line under
the heading is its stamp: the commit (``+dirty`` when the working tree had uncommitted changes),
the date, the command and the machine.  A rerun of one suite replaces its section only; the others
are kept with the stamps they had.  A section written before sections were stamped keeps a line
that says so instead: nothing here can know which commit measured it.
"""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from ..pipeline.runner import run_process
from .photogrammetry import SWEEPS

# the sweep's introduction, then a section for each of its factors
SUITES = ("build", "sample", "sfm", "front", "front-seeds", "sweep", *(f"sweep-{factor}" for factor in SWEEPS),
          "inspect", "photos", "photos-quick", "photos-tiny", "photos-dense", "site", "tradeoffs", "scaleout")
REPOSITORY = Path(__file__).resolve().parent.parent
STAMP_PREFIX = "_Measured at commit "
NO_STAMP = ("_This section carries no stamp: it was measured before sections were stamped, "
            "and its commit is not known._")
HEADER = ["# Benchmarks", "",
          "Each section below is stamped with the commit (`+dirty`: with uncommitted changes), date, command "
          "and machine that measured it.  `bench --suite NAME` reruns one section; the others are kept as "
          "they were, with their own stamps.", ""]


@dataclass(frozen=True)
class Stamp:
    commit: str
    date: str
    command: str
    machine: str
    blender: str

    def line(self) -> str:
        return (f"{STAMP_PREFIX}`{self.commit}` on {self.date} by `{self.command}`; machine: {self.machine}, "
                f"bpy {self.blender}._")


def machine() -> str:
    """CPU model, cores, memory, system and Python, in one line."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = ""
    try:
        kib = int(next(l for l in Path("/proc/meminfo").read_text().splitlines() if l.startswith("MemTotal")).split()[1])
        memory = f", {kib / 2**20:.0f} GiB RAM"
    except (OSError, StopIteration, ValueError):
        pass
    return f"{cpu}, {os.cpu_count()} cores{memory}, {platform.system()} {platform.release()}, Python {platform.python_version()}"


# What the benchmarks themselves write: a change there is their output, not a change to the code measured.
BENCH_OUTPUTS = ("BENCHMARKS.md", "benchmarks")


def commit(repository: Path = REPOSITORY) -> str:
    """``git rev-parse --short HEAD``, with ``+dirty`` when the code differs from it (the benchmarks'
    own outputs aside: the second suite of a run would otherwise call the first one's report dirt)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=repository, capture_output=True,
                              text=True, check=True).stdout.strip()
        excluded = [f":(exclude){path}" for path in BENCH_OUTPUTS]
        changes = subprocess.run(["git", "status", "--porcelain", "--", ".", *excluded], cwd=repository,
                                 capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return head + ("+dirty" if changes else "")


def blender_version() -> str:
    """The bpy module's version, asked of a fresh process: the bench process itself never loads Blender."""
    done = run_process([sys.executable, "-c", "import bpy; print(bpy.app.version_string)"])
    return done.stdout.strip().splitlines()[-1] if done.returncode == 0 and done.stdout.strip() else "unknown"


def stamp_now(command: str) -> Stamp:
    return Stamp(commit(), datetime.date.today().isoformat(), command, machine(), blender_version())


def is_stamped(text: str) -> bool:
    return any(line.startswith((STAMP_PREFIX, NO_STAMP)) for line in text.splitlines())


def with_line_under_heading(text: str, line: str) -> str:
    """``text`` with ``line`` (and a blank line) right under its first heading, or first if it has none."""
    lines = text.split("\n")
    at = next((k + 1 for k, l in enumerate(lines) if l.startswith("#")), 0)
    return "\n".join(lines[:at] + ["", line] + lines[at:]) if at else "\n".join([line, ""] + lines)


def stamped(text: str, stamp: Stamp) -> str:
    """A freshly measured section with its stamp (a report that stamped itself keeps its own)."""
    return text if is_stamped(text) else with_line_under_heading(text, stamp.line())


def kept_sections(report: Path) -> dict[str, str]:
    """Each suite's section of an earlier report, between its markers; one without a stamp says so."""
    if not report.is_file():
        return {}
    text = report.read_text(encoding="utf-8")
    kept = {}
    for name in SUITES:
        begin, end = f"<!-- section:{name} -->", f"<!-- /section:{name} -->"
        if begin in text and end in text:
            section = text[text.index(begin) + len(begin):text.index(end)]
            kept[name] = section if is_stamped(section) else with_line_under_heading(section, NO_STAMP)
    return kept


def document(sections: dict[str, str]) -> str:
    """The whole report: the header and the sections in suite order."""
    body = "".join(f"\n<!-- section:{name} -->{sections[name]}<!-- /section:{name} -->\n"
                   for name in SUITES if name in sections)
    return "\n".join(HEADER) + body
