"""``fjrobots compare-controllers [SCENARIO]``: the DSC against its baselines, one table and
one figure, through the sampled-data loop."""

from __future__ import annotations

import argparse
import json

from fjrobots.cli import DEFAULT_T_FINAL, progress_wanted, write_json
from fjrobots.cli.options import (
    adaptation_from_args,
    add_adaptation_options,
    add_chain_options,
    add_loop_options,
    chain_from_args,
    loop_from_args,
    start_from_args,
)

__all__ = ["register"]

#: Scenario names accepted on the command line.
SCENARIOS = ("paper", "paper-analytic")


class _ControllersOption(argparse.Action):
    """``--controllers``, stored as given. Its help lists the registered controllers
    (:mod:`fjrobots.control.registry`) when it is printed: reading the registry imports them,
    and NumPy, which building the parser must not."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        setattr(namespace, self.dest, values)

    @property
    def help(self) -> str:
        from fjrobots.control.registry import controllers

        entries = controllers()
        quick = ",".join(k for k, e in entries.items() if not e.slow)
        slow = ",".join(k for k, e in entries.items() if e.slow)
        text = (f"comma-separated subset of {','.join(entries)}, or all (default: {quick}"
                + (f"; {slow} too when an adaptation flag is given: slow, several times "
                   "longer runs" if slow else "") + "). "
                + "; ".join(f"{k}: {e.summary}" for k, e in entries.items()))  # fmt: skip
        return text.replace("%", "%%")

    @help.setter
    def help(self, value) -> None:  # argparse sets it; the text is made when read
        pass


def register(sub) -> None:
    p = sub.add_parser(
        "compare-controllers",
        help="run the DSC and the baseline controllers on one scenario (sampled loop)",
        description="Run the output-feedback DSC and its baselines (see --controllers) on the "
        "same scenario through the sampled-data loop. Prints one table and writes "
        "compare.png and compare.json into --out.",
    )
    p.add_argument(
        "scenario",
        nargs="?",
        default="paper",
        help=f"scenario: {', '.join(SCENARIOS)}, a scenario .toml file, or a robot (URDF "
        "path or example-robot-data name) with default settings (default %(default)s)",
    )

    add_chain_options(p)
    p.add_argument("--t-final", type=float, default=DEFAULT_T_FINAL,
                   help="horizon [s] (default %(default)g)")
    from fjrobots.cli.paper import add_outcome_options

    add_outcome_options(p)
    p.add_argument("--controllers", default=None, action=_ControllersOption)
    p.add_argument(
        "--observer-start",
        choices=("zero", "measured", "exact"),
        default="zero",
        help="DSC observer start (default %(default)s, the paper preset)",
    )
    add_loop_options(p, controller=False)
    add_adaptation_options(p)
    p.add_argument("--out", default="runs/compare", help="output directory (runs/compare)")
    p.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    p.set_defaults(func=run)


def _controller_names(arg: str | None, *, adaptive: bool) -> tuple[str, ...]:
    """The controllers of ``--controllers`` (None: every registered one that is not slow, plus
    those that take the adaptation flags when they are given; ``all``: every registered one)."""
    from fjrobots.control.registry import controller_names, controllers

    if arg is None:
        quick = controller_names(slow=False)
        return quick + (tuple(k for k, e in controllers().items()
                              if adaptive and "adaptation" in e.options and k not in quick))
    if arg.strip() == "all":
        return controller_names()
    return tuple(c for c in arg.replace(" ", "").split(",") if c)


def run(args: argparse.Namespace) -> int:
    from fjrobots._io import check_output_dir, staged_dir
    from fjrobots.cli.paper import run_options
    from fjrobots.simulation.metrics import metric_windows
    from fjrobots.studies.compare_controllers import compare_controllers, format_comparison_table
    from fjrobots.viz.comparisons import comparison_figure

    names = _controller_names(args.controllers, adaptive=adaptation_from_args(args) is not None)
    out = check_output_dir(args.out, files=["compare.png", "compare.json"])
    sc = start_from_args(args, _scenario(args))
    opts = run_options(args)
    metric_windows(args.t_final, opts["settle"])  # a bad --settle fails before the runs
    loop = loop_from_args(args, sc.loop)
    from fjrobots.cli.paper import say_warning

    results, metrics = compare_controllers(sc, loop, names, progress=progress_wanted(args),
                                           report=say_warning, **opts)  # fmt: skip
    title = (f"{args.scenario}: {loop.rate:g} Hz, noise {loop.noise_q:g}/{loop.noise_qm:g} rad, "
             f"limit {loop.torque_limit}, payload {loop.mismatch.payload:g} kg")  # fmt: skip
    from fjrobots.options import as_record

    with staged_dir(out) as tmp:  # both files, or neither
        if results:
            comparison_figure(results, tmp / "compare.png", title=title)
        write_json(tmp / "compare.json", {"scenario": args.scenario, "metrics": metrics,
                                          "loop": json.loads(json.dumps(as_record(loop),
                                                                        default=str))})  # fmt: skip
    print(format_comparison_table(metrics, markdown=args.markdown, settle=opts["settle"]))
    print(f"wrote {out / 'compare.json'}" + (f" and {out / 'compare.png'}" if results else ""))
    return 0


def _scenario(args):
    from fjrobots.exceptions import ModelLoadError
    from fjrobots.simulation.presets import scenario_by_name  # loads Pinocchio, SciPy

    try:
        return scenario_by_name(args.scenario, t_final=args.t_final,
                                observer=args.observer_start, **chain_from_args(args))
    except ModelLoadError as e:
        if "lock=" not in str(e) and "tip=" not in str(e):
            raise
        raise ModelLoadError(
            f"{e} On the command line: --lock NAME=VALUE[,...], --tip LINK, --root LINK "
            "(e.g. fjrobots compare-controllers panda --lock panda_finger_joint1=0)."
        ) from None
