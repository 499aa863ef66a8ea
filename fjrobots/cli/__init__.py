"""Command line: ``fjrobots paper`` and friends.

User errors (bad file, bad parameter, diverging run) print one line ``fjrobots: error: ...``
and exit with status 2; no traceback. ``--traceback`` shows the traceback.

Every subcommand takes ``--quiet`` (no progress, no tables; warnings and errors only) and
``--verbose`` (each phase's time on stderr), added here once. Progress bars are drawn only
when stderr is a terminal: a log gets none of their carriage-return updates.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from fjrobots._io import atomic_write_text
from fjrobots.exceptions import FJRobotsError, first_line

__all__ = ["DEFAULT_T_FINAL", "main", "phase", "progress_wanted", "step_bar", "write_json"]

#: Horizon of a run from the command line when --t-final is not given [s].
DEFAULT_T_FINAL = 10.0

#: Sub-command modules: each has ``register(subparsers)`` that adds its parser and sets
#: ``func`` (a callable taking the parsed namespace, returning an exit code).
_COMMAND_MODULES = (
    "fjrobots.cli.paper",
    "fjrobots.cli.simulate",
    "fjrobots.cli.inspect",
    "fjrobots.cli.play",
    "fjrobots.cli.figures",
    "fjrobots.cli.compare",
    "fjrobots.cli.sweep",
    "fjrobots.cli.gains",
    "fjrobots.cli.tune",
)

def floats(text: str) -> list[float] | float:
    """Parse ``0.5`` or ``0.5,0.4,0.3`` (for per-joint options)."""
    parts = [p for p in text.replace(" ", "").split(",") if p]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a number or a comma-separated list of numbers"
        ) from None
    if not vals:
        raise argparse.ArgumentTypeError("expected a number or a comma-separated list")
    return vals[0] if len(vals) == 1 else vals


def write_json(path: str | os.PathLike, obj) -> Path:
    """Write JSON atomically (temporary file + rename)."""
    return atomic_write_text(path, json.dumps(obj, indent=2) + "\n")


def add_common_options(p: argparse.ArgumentParser) -> None:
    """``--quiet`` and ``--verbose``, on every subcommand."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true",
                   help="no progress and no tables: only warnings and errors")
    g.add_argument("-v", "--verbose", action="store_true",
                   help="also print each phase's time (simulation, figures, page) "
                        "on stderr")  # fmt: skip


def progress_wanted(args: argparse.Namespace) -> bool:
    """Draw progress: not --quiet and stderr is a terminal."""
    return not getattr(args, "quiet", False) and sys.stderr.isatty()


@contextlib.contextmanager
def phase(args: argparse.Namespace, name: str) -> Iterator[None]:
    """Time a phase of a command; with --verbose print it on stderr."""
    t0, c0 = time.perf_counter(), time.process_time()
    yield
    if getattr(args, "verbose", False):
        print(f"fjrobots: {name}: {time.perf_counter() - t0:.2f} s "
              f"(cpu {time.process_time() - c0:.2f} s)", file=sys.stderr)


@contextlib.contextmanager
def figure_pool(wanted: bool):
    """A :class:`~fjrobots.viz.figure_pool.FigurePool` started now (its worker imports
    matplotlib while the command simulates), stopped at the end; ``None`` when no figures
    are wanted or this process has a single core (the figures are then drawn in-process)."""
    if not wanted:
        yield None
        return
    from fjrobots._process import available_cores
    from fjrobots.viz.figure_pool import FigurePool

    if available_cores() < 2:
        yield None
        return
    with FigurePool() as pool:
        yield pool


