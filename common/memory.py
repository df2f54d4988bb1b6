"""Peak memory of this process, measured the same way on Linux, macOS and Windows."""

from __future__ import annotations

import sys
from pathlib import Path


def peak_rss_mb() -> float:
    """The process's peak resident set size so far, in MiB."""
    if sys.platform == "win32":
        import psutil  # Windows has no `resource`; psutil reads the peak working set the OS keeps

        return psutil.Process().memory_info().peak_wset / 2**20
    if sys.platform.startswith("linux"):
        # The kernel's high-water mark of this process's own memory.  ru_maxrss would not do: Linux
        # carries it across fork and exec, so a child of a large process reports its parent's peak.
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    import resource  # POSIX-only, so imported here: a module-level import breaks the CLI on Windows

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024  # macOS reports bytes, elsewhere KiB
