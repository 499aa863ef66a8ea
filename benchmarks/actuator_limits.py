"""Effort limits: the paper's `dsc` against the anti-windup `dsc-aw`, with and without soft start.

    python benchmarks/actuator_limits.py [paper|robots|rates|all]

paper: the paper's arm at 1 kHz (sampled loop), |u| <= 30, 50, 100, 300, 1000 N m.
  - the torque the reference itself needs: u_ref = J q̈m_d + B q̇m_d + Km (qm_d - q_d) with
    qm_d = q_d + Km^-1 (M q̈_d + C q̇_d + G + F q̇_d) (the flexible-joint inverse dynamics of
    q_d, derivatives of the link torque by central differences on a 0.1 ms grid); a limit is
    feasible when it is above max |u_ref_i| on every joint;
  - rows: dsc without a limit (the reference number), then per limit: dsc (unaware, paper
    start), dsc-aw (paper start: at rest at q = qm = 0.5 rad, observer at z = 0), and both
    from a realisable rest (springs holding the links, qm = q + G/Km, observer from the
    first measurement) with the soft start (2 s quintic blend from the measured q).
  RMS error over [3, 10] s, peak applied |u|, max |u| - limit (must be <= 0), status.
robots [--workers N] [--only a,b] [--redo] [--table-only]: every chain of the all-robots table
  (benchmarks/all_robots.py's discover + extra_robots) at 1 kHz with its URDF effort limits,
  default scenario, the 1 kHz design: what the reference itself needs against the effort
  (feasible when max |u_ref_i| <= effort_i on every joint), dsc unlimited, dsc-aw limited,
  dsc-aw limited + soft start. Goals per feasible row: applied |u| never above the limit, RMS
  <= 2x the unlimited run, soft start's peak |u| over the first second <= that of the rest.
  An infeasible row is classified "infeasible: the reference needs X x the effort of joint J"
  (only the limit itself is checked). One JSON line per row in
  results/actuator_limits_robots.jsonl, appended as rows finish: a rerun skips the rows done
  (resumable); the table goes to results/actuator_limits_robots.md.
rates: the torque rate limit (a second saturation) for dsc-aw from three starts, and the rate
  the reference itself needs (max |du_ref/dt|).
Writes benchmarks/results/actuator_limits_paper.csv and the robots files; prints Markdown.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

import fjrobots
from fjrobots.reference.joint import SoftStartReference
from fjrobots.simulation.defaults import equilibrium_initial_state
from fjrobots.simulation.metrics import rms_over
from fjrobots.simulation import RealisticLoop, StartOptions, simulate_sampled
from fjrobots.simulation.scenario import paper_scenario

OUT = Path(__file__).resolve().parent / "results"
LIMITS = (30.0, 50.0, 100.0, 300.0, 1000.0)
SOFT = 2.0


def reference_torque(scenario, t_final: float, dt: float = 1e-4, *, rate: bool = False):
    """u_ref(t) on [0, t_final] every dt (N, n): the torque that makes the flexible-joint robot
    follow q_d exactly; with ``rate``, also du_ref/dt. The derivatives of the link torque are
    central differences on a grid padded by 3 samples each side (one-sided differences at the
    ends would put O(1) errors into the second derivative and O(1/dt) into the rate)."""
    r = scenario.robot
    dyn = r.create_dynamics()
    pad = 3
    t = np.arange(-pad, round(t_final / dt) + pad + 1) * dt
    s = scenario.reference.sample(t)
    tau = np.array([dyn.inverse_dynamics(q, v, a) for q, v, a in zip(s.q, s.v, s.a)])
    tau = tau + r.F * s.v
    d1 = np.gradient(tau, dt, axis=0)
    d2 = np.gradient(d1, dt, axis=0)
    vm = s.v + d1 / r.Km  # q̇m_d
    am = s.a + d2 / r.Km  # q̈m_d
    u = r.J * am + r.B * vm + tau
    keep = slice(pad, -pad)
    return (u[keep], np.gradient(u, dt, axis=0)[keep]) if rate else u[keep]


def run(sc, loop, ctrl, soft=None):
    """The run of ``sc`` in ``loop`` with ``ctrl`` (``soft``: its soft start [s], None: the
    default)."""
    if soft is not None:
        sc = sc.replace(start=StartOptions(soft_start=soft))
    res = simulate_sampled(sc, loop, controller=ctrl, throw=False)
    t = res.t
    e = rms_over(t, res.tracking_error, 3.0, t[-1]) if res.success else None
    lim = res.torque_limit
    over = float(np.max(np.abs(res.u) - lim)) if lim is not None else float("nan")
    ratio = float(np.max(np.abs(res.u) / lim)) if lim is not None else float("nan")
    early = np.abs(res.u[t < 1.0]).max()
    late = np.abs(res.u[t >= 1.0]).max() if res.success else float("nan")
    return {
        "rms": float(np.sqrt(np.mean(e**2))) if e is not None else float("nan"),
        "peak": float(np.abs(res.u).max()),
        "over": over,
        "u_over_limit": ratio,
        "early": float(early),
        "late": float(late),
        "sat": float(np.max(res.time_saturated)),
        "max_rate": float(np.abs(np.diff(res.u[t > 0.0], axis=0)).max() * loop.rate)
        if t.size > 2 else float("nan"),
        "status": "ok" if res.success else f"diverged {t[-1]:.2f} s",
    }


def paper() -> None:
    sc = paper_scenario(t_final=10.0)
    u_ref = reference_torque(sc, 10.0)
    need = np.abs(u_ref).max(axis=0)
    print(f"paper arm: the reference needs max |u_ref| = {np.round(need, 2).tolist()} N m; "
          f"feasible limits: {[L for L in LIMITS if np.all(L > need)]}")  # fmt: skip
    rest = sc.replace(initial=equilibrium_initial_state(sc.robot, 0.5))
    base = run(sc, RealisticLoop(), "dsc")
    rows = [("none", "dsc", "paper", base)]
    print(f"dsc unlimited: RMS[3,10] = {base['rms']:.3e} rad, peak {base['peak']:.3g} N m")
    for L in LIMITS:
        for ctrl, start, s, soft in (
            ("dsc", "paper", sc, None),
            ("dsc-aw", "paper", sc, None),
            ("dsc", "rest+soft", rest, SOFT),
            ("dsc-aw", "rest+soft", rest, SOFT),
        ):
            m = run(s, RealisticLoop(torque_limit=L), ctrl, soft)
            rows.append((f"{L:g}", ctrl, start, m))
            print(f"  {L:g} {ctrl} {start}: {m}", flush=True)
    _table("paper", rows, base["rms"])


#: The rate-limit grid: (start, magnitude limit [N m], rate limits [N m/s]).
RATE_GRID = (
    ("paper", 100.0, (1e4, 5e3, 3e3, 2e3)),
    ("paper+soft", 100.0, (2e3, 500.0, 100.0, 50.0)),
    ("rest+soft", 30.0, (50.0, 30.0, 20.0, 10.0)),
)


def rate_feasibility(s, L: float, R: float, need_u, need_rate) -> str:
    """Whether dsc-aw's task is feasible under |u| <= L [N m] and |du/dt| <= R [N m/s] from
    the start of ``s`` (its tracked reference already the soft start's when there is one):
    the start must be on the reference's flexible-joint trajectory (q = q_d(0) and
    qm = qm_d(0) = q_d(0) + Km^-1 tau_d(0), the springs already holding the links; off it the
    reference asks a torque step at t = 0, which a rate limit cannot give), and L, R at or
    above the reference's own max |u_ref|, max |du_ref/dt| on every joint."""
    r, names = s.robot, s.robot.joint_names
    init = s.initial.resolve(r.n)
    d = s.reference.sample(0.0)
    tau = r.create_dynamics().inverse_dynamics(d.q, d.v, d.a) + r.F * np.asarray(d.v)
    off_q = float(np.max(np.abs(init["q"] - d.q)))
    off_qm = float(np.max(np.abs(init["qm"] - (d.q + tau / r.Km))))
    if max(off_q, off_qm) > 1e-6:
        return (f"infeasible: the start is off the reference (|q - q_d| {off_q:.3g} rad, "
                f"|qm - qm_d| {off_qm:.3g} rad at t = 0)")  # fmt: skip
    short = [(need_rate[i], names[i]) for i in range(r.n) if need_rate[i] > R]
    if short:
        x, j = max(short)
        return f"infeasible: the reference needs {x:.3g} N m/s on {j}"
    if np.any(need_u > L):
        i = int(np.argmax(need_u / L))
        return f"infeasible: the reference needs {need_u[i]:.3g} N m on {names[i]}"
    return "feasible"


