"""Cost of one closed-loop right-hand side against the number of joints, with the Pinocchio floor.

    python benchmarks/scaling.py [--n 3,7,12,25,50,100] [--out benchmarks/figures/scaling.png]

For synthetic chains of n joints (``fjrobots.model.write_serial_chain_urdf``) it times, in one
process, the best-of-9 mean of:

* the fused right-hand side (:class:`fjrobots.simulation.fused.FusedClosedLoop`, what
  ``simulate`` uses), for one state and per state of the batch of three Radau stages
  (``FusedClosedLoop.stages``),
* the plain :class:`fjrobots.simulation.ClosedLoop` (one concept per module, for reference),
* the Pinocchio floor of one evaluation: 2 ``aba`` + 1 ``rnea`` (the three rigid-body terms
  the fused loop needs), and ``aba`` + ``crba`` + ``nonLinearEffects`` (the plain loop's calls),

prints a table with fused / floor, and writes a log-log plot.
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import timeit
from pathlib import Path

import numpy as np
import pinocchio as pin

import fjrobots as fj
from fjrobots.simulation.fused import FusedClosedLoop


def per_call_us(fn, number: int | None = None, repeat: int = 9) -> float:
    """Best-of-``repeat`` mean time of one call [µs]; ``number`` chosen for ~50 ms a repeat."""
    if number is None:
        t = timeit.timeit(fn, number=20) / 20
        number = max(20, int(0.05 / max(t, 1e-7)))
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6


def chain_loop(n: int, tmp: Path):
    robot = fj.load_robot(fj.model.write_serial_chain_urdf(tmp / f"chain{n}.urdf", n))
    sc = fj.Scenario(robot=robot, gains=fj.Gains.paper(),
                     reference=fj.reference.default_reference(robot.rigid),
                     initial=fj.InitialState(q=0.1))  # fmt: skip
    loop = fj.simulation.build_closed_loop(sc)
    return robot, loop


def measure(n: int, tmp: Path, rng: np.random.Generator) -> dict:
    robot, loop = chain_loop(n, tmp)
    fused = FusedClosedLoop(loop)
    y = 0.1 * rng.standard_normal(loop.layout.size)
    np.testing.assert_allclose(fused(0.3, y), loop(0.3, y), rtol=1e-8,
                               atol=1e-8 * np.abs(loop(0.3, y)).max())  # fmt: skip
    model = robot.rigid.model
    data = model.createData()
    q, v, tau = (rng.standard_normal(n) for _ in range(3))
    aba = per_call_us(lambda: pin.aba(model, data, q, v, tau))
    rnea = per_call_us(lambda: pin.rnea(model, data, q, v, tau))
    crba = per_call_us(lambda: pin.crba(model, data, q))
    nle = per_call_us(lambda: pin.nonLinearEffects(model, data, q, v))
    Y = y + 1e-3 * rng.standard_normal((3, y.size))
    ts = np.array([0.3, 0.31, 0.32])
    return {
        "n": n,
        "fused": per_call_us(lambda: fused(0.3, y)),
        "batch": per_call_us(lambda: fused.stages(ts, Y)) / 3,
        "plain": per_call_us(lambda: loop(0.3, y)),
        "floor": 2 * aba + rnea,
        "floor_crba": aba + crba + nle,
        "aba": aba,
        "rnea": rnea,
    }


def plot(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.array([r["n"] for r in rows])
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for key, label, style in (
        ("plain", "plain ClosedLoop rhs", "s-"),
        ("fused", "fused rhs, one state", "o-"),
        ("batch", "fused rhs, per state of a 3-stage batch (simulate's)", "^-"),
        ("floor", "floor: 2 aba + 1 rnea", "k--"),
        ("floor_crba", "aba + crba + nle", "k:"),
    ):
        ax.loglog(n, [r[key] for r in rows], style, label=label)
    ref = rows[0]["floor"] * (n / n[0]) ** 2
    ax.loglog(n, ref, color="0.7", lw=0.8, label="∝ n² (from the floor at n = 3)")
    ax.set_xlabel("joints n")
    ax.set_ylabel("time per call [µs]")
    ax.set_title("One closed-loop right-hand side (synthetic chains)")
    ax.set_xticks(n, [str(k) for k in n])
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="3,7,12,25,50,100", help="joint counts, comma separated")
    ap.add_argument("--out", default=str(Path(__file__).parent / "figures" / "scaling.png"))
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for n in (int(x) for x in args.n.split(",")):
            rows.append(measure(n, Path(d), rng))
            print(f"n = {n}: done", file=sys.stderr, flush=True)
    print(f"machine: {platform.machine()} ({platform.processor() or 'processor not reported'}), "
          f"python {platform.python_version()}, pinocchio {pin.__version__}, "
          f"numpy {np.__version__}")  # fmt: skip
    print("| n | fused rhs [µs] | per state, 3-stage batch [µs] | plain rhs [µs] "
          "| floor 2 aba + rnea [µs] | aba + crba + nle [µs] | fused / floor | batch / floor "
          "| plain / fused |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['n']} | {r['fused']:.1f} | {r['batch']:.1f} | {r['plain']:.1f} | "
              f"{r['floor']:.1f} | {r['floor_crba']:.1f} | {r['fused'] / r['floor']:.2f} | "
              f"{r['batch'] / r['floor']:.2f} | {r['plain'] / r['fused']:.1f} |")  # fmt: skip
    plot(rows, Path(args.out))
    print(f"plot: {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
