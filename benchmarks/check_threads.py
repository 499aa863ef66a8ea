"""The pre-run check's cost on one BLAS thread against BLAS's own thread count.

    python benchmarks/check_threads.py [--joints 7,12,25] [--repeats 3]

``check_design`` of the default design (ideal loop, 8 frozen times and the periodic check)
on the synthetic chains of ``--joints`` links (benchmarks/_chains.py's URDF writer), timed in
one process with BLAS held to one thread (what ``check_design`` does) and with BLAS's own count
(one thread per core), the best of ``--repeats``; the ratio is the second over the first. Run it
on a quiet machine and again beside other work (a second copy, a sweep): the second case is
where threads of a BLAS that starts one per core wait on each other.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from threadpoolctl import threadpool_info

import fjrobots.simulation.linear_check as lc
from fjrobots.model.chains import write_serial_chain_urdf
from fjrobots.model.loading import load_robot
from fjrobots.simulation.defaults import default_scenario


def best(fn, repeats: int) -> float:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return min(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--joints", default="7,12,25")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    folder = Path(tempfile.mkdtemp())
    threads = max(i["num_threads"] for i in threadpool_info())
    print(f"BLAS threads by default: {threads}; load average {os.getloadavg()[0]:.2f}\n")
    print("| links | one thread [s] | default threads [s] | ratio |\n|---|---|---|---|")
    for n in (int(x) for x in a.joints.split(",")):
        robot = load_robot(str(write_serial_chain_urdf(folder / f"c{n}.urdf", n)),
                           J=0.05, B=1.0, Km=2000.0)  # fmt: skip
        sc = default_scenario(robot, t_final=10.0, warn_limits=False)
        one = best(lambda: lc.check_design(sc), a.repeats)
        held = lc._one_blas_thread
        lc._one_blas_thread = lambda: threadpool_limits_none()
        try:
            many = best(lambda: lc.check_design(sc), a.repeats)
        finally:
            lc._one_blas_thread = held
        print(f"| {n} | {one:.2f} | {many:.2f} | {many / one:.1f} |", flush=True)


def threadpool_limits_none():
    """A context that leaves BLAS's thread count as it is."""
    import contextlib

    return contextlib.nullcontext()


if __name__ == "__main__":
    main()
