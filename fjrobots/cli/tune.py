"""``fjrobots tune ROBOT``: search the design's scale parameters, write a scenario TOML.

ROBOT is ``paper``, a URDF path or an example-robot-data name, with the robot options of
``fjrobots simulate`` (``--J --B --Km --F --lock --root --tip``). The search
(:func:`fjrobots.studies.tune.tune`) runs the default reference from rest over ``--t-final``
seconds per candidate, in ``--workers`` processes, ideal loop or ``--rate HZ``. The file
written (``--out``, default ``tune_<robot>.toml``) holds the robot with its J, B, Km, F
written out and all thirteen gains, so ``fjrobots simulate FILE.toml`` runs it as it is;
``--gains-only`` writes just the ``[gains]`` table.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from fjrobots.cli import floats
from fjrobots.cli.options import add_chain_options, chain_from_args
from fjrobots.exceptions import InvalidParameterError

__all__ = ["register", "scenario_toml"]


def register(sub) -> None:
    p = sub.add_parser(
        "tune",
        help="search the gain design's scale parameters for the smallest tracking error",
        description="Search the robot-derived design's scale parameters (k1, k2/k1, k2 τ2, "
        "and κ_F, the k2 of joints whose link friction is faster than it) "
        "for the smallest steady tracking error among designs that pass the linearised "
        "check, and write a scenario TOML that `fjrobots simulate` runs as it is.",
    )
    p.add_argument("robot", metavar="ROBOT", help="'paper', a URDF file, or an "
                   "example-robot-data name")  # fmt: skip
    for k, what in (("J", "motor inertia [kg m^2]"), ("B", "motor damping [N m s/rad]"),
                    ("Km", "joint stiffness [N m/rad]"), ("F", "link friction [N m s/rad]")):
        p.add_argument(f"--{k}", type=floats, default=None, help=f"{what}, one or per joint")
    add_chain_options(p)
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="tune the sampled loop at this control rate (default: ideal loop)")
    p.add_argument("--t-final", type=float, default=4.0,
                   help="horizon of each candidate run [s] (4); RMS over its second half")
    p.add_argument("--iterations", type=int, default=6, help="search rounds (%(default)s)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (%(default)s)")
    p.add_argument("--torque-limit", default="urdf", metavar="urdf|none|N_M",
                   help="reject designs whose peak |u| exceeds this: 'urdf' (the URDF's "
                   "effort limits, default), 'none', or a number [N m]")
    p.add_argument("--out", default=None, help="TOML file to write (tune_<robot>.toml)")
    p.add_argument("--gains-only", action="store_true", help="write only the [gains] table")
    p.set_defaults(func=run)


def _robot(args):
    from fjrobots.model.loading import load_robot
    from fjrobots.simulation.scenario import paper_robot

    if args.robot == "paper":
        kw = {k: getattr(args, k) for k in ("J", "B", "Km", "F") if getattr(args, k) is not None}
        return paper_robot(**kw), None
    robot = load_robot(args.robot, J=args.J, B=args.B, Km=args.Km, F=args.F,
                       **chain_from_args(args))  # fmt: skip
    return robot, args.robot


def _limit(text: str, robot):
    import numpy as np

    if text == "none":
        return None
    if text == "urdf":
        eff = np.asarray(getattr(robot.rigid, "effort_limits", [np.inf] * robot.n), float)
        return eff if np.all(np.isfinite(eff) & (eff > 0)) else None
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise InvalidParameterError(f"--torque-limit is {text!r}; give 'urdf', 'none' or a "
                                    "number > 0 [N m].")  # fmt: skip
    return v


def _vec(x) -> str:
    return "[" + ", ".join(f"{float(v):.17g}" for v in x) + "]"


def scenario_toml(robot, source: str | None, args, gains, note: str,
                  folder: Path | None = None, soft_start: float = 0.0) -> str:  # fmt: skip
    """TOML text of a scenario that `fjrobots simulate` runs as it is (with the soft start
    [s] the candidates ran with); a URDF path is written relative to ``folder`` (the file's
    own, as a scenario file reads its paths)."""
    import numpy as np

    from fjrobots.model.urdf import paper_urdf_path

    lines = [f"# written by fjrobots tune: {note}"]
    if not args.gains_only:
        lines += [f'name = "{robot.name} (tuned)"', "t_final = 10.0", "", "[robot]"]
        src = str(paper_urdf_path()) if source is None else str(source)
        if Path(src).is_file():
            src = str(Path(src).resolve())
            if folder is not None:
                src = os.path.relpath(src, Path(folder).resolve())
        lines.append(f"source = {_q(src)}")
        for k in ("root", "tip"):
            if getattr(args, k):
                lines.append(f"{k} = {_q(getattr(args, k))}")
        if args.repair_inertia:
            lines.append("repair_inertia = true")
        if args.lock:
            lines.append("lock = { " + ", ".join(f"{_q(k)} = {v!r}" for k, v in
                                                 args.lock.items()) + " }")  # fmt: skip
        for k in ("J", "B", "Km", "F"):
            lines.append(f"{k} = {_vec(getattr(robot, k))}")
        lines.append("")
    lines.append("[gains]")
    lines += [f"{k} = {_vec(v) if np.ndim(v) else f'{v:.17g}'}"  # a list if per joint
              for k, v in gains.as_dict().items()]  # fmt: skip
    if args.rate is not None and not args.gains_only:  # run as tuned: the sampled loop
        lines += ["", "[loop]", f"rate = {args.rate:.17g}"]
    if soft_start and not args.gains_only:  # and its start: given gains get none by default
        lines += ["", "[start]", f"soft_start = {soft_start:.17g}"]
    if args.package_dir and not args.gains_only:  # a xacro's $(find NAME), meshes
        dirs = {k: str(Path(v).expanduser().resolve()) for k, v in args.package_dir}
        if folder is not None:
            dirs = {k: os.path.relpath(v, Path(folder).resolve()) for k, v in dirs.items()}
        lines += ["", "[output]", "package_dirs = { " + ", ".join(
            f"{_q(k)} = {_q(v)}" for k, v in dirs.items()) + " }"]  # fmt: skip
    return "\n".join(lines) + "\n"


def _q(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def run(args: argparse.Namespace) -> int:
    from fjrobots._io import atomic_write_text
    from fjrobots.simulation.defaults import default_scenario
    from fjrobots.studies.tune import tune

    for name in ("rate", "t_final"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v > 0):
            raise InvalidParameterError(f"--{name.replace('_', '-')} is {v}; it must be > 0.")
    out = Path(args.out) if args.out else Path(f"tune_{Path(args.robot).stem}.toml")
    if out.suffix.lower() != ".toml":
        raise InvalidParameterError(f"--out {out} must end in .toml.")
    robot, source = _robot(args)
    t_final = args.t_final
    if args.rate is not None:  # a whole number of periods
        t_final = round(t_final * args.rate) / args.rate
    scenario = default_scenario(robot, t_final=t_final, warn_limits=False)
    from fjrobots.control.design import design_gains

    design_gains(robot, reference=scenario.reference, rate=args.rate)  # bad input: fail now
    res = tune(scenario, rate=args.rate, iterations=args.iterations, workers=args.workers,
               torque_limit=_limit(args.torque_limit, robot),
               progress=sys.stderr.isatty())  # fmt: skip
    b, s = res.best, res.start
    where = "ideal loop" if args.rate is None else f"sampled loop at {args.rate:g} Hz"
    p = b.parameters
    note = (f"{where}, RMS over [{t_final / 2:g}, {t_final:g}] s {b.rms:.3g} (start "
            f"{s.rms:.3g}), k1 = {p.bandwidth:.4g}, k2/k1 = {p.ratio:.4g}, k2 τ2 = "
            f"{p.filter:.4g}" + (f", κ_F = {p.friction_gain:.3g}" if p.friction_gain else "")
            + f", check margin {b.margin:.3g} 1/s, peak |u| "
            f"{b.peak_torque:.3g}" + (" x the limit" if args.torque_limit != "none" else
                                       " N m"))  # fmt: skip
    from fjrobots.simulation.runner import soft_start_for

    atomic_write_text(out, scenario_toml(robot, source, args, b.gains, note, out.parent,
                                         soft_start=soft_start_for(scenario)))  # fmt: skip
    print(f"{len(res.trials)} designs tried; best: {note}")
    print(f"wrote {out}" + ("" if args.gains_only else f" (run it: fjrobots simulate {out})"))
    return 0