def rates() -> None:
    """The rate limit as a second saturation, dsc-aw (which knows both limits) from three
    starts: the paper's; the paper's state with the soft start (observer from the measurement,
    reference blended from the measured q; the springs still unloaded); a rest the springs
    hold, with the soft start. Also what the reference itself needs, max |u_ref| and
    max |du_ref/dt| (the soft start's blend included), and which cells are feasible
    (:func:`rate_feasibility`)."""
    sc = paper_scenario(t_final=10.0)
    rest = sc.replace(initial=equilibrium_initial_state(sc.robot, 0.5))
    q0 = np.full(sc.robot.n, 0.5)
    dt = 1e-4
    soft = SoftStartReference(sc.reference, q0, SOFT)
    need = {}
    for label, s in (("q_d", sc), ("soft start from q = 0.5 rad", sc.replace(reference=soft))):
        u, du = (np.abs(a).max(axis=0) for a in reference_torque(s, 10.0, dt, rate=True))
        need[label] = (u, du)
        print(f"along {label}: max |u_ref| {np.round(u, 1).tolist()} N m, max |du_ref/dt| "
              f"{np.round(du, 1).tolist()} N m/s")  # fmt: skip
    rows = []
    for start, L, rate_limits in RATE_GRID:
        s = rest if start == "rest+soft" else sc
        tracked = s.replace(reference=soft) if "soft" in start else s
        nu, nr = need["soft start from q = 0.5 rad" if "soft" in start else "q_d"]
        for R in rate_limits:
            loop = RealisticLoop(torque_limit=L, torque_rate_limit=R)
            m = run(s, loop, "dsc-aw", SOFT if "soft" in start else 0.0)
            feas = rate_feasibility(tracked, L, R, nu, nr)
            rows.append((f"{L:g}", f"{R:g}", "dsc-aw", start, m, m["max_rate"], feas))
            print(f"  {L:g} N m, {R:g} N m/s, dsc-aw {start}: {feas}; {m}", flush=True)
    print("\n| start | limit [N m] | rate limit [N m/s] | feasible? | RMS [3,10] s [rad] | "
          "max \\|du/dt\\| [N m/s] | time saturated [s] | status |")
    print("|---|---|---|---|---|---|---|---|")
    for L, R, c, st, m, rate, feas in rows:
        print(f"| {st} | {L} | {R} | {feas} | {m['rms']:.3e} | {rate:.4g} | {m['sat']:.3g} | "
              f"{m['status']} |")  # fmt: skip


