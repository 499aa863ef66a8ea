"""Shared by the playback, compare and notebook tests: one short paper run, made once.

Plain functions (``tests/conftest.py`` wraps them in the ``short_result*`` fixtures): the run
is simulated once per test process and cached.
"""

from __future__ import annotations

import atexit
import functools
import selectors
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Horizon of the shared run [s]: short, but long enough for the arm to move visibly.
T_SHORT = 0.5


@functools.cache
def short_run_file() -> Path:
    """result.npz of the paper scenario over T_SHORT seconds (Pinocchio backend)."""
    import fjrobots

    result = fjrobots.simulate(fjrobots.paper_scenario(t_final=T_SHORT))
    assert result.success
    d = Path(tempfile.mkdtemp(prefix="fjrobots-short-run-"))
    atexit.register(shutil.rmtree, d, True)
    return result.save(d / "result.npz")


def short_run():
    """The run of :func:`short_run_file`, loaded (a fresh object each call)."""
    from fjrobots import SimulationResult

    return SimulationResult.load(short_run_file())


def start_play(path, *extra):
    """`fjrobots play PATH ...` as a subprocess, once it serves: (process, viewer URL)."""
    import pytest

    proc = subprocess.Popen(
        [sys.executable, "-m", "fjrobots", "play", str(path), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if sel.select(timeout=1.0):
            line = proc.stdout.readline()
            if line.startswith("meshcat viewer: http://"):
                return proc, line.split(": ", 1)[1].strip()
            if not line and proc.poll() is not None:
                break
    proc.kill()
    pytest.fail(f"`fjrobots play` printed no URL: {proc.communicate()[1][-2000:]}")
