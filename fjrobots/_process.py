"""Child processes that end with their parent (the sweep's workers, the meshcat server, the
figure worker's forks)."""

from __future__ import annotations

import contextlib
import signal
import sys

__all__ = ["die_with_parent"]


def die_with_parent(sig: int = signal.SIGKILL) -> None:
    """Linux: ask the kernel to send this process ``sig`` when its parent (the thread that
    started it) dies; elsewhere nothing. Call it in the child."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, sig)
