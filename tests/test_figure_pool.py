"""Figures written by worker processes are the figures ``paper_figures`` writes in-process.

The pool's workers are other interpreters: what they draw must be the same files (pixel for
pixel, every figure once), a worker's failure must reach the caller as an error, and no
worker may outlive the pool.
"""

from __future__ import annotations

import numpy as np
import pytest

from fjrobots.exceptions import FJRobotsError
from fjrobots.viz import plotting
from fjrobots.viz.figure_pool import GROUPS, FigurePool


def _pixels(folder):
    from PIL import Image

    return {p.name: np.asarray(Image.open(p)) for p in sorted(folder.glob("*.png"))}


def test_groups_cover_every_figure_once():
    names = [name for group in GROUPS for name in group]
    assert sorted(names) == sorted(plotting.FIGURES)


@pytest.mark.parametrize("workers", [1, 2])
def test_workers_write_the_in_process_figures(short_result, tmp_path, workers):
    seen = []
    with FigurePool(workers) as pool:
        procs = [pool._proc]
        paths = pool.write(short_result, tmp_path / "pool", progress=seen.append)
    assert all(p.poll() is not None for p in procs)  # none outlives the pool
    assert sorted(p.name for p in paths) == sorted(seen) == sorted(plotting.FIGURES)
    plotting.paper_figures(short_result, tmp_path / "here")
    pool_px, here_px = _pixels(tmp_path / "pool"), _pixels(tmp_path / "here")
    assert set(pool_px) == set(here_px) == set(plotting.FIGURES)
    for name in here_px:
        assert np.array_equal(pool_px[name], here_px[name]), f"{name}: pixels differ"


def test_a_worker_error_is_raised_and_the_pool_stops(tmp_path):
    with pytest.raises(FJRobotsError, match="writing the figures failed: AttributeError"):
        with FigurePool(1) as pool:
            procs = [pool._proc]
            pool.write(object(), tmp_path)  # not a result: the worker cannot draw it
    assert all(p.poll() is not None for p in procs)


def test_workers_are_stopped_when_the_caller_fails(tmp_path):
    with pytest.raises(RuntimeError, match="the run failed"):
        with FigurePool(2) as pool:
            procs = [pool._proc]
            raise RuntimeError("the run failed")
    assert all(p.poll() is not None for p in procs)


def test_bad_worker_count():
    from fjrobots.exceptions import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="workers must be 1 to 2, got 3"):
        FigurePool(3)
    with pytest.raises(InvalidParameterError, match="workers must be 1 to 2, got 0"):
        FigurePool(0)


def test_workers_write_the_estimates_figure_of_an_adaptive_run(short_result, tmp_path):
    import dataclasses

    from fjrobots.simulation.result import SampledResult, SimulationResult

    n_rows, n = short_result.q.shape
    fields = {f.name: getattr(short_result, f.name) for f in dataclasses.fields(SimulationResult)}
    inertial = np.tile([1.0, 0.1, 0.0, 0.0, 0.01, 0.0, 0.01, 0.0, 0.0, 0.01], (n_rows, 1))
    adaptive = SampledResult(**fields, controller="dsc-adaptive",
                             estimates={"inertial": inertial,
                                        "Km": np.ones((n_rows, n))})  # fmt: skip
    with FigurePool(2) as pool:
        names = {p.name for p in pool.write(adaptive, tmp_path)}
    assert names == {*plotting.FIGURES, plotting.ESTIMATES_FIGURE}


def test_the_worker_does_not_import_from_the_current_directory(short_result, tmp_path,
                                                             monkeypatch):
    """A ``fjrobots`` folder where the command runs is not what the worker imports (``python
    -m`` would put the current directory first on its path)."""
    fake = tmp_path / "cwd" / "fjrobots"
    fake.mkdir(parents=True)
    marker = tmp_path / "imported"
    (fake / "__init__.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    monkeypatch.chdir(fake.parent)
    with FigurePool(1) as pool:
        paths = pool.write(short_result, tmp_path / "out")
    assert sorted(p.name for p in paths) == sorted(plotting.FIGURES)
    assert not marker.exists()


def test_frames_built_beforehand_give_the_same_figures(short_result, tmp_path):
    """Told the robot first (``prepare``), the worker builds the frames while it waits: the
    figures are the in-process ones, pixel for pixel; frames for other joints are not used."""
    from fjrobots.viz.plotting import FigureFrames, RunLabels

    lab = RunLabels.of(short_result)
    with FigurePool(2) as pool:
        pool._send(("frames", lab))
        pool.write(short_result, tmp_path / "pool")
    frames = FigureFrames(lab)
    frames.build(plotting.FIGURES)
    plotting.paper_figures(short_result, tmp_path / "framed", frames=frames)
    assert not frames._figs or set(frames._figs) == {"fig2_motor_velocity.png"}  # all taken
    other = FigureFrames(RunLabels(tuple(f"j{i}" for i in range(lab.n)), lab.joint_kinds))
    other.build(["fig4_tracking.png"])
    assert other.take("fig4_tracking.png", short_result) is None  # built for other names
    plotting.paper_figures(short_result, tmp_path / "here")
    here = _pixels(tmp_path / "here")
    for folder in ("pool", "framed"):
        px = _pixels(tmp_path / folder)
        assert set(px) == set(here) == set(plotting.FIGURES)
        for name in here:
            assert np.array_equal(px[name], here[name]), f"{folder}/{name}: pixels differ"


def test_the_inbox_reads_whole_messages_and_sees_one_waiting():
    """The worker's inbox: nothing waiting on an empty pipe; a message (length, then pickle,
    written in pieces) is seen waiting and read whole; the closed pipe ends it (EOFError)."""
    import os
    import threading

    from fjrobots.viz.figure_pool import _HEADER, _Inbox

    r, w = os.pipe()
    inbox = _Inbox(r)
    assert not inbox.waiting()
    import pickle

    big = ("draw", np.arange(300_000.0))  # larger than a pipe's buffer: read in pieces
    data = pickle.dumps(big)
    writer = threading.Thread(target=lambda: (os.write(w, _HEADER.pack(len(data))),
                                              [os.write(w, data[i:i + 4096])
                                               for i in range(0, len(data), 4096)]))
    writer.start()
    got = inbox.get()
    writer.join()
    assert got[0] == "draw" and np.array_equal(got[1], big[1])
    os.write(w, _HEADER.pack(10) + pickle.dumps(7)[:3])  # a torn message, then the end
    assert inbox.waiting()
    os.close(w)
    with pytest.raises(EOFError):
        inbox.get()
    os.close(r)
