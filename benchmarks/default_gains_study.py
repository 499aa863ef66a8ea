"""Default flexible joints and gains on UR5, Panda (fingers locked), Kinova, a 12-link chain.

The acceptance study of issue 3: a 10 s run of the default reference from rest on q_d(0),
springs pre-loaded, observer started on the measured positions; RMS tracking error over
[5, 10] s per joint (must be < 1e-3 rad), peak torque against the URDF effort limits, over the
whole run and after the first 0.5 s. Slow (about 2 min, mostly the 12-link chain)::

    python benchmarks/default_gains_study.py [--t-final 10] [--robots ur5,panda,kinova,chain12]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

import _robots

import fjrobots as fj
from fjrobots.control.tuning import modal_frequencies
from fjrobots.simulation.metrics import rms_over

ROBOTS = {
    "ur5": _robots.ur5,
    "panda": _robots.panda_arm,
    "kinova": _robots.kinova,
    "chain12": lambda: _robots.chain(12),
}


def study(name: str, t_final: float) -> dict:
    rigid = ROBOTS[name]()
    sc = _robots.default_scenario(rigid, t_final)
    t0 = time.perf_counter()
    r = fj.simulate(sc)
    wall = time.perf_counter() - t0
    rms = rms_over(r.t, r.q - r.q_d, t_final / 2, t_final)
    eff = np.asarray(rigid.effort_limits)
    late = r.t > 0.5
    return {
        "robot": name,
        "n": rigid.nv,
        "rms": rms,
        "peak_u": np.abs(r.u).max(axis=0),
        "peak_u_after_0.5s": np.abs(r.u[late]).max(axis=0),
        "effort": eff,
        "modal_max": float(modal_frequencies(sc.robot).max()),
        "tau3": sc.gains.tau3,
        "wall": wall,
        "nfev": r.stats["nfev"],
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--t-final", type=float, default=10.0)
    p.add_argument("--robots", default=",".join(ROBOTS))
    a = p.parse_args(argv)
    ok = True
    for name in a.robots.split(","):
        s = study(name, a.t_final)
        worst = float(s["rms"].max())
        ok &= worst < 1e-3
        print(f"\n{name} ({s['n']} joints): max modal freq {s['modal_max']:.1f} rad/s, "
              f"tau3 = {s['tau3'] * 1e3:.3f} ms, {s['nfev']} rhs, wall {s['wall']:.1f} s")
        print(f"  {'joint':>5} {'RMS [rad]':>11} {'peak|u|':>10} {'after 0.5s':>10} {'effort':>8}")
        for i in range(s["n"]):
            print(f"  {i:>5} {s['rms'][i]:>11.3e} {s['peak_u'][i]:>10.2f} "
                  f"{s['peak_u_after_0.5s'][i]:>10.2f} {s['effort'][i]:>8.1f}")
        print(f"  worst RMS over [{a.t_final / 2:g}, {a.t_final:g}] s: {worst:.3e} rad "
              f"({'PASS' if worst < 1e-3 else 'FAIL'} < 1e-3); peak |u|/effort "
              f"{(s['peak_u'] / s['effort']).max():.2f}, after 0.5 s "
              f"{(s['peak_u_after_0.5s'] / s['effort']).max():.2f}", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
