"""``fjrobots sweep [SCENARIO] -p NAME=VALUES ...``: a resumable parameter sweep to CSV."""

from __future__ import annotations

import argparse
import sys

from fjrobots.cli import progress_wanted
from fjrobots.options import MAX_RUNS

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a grid or random sample of sampled-loop scenarios into a CSV (resumable)",
        description="Run a grid (default) or a random sample (--random N) of scenarios through "
        "the sampled-data loop in worker processes, writing one CSV row of metrics per run as "
        "it finishes. Run the same command again to resume: finished rows are kept and not "
        "redone. Parameters: gains.FIELD (gains.tau = tau2 = tau3 = tau4), loop.OPTION "
        "(the sampled loop's options by the names of their flags: loop.rate, loop.controller, "
        "loop.payload...; loop.noise = both noise std), loop (sampled or ideal), "
        "robot.J|B|Km|F, scenario.t_final, scenario.observer. Values: 1,2,3 or LO:HI:N or "
        "LO:HI:Nlog; with --random "
        "also LO:HI or LO:HI:log.",
    )
    p.add_argument("scenario", nargs="?", default="paper", help="scenario (default %(default)s)")
    p.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUES",
        help="a swept parameter, e.g. gains.k1=100,130,160 (repeat the option)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter held fixed for every run, e.g. loop.rate=2000",
    )
    p.add_argument(
        "--random",
        type=int,
        default=0,
        metavar="N",
        help="N random parameter sets instead of the grid",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the random sample (%(default)s)")
    p.add_argument("--max-runs", type=int, default=MAX_RUNS, metavar="N",
                   help="refuse a grid or sample of more runs (default %(default)s)")
    p.add_argument("--t-final", type=float, default=4.0, help="horizon [s] (default %(default)g)")
    p.add_argument(
        "--settle",
        type=float,
        default=2.0,
        help="errors are measured after this time [s] (default %(default)g)",
    )
    from fjrobots.cli.paper import add_check_options

    add_check_options(p)
    p.add_argument("--workers", type=int, default=2, help="worker processes (default %(default)s)")
    p.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="run on a Dask distributed cluster: its scheduler address, e.g. tcp://HOST:8786 "
        "(needs pip install 'fjrobots[cluster]'); the CSV is written here, resumable as usual",
    )
    p.add_argument("--out", default="runs/sweep.csv", help="CSV file (default %(default)s)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fjrobots.exceptions import InvalidParameterError
    from fjrobots.studies.sweep import SweepSpec, parse_parameter, run_sweep

    if not args.param:
        raise InvalidParameterError("give at least one -p NAME=VALUES, e.g. -p gains.k1=100,130")
    fixed = {}
    for text in args.set:
        a = parse_parameter(text, args.max_runs)
        if a.values is None or len(a.values) != 1:
            raise InvalidParameterError(f"--set {text!r} must give exactly one value.")
        fixed[a.name] = a.values[0]
    spec = SweepSpec(
        scenario=args.scenario,
        t_final=args.t_final,
        settle=args.settle,
        axes=tuple(parse_parameter(t, args.max_runs) for t in args.param),
        fixed=fixed,
        random=args.random,
        seed=args.seed,
        max_runs=args.max_runs,
        options={k: v for k in ("force", "max_error") if (v := getattr(args, k)) is not None},
    )
    from fjrobots.simulation.presets import scenario_by_name

    scenario_by_name(spec.scenario, t_final=spec.t_final)  # a bad name fails before any run
    # SIGTERM unwinds like Ctrl-C (fjrobots.cli.main): the pool is shut down, its workers
    # terminated.
    counts = run_sweep(spec, args.out, workers=args.workers, progress=progress_wanted(args),
                       dask=args.dask)  # fmt: skip
    print(f"{args.out}: {counts['total']} runs, {counts['skipped']} already done, "
          f"{counts['ran']} run now, {counts['diverged']} diverged")  # fmt: skip
    if counts["diverged"]:  # results, not errors: the rows say when and which joint
        print(f"fjrobots: note: {counts['diverged']} of {counts['total']} runs diverged (status "
              f"'diverged' in {args.out}).", file=sys.stderr)  # fmt: skip
    return 0
