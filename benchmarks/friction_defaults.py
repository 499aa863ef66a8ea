"""The xArm7 of issue 10: default J, B, Km with and without the URDF's damping F, and what the
divergence check reports.

    python benchmarks/friction_defaults.py

10 s of the default reference in the ideal loop, default gains, RMS |q - q_d| over [5, 10] s
per joint. Rows: Km from the link inertia alone (the old default, Km = ω_j² m_i), the default
Km = ω_j sqrt((ω_j m_i)² + (c F_i)²) for c = 1 and, to show the rule is not a tuned optimum,
c = 0.2, 0.5, 2; and the URDF's damping dropped (F = 0). Prints a Markdown table.
"""

from __future__ import annotations

import numpy as np

import fjrobots as fj
from fjrobots.model.actuators import effective_inertias
from fjrobots.simulation.metrics import rms_over


def run(label: str, robot) -> str:
    res = fj.simulate(fj.default_scenario(robot, t_final=10.0), throw=False)
    rms = rms_over(res.t, res.tracking_error, 5.0, float(res.t[-1]))
    worst = "-" if rms is None else f"{rms.max():.2e} ({robot.joint_names[int(rms.argmax())]})"
    d = res.divergence
    what = res.status if d is None else (f"{res.status} at {d['t']:.3g} s, {d['joint']}, "
                                         f"{d['reason']}")  # fmt: skip
    return f"| {label} | {what} | {worst} | {res.stats['wall_time']:.1f} |"


def main() -> None:
    base = fj.load_robot("xarm7")
    m, F = effective_inertias(base.rigid), np.asarray(base.F)
    rows = ["| Km | outcome | worst RMS [5, 10] s [rad] | wall [s] |", "|---|---|---|---|"]
    for label, c in (("ω_j² m (F ignored)", 0.0), ("c = 0.2", 0.2), ("c = 0.5", 0.5),
                     ("c = 1 (default)", 1.0), ("c = 2", 2.0)):  # fmt: skip
        Km = 20.0 * np.hypot(20.0 * m, c * F)
        J = 0.1 * m
        robot = fj.load_robot("xarm7", Km=Km, J=J, B=2 * 0.01 * np.sqrt(Km * J))
        rows.append(run(label, robot))
    rows.append(run("default, F = 0", fj.load_robot("xarm7", F=0.0)))
    print("\n".join(rows))


if __name__ == "__main__":
    main()
