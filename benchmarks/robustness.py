"""Robustness maps of the output-feedback DSC on the paper's arm (sampled loop).

    python benchmarks/robustness.py [--workers 2] [--robot chain7|panda]

Steady-state RMS of q - q_d over [3, 6] s (6 s runs, paper gains, observer started at zero)
against: encoder noise x control rate (a map), control rate alone, measurement delay, an
unknown payload at the tip, a wrong joint stiffness Km, and a torque limit.
Results: benchmarks/results/robust_*.csv, figure benchmarks/figures/robustness.png.
``--robot chain7``: noise, rate and payload on a synthetic 7-joint chain
(benchmarks/_chains.py), into robust7_*.csv and figures/robustness_chain7.png.
``--robot panda``: the Panda (fingers locked) with its default flexible joints, gains and
scenario (``fjrobots.default_scenario``): rate, noise, payload, delay, Km error and its URDF
torque limits, into robust_panda_*.csv and figures/robustness_panda.png.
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


def _mark_diverged(a, line, xs, ys, ok, label: str) -> bool:
    """Crosses above the curve where a run diverged (no error value to plot); True if any."""
    if not (~ok).any():
        return False
    top = np.nanmax(ys[ok]) * 3 if ok.any() else 1.0
    a.plot(xs[~ok], np.full((~ok).sum(), top), "x", color=line.get_color(), ms=10, mew=2,
           label=label)  # fmt: skip
    return True


def _line_panels(runs: dict, tag: str, title: str, fname: str, ncols: int = 3,
                 note: str = "") -> None:  # fmt: skip
    """One semilog panel per study line (x: diverged), printed and saved to figures/FNAME;
    ``note`` is written in the first empty panel."""
    P = plt()
    nrows = -(-len(runs) // ncols)
    fig, ax = P.subplots(nrows, ncols, figsize=(4.4 * ncols, 3.8 * nrows), squeeze=False)
    for a in ax.flat[len(runs) :]:
        a.axis("off")
    if note and len(runs) < ax.size:
        ax.flat[len(runs)].text(0.0, 0.95, note, va="top", fontsize=9, wrap=True,
                                transform=ax.flat[len(runs)].transAxes)  # fmt: skip
    for a, (key, (x, xl, rows)) in zip(ax.flat, runs.items()):
        xs, ys, ok = column(rows, x)
        (line,) = a.semilogy(xs, np.where(ok, ys, np.nan), "o-")
        if _mark_diverged(a, line, xs, ys, ok, "diverged"):
            a.legend(fontsize=8)
        if ok.any():  # a fixed span of decades, so that flat lines look flat
            a.set_ylim(np.nanmin(ys[ok]) / 3, np.nanmax(ys[ok]) * 6)
        if key == "noise":
            a.set_xscale("symlog", linthresh=1e-6)
            a.set_xlim(0, 2e-3)
        if key == "rate":
            from matplotlib.ticker import NullFormatter

            a.set_xscale("log")
            shown = [xs[0]]
            for v in xs[1:]:  # no labels closer than 20 % (they would overlap)
                if v > 1.2 * shown[-1]:
                    shown.append(v)
            a.set_xticks(shown, [f"{v:g}" for v in shown], fontsize=8)
            a.xaxis.set_minor_formatter(NullFormatter())
        a.set_xlabel(xl)
        a.set_ylabel("RMS |q - q_d| 3-6 s [rad]")
        a.grid(True, which="both", alpha=0.3)
        print(
            f"{tag} {key:8s}: "
            + ", ".join(f"{v:g}:{f'{y:.2e}' if o else 'diverged'}" for v, y, o in zip(xs, ys, ok))
        )
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    FIGURES.mkdir(exist_ok=True)
    fig.savefig(FIGURES / fname, dpi=100)
    print("wrote", FIGURES / fname)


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
    _line_panels(
        runs,
        "chain7",
        "Synthetic 7-joint chain (paper J, B, Km = 15, paper gains), DSC, sampled loop "
        "(1 kHz unless varied)",
        "robustness_chain7.png",
    )


def panda_scenario():
    """The Panda (fingers locked) with its default flexible joints, gains and scenario."""
    import fjrobots

    robot = fjrobots.load_robot("panda", lock={"panda_finger_joint1": 0.0})
    return fjrobots.default_scenario(robot, t_final=6.0)


def panda(w: int) -> None:
    """Rate, noise, payload, delay, Km error and the URDF torque limits on the Panda."""
    sc = panda_scenario()
    g = sc.gains
    print(f"panda: tau2 = {g.tau2 * 1e3:g} ms, tau3 = {g.tau3 * 1e3:.4g} ms, tau4 = "
          f"{g.tau4 * 1e3:g} ms; Euler filter limit h < 2 tau3: "
          f"rate > {0.5 / g.tau3:.1f} Hz")  # fmt: skip
    one_k = {"loop.rate": 1000.0}
    runs = {
        "rate": ("loop.rate", "control rate [Hz]",
                 sweep("robust_panda_rate", ["loop.rate=400,450,490,500,600,750,1000,2000,5000"],
                       workers=w, scenario=sc)),
        "noise": ("loop.noise", "encoder noise std (q and qm) [rad]",
                  sweep("robust_panda_noise", ["loop.noise=0,1e-6,1e-5,1e-4,1e-3"],
                        fixed=one_k, workers=w, scenario=sc)),
        "payload": ("mismatch.payload", "unknown payload at the tip [kg]",
                    sweep("robust_panda_payload", ["mismatch.payload=0,0.25,0.5,1,2,3"],
                          fixed=one_k, workers=w, scenario=sc)),
        "delay": ("loop.delay", "measurement delay [samples of 1 ms]",
                  sweep("robust_panda_delay", ["loop.delay=0,1,2,3,5"], fixed=one_k,
                        workers=w, scenario=sc)),
        "Km": ("mismatch.Km_scale", "true Km / nominal Km",
               sweep("robust_panda_km", ["mismatch.Km_scale=0.5,0.7,0.85,1,1.2,1.5,2"],
                     fixed=one_k, workers=w, scenario=sc)),
    }  # fmt: skip
    lim = sweep("robust_panda_urdf_limit", ["loop.rate=1000"],
                fixed={"loop.torque_limit": "urdf"}, workers=w, scenario=sc)  # fmt: skip
    note = [f"tau2 = tau4 = {g.tau2 * 1e3:g} ms, tau3 = {g.tau3 * 1e3:.4g} ms:",
            f"Euler filters need rate > 1/(2 tau3) = {0.5 / g.tau3:.0f} Hz.", ""]  # fmt: skip
    for r in lim:
        line = (f"URDF effort limits (87 / 12 N m), 1 kHz:\nsuccess {r['success']}, RMS "
                f"{float(r['rms_tracking_error']):.3e} rad,\npeak |u| "
                f"{float(r['peak_abs_torque']):.1f} N m, "
                f"saturated {float(r['time_saturated_max']):.3f} s")  # fmt: skip
        print("panda " + line.replace("\n", " "))
        note.append(line)
    _line_panels(
        runs,
        "panda",
        "Panda (fingers locked), default flexible joints and gains (tau3 = 1.0 ms), DSC, "
        "sampled loop (1 kHz unless varied)",
        "robustness_panda.png",
        note="\n".join(note),
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--robot", choices=("paper", "chain7", "panda"), default="paper")
    args = p.parse_args(argv)
    w = args.workers
    if args.robot == "chain7":
        chain7(w)
        return 0
    if args.robot == "panda":
        panda(w)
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
            Z[i, j] = float(r["rms_tracking_error"])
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
            _mark_diverged(a, line, xs, ys, ok,
                           "diverged" + ("" if label is None else " (" + label[:10] + "...)"))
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
