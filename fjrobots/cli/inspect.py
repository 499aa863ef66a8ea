"""``fjrobots inspect``: what fjrobots would control on a robot, and what it changed."""

from __future__ import annotations

import argparse

__all__ = ["describe", "register"]


def register(sub) -> None:
    from fjrobots.cli.options import add_chain_options

    p = sub.add_parser(
        "inspect",
        help="list the joints fjrobots would control on a robot, their limits and masses",
        description="Load ROBOT (a URDF file or an example-robot-data name) as fjrobots "
        "would, and list the controlled joints (type, limits, effort, velocity limit, "
        "damping), the mass each moves, and what was locked, dropped or converted.",
    )
    p.add_argument("robot", metavar="ROBOT", help="URDF path or example-robot-data name")
    add_chain_options(p)
    p.set_defaults(func=run)


def describe(source, *, lock=None, root=None, tip=None, repair_inertia=False,
             package_dirs=None) -> str:
    """The text ``fjrobots inspect`` prints."""
    import numpy as np

    from fjrobots.model.actuators import joint_units
    from fjrobots.model.loading import (
        build_model,
        is_mjcf,
        load_rigid_model,
        plan_model,
        resolve_source,
    )

    src = resolve_source(source, package_dirs)
    if is_mjcf(src.path):  # read by Pinocchio's MJCF reader: no plan, its notes
        rigid = load_rigid_model(src.path, lock=lock, root=root, tip=tip,
                                 repair_inertia=repair_inertia)  # fmt: skip
        notes, types = rigid.notes, {}
    else:
        plan = plan_model(src, lock, root, tip, repair_inertia)
        rigid = build_model(plan)
        notes, types = plan.notes, plan.original_types
    m = rigid.model
    units = joint_units(rigid)
    rows = []
    for i, name in enumerate(rigid.joint_names):
        jid = m.getJointId(name)
        kind = m.joints[jid].shortname()
        jt = types.get(name, "prismatic" if kind.startswith("JointModelP") else "revolute")
        shown = "continuous->revolute" if jt == "continuous" else jt
        lo, hi = m.lowerPositionLimit[i], m.upperPositionLimit[i]
        if jt == "continuous":
            lo, hi = -np.inf, np.inf  # the loader's ±1000π stands for "no limit"
        u = units[i]
        rows.append((
            str(i + 1), name, shown, f"{lo:.4g}", f"{hi:.4g}", u.position,
            f"{m.effortLimit[i]:.4g} {u.effort}", f"{m.velocityLimit[i]:.4g} {u.velocity}",
            f"{m.damping[i]:.4g} {u.damping}", f"{m.inertias[jid].mass:.4g}",
        ))  # fmt: skip
    head = ("#", "joint", "type", "lower", "upper", "unit", "effort", "velocity", "damping",
            "body mass [kg]")  # fmt: skip
    widths = [max(len(r[k]) for r in [head, *rows]) for k in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" if k in (1, 2, 5) else f"{{:>{w}}}"
                    for k, w in enumerate(widths))  # fmt: skip
    total = sum(m.inertias[i].mass for i in range(1, m.njoints))
    lines = [
        f"robot {m.name!r} from {src.label}" + ("" if src.label == str(src.path)
                                               else f" ({src.path})"),
        (f"{rigid.nv} controlled joints; moving mass {total:.4g} kg "
         "(body mass: the link a joint moves plus what is rigidly attached to it)"),
        fmt.format(*head),
        *(fmt.format(*r) for r in rows),
    ]
    lines.append("changes:" if notes else "changes: none (every moving joint is controlled)")
    lines += [f"  - {note}" for note in notes]
    if not np.all(np.isfinite(m.effortLimit)) or np.any(m.effortLimit <= 0):
        lines.append("  note: some effort limits are missing or zero in the robot file")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from fjrobots.cli.options import chain_from_args

    print(describe(args.robot, **chain_from_args(args)))
    return 0
