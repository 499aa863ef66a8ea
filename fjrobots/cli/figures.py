"""``fjrobots plot`` and ``fjrobots compare``: figures from saved runs."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "plot",
        help="redraw the figures of a saved run (result.npz)",
        description="Redraw the paper's figures (Figs 1-5 and the torque) from RESULT.npz.",
    )
    p.add_argument("result", metavar="RESULT.npz", help="a result written by fjrobots")
    p.add_argument("--out", default=None, help="output directory (default: beside RESULT.npz)")
    p.set_defaults(func=run_plot)

    c = sub.add_parser(
        "compare",
        help="overlay two saved runs and plot their difference",
        description="Overlay runs A and B (e.g. the pinocchio and the analytic backend): "
        "q, u and the observer estimates x̂2, x̂4, with |B - A| on a log scale. Prints the "
        "maximum differences.",
    )
    c.add_argument("a", metavar="A.npz")
    c.add_argument("b", metavar="B.npz")
    c.add_argument("--out", default="runs/compare", help="output directory (default runs/compare)")
    c.set_defaults(func=run_compare)


def _writing(out, fn, *args):
    """Run a figure writer into a temporary folder beside ``out``, moved in when every figure
    is written (:func:`fjrobots._io.staged_dir`); an unwritable --out is one clear error."""
    from fjrobots._io import staged_dir
    from fjrobots.exceptions import InvalidParameterError

    try:
        with staged_dir(out) as tmp:
            paths = fn(*args, tmp)
    except OSError as e:
        raise InvalidParameterError(f"Cannot write the figures into {out}: {e.strerror or e}. "
                                    "Choose a writable --out.") from e  # fmt: skip
    return [Path(out) / Path(p).name for p in paths]


def run_plot(args: argparse.Namespace) -> int:
    from fjrobots._io import check_output_dir
    from fjrobots.simulation.result import SimulationResult
    from fjrobots.viz.plotting import estimates_figures, paper_figures, task_space_figures

    out = check_output_dir(Path(args.out) if args.out else Path(args.result).parent,
                           files=["*.png"])  # fmt: skip
    result = SimulationResult.load(args.result)
    paths = _writing(out, lambda r, d: [*paper_figures(r, d), *task_space_figures(r, d),
                                        *estimates_figures(r, d)], result)  # fmt: skip
    print(f"wrote {len(paths)} figures into {out}/")
    return 0


def _labels(pa: str, a, pb: str, b) -> tuple[str, str]:
    """Name the runs by backend if they differ, else by folder, else A / B."""
    ba, bb = a.metadata.get("backend"), b.metadata.get("backend")
    if ba and bb and ba != bb:
        return ba, bb
    da, db = Path(pa).resolve().parent.name, Path(pb).resolve().parent.name
    if da != db:
        return da, db
    return "A", "B"


def run_compare(args: argparse.Namespace) -> int:
    from fjrobots._io import check_output_dir
    from fjrobots.simulation.result import SimulationResult
    from fjrobots.studies.compare import compare_runs, format_differences
    from fjrobots.viz.comparisons import compare_figures

    check_output_dir(args.out, files=["*.png"])
    a, b = SimulationResult.load(args.a), SimulationResult.load(args.b)
    la, lb = _labels(args.a, a, args.b, b)
    d = compare_runs(a, b, labels=(la, lb))
    print(format_differences(d))
    paths = _writing(args.out, compare_figures, d)
    print(f"wrote {len(paths)} figures into {args.out}/")
    return 0