def step_bar(args: argparse.Namespace, total: int, desc: str):
    """A progress bar over ``total`` steps (figures, the page, runs), or a silent stand-in
    when progress is not wanted (see :func:`progress_wanted`). ``bar.set_description`` names
    the step under way; ``bar.update()`` counts one done."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="step", leave=False,
                disable=not progress_wanted(args),
                bar_format="{desc}: {n}/{total} [{elapsed}]")  # fmt: skip


class _LineHandler(logging.StreamHandler):
    """``fjrobots: message`` on stderr; a record with ``extra={"end": ""}`` leaves its line
    open and the next one with ``extra={"continued": True}`` completes it ("compiling ...
    done in 9.8 s" as one line, in a log as on a terminal)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            head = "" if getattr(record, "continued", False) else "fjrobots: "
            self.stream.write(head + record.getMessage() + getattr(record, "end", "\n"))
            self.flush()
        except Exception:  # noqa: BLE001 - logging must not end the command
            self.handleError(record)


@contextlib.contextmanager
def configure_logging(args: argparse.Namespace) -> Iterator[None]:
    """The library's ``logging.getLogger("fjrobots")`` notes (e.g. the one-time kernel
    compilation) on stderr while the command runs: info by default, none with --quiet, debug
    with --verbose. The logger is as it was afterwards (``main`` may be called from Python)."""
    log = logging.getLogger("fjrobots")
    saved = log.level, log.propagate
    handler = _LineHandler(sys.stderr)
    log.addHandler(handler)
    log.propagate = False
    quiet, verbose = getattr(args, "quiet", False), getattr(args, "verbose", False)
    log.setLevel(logging.WARNING if quiet else logging.DEBUG if verbose else logging.INFO)
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(saved[0])
        log.propagate = saved[1]


class _Parser(argparse.ArgumentParser):
    """argparse with "did you mean" on a mistyped subcommand, option or choice (difflib), for
    the parser and every subparser (argparse makes them of the parser's class). ``argv``:
    the command line being parsed (set by :func:`main`), where unknown options are looked
    up against the options of its subcommand."""

    argv: tuple[str, ...] = ()

    def error(self, message: str):
        import difflib
        import re

        words, pool = [], []
        choice = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
        if choice:
            words, pool = [choice[1]], re.findall(r"'([^']*)'", choice[2])
        elif message.startswith("unrecognized arguments: "):
            words = [w.split("=")[0] for w in self.argv if w.startswith("--")]
            pool = [o for p in self._command_parsers() for a in p._actions
                    for o in a.option_strings]  # fmt: skip
            words = [w for w in words if w not in pool]
        hints = [m for w in words for m in difflib.get_close_matches(w, pool, n=1, cutoff=0.6)]
        if hints:
            message += f"; did you mean {' or '.join(dict.fromkeys(hints))}?"
        # One line, like every other error (argparse would print the whole usage first).
        self.exit(2, f"fjrobots: error: {message} (see {self.prog} --help)\n")

    def _command_parsers(self) -> list[argparse.ArgumentParser]:
        """This parser and the subcommand's parser ``argv`` names."""
        subs = [a.choices for a in self._actions if isinstance(a.choices, dict)]
        chosen = [sub[w] for sub in subs for w in self.argv if w in sub]
        return [self, *chosen[:1]]


def build_parser() -> argparse.ArgumentParser:
    from importlib import import_module

    from fjrobots import __version__

    parser = _Parser(
        prog="fjrobots",
        description="Output-feedback dynamic surface control of flexible-joint robots.",
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"fjrobots {__version__}")
    parser.add_argument("--traceback", action="store_true",
                        help="show the traceback of an error instead of its one line")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMAND_MODULES:
        import_module(name).register(sub)
    for p in sub.choices.values():  # once here, for every subcommand
        add_common_options(p)
        p.allow_abbrev = False  # --rat is not --rate
    return parser


def _interrupt(signum, frame):
    raise KeyboardInterrupt


@contextlib.contextmanager
def _sigterm_unwinds() -> Iterator[None]:
    """SIGTERM unwinds a command like Ctrl-C: its workers are stopped, its half-written
    outputs removed, and it exits 130. (Only the main thread may set a handler; elsewhere,
    e.g. ``main`` called from a thread, SIGTERM keeps its default.)"""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


#: The errors of a full disk (or quota): one line that says so and what to do.
_DISK_FULL = (28, 122)  # ENOSPC, EDQUOT


def main(argv: list[str] | None = None) -> int:
    import warnings

    parser = build_parser()
    parser.argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    # A warning is one line too, like an error (no file and line of the library's code).
    warnings.formatwarning = lambda msg, *a, **k: f"fjrobots: warning: {msg}\n"
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        with configure_logging(args), _sigterm_unwinds():
            return int(func(args) or 0)
    except FJRobotsError as e:
        if args.traceback:
            raise
        print(f"fjrobots: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fjrobots: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - whatever escapes: one line, not a traceback
        if args.traceback:
            raise
        if isinstance(e, OSError) and e.errno in _DISK_FULL:
            where = f" while writing {e.filename}" if e.filename else ""
            print(f"fjrobots: error: no space left on the device{where}; "
                  "free some space, or write elsewhere (--out)", file=sys.stderr)  # fmt: skip
            return 2
        print(f"fjrobots: error: {type(e).__name__}: {first_line(e)} (--traceback shows the "
              "traceback)", file=sys.stderr)  # fmt: skip
        return 2


def run() -> None:
    """The ``fjrobots`` command: :func:`main`, then exit with its status."""
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    run()
