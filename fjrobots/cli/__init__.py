"""Command line: ``fjrobots paper`` and friends.

User errors (bad file, bad parameter, diverging run) print one line ``fjrobots: error: ...``
and exit with status 2; no traceback. ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path

from fjrobots._io import atomic_write_text
from fjrobots.exceptions import FJRobotsError

__all__ = ["main", "write_json"]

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


def build_parser() -> argparse.ArgumentParser:
    from importlib import import_module

    from fjrobots import __version__

    parser = argparse.ArgumentParser(
        prog="fjrobots",
        description="Output-feedback dynamic surface control of flexible-joint robots.",
    )
    parser.add_argument("--version", action="version", version=f"fjrobots {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in _COMMAND_MODULES:
        import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return int(func(args) or 0)
    except FJRobotsError as e:
        if args.debug:
            raise
        print(f"fjrobots: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fjrobots: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
