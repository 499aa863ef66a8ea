"""How well the pre-run linearised check predicts the simulation, on designs near the edge.

Frozen-time eigenvalues are no proof for the time-varying loop; this measures how often the
check's verdict matches what the loop then does. Three families, each swept across an edge:

A. the paper's arm and gains, sampled loop (forward Euler) at rates around 2/τ = 500 Hz;
B. the UR5 with the default design, the x2f filter's k2 τ2 from 1 to 50 (ideal loop);
C. a 7-joint chain with a light last link and URDF-like damping 2 N m s/rad on it,
   τ4 around the friction limit (ideal loop);
D. Z1 at 1 kHz with the design for 1 kHz, τ4 × 4 … 6 and k3 × 0.25 … 0.5;
E. the UR5 with the default design (ideal loop), τ3 × 5 … 6 and τ4 × 2.5 … 3.5.

Simulation verdict over ``--t-final`` s (default 15): the run's own status
(``fjrobots.simulation.divergence``): "diverged" (a bound left, the run stopped), "grows" (the
tracking error kept growing, judged period against period of the reference), "bursts" (a
steady peak above 10 √2 times the predicted RMS and 1e-2) or the RMS error over the second
half (the accuracy aside: a stable design that tracks poorly is stable). Two verdicts of the
check: frozen time (every frozen mode decays faster
than 0.5 1/s with damping >= 0.02) and periodic (every Floquet exponent of the monodromy over
one period of the reference decays faster than 0.5 1/s: the check's verdict where the reference
is periodic, as here); "agree" means: the verdict passes exactly when the run neither diverges
nor grows (the check screens stability; how accurate a stable design is, is the RMS column).
Writes benchmarks/results/check_vs_simulation.md::

    nice python benchmarks/check_vs_simulation.py
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

import fjrobots as fj
from fjrobots.control.design import design_gains
from fjrobots.simulation.linear_check import check_design
from fjrobots.simulation.metrics import rms_over

HERE = Path(__file__).resolve().parent


#: The default reference's period [s] (ω = 1 rad/s): the horizon holds two past the start, so
#: that the run's growth test compares whole periods.
PERIOD = 2 * np.pi


def verdict(r, T: float, predicted: float) -> tuple[str, bool]:
    """The run's own verdict, the accuracy aside: a run that diverged, whose error kept
    growing, or whose steady peak bursts above 10 √2 times the check's predicted RMS (and
    above 1e-2), against one that settled (its RMS over the second half)."""
    if r.status in ("diverged", "failed") or r.t[-1] < T - 1e-9:
        return "diverged", False
    if "grow" in (r.message or ""):
        return "grows", False
    k = r.t >= T / 2
    peak = float(np.max(np.abs(r.q - r.q_d)[k]))
    rms = float(np.max(rms_over(r.t, r.q - r.q_d, T / 2, T)))
    if peak > max(10 * np.sqrt(2) * predicted, 1e-2):
        return f"bursts to {peak:.2g} (RMS {rms:.2e})", False
    return f"RMS {rms:.2e}", True


def cases(T: float):
    paper = fj.paper_scenario(t_final=T)
    for rate in (400, 450, 480, 500, 520, 600, 1000):
        yield "A paper gains", f"{rate} Hz", paper, float(rate)
    ur5 = fj.load_robot("ur5")
    base = fj.default_scenario(ur5, t_final=T, warn_limits=False)
    for c in (1.0, 2.0, 4.0, 6.0, 10.0, 15.0, 20.0, 30.0, 50.0):
        g = base.gains
        yield "B UR5", f"k2 τ2 = {c:g}", base.replace(gains=g.replace(tau2=c / g.k2)), None
    p = fj.model.write_serial_chain_urdf(Path(tempfile.mkdtemp()) / "c7.urdf", 7,
                                         tip_mass=0.17)  # fmt: skip
    robot = fj.load_robot(str(p), F=[0.0] * 6 + [2.0])
    sc = fj.default_scenario(robot, t_final=T, warn_limits=False)
    t4 = design_gains(robot).gains.tau4
    for f in (0.5, 1.0, 2.0, 3.0, 4.0, 8.0, 30.0, 240.0):
        yield "C chain7 F=2", f"τ4 = {f:g} x rule ({f * t4:.2g} s)", \
            sc.replace(gains=sc.gains.replace(tau4=f * t4)), None
    yield from edges(T, base)


def edges(T: float, ur5):
    """The designs near the edge: Z1 at 1 kHz (τ4, k3), the UR5 in the ideal loop (τ3, τ4)."""
    z1 = fj.load_robot("z1", tip="link06")
    sc = fj.default_scenario(z1, t_final=T, warn_limits=False)
    g = design_gains(z1, reference=sc.reference, rate=1000.0).gains
    for name, fs in (("tau4", (4.0, 4.5, 5.0, 5.5, 6.0)), ("k3", (0.25, 0.375, 0.5))):
        for f in fs:
            yield "D Z1 1 kHz", f"{name} x {f:g}", \
                sc.replace(gains=g.replace(**{name: f * getattr(g, name)})), 1000.0
    g = ur5.gains
    for name, fs in (("tau3", (5.0, 5.5, 6.0)), ("tau4", (2.5, 3.0, 3.5))):
        for f in fs:
            yield "E UR5", f"{name} x {f:g}", \
                ur5.replace(gains=g.replace(**{name: f * getattr(g, name)})), None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=15.0,
                    help="horizon [s], at least 2 periods of the reference past the start")
    args = ap.parse_args(argv)
    T = args.t_final
    if T < 2 * PERIOD + 1.0:
        ap.error(f"--t-final must be at least {2 * PERIOD + 1:.3g} s (two periods and the start)")
    warnings.simplefilter("ignore")
    head = ("| family | design | frozen margin 1/s | least ζ | frozen | Floquet margin 1/s | "
            "periodic | predicted RMS | simulation | agree frozen | agree periodic |")
    lines = [head, "|" + "---|" * 11]
    agree = [0, 0]
    total = 0
    for fam, label, sc, rate in cases(T):
        c = check_design(sc, rate=rate)
        frozen = check_design(sc, rate=rate, periodic=False, predict=False).passed
        r = (fj.simulate(sc, throw=False, force=True) if rate is None
             else fj.simulate_sampled(sc, fj.RealisticLoop(rate=rate), throw=False,
                                      force=True))  # fmt: skip
        text, ok = verdict(r, T, c.predicted_rms)
        same = (ok == frozen, ok == c.passed)
        agree = [a + s for a, s in zip(agree, same)]
        total += 1
        row = (f"| {fam} | {label} | {c.frozen_margin:.3g} | {c.least_damped.damping:.3g} | "
               f"{'pass' if frozen else 'refuse'} | {c.margin:.3g} | "
               f"{'pass' if c.passed else 'refuse'} | {c.predicted_rms:.2e} | {text} | "
               f"{'yes' if same[0] else 'NO'} | {'yes' if same[1] else 'NO'} |")
        print(row, flush=True)
        lines.append(row)
    lines.append(f"\nFrozen time: {agree[0]} of {total} verdicts agree; periodic: {agree[1]} of "
                 f"{total} (horizon {T:g} s).")
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / "check_vs_simulation.md").write_text("\n".join(lines) + "\n")
    print(lines[-1])
    return 0


if __name__ == "__main__":
    sys.exit(main())
