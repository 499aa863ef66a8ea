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
robots: Panda (fingers locked), UR5, Kinova at 1 kHz with their URDF effort limits, default
  scenario: dsc unlimited; dsc-aw with the limits, with and without the soft start; the peak
  applied torque over the first second against that over the rest.
rates: the torque rate limit (a second saturation) on both starts.
Writes benchmarks/results/actuator_limits_{paper,robots}.csv and prints Markdown tables.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

import fjrobots
from fjrobots.simulation.defaults import equilibrium_initial_state
from fjrobots.simulation.metrics import rms_over
from fjrobots.simulation.sampled import RealisticLoop, simulate_sampled
from fjrobots.simulation.scenario import paper_scenario

OUT = Path(__file__).resolve().parent / "results"
LIMITS = (30.0, 50.0, 100.0, 300.0, 1000.0)
SOFT = 2.0


def reference_torque(scenario, t_final: float, dt: float = 1e-4) -> np.ndarray:
    """u_ref(t) (N, n): the torque that makes the flexible-joint robot follow q_d exactly."""
    r = scenario.robot
    dyn = r.create_dynamics()
    t = np.arange(0.0, t_final + dt / 2, dt)
    s = scenario.reference.sample(t)
    tau = np.array([dyn.inverse_dynamics(q, v, a) for q, v, a in zip(s.q, s.v, s.a)])
    tau = tau + r.F * s.v
    d1 = np.gradient(tau, dt, axis=0)
    d2 = np.gradient(d1, dt, axis=0)
    vm = s.v + d1 / r.Km  # q̇m_d
    am = s.a + d2 / r.Km  # q̈m_d
    return r.J * am + r.B * vm + tau


def run(sc, loop, ctrl):
    res = simulate_sampled(sc, loop, controller=ctrl, throw=False)
    t = res.t
    e = rms_over(t, res.tracking_error, 3.0, t[-1]) if res.success else None
    lim = res.torque_limit
    over = float(np.max(np.abs(res.u) - lim)) if lim is not None else float("nan")
    early = np.abs(res.u[t < 1.0]).max()
    late = np.abs(res.u[t >= 1.0]).max() if res.success else float("nan")
    return {
        "rms": float(np.sqrt(np.mean(e**2))) if e is not None else float("nan"),
        "peak": float(np.abs(res.u).max()),
        "over": over,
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
        for ctrl, start, s, loop in (
            ("dsc", "paper", sc, RealisticLoop(torque_limit=L)),
            ("dsc-aw", "paper", sc, RealisticLoop(torque_limit=L)),
            ("dsc", "rest+soft", rest, RealisticLoop(torque_limit=L, soft_start=SOFT)),
            ("dsc-aw", "rest+soft", rest, RealisticLoop(torque_limit=L, soft_start=SOFT)),
        ):
            m = run(s, loop, ctrl)
            rows.append((f"{L:g}", ctrl, start, m))
            print(f"  {L:g} {ctrl} {start}: {m}", flush=True)
    _table("paper", rows, base["rms"])


def rates() -> None:
    """The rate limit as a second saturation: paper start at 100 N m with 1e4 and 2e3 N m/s
    (the tracking itself moves the torque by at most ~25 N m/s), rest + soft start at 30 N m
    with 50 N m/s."""
    sc = paper_scenario(t_final=10.0)
    rest = sc.replace(initial=equilibrium_initial_state(sc.robot, 0.5))
    rows = []
    for start, s, L, R, soft in (("paper", sc, 100.0, 1e4, 0.0), ("paper", sc, 100.0, 2e3, 0.0),
                                 ("rest+soft", rest, 30.0, 50.0, SOFT)):  # fmt: skip
        for ctrl in ("dsc", "dsc-aw"):
            loop = RealisticLoop(torque_limit=L, torque_rate_limit=R, soft_start=soft)
            m = run(s, loop, ctrl)
            rate = m["max_rate"]
            rows.append((f"{L:g}", f"{R:g}", ctrl, start, m, rate))
            print(f"  {L:g} N m, {R:g} N m/s, {ctrl} {start}: {m} max rate {rate:.6g}", flush=True)
    print("\n| limit [N m] | rate limit [N m/s] | controller | start | RMS [3,10] s [rad] | "
          "max \\|du/dt\\| [N m/s] | status |")
    print("|---|---|---|---|---|---|---|")
    for L, R, c, st, m, rate in rows:
        print(f"| {L} | {R} | {c} | {st} | {m['rms']:.3e} | {rate:.6g} | {m['status']} |")


def robots() -> None:
    rows = []
    for name, lock in (("panda", {"panda_finger_joint1": 0.0}), ("ur5", None),
                       ("kinova", None)):  # fmt: skip
        robot = fjrobots.load_robot(name, lock=lock)
        sc = fjrobots.default_scenario(robot, t_final=10.0)
        eff = np.asarray(robot.rigid.effort_limits)
        base = run(sc, RealisticLoop(), "dsc")
        rows.append((name, "none", "dsc", "default", base))
        print(f"{name}: effort limits {eff.round(1).tolist()}; dsc unlimited {base}", flush=True)
        for ctrl, soft in (("dsc", 0.0), ("dsc-aw", 0.0), ("dsc", SOFT), ("dsc-aw", SOFT)):
            m = run(sc, RealisticLoop(torque_limit="urdf", soft_start=soft), ctrl)
            rows.append((name, "urdf", ctrl, "soft" if soft else "default", m))
            print(f"  {name} {ctrl} soft={soft:g}: {m}", flush=True)
    _robot_table(rows)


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


def _robot_table(rows) -> None:
    OUT.mkdir(exist_ok=True)
    with open(OUT / "actuator_limits_robots.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["robot", "limit", "controller", "start", *rows[0][4]])
        for r in rows:
            w.writerow([*r[:4], *r[4].values()])
    base = {r[0]: r[4]["rms"] for r in rows if r[1] == "none"}
    print("\n| robot | limit | controller | start | RMS [3,10] s [rad] | / unlimited | "
          "max(\\|u\\| - limit) | peak \\|u\\| 0-1 s | peak \\|u\\| 1-10 s | status |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, L, c, s, m in rows:
        print(f"| {name} | {L} | {c} | {s} | {m['rms']:.3e} | {m['rms'] / base[name]:.2f} | "
              f"{m['over']:.3g} | {m['early']:.3g} | {m['late']:.3g} | {m['status']} |")  # fmt: skip


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "all"
    if what in ("paper", "all"):
        paper()
    if what in ("robots", "all"):
        robots()
    if what in ("rates", "all"):
        rates()
