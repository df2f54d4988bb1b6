"""Keep Blender's own log lines (every saved frame, every saved file) off the command line's stdout."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager


@contextmanager
def blender_log_hidden():
    """Send file descriptor 1 to /dev/null inside the block (REBAR_SYNTH_VERBOSE=1 keeps it).

    Blender writes its log from C straight to fd 1, below Python's sys.stdout; the command line shows
    its own progress on stderr and its result on stdout instead.
    """
    if os.environ.get("REBAR_SYNTH_VERBOSE") == "1":
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.close(devnull)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
