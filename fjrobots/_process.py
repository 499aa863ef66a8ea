"""Child processes that end with their parent (the sweep's and the tuner's workers, the
meshcat server, the figure worker), and how many of them a machine can run."""

from __future__ import annotations

import contextlib
import os
import signal
import sys

__all__ = ["available_cores", "check_workers", "die_with_parent", "process_pool", "stop_pool"]


def die_with_parent(sig: int = signal.SIGKILL) -> None:
    """Linux: ask the kernel to send this process ``sig`` when its parent (the thread that
    started it) dies; elsewhere nothing. Call it in the child."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        PR_SET_PDEATHSIG = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, sig)


def available_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_workers(workers, minimum: int, option: str = "--workers") -> int:
    """``workers`` as an int from ``minimum`` to the cores this process may use (at least 2):
    each worker holds its own robot and compiled kernels (about 250 MB), and more workers
    than cores only share them."""
    from fjrobots.exceptions import InvalidParameterError

    most = max(2, available_cores())
    if isinstance(workers, bool) or not isinstance(workers, int) or not (
            minimum <= workers <= most):  # fmt: skip
        raise InvalidParameterError(f"{option} is {workers!r}; give an integer from {minimum} "
                                    f"to {most} (the cores this machine gives it).")  # fmt: skip
    return workers


def _init_worker(parent: int) -> None:  # pragma: no cover - runs in the worker processes
    """Make a pool worker die with its parent: the kernel's parent-death signal (Linux), and
    a thread that exits the process once the parent is gone (any POSIX system)."""
    import threading
    import time

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    die_with_parent(signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="fjrobots-parent-watch", daemon=True).start()


def process_pool(workers: int):
    """A ``ProcessPoolExecutor`` of ``workers`` fresh interpreters (spawn: a forked child of
    a process that runs Pinocchio's or numba's threads can deadlock) that die with this
    process, SIGKILL included. Stop it with :func:`stop_pool` on an error.

    The workers are started here, each taking one empty task, with Ctrl-C and SIGTERM held
    until they all have: a stop in the middle of a worker's start would leave it reading a
    closed pipe (a traceback on the command's stderr)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, wait

    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(
        "spawn"), initializer=_init_worker, initargs=(os.getpid(),))  # fmt: skip
    with _signals_held():
        wait([pool.submit(os.getpid) for _ in range(workers)])
    return pool


@contextlib.contextmanager
def _signals_held():
    """SIGINT and SIGTERM recorded, not acted on, inside; the first one recorded is raised
    as KeyboardInterrupt on leaving (in the main thread; elsewhere nothing is held)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    held = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda sig, frame: caught.append(sig)) for s in held}
    try:
        yield
    finally:
        for s, handler in previous.items():
            if handler is not None:  # None: a handler not set from Python, left as it is
                signal.signal(s, handler)
    if caught:
        raise KeyboardInterrupt


def stop_pool(pool) -> None:
    """Cancel what has not started and terminate the workers (a running task is not waited
    for: ``shutdown(wait=False)`` alone leaves them computing until their task ends)."""
    # The executor has no public handle on its processes; ``_processes`` (pid -> Process) is
    # there since Python 3.2 (without it, running tasks finish and the workers then exit).
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.terminate()
    for proc in procs:
        with contextlib.suppress(Exception):
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
