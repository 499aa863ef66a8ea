"""``fjrobots simulate``: any robot (URDF path or example-robot-data name) or a TOML scenario
file, with the same outputs as ``fjrobots paper`` (metrics.json, result.npz, figures)."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from fjrobots.cli import figure_pool, floats, phase, progress_wanted
from fjrobots.cli.options import (
    adaptation_from_args,
    add_adaptation_options,
    add_chain_options,
    add_loop_options,
    lock_pairs,
    loop_from_args,
    loop_options_given,
)
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.meshes import parse_package_dir

__all__ = ["lock_pairs", "register"]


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
    p.add_argument("--t-final", type=float, default=None, help="horizon [s] (default 10)")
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
    p.add_argument("--method", default=None, help="integrator (default Radau)")
    p.add_argument("--rtol", type=float, default=None, help="relative tolerance (1e-6)")
    p.add_argument("--atol", type=float, default=None, help="absolute tolerance (1e-8)")
    from fjrobots.cli.paper import add_outcome_options

    add_outcome_options(p)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-html", action="store_true",
                   help="skip playback.html (the standalone meshcat animation)")
    from fjrobots.simulation.controllers import CONTROLLERS

    p.add_argument("--controller", choices=tuple(CONTROLLERS), default=None,
                   help="controller (default dsc; any other runs the sampled loop)")  # fmt: skip
    p.add_argument("--package-dir", action="append", default=[], metavar="NAME=FOLDER",
                   type=parse_package_dir,
                   help="where package://NAME/... meshes are, for playback.html (repeat the "
                   "option); meshes are read only from the URDF's folder and these")
    add_loop_options(p)
    add_adaptation_options(p)
    p.add_argument("--force", action="store_true",
                   help="run even if the gains fail the pre-run linearised check")
    p.add_argument("--max-error", type=float, default=None, metavar="RAD",
                   help="also refuse (before the run) gains whose predicted steady tracking "
                   "error exceeds this RMS on some joint [rad or m] (default: stability only)")
    p.set_defaults(func=run)


def _integrator(args, base=None):
    from fjrobots.simulation.scenario import IntegratorOptions

    base = IntegratorOptions() if base is None else base
    return IntegratorOptions(
        method=base.method if args.method is None else args.method,
        rtol=base.rtol if args.rtol is None else args.rtol,
        atol=base.atol if args.atol is None else args.atol,
        max_step=base.max_step,
        divergence_bound=base.divergence_bound,
        error_bound=base.error_bound if args.error_bound is None else (
            tuple(args.error_bound) if isinstance(args.error_bound, list) else args.error_bound),
        growth_check=base.growth_check,
    )


def report_warnings(caught, quiet: bool = False) -> None:
    """Print caught warnings as one line each (no file/line noise)."""
    for w in caught:
        print(f"fjrobots: warning: {w.message}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from fjrobots._io import check_output_dir
    from fjrobots.cli.paper import finish_run
    from fjrobots.simulation.metrics import metric_windows

    if args.out is not None:
        check_output_dir(args.out)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # overrides: what is laid over the robot-derived gains (None: the gains are fixed)
        if args.robot.lower().endswith(".toml"):
            scenario, out, figures, loop, controller, overrides = _from_file(args)
        elif args.robot in PRESETS and not Path(args.robot).exists():
            scenario, out, figures = _from_preset(args)
            loop, controller, overrides = None, "dsc", None
        else:
            scenario, out, figures = _from_robot(args)
            loop, controller, overrides = None, "dsc", {}
    report_warnings(caught)
    metric_windows(scenario.t_final, args.settle)  # a bad --settle fails before the run
    check_output_dir(out)
    spec = getattr(scenario.robot.rigid, "spec", None) or {}
    if not args.no_html and spec.get("urdf"):  # a mesh the page would refuse: refused now
        from fjrobots.model.meshes import check_meshes

        check_meshes(spec["urdf"], dict(args.package_dir))
    loop, controller = _sampled_loop(args, loop, controller)
    if overrides is not None and loop is not None:  # the derived gains are for its rate
        scenario = _designed_for(scenario, overrides, loop.rate)
    adaptation = adaptation_from_args(args)
    if adaptation is not None and controller != "dsc-adaptive":
        raise InvalidParameterError(
            f"the adaptation flags apply to --controller dsc-adaptive, not to {controller!r}; "
            "add --controller dsc-adaptive or drop them."
        )
    if controller == "dsc":
        _check_before_run(scenario, args.force, None if loop is None else loop.rate,
                          max_error=args.max_error)
    figures = figures and not args.no_figures
    with figure_pool(figures) as pool:
        with phase(args, "simulation"):
            if loop is None:
                result = _ideal(scenario, progress=progress_wanted(args))
            else:
                from fjrobots.simulation.sampled import simulate_sampled

                result = simulate_sampled(scenario, loop, controller=controller,
                                          progress=progress_wanted(args), throw=False,
                                          adaptation=adaptation)  # fmt: skip
        return finish_run(result, out, figures=figures, html=not args.no_html,
                          quiet=args.quiet, settle=args.settle, args=args,
                          package_dirs=dict(args.package_dir), pool=pool)  # fmt: skip


def _designed_for(scenario, overrides: dict, rate: float):
    """``scenario`` with the robot-derived gains for the control ``rate`` [Hz] (the design
    keeps its filter constants inside what the rate allows), ``overrides`` laid over them."""
    from fjrobots.control.tuning import default_gains

    gains = default_gains(scenario.robot, reference=scenario.reference, rate=rate)
    return scenario.replace(gains=gains.replace(**overrides))


def _sampled_loop(args, loop, controller):
    """(RealisticLoop or None, controller): the sampled loop when the file has a [loop] table,
    a loop flag is given or a controller other than dsc; else None (the ideal loop)."""

    if args.controller is not None:
        controller = args.controller
    if loop is None and not loop_options_given(args) and controller == "dsc":
        return None, controller
    return loop_from_args(args, loop), controller


def _ideal(scenario, *, progress: bool):
    """The ideal continuous loop; warns, one line per joint, where the command exceeds the
    URDF's effort limits (the ideal loop applies whatever the law asks)."""
    from fjrobots.simulation.metrics import effort_limit_excess
    from fjrobots.simulation.simulate import simulate

    result = simulate(scenario, progress=progress, throw=False)
    for line in effort_limit_excess(result, getattr(scenario.robot.rigid, "effort_limits", None)):
        print(f"fjrobots: warning: {line}", file=sys.stderr)
    return result


