"""Theorem 1 check: does the steady-state tracking error shrink with the design parameters?

    python benchmarks/theorem1.py [--workers 2] [--robot panda]

Sweeps k1, k2 and the filter time constant tau = tau2 = tau3 = tau4 on the paper's arm (6 s runs,
RMS of q - q_d over [3, 6] s, all other gains the paper's), in three settings: the ideal
continuous loop, the sampled loop at 1 kHz, and at 1 kHz with 1e-5 and 1e-4 rad of encoder
noise.
Results: benchmarks/results/theorem1_*.csv, figure benchmarks/figures/theorem1.png.
``--robot panda``: the Panda (fingers locked) with its default flexible joints and gains
(k1 = 10, k2 = 200, tau2 = tau4 = 10 ms, tau3 = 1.0 ms): k1, k2, tau3 and tau2 = tau4 swept
one at a time, in the ideal loop, at 1 kHz and at 1 kHz with 1e-4 rad of noise; into
theorem1_panda_*.csv and figures/theorem1_panda.png.
Resumable: a second run only computes missing points.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _study import FIGURES, column, plt, sweep

K1 = "gains.k1=20,40,80,130,260,520,1040"
TAU = "gains.tau=0.00025,0.0005,0.001,0.002,0.004,0.008"
K2 = "gains.k2=3,7.5,15,30,60,120"
SETTINGS = {
    "ideal (continuous)": {"controller": "ideal"},
    "sampled 1 kHz": {"loop.rate": 1000.0},
    "1 kHz + noise 1e-5 rad": {"loop.rate": 1000.0, "loop.noise": 1e-5},
    "1 kHz + noise 1e-4 rad": {"loop.rate": 1000.0, "loop.noise": 1e-4},
}


PANDA_SETTINGS = {
    "ideal (continuous)": {"controller": "ideal"},
    "sampled 1 kHz": {"loop.rate": 1000.0},
    "1 kHz + noise 1e-4 rad": {"loop.rate": 1000.0, "loop.noise": 1e-4},
}
PANDA_K1 = (2.5, 5.0, 10.0, 20.0, 40.0, 80.0)
PANDA_K2 = (50.0, 100.0, 200.0, 400.0, 800.0)
PANDA_TAU3 = (0.25e-3, 0.5e-3, 1e-3, 2e-3, 4e-3)
PANDA_TAU24 = (2.5e-3, 5e-3, 1e-2, 2e-2, 4e-2)


def panda(w: int) -> int:
    """The four one-at-a-time sweeps on the Panda with its default gains."""
    from robustness import panda_scenario

    sc = panda_scenario()
    g = sc.gains
    print(f"panda default gains: k1 = {g.k1:g}, k2 = {g.k2:g}, tau2 = tau4 = "
          f"{g.tau2 * 1e3:g} ms, tau3 = {g.tau3 * 1e3:.4g} ms")  # fmt: skip
    data = {}
    for label, fixed in PANDA_SETTINGS.items():
        tag = "_".join(f"{k.split('.')[-1]}{v}" for k, v in fixed.items())
        for axis, vals in (("k1", PANDA_K1), ("k2", PANDA_K2), ("tau3", PANDA_TAU3)):
            spec = f"gains.{axis}=" + ",".join(f"{v:g}" for v in vals)
            data[label, axis] = sweep(f"theorem1_panda_{axis}_{tag}", [spec], fixed=fixed,
                                      workers=w, scenario=sc)  # fmt: skip
        # tau2 = tau4 together: one single-point sweep per value, into one file
        for v in PANDA_TAU24:
            rows = sweep(f"theorem1_panda_tau24_{tag}", [f"gains.tau2={v:g}"],
                         fixed={**fixed, "gains.tau4": v}, workers=w, scenario=sc)  # fmt: skip
        data[label, "tau24"] = rows
    P = plt()
    fig, ax = P.subplots(1, 4, figsize=(18, 4.2))
    axes = (("k1", "gains.k1", "k1 [1/s]", 1, g.k1), ("k2", "gains.k2", "k2 [1/s]", 1, g.k2),
            ("tau3", "gains.tau3", "tau3 [ms]", 1e3, g.tau3 * 1e3),
            ("tau24", "gains.tau2", "tau2 = tau4 [ms]", 1e3, g.tau2 * 1e3))  # fmt: skip
    from matplotlib.ticker import NullFormatter

    for a, (axis, x, xl, scale, default) in zip(ax, axes):
        for label in PANDA_SETTINGS:
            xs, ys, ok = column(data[label, axis], x)
            xs_plot = xs * scale
            (line,) = a.loglog(xs_plot[ok], ys[ok], "o-", label=label)
            if (~ok).any():
                a.plot(xs_plot[~ok], [np.nanmax(ys[ok]) * 2 if ok.any() else 1.0] * (~ok).sum(),
                       "x", color=line.get_color(), ms=10, mew=2)  # fmt: skip
            print(
                f"panda {label:24s} {axis}: "
                + ", ".join(
                    f"{v:g}:{f'{y:.2e}' if o else 'diverged'}" for v, y, o in zip(xs, ys, ok)
                )
            )
        a.axvline(default, color="k", ls=":", lw=1)
        a.set_xticks(xs_plot, [f"{v:g}" for v in xs_plot])
        a.xaxis.set_minor_formatter(NullFormatter())
        a.set_xlabel(xl + " (others: Panda defaults, dotted)")
        a.set_ylabel("RMS |q - q_d| over 3-6 s [rad]")
        a.grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle("Theorem 1 on the Panda (default joints and gains): steady-state error vs "
                 "design parameters (x: diverged)", fontsize=10)  # fmt: skip
    fig.tight_layout()
    FIGURES.mkdir(exist_ok=True)
    fig.savefig(FIGURES / "theorem1_panda.png", dpi=100)
    print("wrote", FIGURES / "theorem1_panda.png")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--robot", choices=("paper", "panda"), default="paper")
    args = p.parse_args(argv)
    if args.robot == "panda":
        return panda(args.workers)
    data = {}
    for label, fixed in SETTINGS.items():
        tag = "_".join(f"{k.split('.')[-1]}{v}" for k, v in fixed.items())
        for axis, spec in (("k1", K1), ("tau", TAU), ("k2", K2)):
            data[label, axis] = sweep(
                f"theorem1_{axis}_{tag}", [spec], fixed=fixed, workers=args.workers
            )
    P = plt()
    fig, ax = P.subplots(1, 3, figsize=(15, 4.2))
    for label in SETTINGS:
        for a, axis, x in (
            (ax[0], "k1", "gains.k1"),
            (ax[1], "tau", "gains.tau"),
            (ax[2], "k2", "gains.k2"),
        ):
            xs, ys, ok = column(data[label, axis], x)
            xs_plot = xs * (1e3 if axis == "tau" else 1)
            (line,) = a.loglog(xs_plot[ok], ys[ok], "o-", label=label)
            if (~ok).any():
                a.plot(
                    xs_plot[~ok],
                    [a.get_ylim()[1]] * (~ok).sum() if ok.any() else [1] * (~ok).sum(),
                    "x",
                    color=line.get_color(),
                    ms=10,
                    mew=2,
                )
            print(
                f"{label:24s} {axis}: "
                + ", ".join(
                    f"{x:g}:{f'{y:.2e}' if o else 'diverged'}" for x, y, o in zip(xs, ys, ok)
                )
            )
    from matplotlib.ticker import NullFormatter

    ax[0].set_xticks(
        [20, 40, 80, 130, 260, 520, 1040], ["20", "40", "80", "130", "260", "520", "1040"]
    )
    ax[1].set_xticks([0.25, 0.5, 1, 2, 4, 8], ["0.25", "0.5", "1", "2", "4", "8"])
    ax[2].set_xticks([3, 7.5, 15, 30, 60, 120], ["3", "7.5", "15", "30", "60", "120"])
    ax[2].set_xlabel("k2 [1/s] (other gains: paper)")
    for a in ax:
        a.xaxis.set_minor_formatter(NullFormatter())
    ax[0].set_xlabel("k1 [1/s] (other gains: paper)")
    ax[1].set_xlabel("tau2 = tau3 = tau4 [ms] (other gains: paper)")
    for a in ax:
        a.set_ylabel("RMS |q - q_d| over 3-6 s [rad]")
        a.grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize=8)
    fig.suptitle("Theorem 1: steady-state error vs design parameters (x: diverged)", fontsize=10)
    fig.tight_layout()
    FIGURES.mkdir(exist_ok=True)
    fig.savefig(FIGURES / "theorem1.png", dpi=110)
    print("wrote", FIGURES / "theorem1.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
