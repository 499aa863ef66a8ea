"""``fjrobots compare-controllers [SCENARIO]``: the DSC against its baselines, one table and
one figure, through the sampled-data loop."""

from __future__ import annotations

import argparse
import json
import sys

from fjrobots.cli import floats, progress_wanted, write_json

__all__ = ["add_loop_options", "loop_from_args", "loop_options_given", "register"]

#: Scenario names accepted on the command line.
SCENARIOS = ("paper", "paper-analytic")


#: The loop flags and their defaults (those of RealisticLoop, the paper's assumptions). The
#: parser's defaults are None so that :func:`loop_options_given` can tell a given flag.
_LOOP_DEFAULTS = {"rate": 1000.0, "noise_q": 0.0, "noise_qm": 0.0, "counts": None, "delay": 0,
                  "torque_limit": None, "torque_rate_limit": None, "soft_start": 0.0,
                  "payload": 0.0, "mass_scale": 1.0, "km_scale": 1.0, "seed": 0}  # fmt: skip


def add_loop_options(p: argparse.ArgumentParser) -> None:
    """The :class:`~fjrobots.simulation.sampled.RealisticLoop` options as command-line flags."""
    g = p.add_argument_group("sampled loop (all off by default, as in the paper)")
    g.add_argument("--rate", type=float, default=None, help="control rate [Hz] (1000)")
    g.add_argument("--noise-q", type=float, default=None, help="link encoder noise std [rad]")
    g.add_argument("--noise-qm", type=float, default=None, help="motor encoder noise std [rad]")
    g.add_argument("--counts", type=int, default=None, help="encoder counts per revolution")
    g.add_argument("--delay", type=int, default=None, help="measurement delay [samples]")
    g.add_argument(
        "--torque-limit",
        default=None,
        help="torque limit [N m]: one value, one per joint (a,b,c) or 'urdf'",
    )
    g.add_argument("--torque-rate-limit", type=floats, default=None,
                   help="torque rate limit [N m/s], one value or one per joint")  # fmt: skip
    g.add_argument("--soft-start", type=float, default=None, metavar="SECONDS",
                   help="start from the first measurement and blend into q_d over SECONDS "
                   "(0: the scenario's start)")  # fmt: skip
    g.add_argument(
        "--payload",
        type=float,
        default=None,
        help="payload at the tip that the controller does not know [kg]",
    )
    g.add_argument(
        "--mass-scale",
        type=floats,
        default=None,
        help="true/nominal link mass factor, one value or one per joint",
    )
    g.add_argument("--km-scale", type=floats, default=None, help="true/nominal Km factor")
    g.add_argument("--seed", type=int, default=None, help="noise seed (0)")


def loop_options_given(args: argparse.Namespace) -> list[str]:
    """The loop flags given on the command line, as ``--name``."""
    return [f"--{k.replace('_', '-')}" for k in _LOOP_DEFAULTS if getattr(args, k) is not None]


def loop_from_args(args: argparse.Namespace, base=None):
    """The :class:`~fjrobots.simulation.sampled.RealisticLoop` of the flags; a flag not given
    keeps ``base``'s value (default: the paper's loop)."""
    import dataclasses

    from fjrobots.simulation.sampled import RealisticLoop

    base = RealisticLoop() if base is None else base
    mm = base.mismatch

    def get(key, current):
        v = getattr(args, key)
        return current if v is None else v

    lim = args.torque_limit
    if lim is not None and lim != "urdf":
        try:
            lim = floats(lim)
        except argparse.ArgumentTypeError as e:
            from fjrobots.exceptions import InvalidParameterError

            raise InvalidParameterError(f"--torque-limit: {e}; or give 'urdf'.") from None
    return base.replace(
        rate=get("rate", base.rate),
        noise_q=get("noise_q", base.noise_q),
        noise_qm=get("noise_qm", base.noise_qm),
        counts_per_rev=get("counts", base.counts_per_rev),
        delay=get("delay", base.delay),
        torque_limit=base.torque_limit if lim is None else lim,
        torque_rate_limit=get("torque_rate_limit", base.torque_rate_limit),
        soft_start=get("soft_start", base.soft_start),
        mismatch=dataclasses.replace(
            mm, payload=get("payload", mm.payload), mass_scale=get("mass_scale", mm.mass_scale),
            Km_scale=get("km_scale", mm.Km_scale),
        ),
        seed=get("seed", base.seed),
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
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fjrobots._io import check_output_dir, staged_dir
    from fjrobots.simulation.presets import scenario_by_name  # loads Pinocchio, SciPy
    from fjrobots.studies.compare_controllers import compare_controllers, format_comparison_table
    from fjrobots.viz.comparisons import comparison_figure

    names = tuple(c for c in args.controllers.replace(" ", "").split(",") if c)
    out = check_output_dir(args.out)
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
                                           progress=progress_wanted(args))  # fmt: skip
    title = (f"{args.scenario}: {loop.rate:g} Hz, noise {loop.noise_q:g}/{loop.noise_qm:g} rad, "
             f"limit {loop.torque_limit}, payload {loop.mismatch.payload:g} kg")  # fmt: skip
    loop_meta = json.loads(json.dumps(results[names[0]].metadata["loop"], default=str))
    with staged_dir(out) as tmp:  # both files, or neither
        comparison_figure(results, tmp / "compare.png", title=title)
        write_json(
            tmp / "compare.json", {"scenario": args.scenario, "metrics": metrics, "loop": loop_meta}
        )
    print(format_comparison_table(metrics, markdown=args.markdown))
    print(f"wrote {out / 'compare.png'} and {out / 'compare.json'}")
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
