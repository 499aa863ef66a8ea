"""fjrobots' speed in one table: against a naive numpy baseline, the Pinocchio floor and MuJoCo.

    pip install -e ".[bench]"      # mujoco, a benchmark-only dependency (its rows are skipped
                                   # without it)
    python benchmarks/speed_table.py [--repeat 5] [--accuracy] [--markdown]

Everything runs in this one process, so the ratios compare like with like on whatever the
machine is doing at the time; absolute times on this shared 2-core machine move by +-30 %
from run to run, the ratios much less. Each time is the best of ``--repeat`` runs (the run
least disturbed by other load); the median is printed beside it for the whole runs.

Rows:

* **One right-hand side** of the closed loop (plant + observer + DSC, 11n states) for the
  paper's arm (n = 3) and synthetic 7- and 25-joint chains: the *Pinocchio floor* (the three
  rigid-body calls it cannot avoid, 2 ``aba`` + 1 ``rnea``, called from Python), the *naive
  numpy baseline* (:class:`fjrobots.simulation.ClosedLoop`, one concept per module), and the fused
  path (:class:`fjrobots.simulation.fused.FusedClosedLoop`) for one state and per state in the batch
  of three Radau stages.
* **The 10 s paper run**: ``fjrobots.simulate`` (the fused loop under fjrobots' own Radau;
  and with ``method="Radau9"``, its 5-stage order-9 Radau IIA, at rtol 1e-7),
  scipy's Radau on the same fused loop and exact Jacobian, and the naive baseline (plain loop,
  scipy Radau with finite-difference Jacobians); MuJoCo stepping the same flexible-joint plant
  (benchmarks/mujoco_plant.py: rotor hinges + tendon springs, agreement 7e-16 rad) for 10 s,
  bare and under a 1 kHz Python PD. ``--accuracy`` adds max |q - q_ref| and |u - u_ref| over
  t >= 1 s against a run at rtol 1e-8 (about 40 s more).
* **The real-time controller step** (``RealTimeDSC.step``) at 7 joints, fast and plain.
"""

from __future__ import annotations

import argparse
import importlib
import platform
import statistics
import sys
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _chains import chain_reference, chain_robot  # noqa: E402
from realtime_step import bench_fresh  # noqa: E402
from scaling import chain_loop, per_call_us  # noqa: E402

import fjrobots as fj  # noqa: E402
from fjrobots.simulation.fused import FusedClosedLoop  # noqa: E402

sim = importlib.import_module("fjrobots.simulation.ideal")


def rhs_rows(repeat: int) -> list[tuple]:
    rows = []
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        loops = [("paper arm", fj.simulation.build_closed_loop(fj.paper_scenario()))]
        for n in (7, 25):
            loops.append((f"chain {n}", chain_loop(n, Path(tmp))[1]))
        for name, loop in loops:
            n = loop.layout.n
            fused = FusedClosedLoop(loop)
            y = 0.1 * rng.standard_normal(loop.layout.size)
            Y = y + 1e-3 * rng.standard_normal((3, y.size))
            ts = np.array([0.3, 0.31, 0.32])
            fused.stages(ts, Y)
            model = loop.plant.rigid.model
            data = model.createData()
            q, v, tau = (rng.standard_normal(n) for _ in range(3))
            floor = 2 * per_call_us(
                lambda: pin.aba(model, data, q, v, tau), repeat=repeat
            ) + per_call_us(lambda: pin.rnea(model, data, q, v, tau), repeat=repeat)
            naive = per_call_us(lambda: loop(0.3, y), repeat=repeat)
            one = per_call_us(lambda: fused(0.3, y), repeat=repeat)
            batch = per_call_us(lambda: fused.stages(ts, Y), repeat=repeat) / 3
            label = f"rhs, {name} (n = {n})"
            rows.append((f"{label}: Pinocchio floor, 2 aba + 1 rnea", floor, floor, naive))
            rows.append((f"{label}: naive numpy (ClosedLoop)", naive, floor, naive))
            rows.append((f"{label}: fjrobots, one state", one, floor, naive))
            rows.append((f"{label}: fjrobots, per state of 3 stages", batch, floor, naive))
    return rows


def _scipy_radau_on_fused(scenario):
    """simulate() with the fused loop stepped by scipy's Radau instead of fjrobots'."""
    original = sim._integrate_lean

    def via_scipy(fun, y0, t_out, opts, report, loop):
        return sim._integrate_scipy(fun, fun.jac, y0, t_out, opts, report, loop)

    sim._integrate_lean = via_scipy
    try:
        return fj.simulate(scenario)
    finally:
        sim._integrate_lean = original


