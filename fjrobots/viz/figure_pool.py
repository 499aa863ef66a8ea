"""Figures drawn in worker processes, in parallel with the rest of a command.

Drawing the six paper figures is matplotlib's Python code, one core's work, and costs several
times the simulation. A :class:`FigurePool` starts its workers first, so each imports
matplotlib and warms its text rendering while the caller simulates; given the result, the
workers share the figures (each writes whole figures, the same files
:func:`fjrobots.viz.plotting.paper_figures` writes, pixel for pixel) while the caller goes on
with its own work (the playback page) and collects them at the end.

Told the run's joints beforehand (:meth:`FigurePool.prepare`, from the robot, before the run
starts), the worker also builds the figures' frames (Axes, ticks, texts, legends:
:class:`~fjrobots.viz.plotting.FigureFrames`) while it waits, so that what is left once the
result arrives is the data and the drawing. It stops building as soon as the result comes:
a frame not yet built is built with its figure.

A worker is a fresh interpreter running this module (as ``python -m fjrobots.viz.figure_pool``
would, but without the current directory on its path), not a ``multiprocessing`` child:
nothing of the caller's state (Pinocchio, numba, threads) is copied, and the caller's
``__main__`` is not imported again (``spawn`` would run a script without a main guard once
more per worker). Messages and replies are pickles on the worker's stdin and stdout, a
private pipe between the two processes; a message is preceded by its length, so that the
worker can tell, without reading it, that one is waiting.
"""

from __future__ import annotations

import io
import os
import pickle
import select
import struct
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

__all__ = ["FigurePool", "PendingFigures", "available_cores"]

#: The paper figures per worker: Figs 1 and 2 share a grid (Fig 2 redraws Fig 1's), and the
#: two groups cost about the same. The last group also draws the task-space and parameter
#: estimates figures of runs that have them.
GROUPS = (
    ("fig1_link_velocity.png", "fig2_motor_velocity.png", "fig4_tracking.png"),
    ("fig3_observation_errors.png", "fig5_tracking_errors.png", "fig6_torque.png"),
)

#: The frames a worker builds while it waits, in this order (the groups' figures taken in
#: turn, so that both drawers gain if the result comes early; Fig 2 redraws Fig 1's frame).
FRAME_ORDER = ("fig1_link_velocity.png", "fig3_observation_errors.png", "fig4_tracking.png",
               "fig5_tracking_errors.png", "fig6_torque.png")  # fmt: skip

_HEADER = struct.Struct("<Q")  # a message's length in bytes, before it

#: The worker's command line: this module as ``__main__``, without the current directory on
#: ``sys.path`` (``python -m`` would put it first, so a ``fjrobots`` folder, or any module,
#: where the command is run would be imported instead of the caller's own; Python 3.11's
#: ``-P`` does the same).
_WORKER_MAIN = ("import sys\n"
                "if not getattr(sys.flags, 'safe_path', False): del sys.path[0]\n"
                "import runpy\n"
                "runpy.run_module('fjrobots.viz.figure_pool', run_name='__main__')")  # fmt: skip


