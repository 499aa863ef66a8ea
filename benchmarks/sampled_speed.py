"""Wall time of the sampled loop with the lean plant stepper against scipy's RK45.

    python benchmarks/sampled_speed.py [--repeats 3] [--t-final 10]

The 10 s run of the paper's arm (preset "paper") and of the Panda (7 links to panda_link7,
default flexible joints and scenario, gains designed for 1 kHz) under
``RealisticLoop(rate=1000.0)``, controller "dsc", with the plant between samples integrated by
:class:`fjrobots.simulation.plant_rk.LeanRK45` (the default for ``plant_method="RK45"``) and by
scipy's ``RK45`` itself (``fjrobots.simulation.sampled.lean_rk45_supports`` patched to
decline: the stepper's fallback), alternating run by run in one process; best of
``--repeats`` each. Prints the wall times, their ratio, the plant evaluations of each and the
largest differences of q and u between the two.
A second table times the plant integration alone: each period of the scipy run replayed
through each stepper from the run's state at its start under its held torque (as the loop
drives it: restarted at each sample, the last step seeding the next period's first), without
the controller, sensor and recording; and the largest difference of the two end states per
period, relative to the state's largest entry. (Chained open loop instead, the two replays
drift apart by 1e-2 rad over 10 s on the paper's arm: the held torques do not correct the
round-off as the controller does.)
One warm-up run first (compiles or loads the kernels).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import integrate

import fjrobots as fj
from fjrobots.simulation import sampled
from fjrobots.simulation.plant_rk import LeanRK45
from fjrobots.simulation.presets import scenario_by_name


def paper(t_final: float) -> fj.Scenario:
    return scenario_by_name("paper", t_final=t_final)


def panda(t_final: float) -> fj.Scenario:
    robot = fj.load_robot("panda", tip="panda_link7")
    sc = fj.default_scenario(robot, t_final=t_final)
    gains = fj.control.design.design_gains(robot, reference=sc.reference, rate=1000.0).gains
    return sc.replace(gains=gains)


def timed(sc: fj.Scenario, lean: bool) -> tuple[float, fj.SimulationResult]:
    """One sampled run with the lean stepper or scipy's RK45: (wall [s], result)."""
    supports = sampled.lean_rk45_supports
    if not lean:  # scipy's RK45: the stepper's fallback where the lean one declines
        sampled.lean_rk45_supports = lambda rtol, atol: False
    try:
        t0 = time.perf_counter()
        res = fj.simulate_sampled(sc, fj.RealisticLoop(rate=1000.0))
        return time.perf_counter() - t0, res
    finally:
        sampled.lean_rk45_supports = supports


def replay(sc: fj.Scenario, res: fj.SimulationResult, lean: bool) -> tuple[float, np.ndarray]:
    """The plant alone over each period of ``res`` from its recorded state under its held
    torque: (wall [s], end states (N, 4n))."""
    robot, n = sc.robot, sc.robot.n
    rtol, atol = fj.RealisticLoop().plant_rtol, fj.RealisticLoop().plant_atol
    t, u = res.t, res.u
    start = np.hstack((res.q, res.v, res.qm, res.vm))
    X = np.empty((t.size - 1, 4 * n))
    dyn, h = robot.create_dynamics(), None
    stepper = LeanRK45(robot, rtol, atol) if lean else None
    held = np.zeros(n)

    def rhs(_t, y):
        return robot.plant_derivative(dyn, y[:n], y[n:2 * n], y[2 * n:3 * n], y[3 * n:], held)

    t0 = time.perf_counter()
    for k in range(t.size - 1):
        x = start[k]
        first = None if h is None else min(h, t[k + 1] - t[k])
        if lean:
            stepper.u[:] = u[k]
            assert stepper.advance(t[k], t[k + 1], x, first)
            x, h = stepper.y, stepper.step_size
        else:
            held[:] = u[k]
            s = integrate.RK45(rhs, t[k], x, t[k + 1], rtol=rtol, atol=atol,
                               **({} if first is None else {"first_step": first}))
            while s.status == "running":
                s.step()
            x, h = s.y, s.step_size
        X[k] = x
    return time.perf_counter() - t0, X


def compare_plant(name: str, sc: fj.Scenario, res: fj.SimulationResult, repeats: int) -> None:
    walls = {True: [], False: []}
    states = {}
    for _ in range(repeats):
        for lean in (False, True):
            wall, states[lean] = replay(sc, res, lean)
            walls[lean].append(wall)
    old, new = min(walls[False]), min(walls[True])
    a, b = states[True], states[False]
    rel = float((np.abs(a - b).max(axis=1) / np.abs(b).max(axis=1)).max())
    print(f"| {name} | {old:.2f} | {new:.2f} | {old / new:.1f} | {rel:.1e} |", flush=True)


def compare(name: str, sc: fj.Scenario, repeats: int) -> fj.SimulationResult:
    walls = {True: [], False: []}
    runs = {}
    for _ in range(repeats):
        for lean in (False, True):
            wall, runs[lean] = timed(sc, lean)
            walls[lean].append(wall)
    old, new = min(walls[False]), min(walls[True])
    a, b = runs[True], runs[False]
    dq = float(np.abs(a.q - b.q).max())
    du = float(np.abs(a.u - b.u).max())
    print(f"| {name} | {old:.2f} | {new:.2f} | {old / new:.1f} | {b.stats['nfev']} | "
          f"{a.stats['nfev']} | {dq:.1e} | {du:.1e} | {np.abs(b.u).max():.2g} |", flush=True)
    return b


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--t-final", type=float, default=10.0)
    args = p.parse_args(argv)
    timed(paper(0.01), True)  # the kernels, compiled or loaded from the cache
    print("| robot | scipy RK45 [s] | lean [s] | ratio | nfev scipy | nfev lean | "
          "max abs dq [rad] | max abs du [N m] | max abs u [N m] |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    scenarios = {"paper arm (n = 3)": paper(args.t_final), "Panda (n = 7)": panda(args.t_final)}
    runs = {name: compare(name, sc, args.repeats) for name, sc in scenarios.items()}
    print("\nThe plant integration alone (the scipy run's periods replayed):\n")
    print("| robot | scipy RK45 [s] | lean [s] | ratio | max relative end-state difference |")
    print("|---|---:|---:|---:|---:|")
    for name, sc in scenarios.items():
        compare_plant(name, sc, runs[name], args.repeats)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