def _table(tag, rows, rms0) -> None:
    OUT.mkdir(exist_ok=True)
    with open(OUT / f"actuator_limits_{tag}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["limit", "controller", "start", *rows[0][3]])
        for L, c, s, m in rows:
            w.writerow([L, c, s, *m.values()])
    print("\n| limit [N m] | controller | start | RMS [3,10] s [rad] | / unlimited dsc | "
          "peak \\|u\\| [N m] | max(\\|u\\| - limit) | time saturated [s] | status |")
    print("|---|---|---|---|---|---|---|---|---|")
    for L, c, s, m in rows:
        print(f"| {L} | {c} | {s} | {m['rms']:.3e} | {m['rms'] / rms0:.2f} | {m['peak']:.3g} | "
              f"{m['over']:.3g} | {m['sat']:.3g} | {m['status']} |")  # fmt: skip


#: Control rate of the robots study [Hz] and the window of its RMS error [s].
RATE = 1000.0
RMS_FROM = 3.0
#: Stand-in limit for a joint whose URDF effort is 0 or missing (no limit: never binds) [N m].
NO_LIMIT = 1e12
ROBOTS_JSONL = OUT / "actuator_limits_robots.jsonl"


def robot_row(row: dict, t_final: float) -> dict:
    """One robot of the all-robots table at 1 kHz with its URDF effort limits (a worker's job):
    the 1 kHz design and its check (refused rows stop there), what the reference needs
    against the effort, then dsc unlimited, dsc-aw limited, dsc-aw limited + soft start."""
    import time
    import warnings

    from fjrobots.control.design import design_gains
    from fjrobots.simulation.linear_check import check_design

    warnings.simplefilter("ignore")
    out = {"robot": row["robot"], "tip": row.get("tip"), "t_final": t_final}
    t0 = time.perf_counter()
    try:
        robot = fjrobots.load_robot(row.get("source", row["robot"]), tip=row.get("tip"),
                                    F=row.get("F"))  # fmt: skip
        sc = fjrobots.default_scenario(robot, t_final=t_final, warn_limits=False)
        sc = sc.replace(gains=design_gains(robot, reference=sc.reference, rate=RATE).gains)
    except fjrobots.FJRobotsError as e:
        return {**out, "status": "refused", "why": f"design: {e}"}
    out["n"] = robot.n
    eff = np.asarray(getattr(robot.rigid, "effort_limits", np.full(robot.n, np.nan)), float)
    has = np.isfinite(eff) & (eff > 0)
    out["unlimited_joints"] = [robot.joint_names[i] for i in np.flatnonzero(~has)]
    need = np.abs(reference_torque(sc, t_final, dt=5e-4)).max(axis=0)
    if has.any():
        r = np.where(has, need / np.where(has, eff, 1.0), 0.0)
        i = int(np.argmax(r))
        out.update(need_over_effort=float(r[i]), worst_joint=robot.joint_names[i],
                   feasible=bool(r[i] <= 1.0))  # fmt: skip
    check = check_design(sc, rate=RATE)
    if not check.passed:
        return {**out, "status": "refused", "why": f"1 kHz check: {check.reason()}",
                "wall_s": time.perf_counter() - t0}  # fmt: skip
    if not has.any():
        return {**out, "status": "no limit in URDF", "wall_s": time.perf_counter() - t0}
    lim = np.where(has, eff, NO_LIMIT)
    limited = RealisticLoop(rate=RATE, torque_limit=lim.tolist())
    out["dsc"] = run(sc, RealisticLoop(rate=RATE), "dsc")
    for key, soft in (("aw", None), ("aw_soft", SOFT)):
        try:
            m = run(sc, limited, "dsc-aw", soft)
        except fjrobots.InvalidParameterError as e:  # below gravity at the start pose
            return {**out, "status": "refused", "why": f"limit: {e}",
                    "wall_s": time.perf_counter() - t0}  # fmt: skip
        out[key] = m
    q0 = sc.initial.resolve(robot.n)["q"]
    for T in (SOFT, *LONGER_SOFT):  # the soft reference's own need, first second and after
        need_t = _soft_need(sc, q0, T, t_final)
        out.setdefault("soft_ref_need", {})[f"{T:g}"] = need_t
        if T == SOFT and out["aw_soft"]["early"] <= out["aw_soft"]["late"]:
            break
        if T != SOFT:  # the 2 s blend asked more than tracking: the run with a longer one
            out.setdefault("aw_soft_longer", {})[f"{T:g}"] = run(
                sc, limited, "dsc-aw", T)
            if out["aw_soft_longer"][f"{T:g}"]["early"] <= out["aw_soft_longer"][f"{T:g}"]["late"]:
                break
    out["wall_s"] = time.perf_counter() - t0
    out["status"] = "run"
    out["status"] = row_status(out)
    return out


#: Settle times tried when the soft start's 2 s blend itself asks more in the first second
#: than the tracking after it [s].
LONGER_SOFT = (4.0, 8.0)


def _soft_need(sc, q0, T: float, t_final: float) -> list[float]:
    """max |u_ref| over [0, 1) s and over [1, t_final] s [N m] along the soft start's reference
    (T s blend from q0): what the soft-start check can at best reach."""
    s = sc.replace(reference=SoftStartReference(sc.reference, q0, T))
    dt = 5e-4
    u = np.abs(reference_torque(s, t_final, dt=dt))
    t = np.arange(u.shape[0]) * dt
    return [float(u[t < 1.0].max()), float(u[t >= 1.0].max())]


def _bounded(status: str) -> str:
    return "bounded to t_final" if status == "ok" else status


def row_status(r: dict) -> str:
    """The row's outcome from its stored numbers (recomputed when the table is written, so the
    classification can change without rerunning): "refused" (the 1 kHz design or its check
    refused the chain, as in the all-robots table), "infeasible: ..." (the reference itself
    needs more than the URDF effort on some joint: no controller can track it within the
    limit, so the RMS, soft-start and divergence goals do not apply; the applied torque must
    still stay within the limit), "ok" (every goal met) or "FAIL: " and the goals it misses."""
    if r["status"] in ("refused", "no limit in URDF", "crashed", "skipped") and not (
        r["status"] == "refused" and str(r.get("why", "")).startswith("limit:")
    ):
        return r["status"]
    fails = []
    for key, label in (("aw", "dsc-aw"), ("aw_soft", "dsc-aw+soft")):
        m = r.get(key)
        if m is not None and not m["u_over_limit"] <= 1.0:
            fails.append(f"{label} applied {m['u_over_limit']:.4g}x the limit")
    if not r.get("feasible", True):
        why = (f"infeasible: the reference needs {r['need_over_effort']:.2f}x the effort of "
               f"joint {r['worst_joint']}")  # fmt: skip
        if r["status"] == "refused":  # below gravity at the start pose
            return f"{why}; {r['why']}"
        if fails:
            return "FAIL: " + "; ".join(fails) + f" ({why})"
        outcome = "; ".join(f"{label} {_bounded(r[k]['status'])}" for k, label in
                            (("aw", "dsc-aw"), ("aw_soft", "dsc-aw+soft")))  # fmt: skip
        return f"{why} ({outcome})"
    if r["status"] == "refused":
        return "FAIL: " + str(r.get("why"))  # feasible, yet the limit was refused
    base = r["dsc"]
    if base["status"] != "ok":
        fails.append(f"unlimited dsc {base['status']}")
    for key, label in (("aw", "dsc-aw"), ("aw_soft", "dsc-aw+soft")):
        m = r[key]
        if m["status"] != "ok":
            fails.append(f"{label} {m['status']}")
        if base["status"] == "ok" and not m["rms"] <= 2.0 * base["rms"]:
            fails.append(f"{label} RMS {m['rms'] / base['rms']:.3g}x unlimited")
    s, note = r["aw_soft"], ""
    if not s["early"] <= s["late"]:
        need = r.get("soft_ref_need", {}).get(f"{SOFT:g}")
        longer = [(float(T), m) for T, m in r.get("aw_soft_longer", {}).items()
                  if m["status"] == "ok" and m["early"] <= m["late"]
                  and m["u_over_limit"] <= 1.0 and m["rms"] <= 2.0 * base["rms"]]  # fmt: skip
        why = (f"soft start {SOFT:g} s: peak {s['early']:.4g} > {s['late']:.4g} N m after 1 s"
               + (f" (the blend itself asks {need[0]:.4g} > {need[1]:.4g})" if need else ""))
        if longer:
            T, m = min(longer, key=lambda x: x[0])
            note = f" ({why}; with a {T:g} s blend {m['early']:.4g} <= {m['late']:.4g})"
        else:
            fails.append(why)
    return ("ok" + note) if not fails else "FAIL: " + "; ".join(fails)


def _done_rows(path: Path, t_final: float) -> dict:
    """Rows of an earlier (perhaps interrupted) run with this horizon, by (robot, tip); a torn
    last line is dropped, a later row replaces an earlier one unless it is a crash (a crashed
    row alone is rerun on the next call)."""
    done = {}
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                o = json.loads(line)
            except json.JSONDecodeError:
                continue
            k = (o["robot"], o.get("tip"))
            if o.get("t_final") == t_final and (o["status"] != "crashed" or k not in done):
                done[k] = o  # a crash does not hide a finished run of the same row
    return done


def robots(argv: list[str]) -> int:
    """The all-robots table (benchmarks/all_robots.py's chains) under the URDF effort limits."""
    import argparse
    import tempfile
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from all_robots import discover, extra_robots

    ap = argparse.ArgumentParser(prog="actuator_limits.py robots")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--only", default=None, help="comma-separated robot names")
    ap.add_argument("--redo", action="store_true",
                    help="rerun the selected rows even if the results file holds them")
    ap.add_argument("--table-only", action="store_true",
                    help="run nothing: write the table from the results file")
    args = ap.parse_args(argv)
    rows = discover() + extra_robots(Path(tempfile.mkdtemp()))
    if args.only:
        keep = set(args.only.split(","))
        unknown = keep - {r["robot"] for r in rows}
        if unknown:
            print(f"actuator_limits.py: unknown robot(s) {sorted(unknown)}; see "
                  "`python benchmarks/all_robots.py --list`", file=sys.stderr)  # fmt: skip
            return 2
    sel = [r for r in rows if not args.only or r["robot"] in keep]
    OUT.mkdir(exist_ok=True)
    done = _done_rows(ROBOTS_JSONL, args.t_final)
    key = lambda r: (r["robot"], r.get("tip"))  # noqa: E731
    todo = [r for r in sel if "skip" not in r and not args.table_only
            and (args.redo or key(r) not in done or done[key(r)]["status"] == "crashed")]
    if not args.table_only:
        print(f"{len(todo)} rows to run, {len(sel) - len(todo)} from {ROBOTS_JSONL.name}",
              flush=True)  # fmt: skip
    with open(ROBOTS_JSONL, "a") as f, ProcessPoolExecutor(args.workers) as ex:
        futs = {ex.submit(robot_row, r, args.t_final): r for r in todo}
        for fut in as_completed(futs):
            r = futs[fut]
            try:
                o = fut.result()
            except Exception as e:  # noqa: BLE001 - a crash is a row, not the end
                o = {**dict(zip(("robot", "tip"), key(r))), "t_final": args.t_final,
                     "status": "crashed",
                     "why": f"{type(e).__name__}: {e}"[:300]}  # fmt: skip
            done[key(r)] = o
            f.write(json.dumps(o, default=float) + "\n")
            f.flush()
            print(f"{o['robot']} {o.get('tip')}: {o['status']} "
                  f"({o.get('wall_s', 0):.0f} s)", flush=True)  # fmt: skip
    table = robots_table([done.get(key(r), {**r, "status": "skipped", "why": r.get("skip")})
                          for r in sel if key(r) in done or "skip" in r])  # fmt: skip
    (OUT / "actuator_limits_robots.md").write_text(table + "\n")
    print(table)
    return 1 if any(row_status(o) == "crashed" or row_status(o).startswith("FAIL")
                    for o in done.values()) else 0  # fmt: skip


def _cell(x, fmt="{:.3g}") -> str:
    return "" if x is None or (isinstance(x, float) and not np.isfinite(x)) else fmt.format(x)


def robots_table(rows: list[dict]) -> str:
    """The Markdown table of the robots study (one line per chain)."""
    head = ("| robot | tip | joints | reference needs / effort (worst joint) | dsc unlimited "
            "RMS [rad] | dsc-aw limited RMS (× unlimited) | dsc-aw + soft start RMS "
            "(× unlimited) | max \\|u\\|/limit | soft start: peak \\|u\\| 0-1 s / after [N m] "
            "| status |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        need = []
        if "need_over_effort" in r:
            feas = "feasible" if r["feasible"] else "**infeasible**"
            need.append(f"{r['need_over_effort']:.3g} ({r['worst_joint']}): {feas}")
        if r.get("unlimited_joints"):
            need.append(f"no limit in URDF on {', '.join(r['unlimited_joints'])}")
        need = "; ".join(need)
        base = (r.get("dsc") or {}).get("rms")
        cells = [r["robot"], r.get("tip") or "", str(r.get("n", "")), need, _cell(base, "{:.2e}")]
        for k in ("aw", "aw_soft"):
            m = r.get(k)
            cells.append("" if m is None else f"{_cell(m['rms'], '{:.2e}')} "
                         f"({_cell(m['rms'] / base if base else None, '{:.2f}')})")  # fmt: skip
        aw, soft = r.get("aw"), r.get("aw_soft")
        cells.append("" if aw is None else
                     f"{max(aw['u_over_limit'], soft['u_over_limit']):.6g}")  # fmt: skip
        cells.append("" if soft is None else f"{soft['early']:.3g} / {soft['late']:.3g}")
        status = row_status(r)
        if status in ("refused", "crashed", "skipped") and r.get("why"):
            status += f": {r['why']}"
        cells.append(status[:220].replace("|", "/"))
        lines.append("| " + " | ".join(cells) + " |")
    kinds = [row_status(r).split(":")[0].split(" (")[0] for r in rows]
    count = ", ".join(f"{kinds.count(k)} {k}" for k in dict.fromkeys(kinds))
    return "\n".join(lines) + f"\n\n{len(rows)} rows: {count}."


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "all"
    if what not in ("paper", "robots", "rates", "all"):
        print(f"actuator_limits.py: unknown mode {what!r}; choose paper, robots, rates or all",
              file=sys.stderr)  # fmt: skip
        sys.exit(2)
    if what in ("paper", "all"):
        paper()
    if what in ("rates", "all"):
        rates()
    if what in ("robots", "all"):
        sys.exit(robots(sys.argv[2:]))
