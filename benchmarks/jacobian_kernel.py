"""Does the compiled Jacobian (kernels.loop_jacobian) shorten the implicit simulation?

    python benchmarks/jacobian_kernel.py [--repeat 7]

``FusedClosedLoop.jac`` builds the fused loop's exact Jacobian by the chain rule in one
compiled kernel; ``jac_reference`` is the same chain rule in NumPy matrix products. This
times, in one process and interleaved (the ratio survives a loaded machine):

- one call of each, on the paper arm (33 states) and a 7-joint chain (77 states);
- the default 10 s paper run (Radau9) and the 3-stage Radau at rtol 1e-6, each with the
  compiled Jacobian and with the NumPy one swapped in: wall time, Jacobian evaluations,
  and the largest difference between the two runs' q (the same steps: identical to rounding).

Best of ``--repeat``; CPU seconds (``time.process_time``) for the call timings, the run's own
wall clock (``stats["wall_time"]``) for the runs.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

import fjrobots as fj
from fjrobots.simulation.fused import FusedClosedLoop


def per_call(fused: FusedClosedLoop, name: str, k: int = 200) -> float:
    y = 0.3 * np.random.default_rng(0).normal(size=fused.layout.size)
    f = getattr(fused, name)
    t0 = time.process_time()
    for _ in range(k):
        f(1.0, y)
    return (time.process_time() - t0) / k


def run(method: str | None, rtol: float | None, numpy_jac: bool) -> fj.SimulationResult:
    s = fj.paper_scenario()
    if method is not None:
        s = fj.paper_scenario(integrator=fj.IntegratorOptions(method=method, rtol=rtol,
                                                              atol=1e-8))  # fmt: skip
    saved = FusedClosedLoop.jac
    if numpy_jac:
        FusedClosedLoop.jac = FusedClosedLoop.jac_reference
    try:
        return fj.simulate(s)
    finally:
        FusedClosedLoop.jac = saved


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    chain = fj.load_robot(fj.model.write_serial_chain_urdf(
        Path(tempfile.mkdtemp()) / "chain7.urdf", 7), J=0.2, B=0.05, Km=400.0)  # fmt: skip
    cases = {"paper arm (33 states)": fj.paper_scenario(),
             "7-joint chain (77 states)": fj.Scenario(
                 robot=chain, gains=fj.paper_scenario().gains,
                 reference=fj.reference.default_reference(chain.rigid),
                 initial=fj.InitialState(q=0.1))}  # fmt: skip
    print("| loop | compiled jac [µs] | NumPy jac_reference [µs] | ratio |")
    print("|---|---:|---:|---:|")
    for label, s in cases.items():
        fused = FusedClosedLoop(fj.simulation.build_closed_loop(s))
        a = min(per_call(fused, "jac") for _ in range(args.repeat))
        b = min(per_call(fused, "jac_reference") for _ in range(args.repeat))
        print(f"| {label} | {1e6 * a:.0f} | {1e6 * b:.0f} | {a / b:.2f} |")
    print()
    print("| run | njev | compiled: wall [s] | NumPy: wall [s] | ratio | max abs dq [rad] |")
    print("|---|---:|---:|---:|---:|---:|")
    for method, rtol, label in ((None, None, "default (Radau9), 10 s"),
                                ("Radau", 1e-6, "Radau rtol 1e-6, 10 s")):  # fmt: skip
        run(method, rtol, False), run(method, rtol, True)  # warm
        walls: dict[bool, list[float]] = {False: [], True: []}
        runs = {}
        for _ in range(args.repeat):
            for numpy_jac in (False, True):
                runs[numpy_jac] = run(method, rtol, numpy_jac)
                walls[numpy_jac].append(runs[numpy_jac].stats["wall_time"])
        dq = float(np.abs(runs[True].q - runs[False].q).max())
        a, b = min(walls[False]), min(walls[True])
        print(f"| {label} | {runs[False].stats['njev']} | {a:.3f} | {b:.3f} | {a / b:.2f} "
              f"| {dq:.1e} |")


if __name__ == "__main__":
    main()