def run_rows(repeat: int, accuracy: bool) -> tuple[list[tuple], dict]:
    s = fj.paper_scenario()
    fj.simulate(fj.paper_scenario(t_final=0.05))  # load the compiled kernels once
    s9 = fj.paper_scenario(integrator=fj.IntegratorOptions(method="Radau9", rtol=1e-7, atol=1e-9))
    fj.simulate(fj.paper_scenario(t_final=0.05, integrator=s9.integrator))
    runs = {
        "fjrobots.simulate (own Radau, fused loop)": lambda: fj.simulate(s),
        "fjrobots.simulate, method Radau9 (order 9), rtol 1e-7": lambda: fj.simulate(s9),
        "scipy Radau, same fused loop + exact Jacobian": lambda: _scipy_radau_on_fused(s),
        "naive: ClosedLoop + scipy Radau, f.d. Jacobian": lambda: fj.simulate(s, fast=False),
    }
    out, results = [], {}
    for name, fn in runs.items():
        walls = []
        for i in range(repeat if "naive" not in name else max(1, repeat // 2)):
            r = fn()
            walls.append(r.stats["wall_time"])
        results[name] = r
        out.append((name, min(walls), statistics.median(walls), r.stats["nsteps"],
                    r.stats["nfev"]))  # fmt: skip
    acc = {}
    if accuracy:
        tight = fj.paper_scenario(integrator=fj.IntegratorOptions(rtol=1e-8, atol=1e-10))
        ref = fj.simulate(tight)
        late = ref.t >= 1.0
        for name, r in results.items():
            acc[name] = (float(np.abs(r.q[late] - ref.q[late]).max()),
                         float(np.abs(r.u[late] - ref.u[late]).max()))  # fmt: skip
    return out, acc


def mujoco_rows(repeat: int) -> list[tuple] | None:
    try:
        import mujoco
    except ImportError:
        return None
    from mujoco_plant import pd_runs

    run, bare, steps = pd_runs(mujoco, 10.0)
    b = [bare() for _ in range(repeat)]
    p = [run()[0] for _ in range(max(1, repeat // 2))]
    return [
        (
            f"MuJoCo {mujoco.__version__}: bare plant, 10 s at h = 1e-4 s (Euler)",
            min(b),
            statistics.median(b),
            steps,
            None,
        ),
        ("MuJoCo: plant + 1 kHz Python motor PD", min(p), statistics.median(p), steps, None),
    ]


def realtime_rows(calls: int) -> list[tuple]:
    robot, ref = chain_robot(7), chain_reference(7)
    fast, rnea = bench_fresh(robot, ref, calls, "euler", True)
    plain, _ = bench_fresh(robot, ref, calls, "euler", False)
    return [("RealTimeDSC.step, chain 7: fjrobots (fast)", fast * 1e6, plain * 1e6, rnea * 1e6),
            ("RealTimeDSC.step, chain 7: naive numpy (fast=False)", plain * 1e6, plain * 1e6,
             rnea * 1e6)]  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs per row; the best is shown")
    ap.add_argument("--accuracy", action="store_true", help="against an rtol 1e-8 run (+40 s)")
    ap.add_argument("--calls", type=int, default=2000, help="real-time steps per repeat")
    args = ap.parse_args(argv)

    print(f"machine: {platform.machine()}, {_cpu()}, {_cores()} cores; python "
          f"{platform.python_version()}, pinocchio {pin.__version__}, numpy {np.__version__}, "
          f"fjrobots {fj.__version__}")  # fmt: skip
    print()
    print("| one closed-loop right-hand side | µs | x Pinocchio floor | naive / this |")
    print("|---|---:|---:|---:|")
    for name, us, floor, naive in rhs_rows(args.repeat):
        print(f"| {name} | {us:.1f} | {us / floor:.2f} | {naive / us:.1f} |", flush=True)
    print()
    runs, acc = run_rows(args.repeat, args.accuracy)
    mj = mujoco_rows(args.repeat)
    ours = runs[0][1]
    head = "| the 10 s paper run | wall [s], best | median | x real time | steps | rhs evals |"
    head += " this / fjrobots |"
    sep = "|---|---:|---:|---:|---:|---:|---:|"
    if acc:
        head += " max dq, t>=1 [rad] | max du, t>=1 [N m] |"
        sep += "---:|---:|"
    print(head)
    print(sep)
    for name, best, med, steps, nfev in runs + (mj or []):
        line = (f"| {name} | {best:.3f} | {med:.3f} | {10.0 / best:.1f} | {steps} | "
                f"{nfev if nfev is not None else '-'} | {best / ours:.2f} |")  # fmt: skip
        if acc:
            dq, du = acc.get(name, (None, None))
            line += f" {dq:.1e} | {du:.1e} |" if dq is not None else " - | - |"
        print(line, flush=True)
    if mj is None:
        print("(MuJoCo rows skipped: pip install -e '.[bench]')")
    print()
    print("| real-time controller step | µs | x one rnea | naive / this |")
    print("|---|---:|---:|---:|")
    for name, us, plain, rnea in realtime_rows(args.calls):
        print(f"| {name} | {us:.1f} | {us / rnea:.0f} | {plain / us:.1f} |")
    return 0


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _cores() -> int:
    import os

    return os.cpu_count() or 1


if __name__ == "__main__":
    sys.exit(main())
