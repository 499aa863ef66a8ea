"""``fjrobots gains ROBOT``: model bounds, the proof's gain set and the practical default.

ROBOT is ``paper`` (the bundled three-link arm with the paper's J, B, Km), a URDF path, or an
``example-robot-data`` name, loaded by :func:`fjrobots.load_robot` (``--lock``, ``--root``,
``--tip`` as for ``fjrobots simulate``). A robot other than the paper's gets the default
flexible joints (:func:`fjrobots.control.tuning.default_flexible_joint_parameters`).
"""

from __future__ import annotations

import argparse
import math
import sys

from fjrobots.cli import write_json
from fjrobots.cli.options import add_chain_options, chain_from_args
from fjrobots.exceptions import InvalidParameterError

__all__ = ["design_report", "format_design", "format_report", "gains_report", "load_robot",
           "register"]


def register(sub) -> None:
    p = sub.add_parser(
        "gains",
        help="estimate a robot's model bounds and print the proof's and the default gain sets",
        description="Estimate the bounds of Appendix I (M_m, M_M, C_M, H_M, f_m, ω1) over the "
        "joint-limit box, turn them into the proof's gain set for the given margins, and print "
        "the practical default gain set. ROBOT: 'paper', a URDF path or an example-robot-data "
        "name.",
    )
    p.add_argument("robot", metavar="ROBOT", help="'paper', a URDF file, or an "
                   "example-robot-data name (e.g. ur5)")  # fmt: skip
    add_chain_options(p)
    p.add_argument("--samples", type=int, default=2000,
                   help="random samples per bound (%(default)s)")
    p.add_argument("--seed", type=int, default=0, help="sampler seed (%(default)s)")
    p.add_argument("--velocity-bound", type=float, default=None,
                   help="ω1 [rad/s] (default: from the URDF velocity limits)")
    p.add_argument("--k-star", type=float, default=1.0, help="proof margin k_l* (%(default)g)")
    p.add_argument("--d", type=float, default=1.0, help="proof margin d_l (%(default)g)")
    p.add_argument("--gamma", type=float, default=1.0, help="proof margin γ_j (%(default)g)")
    p.add_argument("--omega2", type=float, default=1.0,
                   help="bound ω2 on the observer's link-velocity error [rad/s] (%(default)g)")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="also design for and check the sampled loop at this control rate")
    p.add_argument("--accuracy", type=float, default=1e-3, metavar="RAD",
                   help="the predicted steady RMS error the lowest control rate is searched "
                   "for (1e-3 rad or m)")
    p.add_argument("--json", metavar="PATH", default=None, help="also write the numbers here")
    p.set_defaults(func=run)


def load_robot(spec: str, **chain):
    """The flexible-joint robot named by ``spec`` (see the module docstring); ``chain``: the
    loader's ``lock``, ``root``, ``tip``, ``repair_inertia``."""
    from fjrobots.model.loading import load_robot as load
    from fjrobots.simulation.scenario import paper_robot

    if spec == "paper":
        return paper_robot()
    return load(spec, **chain)


def gains_report(robot, *, samples=2000, seed=0, velocity_bound=None, k_star=1.0, d=1.0,
                 gamma=1.0, omega2=1.0) -> dict:  # fmt: skip
    """Bounds, the proof's gain sets, the default gains and the comparison, JSON-ready."""
    import numpy as np

    from fjrobots.control.bounds import estimate_bounds
    from fjrobots.control.gains import Gains
    from fjrobots.control.tuning import (
        check_proof_conditions,
        default_gains,
        optimal_young_weight,
        proof_gains,
    )

    b = estimate_bounds(robot, n_samples=samples, seed=seed, velocity_bound=velocity_bound)
    margins = {"k_star": k_star, "d": d, "gamma": gamma, "omega2": omega2}
    out: dict = {
        "robot": robot.name,
        "joint_names": list(robot.joint_names),
        "J": robot.J.tolist(), "B": robot.B.tolist(), "Km": robot.Km.tolist(),
        "F": robot.F.tolist(),
        "bounds": b.as_dict(),
        "margins": margins,
    }  # fmt: skip
    try:
        out["proof_gains_paper_split"] = proof_gains(b, **margins).as_dict()
        out["proof_gains_paper_split_refused"] = None
    except InvalidParameterError as e:
        out["proof_gains_paper_split"] = None
        out["proof_gains_paper_split_refused"] = str(e)
    eps = optimal_young_weight(b)
    proof = proof_gains(b, **margins, young_weight=eps)
    out["young_weight"] = eps
    out["proof_gains"] = proof.as_dict()
    default = default_gains(robot)
    out["default_gains"] = default.as_dict()
    out["default_gains_proof_check"] = check_proof_conditions(
        b, default, omega2=omega2, young_weight=eps).as_dict()  # fmt: skip
    out["paper_gains_proof_check"] = check_proof_conditions(
        b, Gains.paper(), omega2=omega2, young_weight=eps).as_dict()  # fmt: skip
    out["proof_over_default"] = {  # against the default's largest entry if per joint
        k: proof.as_dict()[k] / float(np.max(v)) for k, v in default.as_dict().items()
    }
    return out


