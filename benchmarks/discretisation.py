"""How to discretise the DSC's observer and filters: distance of the sampled loop to the ideal.

    python benchmarks/discretisation.py [--t-final 1]

For each discretisation of :class:`fjrobots.RealTimeDSC` (euler, zoh, rk4) and control rate,
runs the paper's scenario through the sampled loop and reports max_t |q - q_ideal| over the
horizon, q_ideal from ``fjrobots.simulate`` (Radau, rtol 1e-8). Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import fjrobots
from fjrobots import RealisticLoop, simulate_sampled


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-final", type=float, default=1.0)
    p.add_argument("--rates", default="500,1000,2000,5000,10000,20000")
    args = p.parse_args(argv)
    sc = fjrobots.paper_scenario(
        t_final=args.t_final, integrator=fjrobots.IntegratorOptions(rtol=1e-8, atol=1e-10)
    )
    ideal = fjrobots.simulate(sc)
    rates = [float(r) for r in args.rates.split(",")]
    print("| rate [Hz] | euler | zoh | rk4 |")
    print("|---|---|---|---|")
    for rate in rates:
        cells = []
        for disc in ("euler", "zoh", "rk4"):
            r = simulate_sampled(sc, RealisticLoop(rate=rate, discretisation=disc), throw=False)
            if not r.success:
                cells.append(f"diverged at {r.t[-1]:.3g} s")
                continue
            qi = np.column_stack([np.interp(r.t, ideal.t, ideal.q[:, j]) for j in range(3)])
            cells.append(f"{np.abs(r.q - qi).max():.2e}")
        print(f"| {rate:g} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
