"""The DSC against its baselines on the paper's arm: three settings, tables and figures.

    python benchmarks/compare_baselines.py [--robot panda]

1. the paper's arm at 1 kHz (the `fjrobots compare-controllers` default);
2. the same arm with stiff joints (Km = 300 N m/rad instead of 15), where the classic
   motor-side regulators' stability condition Km > max |dG/dq| holds;
3. the paper's arm at 1 kHz with a 300 N m torque limit (at 100 N m the DSC loses the arm).
Writes benchmarks/figures/compare_*.png and prints Markdown tables.

``--robot panda``: the Panda (fingers locked) with its default joints, gains and scenario.
First the baselines' gain grids (6 s at 1 kHz, RMS error over [3, 6] s): motor-pd with
Kp = a Km, Kd = 2 zeta sqrt((Kp + Km) J) (``fjrobots.control.baselines.motor_pd_gains``) over a and
zeta, rigid-ct over omega and the velocity filter tau_v; then the comparison with the
default gains (10 s, as ``fjrobots compare-controllers panda --lock panda_finger_joint1=0``),
figure compare_panda.png.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import fjrobots
from fjrobots import RealisticLoop
from fjrobots.studies.compare_controllers import compare_controllers, format_comparison_table
from fjrobots.viz.comparisons import comparison_figure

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


def panda() -> int:
    from fjrobots.control.baselines import MotorPD, RigidComputedTorque, motor_pd_gains
    from fjrobots.simulation.metrics import summary_metrics
    from fjrobots.simulation import simulate_sampled

    robot = fjrobots.load_robot("panda", lock={"panda_finger_joint1": 0.0})
    sc6 = fjrobots.default_scenario(robot, t_final=6.0)
    loop = RealisticLoop(rate=1000)
    print(f"panda: max |dG/dq| = {gravity_gradient_bound(robot, 500):.1f} N m/rad, "
          f"Km = {np.round(robot.Km, 1).tolist()}")  # fmt: skip
    dyn = robot.create_dynamics()
    M0 = dyn.mass_matrix(np.asarray(sc6.reference.sample(0.0).q))
    lam = np.max(np.linalg.eigvals(np.diag(1 / np.asarray(robot.J)) @ (M0 + np.diag(robot.J))).real)
    print(f"panda: max eig J^-1 (M(q_d(0)) + J) = {lam:.0f} (rigid-ct's high-frequency gain)")

    def rms(ctrl) -> str:
        r = simulate_sampled(sc6, loop, controller=ctrl, throw=False)
        m = summary_metrics(r, settle=3.0)
        return f"{m['rms_tracking_error']:.3e}" if m["success"] else f"div. {r.t[-1]:.3g} s"

    ratios, zetas = (0.5, 2, 8, 16, 32, 64), (0.3, 0.7, 1.0)
    print("\nmotor-pd, Kp = a Km, Kd = 2 zeta sqrt((Kp + Km) J): RMS err 3-6 s [rad]\n")
    print("| a \\ zeta | " + " | ".join(f"{z:g}" for z in zetas) + " |")
    print("|---|" + "---|" * len(zetas))
    for a in ratios:
        cells = [rms(MotorPD(robot, sc6.reference,
                             **dict(zip(("Kp", "Kd"), motor_pd_gains(robot, stiffness_ratio=a,
                                                                     damping_ratio=z)))))
                 for z in zetas]  # fmt: skip
        print(f"| {a:g} | " + " | ".join(cells) + " |", flush=True)
    omegas, taus = (0.05, 0.2, 1.0, 5.0), (5e-4, 2e-3)
    print("\nrigid-ct: RMS err 3-6 s [rad] or divergence time\n")
    print("| omega \\ tau_v [ms] | " + " | ".join(f"{t * 1e3:g}" for t in taus) + " |")
    print("|---|" + "---|" * len(taus))
    for w in omegas:
        cells = [rms(RigidComputedTorque(robot, sc6.reference, omega=w, tau_v=t)) for t in taus]
        print(f"| {w:g} | " + " | ".join(cells) + " |", flush=True)
    sc = fjrobots.default_scenario(robot, t_final=10.0)
    results, metrics = compare_controllers(sc, loop)
    comparison_figure(results, FIG / "compare_panda.png",
                      title="Panda, default joints and gains, 1 kHz")  # fmt: skip
    print("\n### Panda, 1 kHz\n")
    print(format_comparison_table(metrics, markdown=True), flush=True)
    return 0


def main() -> int:
    if "--robot" in sys.argv[1:]:
        i = sys.argv.index("--robot")
        if sys.argv[i + 1 : i + 2] != ["panda"]:
            print("usage: compare_baselines.py [--robot panda]", file=sys.stderr)
            return 2
        return panda()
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