def design_report(robot, *, rate=None, accuracy=1e-3) -> dict:
    """The robot-derived design (ideal loop, and at ``rate`` if given), its linearised check
    along the default reference, and the lowest rate at which the design for it passes with
    a predicted error below ``accuracy``, JSON-ready."""
    from fjrobots.control.design import design_gains
    from fjrobots.simulation.defaults import default_scenario
    from fjrobots.simulation.linear_check import check_design, lowest_rate

    out: dict = {}
    for key, r in (("ideal", None), ("sampled", rate)):
        if key == "sampled" and rate is None:
            continue
        d = design_gains(robot, rate=r)
        sc = default_scenario(robot, gains=d.gains, warn_limits=False)
        mimic = getattr(robot.rigid, "has_mimic", False)  # not linearised: format_design
        out[key] = {"design": d.as_dict(),
                    "check": None if mimic else check_design(sc, rate=r).as_dict()}
        if mimic:
            return out
    found = lowest_rate(default_scenario(robot, warn_limits=False), accuracy=accuracy)
    out["lowest_rate"] = {"rate": found.rate, "accuracy": accuracy, "reason": found.reason,
                          "tried": [list(t) for t in found.tried]}  # fmt: skip
    return out


def format_design(r: dict) -> str:
    """The design and check part of the report."""
    import numpy as np

    first = r["ideal"]["design"]
    sc = first["scales"]
    lines = ["", "robot-derived design (docs/gain_design.md) along the default reference:",
             "  (m_j, M_jj, J in kg m^2 and Km in N m/rad on a revolute joint; kg and N/m on a "
             "prismatic one)",
             (f"  {'joint':<24} {'m_j':>11} {'M_jj min..max':>19} {'ω_j rad/s':>10} "
              f"{'F/m 1/s':>9} {'J':>9} {'Km':>9}")]  # fmt: skip
    for j, name in enumerate(sc["joint_names"]):
        lines.append(f"  {name:<24} {sc['inertia'][j]:>11.3g} {sc['mass_diagonal_min'][j]:>9.3g}.."
                     f"{sc['mass_diagonal_max'][j]:<9.3g} {sc['spring_frequency'][j]:>10.3g} "
                     f"{sc['friction_rate'][j]:>9.3g} {sc['J'][j]:>9.3g} "
                     f"{sc['Km'][j]:>9.3g}")  # fmt: skip
    for key, part in r.items():
        if key == "lowest_rate":
            continue
        d, c = part["design"], part["check"]
        where = "ideal loop" if key == "ideal" else f"sampled at {d['rate']:g} Hz"
        g = d["gains"]
        lims = "; ".join(f"{k} set by " + (whys[0] if len(set(whys)) == 1 else ", ".join(
            f"{why} ({whys.count(why)} joint{'s' if whys.count(why) > 1 else ''})"
            for why in dict.fromkeys(whys))) for k, whys in d["limits"].items())  # fmt: skip
        lines.append(f"  {where}: k1..k4 = {_gain_text(g['k1'])}, {_gain_text(g['k2'])}, "
                     f"{_gain_text(g['k3'])}, {_gain_text(g['k4'])} 1/s; τ2, τ3, τ4 = "
                     f"{_gain_text(g['tau2'], '.3g')}, {_gain_text(g['tau3'], '.3g')}, "
                     f"{_gain_text(g['tau4'], '.3g')} s; D2 = {_gain_text(g['D2'], '.3g')} "
                     f"({lims})")  # fmt: skip
        lines += _per_joint_lines(g, sc["joint_names"], d["limits"])
        if c is None:
            lines.append("    check: not run, the loop of a robot with mimic joints is not "
                         "linearised (Pinocchio's ABA derivatives take none)")  # fmt: skip
            continue
        s, z = c["slowest"], c["least_damped"]
        if c.get("floquet"):
            f = c["floquet"]
            lines.append(f"    Floquet exponents over one period ({c['period']:.3g} s): slowest "
                         f"Re = {f['real']:.4g} 1/s (joint {f['joint_name']}, {f['block']})")
        lines.append(f"    check ({len(c['times'])} frozen times): slowest Re λ = {s['real']:.4g} "
                     f"1/s (joint {s['joint_name']}, {s['block']}), least damping ζ = "
                     f"{z['damping']:.3g} (joint {z['joint_name']}, {z['block']}): "
                     + ("passes" if c["passed"] else "FAILS: " + c["reason"]))  # fmt: skip
        if c.get("predicted_error"):
            e = c["predicted_error"]
            j = int(np.argmax(e))
            lines.append(f"    predicted steady tracking error (forced response, RMS over the "
                         f"frozen times): largest {e[j]:.3g} on "
                         f"{sc['joint_names'][j]}")  # fmt: skip
    return "\n".join(lines + _rate_lines(r))


