"""The default design on every fixed-base serial chain example-robot-data ships (issue 10).

Chains are found from the URDFs: every path from the root link to a leaf link through the
moving joints (revolute, prismatic, continuous; mimic joints excluded), with trailing finger
or gripper joints cut off (they are locked by ``--tip``); chains of fewer than two joints,
and hands (every chain a finger) are dropped; a robot's variants (``_limited``, ``_box``,
``_collision``, ``_gripper``) count once, with one arm and one leg each (the other limbs mirror
them). Then robots from outside that set: pybullet's KUKA iiwa and xArm6 (where pybullet_data
is installed and the URDF loads), the SCARA of the tests, generated chains with odd masses and
lengths and the light-last-link arm with URDF damping 2 N m s/rad.

Per row: joints, min λ(M) along the default reference, the check's margin (the slowest Floquet
exponent's -Re, ideal and at 1 kHz) and its predicted steady RMS error (refused above GOAL =
1e-3), RMS tracking error over [5, 10] s of the default run in the ideal loop and in the
sampled loop at 1 kHz (the design for 1 kHz, the default soft start), peak |u| over the effort
limit (ideal: the whole run; 1 kHz: after the soft start). A row refused at 1 kHz gets the
lowest rate at which the design passes (:func:`~fjrobots.simulation.linear_check.lowest_rate`)
and the runs at that rate and at half of it. Rows the check refuses are still simulated
(``force``) to show what the refusal saved. Slow (tens of minutes)::

    nice python benchmarks/all_robots.py [--workers 2] [--t-final 10] [--only ur5,panda]

Writes benchmarks/results/all_robots.json and .md.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
import warnings
import xml.etree.ElementTree as ET
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
#: Issue 10's goal [rad or m]: RMS tracking error over [5, 10] s; the check is run with it as
#: the bound on its predicted steady error (``check_design(max_error=GOAL)``).
GOAL = 1e-3
FINGER = re.compile(r"finger|gripper|jaw|thumb|index|pinky|ring|middle|palm|grip|hand_j|"
                    r"_hand|knuckle", re.IGNORECASE)  # fmt: skip
MOVING = ("revolute", "prismatic", "continuous")
#: Robots that are hands: their chains are fingers (locked, like every gripper).
HAND_ROBOT = re.compile(r"allegro")
LEG = re.compile(r"leg|hip|knee|ankle|calf|thigh|HFE|KFE|shank|foot", re.IGNORECASE)
#: Chains that are not arms or legs: wheels, casters, heads, eyes, hands' virtual joints.
NOT_A_LIMB = re.compile(r"caster|wheel|suspension|virtual|head|neck|eye|hand", re.IGNORECASE)


def _chains_of(name: str) -> list[dict]:
    from fjrobots.model.loading import resolve_source

    src = resolve_source(name)
    root_xml = ET.parse(src.path).getroot()
    joints = [j for j in root_xml.findall("joint")]
    child_of = {j.find("child").get("link"): j for j in joints}
    links = {lk.get("name") for lk in root_xml.findall("link")}
    parents = {j.find("parent").get("link") for j in joints}
    out = []
    for leaf in sorted(links - parents):
        path, link = [], leaf
        while link in child_of:
            j = child_of[link]
            path.append(j)
            link = j.find("parent").get("link")
        path.reverse()
        moving = [j for j in path if j.get("type") in MOVING and j.find("mimic") is None]
        while moving and FINGER.search(moving[-1].get("name")):
            moving.pop()
        if any(FINGER.search(j.get("name")) for j in moving):
            continue  # a finger of a hand
        if len(moving) < 2 or any(NOT_A_LIMB.search(j.get("name")) for j in moving):
            continue
        tip = moving[-1].find("child").get("link")
        out.append({"robot": name, "tip": tip, "joints": [j.get("name") for j in moving],
                    "file": str(src.path)})
    names = [tuple(c["joints"]) for c in out]  # drop a chain that is the start of another
    return [c for c, k in zip(out, names)
            if not any(o != k and o[: len(k)] == k for o in names)]


def _mirror(names) -> tuple:
    swap = {"left": "right", "right": "left", "l_": "r_", "r_": "l_", "_l": "_r", "_r": "_l",
            "L": "R", "R": "L", "FL": "FR", "FR": "FL", "HL": "HR", "HR": "HL", "RL": "RR",
            "RR": "RL", "LF": "RF", "RF": "LF", "LH": "RH", "RH": "LH"}  # fmt: skip
    pat = re.compile("|".join(sorted(map(re.escape, swap), key=len, reverse=True)))
    return tuple(pat.sub(lambda m: swap[m.group(0)], n) for n in names)


def discover() -> list[dict]:
    """Every chain of example-robot-data (see the module docstring)."""
    from fjrobots.model.loading import example_robot_names

    rows, seen = [], set()
    for name in example_robot_names():
        if HAND_ROBOT.search(name):
            continue
        try:
            chains = _chains_of(name)
        except Exception as e:  # noqa: BLE001 - reported, not hidden
            rows.append({"robot": name, "tip": None, "skip": f"not loadable: {e}"[:160]})
            continue
        for c in chains:
            family = name.split("_")[0]  # ur5, ur5_limited, ur5_gripper: one robot
            kind = "leg" if any(LEG.search(j) for j in c["joints"]) else "arm"
            key = (family, kind)  # one arm and one leg per robot (the others mirror them)
            if key in seen or (family, tuple(c["joints"])) in seen:
                continue
            seen.update({key, (family, tuple(c["joints"]))})
            rows.append(c)
    return rows


def extra_robots(tmp: Path) -> list[dict]:
    """Robots from outside example-robot-data: generated chains (fjrobots.model.chains)."""
    from fjrobots.model.chains import write_serial_chain_urdf

    specs = {
        "chain3 long heavy": dict(n_links=3, link_length=0.6, base_mass=12.0, tip_mass=6.0),
        "chain5 odd": dict(n_links=5, link_length=0.13, base_mass=2.7, tip_mass=0.05),
        "chain7 light tip F=2": dict(n_links=7, base_mass=4.0, tip_mass=0.17),
        "chain9 tiny": dict(n_links=9, link_length=0.05, base_mass=0.3, tip_mass=0.02,
                            base_radius=0.01),
    }
    out = []
    try:  # pybullet's robots, where pybullet_data is installed
        import pybullet_data

        data = Path(pybullet_data.getDataPath())
        for label in ("kuka_iiwa/model.urdf", "xarm/xarm6_robot.urdf"):
            out.append({"robot": f"pybullet {label}", "source": str(data / label), "tip": None})
    except ImportError:
        pass
    out.append({"robot": "scara (tests/data)", "tip": None,
                "source": str(HERE.parent / "tests" / "data" / "scara.urdf")})
    for label, kw in specs.items():
        n = kw.pop("n_links")
        p = write_serial_chain_urdf(tmp / f"{label.split()[0]}.urdf", n, **kw)
        row = {"robot": label, "source": str(p), "tip": None}
        if "F=2" in label:
            row["F"] = [0.0] * (n - 1) + [2.0]
        out.append(row)
    return out


def study(row: dict, t_final: float) -> dict:
    """One row of the table (runs in a worker process)."""
    import fjrobots as fj
    from fjrobots.control.design import design_gains
    from fjrobots.simulation.linear_check import check_design, lowest_rate
    from fjrobots.simulation.runner import reference_effort_warnings

    warnings.simplefilter("ignore")
    out = {k: row.get(k) for k in ("robot", "tip")}
    t0 = time.perf_counter()
    try:
        robot = fj.load_robot(row.get("source", row["robot"]), tip=row.get("tip"),
                              F=row.get("F"))  # fmt: skip
        sc = fj.default_scenario(robot, t_final=t_final, warn_limits=False)
    except fj.FJRobotsError as e:
        out["refused"] = f"design: {e}"
        return out
    out["n"] = robot.n
    dyn = robot.create_dynamics()
    qs = [np.asarray(sc.reference.sample(t).q) for t in np.linspace(0, 2 * np.pi, 16)]
    out["min_eig_M"] = float(min(np.linalg.eigvalsh(dyn.mass_matrix(q)).min() for q in qs))
    eff = np.asarray(getattr(robot.rigid, "effort_limits", np.full(robot.n, np.nan)), float)
    out["reference_infeasible"] = reference_effort_warnings(sc)
    for key, rate in (("ideal", None), ("1kHz", 1000.0)):
        try:
            g = design_gains(robot, reference=sc.reference, rate=rate).gains
        except fj.FJRobotsError as e:
            out[key] = {"refused": f"design: {e}"}
            continue
        c = check_design(sc.replace(gains=g), rate=rate, max_error=GOAL)
        out[key] = {"margin": c.margin, "frozen_margin": c.frozen_margin, "passed": c.passed,
                    "reason": c.reason(), "predicted_rms": c.predicted_rms,
                    "stable": c.margin >= c.min_decay and (c.floquet is not None or
                                                           c.least_damped.damping >= c.min_damping),
                    **_run(sc, rate, t_final, eff)}  # fmt: skip
        if rate is not None and not c.passed:
            found = lowest_rate(sc, accuracy=GOAL)
            out[key]["lowest_rate"] = found.rate
            if found.rate is not None:
                out[key]["at_lowest_rate"] = _run(sc, found.rate, t_final, eff)
                out[key]["at_half_rate"] = _run(sc, found.rate / 2, t_final, eff)
    out["wall_s"] = time.perf_counter() - t0
    return out


def _run(sc, rate, t_final: float, eff) -> dict:
    """The default run (the design for the loop, its default soft start):
    RMS over the second half, peak |u| / effort over the run and after the start."""
    import fjrobots as fj
    from fjrobots.simulation.metrics import rms_over

    try:
        res = (fj.simulate(sc, throw=False, force=True) if rate is None else
               fj.simulate_sampled(sc, fj.RealisticLoop(rate=rate), throw=False, force=True))
    except fj.FJRobotsError as e:
        return {"rms_max": None, "refused_run": str(e)[:200], "finished": False}
    done = bool(res.t[-1] >= t_final - 1e-9) and bool(res.finished)
    rms = rms_over(res.t, res.q - res.q_d, t_final / 2, t_final) if done else None
    soft = res.metadata.get("soft_start") or 0.0
    late = res.t >= soft
    u, u_late = np.abs(res.u).max(axis=0), np.abs(res.u[late]).max(axis=0)
    limited = np.isfinite(eff).any() and np.all(eff[np.isfinite(eff)] > 0)
    return {"rms_max": None if rms is None else float(np.max(rms)),
            "worst_joint": None if rms is None else sc.robot.joint_names[int(np.argmax(rms))],
            "peak_u_over_effort": float(np.nanmax(u / eff)) if limited else None,
            "peak_after_start": float(np.nanmax(u_late / eff)) if limited else None,
            "soft_start": soft, "finished": done}  # fmt: skip


def _cell(part: dict | None) -> tuple[str, str]:
    if part is None:
        return "", ""
    if "refused" in part:
        return "refused", ""
    m = f"{part['margin']:.3g}" + ("" if part.get("stable", part["passed"]) else " ✗")
    pred = part.get("predicted_rms")
    if pred is not None:  # the check's predicted steady RMS error
        m += f" / {pred:.2g}" + ("" if part["passed"] or not part.get("stable", True) else " ✗")
    if part["rms_max"] is None:
        return m, "diverged"
    return m, f"{part['rms_max']:.2e}"


def _lowest(part: dict | None) -> str:
    """The lowest rate cell: the rate, and the runs at it and at half of it."""
    if not part or "lowest_rate" not in part:
        return ""
    if part["lowest_rate"] is None:
        return "none up to 64 kHz"
    at, half = part.get("at_lowest_rate", {}), part.get("at_half_rate", {})

    def rms(x):
        return "diverged" if x.get("rms_max") is None else f"{x['rms_max']:.2e}"

    return f"{part['lowest_rate']:g} Hz: {rms(at)} (half: {rms(half)})"


def _peak(part: dict | None, key: str) -> str:
    v = (part or {}).get(key)
    return "" if v is None else f"{v:.2g}"


def table(rows: list[dict]) -> str:
    head = ("| robot | tip | joints | min λ(M) kg m² | check ideal: margin 1/s / predicted RMS "
            "| RMS ideal | check 1 kHz | RMS 1 kHz | lowest rate: RMS there (at half) | "
            "peak |u|/effort ideal | 1 kHz after the soft start | refused because |")
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        if "skip" in r:
            lines.append(f"| {r['robot']} | | | | | | | | | | | skipped: {r['skip']} |")
            continue
        mi, ri = _cell(r.get("ideal"))
        ms, rs = _cell(r.get("1kHz"))
        why = r.get("refused") or next((p.get("reason") or p.get("refused", "")
                                         for p in (r.get("ideal"), r.get("1kHz"))
                                         if p and not p.get("passed", False)), "")  # fmt: skip
        if r.get("reference_infeasible"):
            k = len(r["reference_infeasible"])
            why = f"reference needs more than the effort limit on {k} joint(s); {why}"
        lam = f"{r['min_eig_M']:.2g}" if "min_eig_M" in r else ""
        lines.append(f"| {r['robot']} | {r.get('tip') or ''} | {r.get('n', '')} | {lam} | {mi} "
                     f"| {ri} | {ms} | {rs} | {_lowest(r.get('1kHz'))} | "
                     f"{_peak(r.get('ideal'), 'peak_u_over_effort')} | "
                     f"{_peak(r.get('1kHz'), 'peak_after_start')} | {why[:200]} |")  # fmt: skip
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--only", default=None, help="comma-separated robot names")
    ap.add_argument("--list", action="store_true", help="only list the chains")
    ap.add_argument("--merge", default=None, metavar="LOG",
                    help="take the rows --only leaves out from an earlier run's output (its "
                    "JSON lines), to rerun only the robots a change affects")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp())
    rows = discover() + extra_robots(tmp)
    every = rows
    if args.only:
        keep = set(args.only.split(","))
        rows = [r for r in rows if r["robot"] in keep]
    if args.list:
        for r in rows:
            print(r["robot"], r.get("tip"), r.get("joints", r.get("skip", "")))
        return 0
    todo = [r for r in rows if "skip" not in r]
    done = {}
    with ProcessPoolExecutor(max_workers=args.workers) as ex:
        futs = {ex.submit(study, r, args.t_final): i for i, r in enumerate(rows) if r in todo}
        for f in futs:
            i = futs[f]
            try:
                done[i] = f.result()
            except Exception as e:  # noqa: BLE001 - a crash is a row, not the end
                done[i] = {"robot": rows[i]["robot"], "tip": rows[i].get("tip"),
                           "refused": f"crashed: {type(e).__name__}: {e}"[:200]}  # fmt: skip
            print(json.dumps(done[i], default=float), flush=True)
    out_rows = [done.get(i, r) for i, r in enumerate(rows)]
    if args.merge:
        old = {(o["robot"], o.get("tip")): o for o in map(json.loads, (
            line for line in Path(args.merge).read_text().splitlines() if line.startswith("{")))}
        new = {(o["robot"], o.get("tip")): o for o in out_rows}
        out_rows = [new.get((r["robot"], r.get("tip"))) or old.get((r["robot"], r.get("tip")), r)
                    for r in every]  # fmt: skip
    res = HERE / "results"
    res.mkdir(exist_ok=True)
    (res / "all_robots.json").write_text(json.dumps(out_rows, indent=1, default=float) + "\n")
    (res / "all_robots.md").write_text(table(out_rows) + "\n")
    print(table(out_rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
