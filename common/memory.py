"""Peak memory of this process, measured the same way on Linux, macOS and Windows."""

from __future__ import annotations

import sys


def peak_rss_mb() -> float:
    """The process's peak resident set size so far, in MiB."""
    if sys.platform == "win32":
        import psutil  # Windows has no `resource`; psutil reads the peak working set the OS keeps

        return psutil.Process().memory_info().peak_wset / 2**20
    import resource  # POSIX-only, so imported here: a module-level import breaks the CLI on Windows

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 1024  # macOS reports bytes, Linux KiB