def _rate_lines(r: dict) -> list[str]:
    """The implausible values and the lowest rate (none for a robot with mimic joints: no
    check, no rate search)."""
    lines = [f"  implausible: {note}" for note in (r["ideal"]["check"] or {}).get("notes", [])]
    low = r.get("lowest_rate")
    if low is None:
        return lines
    lines.append(f"  lowest control rate at which the design for it passes its check with a "
                 f"predicted steady error below {low['accuracy']:g}: " + (
                     f"{low['rate']:g} Hz" if low["rate"] is not None
                     else f"none up to 64 kHz ({low['reason']})"))  # fmt: skip
    lines.append("  (the check judges stability by the Floquet exponents of the loop along the "
                 "periodic reference: benchmarks/check_vs_simulation.py)")  # fmt: skip
    return lines


def _gain_text(value, spec: str = ".4g") -> str:
    """A gain for a line of text: its number, or ``min..max`` if it is per joint (a list)."""
    import numpy as np

    if np.ndim(value) == 0:
        return format(value, spec)
    lo, hi = float(np.min(value)), float(np.max(value))
    return format(lo, spec) if lo == hi else f"{lo:{spec}}..{hi:{spec}}"


def _per_joint_lines(g: dict, joint_names, limits: dict) -> list[str]:
    """The per-joint gains (those given as lists with unequal entries), one line per joint,
    with the term of the rule that set k2, τ3 and τ4 on that joint."""
    import numpy as np

    keys = [k for k, v in g.items() if np.ndim(v) == 1 and np.ptp(v) > 0]
    if not keys:
        return []
    limits = {k: w for k, w in limits.items() if len(set(w)) > 1}  # the per-joint ones
    lines = ["    per joint: " + f"{'joint':<24}" + "".join(f"{k:>10}" for k in keys)
             + ("  set by (" + ", ".join(limits) + ")" if limits else "")]  # fmt: skip
    for j, name in enumerate(joint_names):
        lines.append("               " + f"{name:<24}"
                     + "".join(f"{g[k][j]:>10.3g}" for k in keys)
                     + "  " + ", ".join(w[j] for w in limits.values()))  # fmt: skip
    return lines


