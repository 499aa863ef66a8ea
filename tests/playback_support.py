"""Shared by the playback, compare and notebook tests: one short paper run, made once.

Plain functions (``tests/conftest.py`` wraps them in the ``short_result*`` fixtures): the run
is simulated once per test process and cached.
"""

from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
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