def available_cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class FigurePool:
    """A worker process that writes a run's figures (a context manager).

    Args:
        workers: Processes that draw at the same time: 1, or 2 (the default where this
            process has two cores and ``os.fork``): the worker forks a second drawer once it
            holds the result, so matplotlib is imported, and the result unpickled, once.
    """

    def __init__(self, workers: int | None = None) -> None:
        import fjrobots

        forks = hasattr(os, "fork") and sys.platform == "linux"  # fork-safe with matplotlib
        n = (2 if forks and available_cores() >= 2 else 1) if workers is None else int(workers)
        if not 1 <= n <= len(GROUPS):
            from fjrobots.exceptions import InvalidParameterError

            raise InvalidParameterError(f"workers must be 1 to {len(GROUPS)}, got {workers}.")
        self.workers = n if forks else 1
        env = dict(os.environ)
        root = str(Path(fjrobots.__file__).resolve().parent.parent)
        if root not in _installed_paths():  # a checkout: the worker imports this very fjrobots
            env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        self._proc = subprocess.Popen([sys.executable, "-c", _WORKER_MAIN],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      env=env)  # fmt: skip

    def prepare(self, robot) -> None:
        """Say which robot the run is of (a
        :class:`~fjrobots.model.plant.FlexibleJointRobot`): the
        worker builds the figures' frames for its joints while it waits for the result."""
        from fjrobots.viz.plotting import RunLabels

        self._send(("frames", RunLabels.of_robot(robot)))

    def submit(self, result, out_dir: str | os.PathLike) -> PendingFigures:
        """Start writing the figures :func:`~fjrobots.viz.plotting.paper_figures`,
        :func:`~fjrobots.viz.plotting.task_space_figures` and
        :func:`~fjrobots.viz.plotting.estimates_figures` would write into ``out_dir``;
        return at once (:meth:`PendingFigures.wait` collects them)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        self._send(("draw", result, str(out), self.workers))
        return PendingFigures(self._proc)

    def _send(self, message) -> None:
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        self._proc.stdin.write(_HEADER.pack(len(data)) + data)
        self._proc.stdin.flush()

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
            self._proc.kill()  # (a forked drawer sees its parent die: see _serve)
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


def _draw(result, out_dir: str, names: tuple[str, ...], extras: bool,
          frames=None) -> tuple[str, object]:  # fmt: skip
    """("ok", paths) or ("error", message): the figures ``names`` of ``result`` (from
    ``frames``, the :class:`~fjrobots.viz.plotting.FigureFrames` built so far, if any), and
    with ``extras`` the task-space and estimates figures."""
    from fjrobots.viz import plotting

    try:
        paths = plotting.paper_figures(result, out_dir, only=names, frames=frames)
        if extras:
            paths += plotting.task_space_figures(result, out_dir)
            paths += plotting.estimates_figures(result, out_dir)
    except Exception as e:  # sent to the caller, which raises it
        return "error", f"{type(e).__name__}: {e}"
    return "ok", [str(p) for p in paths]


def _draw_all(result, out_dir: str, workers: int, frames=None) -> tuple[str, object]:
    """Every figure, the groups of :data:`GROUPS` shared by ``workers`` processes: this one
    and ``workers - 1`` forks of it (each writes its reply into a pipe, then ends), each from
    the ``frames`` built so far."""
    jobs = [tuple(name for g in GROUPS[i::workers] for name in g) for i in range(workers)]
    forks = []
    for names in jobs[1:]:
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the fork: draw, reply, end (a fork ends with os._exit, not exit)
            from fjrobots._process import die_with_parent

            die_with_parent()  # killed with the worker (when its caller stops it)
            os.close(r)
            with os.fdopen(w, "wb") as pipe:
                pickle.dump(_draw(result, out_dir, names, False, frames), pipe)
            os._exit(0)
        os.close(w)
        forks.append((pid, r))
    replies = [_draw(result, out_dir, jobs[0], True, frames)]
    for pid, r in forks:
        with os.fdopen(r, "rb") as pipe:
            try:
                replies.append(pickle.load(pipe))
            except EOFError:
                replies.append(("error", "a forked figure worker ended without a reply"))
        os.waitpid(pid, 0)
    if errors := [v for status, v in replies if status != "ok"]:
        return "error", errors[0]
    return "ok", [p for _, paths in replies for p in paths]


class _Inbox:
    """The caller's messages on a file descriptor, each a length and a pickle, read with
    ``os.read`` (no buffer in this process: :meth:`waiting` sees what the pipe holds)."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def waiting(self) -> bool:
        """Whether a message (or the end of the stream) can be read without waiting; False
        where pipes cannot be polled (Windows: the frames are then all built first)."""
        try:
            return bool(select.select([self.fd], [], [], 0)[0])
        except (OSError, ValueError):
            return False

    def get(self):
        """The next message; EOFError when the caller has closed the pipe."""
        (size,) = _HEADER.unpack(self._read(_HEADER.size))
        return pickle.loads(self._read(size))

    def _read(self, size: int) -> bytes:
        parts, left = [], size
        while left:
            chunk = os.read(self.fd, min(left, 1 << 20))
            if not chunk:
                raise EOFError
            parts.append(chunk)
            left -= len(chunk)
        return b"".join(parts)


def _serve() -> None:
    """The worker: build frames and draw jobs as the caller's messages ask, reply on stdout,
    until stdin closes."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # ^C is the caller's to handle: it stops us
    replies = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything printed goes to stderr, not into the replies
    inbox = _Inbox(sys.stdin.fileno())
    from fjrobots.viz import plotting  # matplotlib itself is imported with the first figure

    if not inbox.waiting():  # no frames to build yet: warm the text rendering instead
        _warm_up()
    frames = None
    while True:
        try:
            message = inbox.get()
        except EOFError:  # the caller is done
            return
        if message[0] == "frames":
            frames = plotting.FigureFrames(message[1])
            frames.build(FRAME_ORDER, stop=inbox.waiting)
            continue
        _, result, out_dir, workers = message
        pickle.dump(_draw_all(result, out_dir, workers, frames), replies)
        replies.flush()
        frames = None


if __name__ == "__main__":
    _serve()
