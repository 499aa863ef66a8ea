"""Timing of the paper's scenario: one right-hand side per backend, and the whole 10 s run.

Run: ``python benchmarks/bench_paper.py [--t-final 10] [--repeat 3]``. Prints one table.
Ratios are against the Pinocchio floor measured in the same process: the rigid-body calls one
closed-loop right-hand side cannot avoid (two ABA and one RNEA).
"""

from __future__ import annotations

import argparse
import platform
import timeit

import numpy as np
import pinocchio as pin

import fjrobots as fj


def per_call_us(fn, number: int = 2000, repeat: int = 5) -> float:
    """Best-of-``repeat`` mean time of one call [µs]."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3, help="whole runs per backend (best taken)")
    args = ap.parse_args()

    rng = np.random.default_rng(0)
    rows = []
    model = fj.model.load_rigid_model(fj.model.paper_urdf_path()).model
    data = model.createData()
    q, v, tau = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    floor = (2 * per_call_us(lambda: pin.aba(model, data, q, v, tau))
             + per_call_us(lambda: pin.rnea(model, data, q, v, tau)))  # fmt: skip
    rows.append(("Pinocchio floor: 2 aba + 1 rnea", floor, None, None))

    from fjrobots.simulation.fused import FusedClosedLoop

    for backend, fused in (("pinocchio", True), ("pinocchio", False), ("analytic", False)):
        scenario = fj.paper_scenario(backend=backend, t_final=args.t_final)
        loop = fj.simulation.build_closed_loop(scenario)
        y0 = loop.initial_state(**scenario.initial.resolve(3))
        label = f"{backend}{' fused' if fused else ' plain'}"
        if fused:
            f = FusedClosedLoop(loop)
            rows.append((f"{label}: one closed-loop rhs", per_call_us(lambda: f(0.1, y0)),
                         None, None))  # fmt: skip
            rows.append((f"{label}: exact Jacobian (33x33)",
                         per_call_us(lambda: f.jac(0.1, y0), number=500), None, None))
        else:
            rows.append((f"{label}: one closed-loop rhs",
                         per_call_us(lambda loop=loop, y0=y0: loop(0.1, y0)), None, None))
        walls, nfev = [], 0
        for _ in range(args.repeat):
            r = fj.simulate(scenario, fast=fused)
            walls.append(r.stats["wall_time"])
            nfev = r.stats["nfev"]
        jac = "exact jac" if r.stats["fast"] else "f.d. jac"
        rows.append((f"{label}: {args.t_final:g} s run ({r.stats['method']}, {jac})", None,
                     min(walls), nfev))  # fmt: skip

    print(f"machine: {platform.processor() or platform.machine()}, python "
          f"{platform.python_version()}, pinocchio {pin.__version__}, numpy {np.__version__}")
    print(f"{'what':<50} {'µs/call':>9} {'x floor':>8} {'wall [s]':>9} {'rhs evals':>10}"
          f" {'x real time':>11}")  # fmt: skip
    for name, us, wall, nfev in rows:
        print(
            f"{name:<50} "
            + (f"{us:>9.1f} {us / floor:>8.1f} " if us is not None else f"{'':>9} {'':>8} ")
            + (f"{wall:>9.2f} {nfev:>10d} {args.t_final / wall:>11.2f}" if wall else "")
        )


if __name__ == "__main__":
    main()
