"""``fjrobots simulate``: any robot (URDF path or example-robot-data name) or a TOML scenario
file, with the same outputs as ``fjrobots paper`` (metrics.json, result.npz, figures)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import warnings
from pathlib import Path
from typing import NamedTuple

from fjrobots.cli import DEFAULT_T_FINAL, figure_pool, floats, phase, progress_wanted
from fjrobots.cli.paper import integrator_from_args
from fjrobots.cli.options import (
    adaptation_from_args,
    add_adaptation_options,
    add_chain_options,
    add_loop_options,
    chain_from_args,
    lock_pairs,
    loop_from_args,
    loop_options_given,
    start_from_args,
    table_entry,
)
from fjrobots.exceptions import InvalidParameterError

__all__ = ["Command", "lock_pairs", "register", "scenario_from_args"]


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate any robot (URDF path, example-robot-data name) or a TOML scenario",
        description="Simulate a flexible-joint version of ROBOT (a URDF file or an "
        "example-robot-data name such as ur5, panda, kinova) under output-feedback DSC, "
        "tracking the default reference; or run a TOML scenario file, or the paper's arm "
        "(paper, paper-analytic: the paper's scenario, e.g. with the sampled loop's options). "
        "Writes metrics.json, result.npz and PNG figures into --out.",
    )
    p.add_argument("robot", metavar="ROBOT|SCENARIO.toml",
                   help="URDF path, example-robot-data name, scenario file (.toml), or paper / "
                   "paper-analytic (the paper's scenario)")
    p.add_argument("--t-final", type=float, default=None,
                   help=f"horizon [s] (default {DEFAULT_T_FINAL:g})")
    p.add_argument("--out", default=None, help="output directory (default runs/<name>)")
    p.add_argument("--J", type=floats, default=None,
                   help="motor inertia [kg m^2], one value or one per joint")
    p.add_argument("--B", type=floats, default=None,
                   help="motor damping [N m s/rad], one value or one per joint")
    p.add_argument("--Km", type=floats, default=None,
                   help="joint stiffness [N m/rad], one value or one per joint")
    p.add_argument("--F", type=floats, default=None,
                   help="link friction [N m s/rad] (default: the URDF's <dynamics damping>)")
    add_chain_options(p)
    from fjrobots.cli.paper import add_integrator_options, add_outcome_options

    add_integrator_options(p)
    add_outcome_options(p)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-html", action="store_true",
                   help="skip playback.html (the standalone meshcat animation)")
    p.add_argument("--q0", type=floats, default=None, metavar="Q",
                   help="start at rest at these link positions [rad or m], one value or one per "
                   "joint, springs holding the links (a scenario file's [initial] q)")
    p.add_argument("--observer-start", choices=("zero", "measured", "exact"), default=None,
                   help="observer state z(0) (a scenario file's [initial] observer)")
    p.add_argument("--gains", type=lock_pairs, default=None, metavar="NAME=VALUE,...",
                   help="gains laid over the design (or over the scenario's own gains), e.g. "
                   "k1=12,tau3=1e-3 (a scenario file's [gains] table)")
    p.add_argument("--reference", type=table_entry, action="append", default=[],
                   metavar="KEY=VALUE",
                   help="a key of a scenario file's [reference] table (repeat the option), "
                   "e.g. --reference kind=sinusoid --reference amplitude=0.3 --reference "
                   "omega=1; values in TOML (lists as [0.1, 0.2])")
    add_loop_options(p)
    add_adaptation_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fjrobots._io import check_output_dir
    from fjrobots.cli.paper import OUTPUT_FILES, finish_run, run_options, say_warning
    from fjrobots.simulation.metrics import metric_windows
    from fjrobots.simulation.runner import run as run_scenario

    if args.out is not None:
        check_output_dir(args.out, files=OUTPUT_FILES)
    c = scenario_from_args(args)
    scenario, out, figures, html = c.scenario, c.out, c.figures, c.html
    packages = {**c.package_dirs, **dict(args.package_dir)}
    opts = run_options(args, c.check)
    metric_windows(scenario.t_final, opts["settle"])  # a bad --settle fails before the run
    check_output_dir(out, files=OUTPUT_FILES)
    html = html and not args.no_html
    spec = getattr(scenario.robot.rigid, "spec", None) or {}
    if html and spec.get("urdf"):  # a mesh the page would refuse: refused now
        from fjrobots.model.meshes import check_meshes

        check_meshes(spec["urdf"], packages)
    figures = figures and not args.no_figures
    with figure_pool(figures) as pool:
        with phase(args, "simulation"):
            result = run_scenario(scenario, progress=progress_wanted(args), throw=False,
                                  report=say_warning, **opts)  # fmt: skip
        return finish_run(result, out, figures=figures, html=html, quiet=args.quiet,
                          settle=opts["settle"], args=args,
                          package_dirs=packages, pool=pool)  # fmt: skip


class Command(NamedTuple):
    """What ``simulate`` runs and writes: the scenario, the output folder, whether figures
    and the page are drawn, the ``[check]`` options, the ``package://`` folders."""

    scenario: object
    out: Path
    figures: bool = True
    html: bool = True
    check: dict | None = None
    package_dirs: dict = {}


