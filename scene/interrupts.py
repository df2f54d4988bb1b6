"""Hold Ctrl-C during Blender calls that run Python add-on code and swallow its exceptions."""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager


@contextmanager
def deferred():
    """Inside the block SIGINT/SIGTERM are only noted; one that came is raised as KeyboardInterrupt at its end.

    Importing bpy and loading factory settings register add-ons (Cycles among them); a
    KeyboardInterrupt raised there is caught and printed by Blender's add-on loader, and the
    command would go on as if not cancelled.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted = []
    previous = {s: signal.signal(s, lambda signum, frame: noted.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if noted:
        raise KeyboardInterrupt
