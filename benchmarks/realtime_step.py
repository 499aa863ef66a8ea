"""Cost of one real-time controller call, ``step`` (and ``applied``), for 3, 7 and 25 joints.

    python benchmarks/realtime_step.py [--controllers] [--calls 2000] [--only-friction]
        [--repeats 7]

``--controllers``: every registered controller on the paper's arm (3 joints), the Panda
(fingers locked) and the synthetic chains of 7 and 25 joints, each (with its default gains but
the paper's on the paper's arm) replaying 3 s of the plant moving along its reference exactly
(:class:`Replay`: data a plant makes, so that an adaptive controller identifies, not noise):
the best over 5 repeats of the mean time per call over [1.5, 3] s (the identifier learns from
1.2 s), and its ratio to one
``pinocchio.rnea`` call on the same model in the same process, at the same recorded states.

Without it:
Reports the best wall time per call [µs] (the minimum over 7 repeats of the mean over
``--calls`` calls: the one least disturbed by other load) and its ratio to one
``pinocchio.rnea`` call on the same model in the same process (the step makes one RNEA, one ABA
and a few vector operations per discretisation stage, plus the Python overhead). For "euler"
it times both the fast path (the default, ``fast=True``) and the plain code (``fast=False``)
in the same process. The 3-joint robot is the paper's arm; the 7- and 25-joint ones are
synthetic chains (benchmarks/_chains.py). These robots have F = 0, where the default
"semi-implicit" runs Euler's very code; a second table gives the fast path's cost with link
friction (F = 1e-3 N m s/rad on every joint: the value does not change the work), euler and
semi-implicit alternating repeat by repeat in one process (the semi-implicit step adds one
``crba`` and an n x n Cholesky solve).
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _chains import chain_reference, chain_robot

import fjrobots


def time_calls(fn, calls: int, repeats: int = 7) -> float:
    """Minimum over ``repeats`` of the mean time per call [s]."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(calls):
            fn(k)
        out.append((time.perf_counter() - t0) / calls)
    return min(out)


def replay_robots():
    """(name, scenario) of the robots of the controllers' table: the paper's arm with its
    gains, the Panda and the chains with their default gains."""
    panda = fjrobots.load_robot("panda", lock={"panda_finger_joint1": 0.0})
    return [("paper arm", fjrobots.paper_scenario(t_final=3.0)),
            ("panda", fjrobots.default_scenario(panda, t_final=3.0)),
            ("chain 7", fjrobots.default_scenario(chain_robot(7), t_final=3.0)),
            ("chain 25", fjrobots.default_scenario(chain_robot(25), t_final=3.0))]  # fmt: skip


class Replay(NamedTuple):
    """Samples of the plant moving along the reference exactly (every 1 ms over [0, 3] s):
    positions, velocities and the torque of the flexible-joint inverse dynamics."""

    t: np.ndarray
    q_meas: np.ndarray
    qm_meas: np.ndarray
    v: np.ndarray
    vm: np.ndarray
    u: np.ndarray

    @classmethod
    def along(cls, sc, dt: float = 1e-3, t_final: float = 3.0) -> Replay:
        """qm from the link side (plant.motor_position at q_d, q̇_d, q̈_d), u from the motor
        side J q̈m + B q̇m + Km (qm - q), q̈m and q̇m by central differences of qm."""
        r, dyn = sc.robot, sc.robot.create_dynamics()
        t = np.arange(0.0, t_final + dt / 2, dt)
        ref = [sc.reference.sample(tk) for tk in t]
        q = np.array([s.q for s in ref])
        v = np.array([s.v for s in ref])
        qm = np.array([r.motor_position(dyn, s.q, s.v, s.a) for s in ref])
        vm = np.gradient(qm, dt, axis=0)
        u = r.J * np.gradient(vm, dt, axis=0) + r.B * vm + r.Km * (qm - q)
        return cls(t, q, qm, v, vm, u)


def replay_cost(sc, res, name: str, repeats: int = 5) -> float:
    """Best mean time per call [s] of controller ``name`` replaying ``res`` (a
    :class:`Replay`)."""
    from fjrobots.control.registry import make_controller

    loop = fjrobots.RealisticLoop(rate=1000.0)
    out = []
    for _ in range(repeats):
        c = make_controller(name, sc.robot, sc.gains, sc.reference, loop)
        full = c.uses_true_velocity
        start = {"v": res.v[0], "vm": res.vm[0]} if full else {}
        c.reset(res.q_meas[0], res.qm_meas[0], 0.0, **start)
        timed = int(np.searchsorted(res.t, TIMED))
        for k in range(1, len(res.t)):
            if k == timed:
                t0 = time.perf_counter()
            if full:
                c.step(res.t[k], res.q_meas[k], res.qm_meas[k], v=res.v[k], vm=res.vm[k])
            else:
                c.step(res.t[k], res.q_meas[k], res.qm_meas[k])
            c.applied(res.u[k])
        out.append((time.perf_counter() - t0) / (len(res.t) - timed))
    return min(out)


#: The calls from this time on are timed [s]: dsc-adaptive's identifier learns from 1.2 s.
TIMED = 1.5


def _rnea_at(model, data, X, n, k):
    """One rnea at the k-th recorded state (cyclically), its velocity also as the acceleration."""
    x = X[k % len(X)]
    return pin.rnea(model, data, x[:n], x[n:], x[n:])


