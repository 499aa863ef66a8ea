"""Figures drawn in a worker process, in parallel with the rest of a command.

Drawing the six paper figures is matplotlib's Python code, one core's work, and costs several
times the simulation. A :class:`FigurePool` starts its worker first, so that it imports
matplotlib and warms its text rendering while the caller simulates; given the result, the
worker writes the figures (the same files :func:`fjrobots.viz.plotting.paper_figures`,
``task_space_figures`` and ``estimates_figures`` write, pixel for pixel) while the caller goes
on with its own work (the playback page) and collects them at the end. Where a second core
is free, ``fjrobots paper`` then takes about 0.7x the time it takes with the figures drawn
in-process (benchmarks/README.md, "What the speed measures buy").

A worker is a fresh interpreter running this module (as ``python -m fjrobots.viz.figure_pool``
would, but without the current directory on its path), not a ``multiprocessing`` child:
nothing of the caller's state (Pinocchio, numba, threads) is copied, and the caller's
``__main__`` is not imported again (``spawn`` would run a script without a main guard once
more per worker). Requests and replies are pickles on the worker's stdin and stdout, a private
pipe between the two processes; the worker ends when its stdin closes.
"""

from __future__ import annotations

import io
import os
import pickle
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

__all__ = ["FigurePool", "PendingFigures"]

#: The worker's command line: this module as ``__main__``, without the current directory on
#: ``sys.path`` (``python -m`` would put it first, so a ``fjrobots`` folder, or any module,
#: where the command is run would be imported instead of the caller's own; Python 3.11's
#: ``-P`` does the same).
_WORKER_MAIN = ("import sys\n"
                "if not getattr(sys.flags, 'safe_path', False): del sys.path[0]\n"
                "import runpy\n"
                "runpy.run_module('fjrobots.viz.figure_pool', run_name='__main__')")  # fmt: skip


class FigurePool:
    """A worker process that writes a run's figures (a context manager)."""

    def __init__(self) -> None:
        import fjrobots

        env = dict(os.environ)
        root = str(Path(fjrobots.__file__).resolve().parent.parent)
        if root not in _installed_paths():  # a checkout: the worker imports this very fjrobots
            env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        self._proc = subprocess.Popen([sys.executable, "-c", _WORKER_MAIN],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      env=env)  # fmt: skip

    def submit(self, result, out_dir: str | os.PathLike) -> PendingFigures:
        """Start writing the figures :func:`~fjrobots.viz.plotting.paper_figures`,
        :func:`~fjrobots.viz.plotting.task_space_figures` and
        :func:`~fjrobots.viz.plotting.estimates_figures` would write into ``out_dir``;
        return at once (:meth:`PendingFigures.wait` collects them)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        pickle.dump((result, str(out)), self._proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
        self._proc.stdin.flush()
        return PendingFigures(self._proc)

    def write(self, result, out_dir: str | os.PathLike, *,
              progress: Callable[[str], None] | None = None) -> list[Path]:  # fmt: skip
        """:meth:`submit`, then wait for the figures; return their paths."""
        return self.submit(result, out_dir).wait(progress)

    def close(self) -> None:
        """Stop the worker: it ends when its stdin closes; one still drawing is killed."""
        proc = self._proc
        if proc.stdin and not proc.stdin.closed:
            proc.stdin.close()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stdout.close()

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is not None:  # an error or ^C in the caller: nothing more to draw
            self._proc.kill()
        self.close()


class PendingFigures:
    """Figures being written by a :class:`FigurePool`'s worker."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self._proc = proc

    def wait(self, progress: Callable[[str], None] | None = None) -> list[Path]:
        """The figures' paths, once all are written; ``progress(name)`` is called for each.
        A worker's error is raised here as a :class:`~fjrobots.exceptions.FJRobotsError`."""
        from fjrobots.exceptions import FJRobotsError

        try:
            status, value = pickle.load(self._proc.stdout)
        except (EOFError, pickle.UnpicklingError):
            raise FJRobotsError(
                f"the figure worker ended without the figures (exit status "
                f"{self._proc.poll()}); see its message above.") from None  # fmt: skip
        if status != "ok":
            raise FJRobotsError(f"writing the figures failed: {value}")
        paths = [Path(p) for p in value]
        for p in paths:
            if progress is not None:
                progress(p.name)
        return paths


def _installed_paths() -> set[str]:
    """Where installed packages live (put on PYTHONPATH, they would shadow the standard
    library)."""
    import sysconfig

    paths = sysconfig.get_paths()
    return {str(Path(paths[k]).resolve()) for k in ("purelib", "platlib")}


def _warm_up() -> None:
    """Import matplotlib and draw a small figure with text: the first figure of a process
    otherwise pays for the font loading and the text layout caches."""
    from fjrobots.viz import plotting

    fig = plotting.new_figure(figsize=(2, 1))
    ax = fig.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0])
    ax.set_title("warm-up", fontsize=9, loc="left")
    ax.set_xlabel("time [s]")
    fig.savefig(io.BytesIO(), format="png")


def _draw(result, out_dir: str) -> tuple[str, object]:
    """("ok", paths) or ("error", message): every figure of ``result`` into ``out_dir``."""
    from fjrobots.viz import plotting

    try:
        paths = plotting.paper_figures(result, out_dir)
        paths += plotting.task_space_figures(result, out_dir)
        paths += plotting.estimates_figures(result, out_dir)
    except Exception as e:  # sent to the caller, which raises it
        return "error", f"{type(e).__name__}: {e}"
    return "ok", [str(p) for p in paths]


def _serve() -> None:
    """The worker: warm up, then draw each request of stdin and reply on stdout, until stdin
    closes (or holds a torn request)."""
    import signal

    from fjrobots._process import die_with_parent

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # ^C is the caller's to handle: it stops us
    die_with_parent(signal.SIGKILL)  # and a killed caller kills us (no reply to a dead pipe)
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed goes to stderr, not into the replies
    _warm_up()
    while True:
        try:
            result, out_dir = pickle.load(sys.stdin.buffer)
        except (EOFError, pickle.UnpicklingError):  # the caller is done
            return
        try:
            pickle.dump(_draw(result, out_dir), replies)
            replies.flush()
        except BrokenPipeError:  # the caller is gone: nobody to tell
            os._exit(0)


if __name__ == "__main__":
    _serve()
