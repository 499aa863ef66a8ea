"""The proof's gain set (Appendix I) simulated on the paper's arm, against the paper's gains.

Paper's arm (J = 0.5, B = 0.02, Km = 15), paper's reference and q(0) = 0.5, observer started
exact (so ω2 can be small). Proof gains with the weighted split ε = 1/(2 M_m), margins
k* = d = 1 and several γ; ω1 from the URDF's velocity limits or given. Prints, per set: whether
it diverged, the tracking error, the peak torque. About a minute::

    python benchmarks/proof_gains_paper.py [--t-final 1] [--velocity-bound 2]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

import fjrobots as fj
from fjrobots.control.tuning import check_proof_conditions, optimal_young_weight, proof_gains
from fjrobots.simulation.metrics import rms_over


def run(gains: fj.Gains, t_final: float) -> str:
    sc = fj.paper_scenario(t_final=t_final, observer="exact").replace(gains=gains)
    t0 = time.perf_counter()
    try:
        r = fj.simulate(sc)
    except fj.SimulationError as e:
        return f"DIVERGED ({str(e)[:70]}...)"
    e = r.q - r.q_d
    rms = " ".join(f"{x:.2e}" for x in rms_over(r.t, e, t_final / 2, t_final))
    return (f"RMS[{t_final / 2:g},{t_final:g}] = [{rms}] rad, "
            f"peak |u| = {np.abs(r.u).max():.3g} N m, after 0.5 s "
            f"{np.abs(r.u[r.t > 0.5]).max():.3g}"
            f" N m, wall {time.perf_counter() - t0:.1f} s")  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-final", type=float, default=1.0)
    p.add_argument("--velocity-bound", type=float, default=None)
    p.add_argument("--gammas", default="1,1000,30000")
    a = p.parse_args(argv)
    robot = fj.paper_robot()
    b = fj.estimate_bounds(robot, n_samples=1000, velocity_bound=a.velocity_bound)
    eps = optimal_young_weight(b)
    print(f"bounds: M_m={b.M_m:.4g} M_M={b.M_M:.4g} C_M={b.C_M:.4g} H_M={b.H_M:.4g} "
          f"ω1={b.omega1:.4g} ({b.omega1_source}); ε = 1/(2 M_m) = {eps:.4g}")  # fmt: skip
    chk = check_proof_conditions(b, fj.Gains.paper(), young_weight=eps)
    print("paper gains violate: " + ", ".join(f"{c.name} = {c.value:.4g}" for c in chk.violated))
    print(f"paper gains: {run(fj.Gains.paper(), a.t_final)}")
    for gam in (float(x) for x in a.gammas.split(",")):
        g = proof_gains(b, gamma=gam, young_weight=eps)
        print(f"proof gains γ={gam:g} (l1={g.l1:.4g}, k2={g.k2:.4g}, k3={g.k3:.4g}, "
              f"τ2={g.tau2:.3g}, τ3={g.tau3:.3g}): {run(g, a.t_final)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
