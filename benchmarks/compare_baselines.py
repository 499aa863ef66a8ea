"""The DSC against its baselines on the paper's arm: three settings, tables and figures.

    python benchmarks/compare_baselines.py

1. the paper's arm at 1 kHz (the `fjrobots compare-controllers` default);
2. the same arm with stiff joints (Km = 300 N m/rad instead of 15), where the classic
   motor-side regulators' stability condition Km > max |dG/dq| holds;
3. the paper's arm at 1 kHz with a 300 N m torque limit (at 100 N m the DSC loses the arm).
Writes benchmarks/figures/compare_*.png and prints Markdown tables.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import fjrobots
from fjrobots import RealisticLoop
from fjrobots.compare_controllers import (
    compare_controllers,
    comparison_figure,
    format_comparison_table,
)

FIG = Path(__file__).resolve().parent / "figures"


def gravity_gradient_bound(robot, samples: int = 2000) -> float:
    """max over random q of the spectral norm of dG/dq (central differences)."""
    dyn = robot.create_dynamics()
    best = 0.0
    for q in np.random.default_rng(0).uniform(-np.pi, np.pi, (samples, robot.n)):
        jac = np.column_stack([(dyn.gravity(q + 1e-6 * e) - dyn.gravity(q - 1e-6 * e)) / 2e-6
                               for e in np.eye(robot.n)])  # fmt: skip
        best = max(best, float(np.linalg.norm(jac, 2)))
    return best


def main() -> int:
    sc = fjrobots.paper_scenario(t_final=10.0)
    print(f"paper arm: max |dG/dq| = {gravity_gradient_bound(sc.robot):.1f} N m/rad, Km = 15")
    settings = {
        "paper": (sc, RealisticLoop(rate=1000), "paper arm, 1 kHz"),
        "stiff": (sc.replace(robot=sc.robot.replace(Km=300.0)), RealisticLoop(rate=1000),
                  "paper arm with Km = 300 N m/rad, 1 kHz"),
        "limit300": (sc, RealisticLoop(rate=1000, torque_limit=300.0),
                     "paper arm, 1 kHz, |u| <= 300 N m"),
    }  # fmt: skip
    for tag, (scen, loop, title) in settings.items():
        results, metrics = compare_controllers(scen, loop)
        comparison_figure(results, FIG / f"compare_{tag}.png", title=title)
        print(f"\n### {title}\n")
        print(format_comparison_table(metrics, markdown=True), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