def scenario_from_args(args: argparse.Namespace) -> Command:
    """The command line's run: a robot with the defaults, a preset or a scenario file, with
    the flags laid over it (a loop flag, or ``--controller``, runs the sampled loop)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if args.robot.lower().endswith(".toml"):
            c = _from_file(args)
        elif args.robot in PRESETS and not Path(args.robot).exists():
            c = Command(*_from_preset(args))
        else:
            c = Command(*_from_robot(args))
    report_warnings(caught)
    s = c.scenario
    if s.loop is not None or loop_options_given(args) or adaptation_from_args(args):
        s = s.replace(loop=loop_from_args(args, s.loop))
    s = _initial_from_args(args, start_from_args(args, s))
    if args.gains:
        rule = s.rule
        s = s.replace(gains=s.gains.replace(**args.gains) if rule is None else
                      dataclasses.replace(rule, overrides={**dict(rule.overrides), **args.gains}))
    return c._replace(scenario=s)


def _initial_from_args(args: argparse.Namespace, s):
    """``s`` with ``--q0`` (at rest there, springs holding the links against gravity) and
    ``--observer-start`` laid over its start."""
    if args.q0 is None and args.observer_start is None:
        return s
    from fjrobots.simulation.defaults import equilibrium_initial_state

    observer = args.observer_start or s.initial.observer
    if args.q0 is not None:
        return s.replace(initial=equilibrium_initial_state(s.robot, args.q0, observer=observer))
    return s.replace(initial=dataclasses.replace(s.initial, observer=observer))


def report_warnings(caught) -> None:
    """Print caught warnings as one line each (no file/line noise)."""
    for w in caught:
        print(f"fjrobots: warning: {w.message}", file=sys.stderr)


#: Scenario names ``simulate`` takes besides robots and files (as ``compare-controllers``).
PRESETS = ("paper", "paper-analytic")


def _robot_flags_refused(args, where: str) -> None:
    given = [f"--{k.replace('_', '-')}" for k in ("J", "B", "Km", "F", "lock", "root", "tip")
             if getattr(args, k) is not None]  # fmt: skip
    given += ["--repair-inertia"] if args.repair_inertia else []
    if given:
        raise InvalidParameterError(f"{', '.join(given)} apply to a robot, not to {where}.")


def _from_preset(args):
    """The paper's scenario (its arm, gains, reference and start), for the sampled loop's
    options and the other controllers; ``fjrobots paper`` is its ideal-loop reproduction."""
    from fjrobots.simulation.presets import scenario_by_name

    _robot_flags_refused(args, f"the {args.robot} scenario (fjrobots paper --friction sets F)")
    if args.reference:
        raise InvalidParameterError(
            f"--reference applies to a robot or a scenario file, not to the {args.robot} "
            "scenario; give the paper arm's URDF (urdf/three_link_arm.urdf) as ROBOT instead.")
    t_final = DEFAULT_T_FINAL if args.t_final is None else args.t_final
    s = scenario_by_name(args.robot, t_final=t_final)
    s = s.replace(integrator=integrator_from_args(args, s.integrator))
    return s, Path(args.out) if args.out else Path("runs") / args.robot


def _from_file(args):
    from fjrobots.simulation.scenario_file import load_scenario_file

    _robot_flags_refused(args, f"a scenario file; set them in the [robot] table of {args.robot}")
    sf = load_scenario_file(args.robot, reference=dict(args.reference))
    s = sf.scenario
    changes = {"integrator": integrator_from_args(args, s.integrator)}
    if args.t_final is not None:
        changes["t_final"] = args.t_final
    s = s.replace(**changes)
    out = Path(args.out) if args.out else sf.out_dir
    return Command(s, out, sf.figures, sf.html, sf.check, sf.package_dirs or {})


def _from_robot(args):
    from fjrobots.model.loading import load_robot
    from fjrobots.simulation.defaults import default_scenario

    robot = load_robot(args.robot, J=args.J, B=args.B, Km=args.Km, F=args.F,
                       **chain_from_args(args))  # fmt: skip
    reference = None
    if args.reference:
        from fjrobots.simulation.scenario_file import reference_from_table

        reference = reference_from_table(dict(args.reference), robot)
    s = default_scenario(
        robot,
        reference=reference,
        t_final=DEFAULT_T_FINAL if args.t_final is None else args.t_final,
        integrator=integrator_from_args(args),
        name=f"{robot.name} (default reference)",
    )
    return s, Path(args.out) if args.out else Path("runs") / Path(args.robot).stem
