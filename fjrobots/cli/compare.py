"""``fjrobots compare-controllers [SCENARIO]``: the DSC against its baselines, one table and
one figure, through the sampled-data loop."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from fjrobots.cli import floats, write_json
from fjrobots.simulation.presets import scenario_by_name

__all__ = ["add_loop_options", "loop_from_args", "register"]

#: Scenario names accepted on the command line.
SCENARIOS = ("paper", "paper-analytic")


def add_loop_options(p: argparse.ArgumentParser) -> None:
    """The :class:`~fjrobots.simulation.sampled.RealisticLoop` options as command-line flags."""
    g = p.add_argument_group("sampled loop (all off by default, as in the paper)")
    g.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz] (1000)")
    g.add_argument("--noise-q", type=float, default=0.0, help="link encoder noise std [rad]")
    g.add_argument("--noise-qm", type=float, default=0.0, help="motor encoder noise std [rad]")
    g.add_argument("--counts", type=int, default=None, help="encoder counts per revolution")
    g.add_argument("--delay", type=int, default=0, help="measurement delay [samples]")
    g.add_argument(
        "--torque-limit",
        default=None,
        help="torque limit [N m]: one value, one per joint (a,b,c) or 'urdf'",
    )
    g.add_argument(
        "--payload",
        type=float,
        default=0.0,
        help="payload at the tip that the controller does not know [kg]",
    )
    g.add_argument(
        "--mass-scale",
        type=floats,
        default=1.0,
        help="true/nominal link mass factor, one value or one per joint",
    )
    g.add_argument("--km-scale", type=floats, default=1.0, help="true/nominal Km factor")
    g.add_argument("--seed", type=int, default=0, help="noise seed (0)")


def loop_from_args(args: argparse.Namespace):
    from fjrobots.model.mismatch import ModelMismatch
    from fjrobots.simulation.sampled import RealisticLoop

    lim = args.torque_limit
    if lim is not None and lim != "urdf":
        try:
            lim = floats(lim)
        except argparse.ArgumentTypeError as e:
            from fjrobots.exceptions import InvalidParameterError

            raise InvalidParameterError(f"--torque-limit: {e}; or give 'urdf'.") from None
    return RealisticLoop(
        rate=args.rate,
        noise_q=args.noise_q,
        noise_qm=args.noise_qm,
        counts_per_rev=args.counts,
        delay=args.delay,
        torque_limit=lim,
        mismatch=ModelMismatch(
            payload=args.payload, mass_scale=args.mass_scale, Km_scale=args.km_scale
        ),
        seed=args.seed,
    )


def register(sub) -> None:
    from fjrobots.simulation.controllers import CONTROLLERS

    p = sub.add_parser(
        "compare-controllers",
        help="run the DSC and the baseline controllers on one scenario (sampled loop)",
        description="Run the output-feedback DSC and its baselines ("
        + "; ".join(f"{k}: {v}" for k, v in CONTROLLERS.items())
        + ") on the same scenario through the sampled-data loop. Prints one table and writes "
        "compare.png and compare.json into --out.",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default="paper",
        help=f"scenario: {', '.join(SCENARIOS)}, a scenario .toml file, or a robot (URDF "
        "path or example-robot-data name) with default settings (default paper)",
    )
    from fjrobots.cli.simulate import add_chain_options

    add_chain_options(p)
    p.add_argument("--t-final", type=float, default=10.0, help="horizon [s] (default 10)")
    p.add_argument(
        "--settle",
        type=float,
        default=2.0,
        help="errors are measured after this time [s] (default 2)",
    )
    p.add_argument(
        "--controllers",
        default=",".join(CONTROLLERS),
        help=f"comma-separated subset of {','.join(CONTROLLERS)}",
    )
    p.add_argument(
        "--observer-start",
        choices=("zero", "measured", "exact"),
        default="zero",
        help="DSC observer start (default zero, the paper preset)",
    )
    add_loop_options(p)
    p.add_argument("--out", default="runs/compare", help="output directory (runs/compare)")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fjrobots.studies.compare_controllers import compare_controllers, format_comparison_table
    from fjrobots.viz.comparisons import comparison_figure

    names = tuple(c for c in args.controllers.replace(" ", "").split(",") if c)
    from fjrobots.exceptions import ModelLoadError

    try:
        sc = scenario_by_name(args.scenario, t_final=args.t_final, observer=args.observer_start,
                              lock=args.lock, root=args.root, tip=args.tip)  # fmt: skip
    except ModelLoadError as e:
        if "lock=" not in str(e) and "tip=" not in str(e):
            raise
        raise ModelLoadError(
            f"{e} On the command line: --lock NAME=VALUE[,...], --tip LINK, --root LINK "
            "(e.g. fjrobots compare-controllers panda --lock panda_finger_joint1=0)."
        ) from None
    from fjrobots.simulation.metrics import metric_windows

    metric_windows(args.t_final, args.settle)  # a bad --settle fails before the runs
    loop = loop_from_args(args)
    results, metrics = compare_controllers(sc, loop, names, settle=args.settle,
                                           progress=not args.quiet)  # fmt: skip
    out = Path(args.out)
    title = (f"{args.scenario}: {loop.rate:g} Hz, noise {loop.noise_q:g}/{loop.noise_qm:g} rad, "
             f"limit {loop.torque_limit}, payload {loop.mismatch.payload:g} kg")  # fmt: skip
    fig = comparison_figure(results, out / "compare.png", title=title)
    loop_meta = json.loads(json.dumps(results[names[0]].metadata["loop"], default=str))
    write_json(
        out / "compare.json", {"scenario": args.scenario, "metrics": metrics, "loop": loop_meta}
    )
    print(format_comparison_table(metrics, markdown=args.markdown))
    print(f"wrote {fig} and {out / 'compare.json'}")
    bad = {c: r for c, r in results.items() if not r.success}
    if bad:
        what = "; ".join(f"{c} {r.status} at t = {r.t[-1]:.4g} s"
                         + (f" (joint {r.divergence['joint']!r})"
                            if r.divergence and r.divergence.get("joint") else "")
                         for c, r in bad.items())  # fmt: skip
        print(f"fjrobots: error: {len(bad)} of {len(results)} controllers did not finish: "
              f"{what}. Their rows and compare.json say so (written for diagnosis).",
              file=sys.stderr)  # fmt: skip
        return 2
    return 0
