"""Sweep throughput: robot-seconds simulated per wall second, one core and both cores.

    python benchmarks/sweep_throughput.py [--runs 8] [--t-final 2]

For the paper's arm (paper scenario) and a 7-joint chain
(``fjrobots.model.write_serial_chain_urdf``, the toolkit's default scenario), a grid of ``--runs``
values of ``gains.k1`` (±10 % around the scenario's) is swept with
:func:`fjrobots.studies.sweep.run_sweep` in the sampled loop (1 kHz DSC) and in the ideal loop
(``controller=ideal``: ``fjrobots.simulate``), with 1 and 2 worker processes, each into a
fresh CSV. Reports runs x horizon / wall time (worker start-up included: what a user waits
for), and the 2-worker speed-up measured in the same process. The machine is shared: the speed-up is
bounded by what the other users leave free.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import fjrobots as fj
from fjrobots.studies.sweep import SweepSpec, parse_parameter, run_sweep


def throughput(scenario, controller: str, runs: int, t_final: float, workers: int,
               tmp: Path) -> float:  # fmt: skip
    k1 = ",".join(f"{x:.6g}" for x in scenario.gains.k1 * np.linspace(0.9, 1.1, runs))
    axes = (parse_parameter(f"gains.k1={k1}"),)
    fixed = {"controller": controller}
    spec = SweepSpec(scenario=scenario, t_final=t_final, settle=t_final / 2, axes=axes,
                     fixed=fixed)  # fmt: skip
    out = tmp / f"{controller}-{workers}-{time.monotonic_ns()}.csv"
    t0 = time.perf_counter()
    c = run_sweep(spec, out, workers=workers, progress=False)
    wall = time.perf_counter() - t0
    assert c["ran"] == runs
    return runs * t_final / wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--t-final", type=float, default=2.0)
    args = ap.parse_args(argv)
    print(f"machine: {platform.machine()}, 2 cores shared, python {platform.python_version()}")
    print("| robot | loop | 1 worker [robot-s / s] | 2 workers [robot-s / s] | speed-up |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        chain = fj.model.write_serial_chain_urdf(tmp / "chain7.urdf", 7)
        robots = (
            ("paper arm", fj.paper_scenario()),
            ("chain 7", fj.default_scenario(fj.load_robot(chain))),
        )
        for name, sc in robots:
            for controller, label in (("dsc", "sampled 1 kHz"), ("ideal", "ideal (simulate)")):
                one = throughput(sc, controller, args.runs, args.t_final, 1, tmp)
                two = throughput(sc, controller, args.runs, args.t_final, 2, tmp)
                print(f"| {name} | {label} | {one:.2f} | {two:.2f} | {two / one:.2f} |",
                      flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