def format_report(r: dict) -> str:
    b = r["bounds"]
    lines = [f"robot: {r['robot']} ({len(r['joint_names'])} joints)", ""]
    lines.append(f"model bounds over the joint-limit box ({b['n_samples']} random samples per "
                 f"bound, seed {b['seed']}, then L-BFGS-B refinement):")  # fmt: skip
    units = {"M_m": "kg m^2", "M_M": "kg m^2", "C_M": "kg m^2", "H_M": "1/s^2"}
    labels = {"M_m": "min λ_min(M)", "M_M": "max λ_max(M)", "C_M": "sup |C(q,v)|/|v|",
              "H_M": "sup |M^-1 Km|"}  # fmt: skip
    for k in ("M_m", "M_M", "C_M", "H_M"):
        e = b["estimates"][k]
        lines.append(f"  {k} = {b[k]:<11.5g} {units[k]:<7} {labels[k]:<17} sampled "
                     f"{e['sampled']:.5g}, refinement moved it "
                     f"{100 * e['refinement_change']:.2f}%")  # fmt: skip
    lines.append(f"  f_m = {b['f_m']:<11.5g} N m s/rad  min F")
    lines.append(f"  ω1  = {b['omega1']:<11.5g} rad/s   ({b['omega1_source']})")
    lines.append("")
    m = r["margins"]
    lines.append(f"proof gain set (Appendix I) for margins k* = {m['k_star']:g}, d = {m['d']:g}, "
                 f"γ = {m['gamma']:g}, ω2 = {m['omega2']:g} rad/s:")  # fmt: skip
    if r["proof_gains_paper_split_refused"]:
        lines.append("  paper's split (ε = 1): refused. " + r["proof_gains_paper_split_refused"])
    lines.append(f"  with the weighted Young split ε = 1/(2 M_m) = {r['young_weight']:.4g}:")
    keys = list(r["default_gains"])
    w = max(len(k) for k in keys)
    lines.append(f"  {'gain':<{w}}  {'proof':>12}  {'default':>12}  {'proof/default':>13}")
    for k in keys:
        lines.append(f"  {k:<{w}}  {r['proof_gains'][k]:>12.5g}  "
                     f"{_gain_text(r['default_gains'][k], '.5g'):>12}"
                     f"  {r['proof_over_default'][k]:>13.4g}")  # fmt: skip
    for label, key in (("default", "default_gains_proof_check"),
                       ("paper's", "paper_gains_proof_check")):  # fmt: skip
        chk = r[key]
        bad = [c for c in chk["conditions"] if not c["satisfied"]]
        text = ", ".join(f"{c['name']} = {c['value']:.4g}"
                         + (" (needs 1)" if c["name"] in ("D2", "D4") else "")
                         for c in bad) or "none"  # fmt: skip
        lines.append(f"{label} gains: proof inequalities violated (ε = {chk['young_weight']:.4g})"
                     f": {text}" + ("" if chk["any_young_weight_works"] else
                                    "; no split weight ε satisfies both d2 > 0 and "
                                    "k2* > 0"))  # fmt: skip
    ratio = r["proof_over_default"]
    big = max(("k2", "l1", "k3"), key=lambda k: ratio[k])
    lines.append(
        f"conservatism: the proof set needs {big} {ratio[big]:.3g}x the default "
        f"(k2 {ratio['k2']:.3g}x, l1 {ratio['l1']:.3g}x, k3 {ratio['k3']:.3g}x); its filters "
        f"are {_slower(ratio)} than the default's."
    )
    return "\n".join(lines)


def _slower(ratio) -> str:
    t = [ratio[k] for k in ("tau2", "tau3", "tau4")]
    return "τ2/τ3/τ4 = " + "/".join(f"{x:.3g}x" for x in t)


def run(args: argparse.Namespace) -> int:
    if args.samples < 1:
        raise InvalidParameterError(f"--samples is {args.samples}; give a positive integer.")
    for name in ("velocity_bound", "k_star", "d", "gamma", "omega2"):
        val = getattr(args, name)
        if val is not None and not (math.isfinite(val) and val > 0):
            raise InvalidParameterError(f"--{name.replace('_', '-')} is {val}; it must be > 0.")
    if args.json:
        from fjrobots._io import check_output_file

        check_output_file(args.json, "--json")
    robot = load_robot(args.robot, **chain_from_args(args))
    report = gains_report(
        robot, samples=args.samples, seed=args.seed, velocity_bound=args.velocity_bound,
        k_star=args.k_star, d=args.d, gamma=args.gamma, omega2=args.omega2,
    )  # fmt: skip
    if args.rate is not None and not (math.isfinite(args.rate) and args.rate > 0):
        raise InvalidParameterError(f"--rate is {args.rate}; it must be > 0 [Hz].")
    if not (math.isfinite(args.accuracy) and args.accuracy > 0):
        raise InvalidParameterError(f"--accuracy is {args.accuracy}; it must be > 0 [rad or m].")
    report["design"] = design_report(robot, rate=args.rate, accuracy=args.accuracy)
    print(format_report(report))
    print(format_design(report["design"]))
    if args.json:
        write_json(args.json, report)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
