"""Robustness maps of the output-feedback DSC on the paper's arm (sampled loop).

    python benchmarks/robustness.py [--workers 2] [--robot chain7]

Steady-state RMS of q - q_d over [3, 6] s (6 s runs, paper gains, observer started at zero)
against: encoder noise x control rate (a map), control rate alone, measurement delay, an
unknown payload at the tip, a wrong joint stiffness Km, and a torque limit.
Results: benchmarks/results/robust_*.csv, figure benchmarks/figures/robustness.png.
``--robot chain7``: noise, rate and payload on a synthetic 7-joint chain
(benchmarks/_chains.py), into robust7_*.csv and figures/robustness_chain7.png.
Resumable: a second run only computes missing points.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _study import FIGURES, column, plt, sweep

NOISE = "loop.noise=1e-7,1e-6,1e-5,1e-4,1e-3"
RATES_MAP = "loop.rate=1000,2000,5000"
RATES = "loop.rate=500,600,750,1000,1500,2000,5000"
DELAY = "loop.delay=0,1,2,3,5"
PAYLOAD = "mismatch.payload=0,0.5,1,2,4,8"
KM = "mismatch.Km_scale=0.5,0.7,0.85,1,1.2,1.5,2"
LIMIT = "loop.torque_limit=30,100,300,1000,10000,100000,1000000,10000000"


def chain7(w: int) -> None:
    """Noise, rate and payload lines for a synthetic 7-joint chain (paper J, B, Km, gains)."""
    from _chains import chain_scenario

    sc = chain_scenario(7)
    runs = {
        "noise": ("loop.noise", "encoder noise std [rad]",
                  sweep("robust7_noise", ["loop.noise=0,1e-6,1e-5,1e-4,1e-3"],
                        fixed={"loop.rate": 1000.0}, workers=w, scenario=sc)),
        "rate": ("loop.rate", "control rate [Hz]",
                 sweep("robust7_rate", ["loop.rate=500,750,1000,2000,5000"], workers=w,
                       scenario=sc)),
        "payload": ("mismatch.payload", "unknown payload at the tip [kg]",
                    sweep("robust7_payload", ["mismatch.payload=0,0.25,0.5,1,2,4"],
                          fixed={"loop.rate": 1000.0}, workers=w, scenario=sc)),
    }  # fmt: skip
    P = plt()
    fig, ax = P.subplots(1, 3, figsize=(13, 3.8))
    for a, (key, (x, xl, rows)) in zip(ax, runs.items()):
        xs, ys, ok = column(rows, x)
        (line,) = a.semilogy(xs, np.where(ok, ys, np.nan), "o-")
        if (~ok).any():
            top = np.nanmax(ys[ok]) * 3 if ok.any() else 1.0
            a.plot(
                xs[~ok],
                np.full((~ok).sum(), top),
                "x",
                color=line.get_color(),
                ms=10,
                mew=2,
                label="diverged",
            )
            a.legend(fontsize=8)
        if ok.any():  # a fixed span of decades, so that flat lines look flat
            a.set_ylim(np.nanmin(ys[ok]) / 3, np.nanmax(ys[ok]) * 6)
        if key == "noise":
            a.set_xscale("symlog", linthresh=1e-6)
            a.set_xlim(0, 2e-3)
        if key == "rate":
            from matplotlib.ticker import NullFormatter

            a.set_xscale("log")
            a.set_xticks(xs, [f"{v:g}" for v in xs])
            a.xaxis.set_minor_formatter(NullFormatter())
        a.set_xlabel(xl)
        a.set_ylabel("RMS |q - q_d| 3-6 s [rad]")
        a.grid(True, which="both", alpha=0.3)
        print(
            f"chain7 {key:8s}: "
            + ", ".join(f"{v:g}:{f'{y:.2e}' if o else 'diverged'}" for v, y, o in zip(xs, ys, ok))
        )
    fig.suptitle(
        "Synthetic 7-joint chain (paper J, B, Km = 15, paper gains), DSC, sampled loop "
        "(1 kHz unless varied)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(FIGURES / "robustness_chain7.png", dpi=100)
    print("wrote", FIGURES / "robustness_chain7.png")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--robot", choices=("paper", "chain7"), default="paper")
    args = p.parse_args(argv)
    w = args.workers
    if args.robot == "chain7":
        chain7(w)
        return 0
    lines = {
        "rate": sweep("robust_rate", [RATES], workers=w),
        "delay": sweep("robust_delay", [DELAY], fixed={"loop.rate": 1000.0}, workers=w),
        "payload": sweep("robust_payload", [PAYLOAD], fixed={"loop.rate": 1000.0}, workers=w),
        "Km": sweep("robust_km", [KM], fixed={"loop.rate": 1000.0}, workers=w),
        "limit": sweep(
            "robust_limit",
            [LIMIT, "loop.limit_known=true,false"],
            fixed={"loop.rate": 1000.0},
            workers=w,
        ),
    }
    grid = sweep("robust_noise_rate", [NOISE, RATES_MAP], workers=w)

    P = plt()
    fig, ax = P.subplots(2, 3, figsize=(14, 8))
    # (a) noise x rate map
    noises = sorted({float(r["loop.noise"]) for r in grid})
    rates = sorted({float(r["loop.rate"]) for r in grid})
    Z = np.full((len(rates), len(noises)), np.nan)
    for r in grid:
        i, j = rates.index(float(r["loop.rate"])), noises.index(float(r["loop.noise"]))
        if r["success"] == "True":
            Z[i, j] = float(r["rms_error"])
    a = ax[0, 0]
    im = a.imshow(np.log10(Z), origin="lower", aspect="auto", cmap="viridis")
    a.set_xticks(range(len(noises)), [f"{x:g}" for x in noises])
    a.set_yticks(range(len(rates)), [f"{x:g}" for x in rates])
    for i in range(len(rates)):
        for j in range(len(noises)):
            a.text(
                j,
                i,
                "div." if np.isnan(Z[i, j]) else f"{Z[i, j]:.1e}",
                ha="center",
                va="center",
                fontsize=7,
                color="w",
            )
    a.set_xlabel("encoder noise std (q and qm) [rad]")
    a.set_ylabel("control rate [Hz]")
    fig.colorbar(im, ax=a, label="log10 RMS error [rad]")
    a.set_title("(a) noise x rate")
    panels = [
        (ax[0, 1], "rate", "loop.rate", "control rate [Hz]", "(b) control rate", True),
        (
            ax[0, 2],
            "delay",
            "loop.delay",
            "measurement delay [samples of 1 ms]",
            "(c) delay",
            False,
        ),
        (
            ax[1, 0],
            "payload",
            "mismatch.payload",
            "unknown payload at the tip [kg]",
            "(d) payload",
            False,
        ),
        (ax[1, 1], "Km", "mismatch.Km_scale", "true Km / nominal Km", "(e) stiffness error", False),
        (ax[1, 2], "limit", "loop.torque_limit", "torque limit [N m]", "(f) torque limit", True),
    ]
    for a, key, x, xl, title, logx in panels:
        series = [(None, {})]
        if key == "limit":
            series = [
                ("controller knows the limit", {"loop.limit_known": True}),
                ("observer fed the unclipped command", {"loop.limit_known": False}),
            ]
        for label, where in series:
            xs, ys, ok = column(lines[key], x, where=where)
            (line,) = a.semilogy(xs, np.where(ok, ys, np.nan), "o-", label=label)
            top = np.nanmax(ys[ok]) * 3 if ok.any() else 1.0
            if (~ok).any():
                a.plot(
                    xs[~ok],
                    np.full((~ok).sum(), top),
                    "x",
                    color=line.get_color(),
                    ms=10,
                    mew=2,
                    label="diverged" + ("" if label is None else " (" + label[:10] + "...)"),
                )
            print(
                f"{key:8s}{'' if label is None else ' (' + label + ')'}: "
                + ", ".join(
                    f"{x:g}:{f'{y:.2e}' if o else 'diverged'}" for x, y, o in zip(xs, ys, ok)
                )
            )
        if logx:
            from matplotlib.ticker import NullFormatter

            a.set_xscale("log")
            a.set_xticks(
                xs, [f"{v:g}" for v in xs], rotation=45 if key == "limit" else 0, fontsize=8
            )
            a.xaxis.set_minor_formatter(NullFormatter())
        a.set_xlabel(xl)
        a.set_title(title)
        a.grid(True, which="both", alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8)
    for a in (ax[0, 1], ax[0, 2], ax[1, 0], ax[1, 1], ax[1, 2]):
        a.set_ylabel("RMS |q - q_d| 3-6 s [rad]")
    print(f"noise x rate (rows: rates {rates}; cols: noise {noises}):")
    print(np.array2string(Z, formatter={"float_kind": lambda v: f"{v:.2e}"}))
    fig.suptitle(
        "Paper arm, output-feedback DSC, paper gains, sampled loop (1 kHz unless varied)",
        fontsize=10,
    )
    fig.tight_layout()
    FIGURES.mkdir(exist_ok=True)
    fig.savefig(FIGURES / "robustness.png", dpi=100)
    print("wrote", FIGURES / "robustness.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
