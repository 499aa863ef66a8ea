"""Which method and tolerances the default 10 s paper run should use (issue 14).

    python benchmarks/default_integrator.py [--repeat 3] [--grid] [--ratio]

Each candidate runs the paper scenario for 10 s; its wall time (best of ``--repeat``) is set
against its accuracy over t >= 1 s, max |q - q_ref| [rad] and max |u - u_ref| [N m], where the
reference is the 5-stage Radau IIA at rtol 1e-10, atol 1e-12 (itself checked against the
3-stage method at rtol 1e-9). Goal: <= 0.12 s at |dq| <= 1e-6 rad and |du| <= 0.01 N m.
``--ratio`` only times the new default against the former one (Radau, rtol 1e-6),
interleaved in this process, best of ``--repeat``: the ratio survives a loaded machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import fjrobots as fj

CANDIDATES = [
    ("Radau", 1e-6, 1e-8),
    ("Radau9", 1e-7, 1e-8),
    ("Radau9", 3e-7, 1e-8),
    ("Radau9", 1e-6, 1e-8),
]
GRID = [("Radau9", r, a) for r in (2e-7, 3e-7, 5e-7, 1e-6) for a in (1e-10, 1e-9, 1e-8, 1e-7)]


def run(method: str, rtol: float, atol: float) -> fj.SimulationResult:
    opts = fj.IntegratorOptions(method=method, rtol=rtol, atol=atol)
    return fj.simulate(fj.paper_scenario(integrator=opts))


def errors(r: fj.SimulationResult, ref: fj.SimulationResult) -> tuple[float, float]:
    late = r.t >= 1.0
    return (float(np.abs(r.q[late] - ref.q[late]).max()),
            float(np.abs(r.u[late] - ref.u[late]).max()))  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--grid", action="store_true", help="also rtol x atol for Radau9")
    ap.add_argument("--ratio", action="store_true", help="new default / former, interleaved")
    args = ap.parse_args()
    if args.ratio:
        old, new = [], []
        run("Radau", 1e-6, 1e-8), run("Radau9", 2e-7, 1e-8)  # warm
        for _ in range(args.repeat):
            old.append(run("Radau", 1e-6, 1e-8).stats["wall_time"])
            new.append(run("Radau9", 2e-7, 1e-8).stats["wall_time"])
        print(f"Radau rtol 1e-6: {min(old):.3f} s, Radau9 rtol 2e-7: {min(new):.3f} s "
              f"(best of {args.repeat}), ratio {min(new) / min(old):.2f}")
        return
    ref = run("Radau9", 1e-10, 1e-12)
    check = run("Radau", 1e-9, 1e-11)
    dq, du = errors(check, ref)
    print(f"reference Radau9 rtol 1e-10 vs Radau rtol 1e-9: |dq| {dq:.1e} rad, |du| {du:.1e} N m")
    print("| method | rtol | atol | wall [s], best | steps | rhs evals | max dq, t>=1 [rad] "
          "| max du, t>=1 [N m] |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for method, rtol, atol in CANDIDATES + (GRID if args.grid else []):
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            r = run(method, rtol, atol)
            walls.append(r.stats["wall_time"])
            del t0
        dq, du = errors(r, ref)
        print(f"| {method} | {rtol:g} | {atol:g} | {min(walls):.3f} | {r.stats['nsteps']} | "
              f"{r.stats['nfev']} | {dq:.1e} | {du:.1e} |", flush=True)


if __name__ == "__main__":
    main()
