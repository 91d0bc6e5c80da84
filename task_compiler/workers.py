"""Worker processes that end with the process that started them."""

from __future__ import annotations

import os


def die_with_parent(parent: int) -> None:
    """Worker initializer: the worker ends when the planning process dies (kill -9 included). Linux:
    the kernel sends SIGKILL on the parent's death (prctl PR_SET_PDEATHSIG); elsewhere a thread
    polls the parent's pid."""
    import signal
    import threading

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0:  # PR_SET_PDEATHSIG = 1
            if os.getppid() != parent:  # died before the call
                os._exit(1)
            return
    except (OSError, AttributeError):
        pass

    def watch() -> None:
        import time

        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