def controllers_table() -> None:
    import warnings

    from fjrobots.control.registry import controller_names

    warnings.simplefilter("ignore")  # the paper arm's start-up spike warns
    print("| robot | n | controller | step [µs] | one rnea [µs] | step / rnea |")
    print("|---|---|---|---|---|---|")
    for label, sc in replay_robots():
        res = Replay.along(sc)
        model = sc.robot.rigid.model
        data = model.createData()
        n, X = sc.robot.n, np.concatenate((res.q_meas, res.v), axis=1)
        rnea = min(time_calls(functools.partial(_rnea_at, model, data, X, n), 2000)
                   for _ in range(3))  # fmt: skip
        for name in controller_names():
            step = replay_cost(sc, res, name)
            print(f"| {label} | {sc.robot.n} | `{name}` | {step * 1e6:.1f} | {rnea * 1e6:.2f} | "
                  f"{step / rnea:.0f} |", flush=True)  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--controllers", action="store_true",
                   help="every registered controller, replaying a closed-loop run")
    p.add_argument("--calls", type=int, default=2000)
    p.add_argument("--only-friction", action="store_true",
                   help="only the second table (euler vs semi-implicit with F > 0)")
    p.add_argument("--repeats", type=int, default=7, help="repeats of the second table")
    args = p.parse_args(argv)
    if args.controllers:
        controllers_table()
        return 0
    robots = [
        ("paper arm", fjrobots.paper_robot(), fjrobots.SinusoidReference.paper()),
        ("chain 7", chain_robot(7), chain_reference(7)),
        ("chain 25", chain_robot(25), chain_reference(25)),
    ]
    print("| robot | n | discretisation | step [µs] | one rnea [µs] | step / rnea | plain / fast |")
    print("|---|---|---|---|---|---|---|")
    fast_times = {}
    first = () if args.only_friction else (("euler", True), ("euler", False), ("zoh", False),
                                           ("rk4", False))  # fmt: skip
    for disc, fast in first:
        for name, robot, ref in robots:
            step, rnea = bench_fresh(robot, ref, args.calls, disc, fast)
            speedup = ""
            if disc == "euler" and not fast:
                speedup = f"{step / fast_times[name]:.1f}"
            elif disc == "euler":
                fast_times[name] = step
            label = disc + (" fast" if fast else " plain" if disc == "euler" else "")
            print(
                f"| {name} | {robot.n} | {label} | {step * 1e6:.1f} | {rnea * 1e6:.2f} | "
                f"{step / rnea:.0f} | {speedup} |",
                flush=True,
            )
    print()
    print("| robot | n | euler fast, F > 0 [µs] | semi-implicit fast, F > 0 [µs] | one crba [µs] "
          "| semi-implicit / euler |")
    print("|---|---|---|---|---|---|")
    for name, robot, ref in robots:
        rf = robot.replace(F=1e-3)
        best = bench_alternating(rf, ref, args.calls, ("euler", "semi-implicit"), args.repeats)
        model = robot.rigid.model
        data = model.createData()
        q0 = np.asarray(ref.sample(0.0).q)
        crba = time_calls(lambda k: pin.crba(model, data, q0), args.calls)
        e, si = best["euler"], best["semi-implicit"]
        print(f"| {name} | {robot.n} | {e * 1e6:.1f} | {si * 1e6:.1f} | {crba * 1e6:.2f} | "
              f"{si / e:.2f} |", flush=True)  # fmt: skip
    return 0


def bench_alternating(robot, ref, calls, discs, repeats=7):
    """Best mean time per step [s] of each fast-path discretisation, the discretisations
    alternating repeat by repeat (so load drifts hit both alike)."""
    gains = fjrobots.Gains.paper()
    q0 = np.asarray(ref.sample(0.0).q)
    noise = 1e-4 * np.random.default_rng(0).standard_normal((calls, 2, robot.n))
    out = {d: [] for d in discs}
    for _ in range(repeats):
        for d in discs:
            c = fjrobots.RealTimeDSC(robot, gains, ref, rate=1000, discretisation=d)
            c.reset(q0, q0)
            t0 = time.perf_counter()
            for k in range(calls):
                c.step((k + 1) * 1e-3, q0 + noise[k, 0], q0 + noise[k, 1])
            out[d].append((time.perf_counter() - t0) / calls)
    return {d: min(v) for d, v in out.items()}


def bench_fresh(robot, ref, calls, disc, fast=True):
    """Best mean time per step [s], a fresh controller per repeat (each restarts the time
    from 0), and one rnea's time [s]."""
    gains = fjrobots.Gains.paper()
    q0 = np.asarray(ref.sample(0.0).q)
    rng = np.random.default_rng(0)
    noise = 1e-4 * rng.standard_normal((calls, 2, robot.n))
    out = []
    for _ in range(7):
        c = fjrobots.RealTimeDSC(robot, gains, ref, rate=1000, discretisation=disc, fast=fast)
        c.reset(q0, q0)
        t0 = time.perf_counter()
        for k in range(calls):
            c.step((k + 1) * 1e-3, q0 + noise[k, 0], q0 + noise[k, 1])
        out.append((time.perf_counter() - t0) / calls)
    model = robot.rigid.model
    data = model.createData()
    v = np.zeros(robot.n)
    rnea = time_calls(lambda k: pin.rnea(model, data, q0, v, v), calls)
    return min(out), rnea


if __name__ == "__main__":
    sys.exit(main())