#: Predicted steady RMS tracking error [rad or m] above which ``simulate`` warns (without
#: ``--max-error``, which refuses instead): issue 10's accuracy goal for the default design.
WARN_PREDICTED_ERROR = 1e-3


def _check_before_run(scenario, force: bool, rate: float | None = None, *,
                      max_error: float | None = None) -> None:
    """Refuse gains whose linearised loop fails :func:`~fjrobots.simulation.linear_check.
    check_design` (one line naming the joint and the fix; with ``max_error`` also a predicted
    steady error above it), unless ``--force``. A stable design whose predicted error is above
    :data:`WARN_PREDICTED_ERROR` runs with a one-line warning saying so."""
    import numpy as np

    from fjrobots.model.actuators import joint_units
    from fjrobots.simulation.linear_check import require_passing

    try:
        check = require_passing(scenario, rate=rate, max_error=max_error, predict=True)
    except InvalidParameterError as e:
        if not force:
            raise
        print(f"fjrobots: warning: {e} (running anyway: --force)", file=sys.stderr)
        return
    if check is not None and max_error is None and check.predicted_rms > WARN_PREDICTED_ERROR:
        j = int(np.argmax(check.predicted_error))
        unit = joint_units(scenario.robot.rigid)[j].position
        at = "" if rate is None else f" at {rate:g} Hz"
        tune = "fjrobots tune (same robot options" + (f", --rate {rate:g})" if rate else ")")
        print(f"fjrobots: warning: the pre-run check predicts a steady tracking error of "
              f"{check.predicted_rms:.3g} {unit} RMS on joint {check.names[j]!r}{at}; "
              f"--max-error {WARN_PREDICTED_ERROR:g} refuses such gains, {tune} searches for "
              "better ones", file=sys.stderr)  # fmt: skip


#: Scenario names ``simulate`` takes besides robots and files (as ``compare-controllers``).
PRESETS = ("paper", "paper-analytic")


def _robot_flags_refused(args, where: str) -> None:
    given = [f"--{k.replace('_', '-')}" for k in ("J", "B", "Km", "F", "lock", "root", "tip")
             if getattr(args, k) is not None]  # fmt: skip
    if given:
        raise InvalidParameterError(f"{', '.join(given)} apply to a robot, not to {where}.")


def _from_preset(args):
    """The paper's scenario (its arm, gains, reference and start), for the sampled loop's
    options and the other controllers; ``fjrobots paper`` is its ideal-loop reproduction."""
    from fjrobots.simulation.presets import scenario_by_name

    _robot_flags_refused(args, f"the {args.robot} scenario (fjrobots paper --friction sets F)")
    s = scenario_by_name(args.robot, t_final=10.0 if args.t_final is None else args.t_final)
    s = s.replace(integrator=_integrator(args, s.integrator))
    return s, Path(args.out) if args.out else Path("runs") / args.robot, True


def _from_file(args):
    from fjrobots.simulation.scenario_file import load_scenario_file

    _robot_flags_refused(args, f"a scenario file; set them in the [robot] table of {args.robot}")
    sf = load_scenario_file(args.robot)
    s = sf.scenario
    changes = {"integrator": _integrator(args, s.integrator)}
    if args.t_final is not None:
        changes["t_final"] = args.t_final
    s = s.replace(**changes)
    out = Path(args.out) if args.out else sf.out_dir
    return s, out, sf.figures, sf.loop, sf.controller, sf.gains_overrides


def _from_robot(args):
    from fjrobots.model.loading import load_robot
    from fjrobots.simulation.defaults import default_scenario

    robot = load_robot(args.robot, J=args.J, B=args.B, Km=args.Km, F=args.F,
                       lock=args.lock, root=args.root, tip=args.tip)  # fmt: skip
    s = default_scenario(
        robot,
        t_final=10.0 if args.t_final is None else args.t_final,
        integrator=_integrator(args),
        name=f"{robot.name} (default reference)",
    )
    out = Path(args.out) if args.out else Path("runs") / Path(args.robot).stem
    return s, out, True
