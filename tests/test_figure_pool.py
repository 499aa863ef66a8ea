"""Figures written by the worker process are the figures ``paper_figures`` writes in-process.

The pool's worker is another interpreter: what it draws must be the same files (pixel for
pixel, every figure once), a worker's failure must reach the caller as an error, and no
worker may outlive the pool.
"""

from __future__ import annotations

import numpy as np
import pytest

from fjrobots.exceptions import FJRobotsError
from fjrobots.viz import plotting
from fjrobots.viz.figure_pool import FigurePool


def _pixels(folder):
    from PIL import Image

    return {p.name: np.asarray(Image.open(p)) for p in sorted(folder.glob("*.png"))}


def _adaptive(result):
    """``result`` as a dsc-adaptive run (made-up estimates): it has an estimates figure."""
    import dataclasses

    from fjrobots.simulation.result import SampledResult, SimulationResult

    n_rows, n = result.q.shape
    fields = {f.name: getattr(result, f.name) for f in dataclasses.fields(SimulationResult)}
    inertial = np.tile([1.0, 0.1, 0.0, 0.0, 0.01, 0.0, 0.01, 0.0, 0.0, 0.01], (n_rows, 1))
    return SampledResult(**fields, controller="dsc-adaptive",
                         estimates={"inertial": inertial, "Km": np.ones((n_rows, n))})


def test_the_worker_writes_the_in_process_figures(short_result, tmp_path, monkeypatch):
    """Every figure once (and its progress), the pixels of the in-process figures; a second
    request to the same worker, an adaptive run, adds its estimates figure; none left after
    the pool. And a ``fjrobots`` folder where the command runs is not what the worker
    imports (``python -m`` would put the current directory first on its path)."""
    fake = tmp_path / "cwd" / "fjrobots"
    fake.mkdir(parents=True)
    marker = tmp_path / "imported"
    (fake / "__init__.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.chdir(fake.parent)
    seen = []
    with FigurePool() as pool:
        procs = [pool._proc]
        pending = pool.submit(short_result, tmp_path / "pool")
        plotting.paper_figures(short_result, tmp_path / "here")  # meanwhile, in this process
        paths = pending.wait(progress=seen.append)
        adaptive = pool.write(_adaptive(short_result), tmp_path / "adaptive")
    assert all(p.poll() is not None for p in procs)  # none outlives the pool
    assert sorted(p.name for p in paths) == sorted(seen) == sorted(plotting.FIGURES)
    assert {p.name for p in adaptive} == {*plotting.FIGURES, plotting.ESTIMATES_FIGURE}
    here, px = _pixels(tmp_path / "here"), _pixels(tmp_path / "pool")
    assert set(px) == set(here) == set(plotting.FIGURES)
    for name in here:
        assert np.array_equal(px[name], here[name]), f"{name}: pixels differ"
    assert not marker.exists()


def test_a_worker_error_is_raised_and_the_pool_stops(tmp_path):
    with pytest.raises(FJRobotsError, match="writing the figures failed: AttributeError"):
        with FigurePool() as pool:
            procs = [pool._proc]
            pool.write(object(), tmp_path)  # not a result: the worker cannot draw it
    assert all(p.poll() is not None for p in procs)


def test_the_worker_is_stopped_when_the_caller_fails(tmp_path):
    with pytest.raises(RuntimeError, match="the run failed"):
        with FigurePool() as pool:
            procs = [pool._proc]
            raise RuntimeError("the run failed")
    assert all(p.poll() is not None for p in procs)


def test_a_worker_that_ends_without_a_reply_is_an_error():
    import subprocess
    import sys

    from fjrobots.viz.figure_pool import PendingFigures

    proc = subprocess.Popen([sys.executable, "-c", "pass"], stdout=subprocess.PIPE)
    try:
        with pytest.raises(FJRobotsError, match="the figure worker ended without the figures"):
            PendingFigures(proc).wait()
    finally:
        proc.wait()
        proc.stdout.close()


def test_a_worker_whose_caller_is_gone_exits_without_a_word(short_result, tmp_path):
    """The caller killed while the worker draws: its reply meets a closed pipe, and it exits
    quietly (no BrokenPipeError traceback on the terminal they shared)."""
    import pickle
    import subprocess
    import sys

    from fjrobots.viz import figure_pool

    proc = subprocess.Popen([sys.executable, "-c", figure_pool._WORKER_MAIN],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)  # fmt: skip
    pickle.dump((short_result, str(tmp_path)), proc.stdin)
    proc.stdin.close()
    proc.stdout.close()  # the caller is gone: nobody reads the reply
    proc.wait(timeout=120)
    err = proc.stderr.read()
    assert b"Traceback" not in err and b"BrokenPipe" not in err, err.decode()[-2000:]
    assert any(tmp_path.iterdir())  # the control: it did draw
