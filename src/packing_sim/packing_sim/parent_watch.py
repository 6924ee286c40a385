"""Worker processes that end with their parent.

A benchmark, labelling run or mesh analysis stopped by a signal (kill, a
session's end) could leave its worker processes running their units for
minutes, beside whatever runs next. Each worker's initializer calls
`exit_with_parent`, so a worker ends within seconds once its parent is gone.
Finished shards stay (they are written atomically); the unit a worker was on
is redone on resume.
"""
from __future__ import annotations

import os
import threading
import time

POLL_S = 2.0  # how often a worker checks that its parent is still there


def exit_with_parent(poll_s: float = POLL_S) -> None:
    """Start a daemon thread that ends this process (exit status 1) when its parent process is gone."""
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
