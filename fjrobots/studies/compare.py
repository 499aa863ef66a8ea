"""Comparing two runs (e.g. the Pinocchio and the analytic backend): differences and figures.

Both runs are read from :class:`~fjrobots.simulation.result.SimulationResult` objects, never recomputed.
Run B is interpolated linearly onto run A's sample times where the two grids differ (over
the time span both cover).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from fjrobots.exceptions import ResultFileError
from fjrobots.simulation.result import SimulationResult

__all__ = ["COMPARED", "RunDifference", "compare_figures", "compare_runs", "format_differences"]

#: The compared series: attribute, symbol, unit, what it is.
COMPARED = (
    ("q", "q", "rad", "link position"),
    ("u", "u", "N m", "torque"),
    ("v_hat", "x̂2", "rad/s", "observer estimate of the link velocity"),
    ("vm_hat", "x̂4", "rad/s", "observer estimate of the motor velocity"),
)


class RunDifference:
    """Two runs on a common time grid, and B - A per compared series.

    Attributes:
        t: Common sample times [s], (N,).
        a, b: Per series name, the values of run A and run B on ``t``, (N, n).
        diff: Per series name, B - A, (N, n).
        max_abs: Per series name, max |B - A| over the run per joint, (n,).
        labels: Names of the two runs.
    """

    def __init__(self, a: SimulationResult, b: SimulationResult, labels=("A", "B")) -> None:
        if a.n != b.n:
            raise ResultFileError(
                f"The runs have {a.n} and {b.n} joints; only runs of the same robot can be "
                "compared."
            )
        t_end = min(a.t[-1], b.t[-1])
        keep = a.t <= t_end + 1e-12
        t = a.t[keep]
        same_grid = a.t.shape == b.t.shape and np.allclose(a.t, b.t, rtol=0, atol=1e-12)
        self.t = t
        self.labels = tuple(labels)
        self.a, self.b, self.diff, self.max_abs = {}, {}, {}, {}
        for key, *_ in COMPARED:
            xa = getattr(a, key)[keep]
            xb = getattr(b, key)
            if same_grid:
                xb = xb[keep]
            else:
                xb = np.column_stack([np.interp(t, b.t, xb[:, j]) for j in range(b.n)])
            self.a[key], self.b[key] = xa, xb
            self.diff[key] = xb - xa
            self.max_abs[key] = np.max(np.abs(self.diff[key]), axis=0)
        self.joint_names = a.joint_names
        self.same_grid = same_grid


def compare_runs(a: SimulationResult, b: SimulationResult, labels=("A", "B")) -> RunDifference:
    """B - A for q, u and the observer estimates, on A's time grid."""
    return RunDifference(a, b, labels)


def format_differences(d: RunDifference) -> str:
    """A table: max |B - A| per series and joint."""
    names = d.joint_names
    cols = max(10, *(len(nm) for nm in names))
    rows = [(f"max|Δ{sym}| [{unit}]", d.max_abs[key]) for key, sym, unit, _ in COMPARED]
    w = max(len(r[0]) for r in rows)
    lines = [" " * w + "  " + "  ".join(f"{nm:>{cols}}" for nm in names)]
    lines += [f"{lab:<{w}}  " + "  ".join(f"{x:>{cols}.3e}" for x in val) for lab, val in rows]
    lines.append(f"Δ = {d.labels[1]} - {d.labels[0]} over 0-{d.t[-1]:g} s"
                 + ("" if d.same_grid else f" ({d.labels[1]} interpolated)"))  # fmt: skip
    return "\n".join(lines)


def compare_figures(d: RunDifference, out_dir: str | os.PathLike) -> list[Path]:
    """One PNG per compared series: both runs overlaid per joint (left), |B - A| log (right)."""
    from fjrobots.viz.plotting import _plt

    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    la, lb = d.labels
    t_clip = min(0.1, 0.2 * float(d.t[-1]))  # [s]
    for key, sym, unit, what in COMPARED:
        n = d.a[key].shape[1]
        fig, axes = plt.subplots(n, 2, figsize=(11, 2.3 * n + 0.8), sharex=True, squeeze=False)
        for j in range(n):
            a0, a1 = axes[j]
            a0.plot(d.t, d.a[key][:, j], color="k", lw=1.4, label=la)
            a0.plot(d.t, d.b[key][:, j], color="C1", lw=1.0, ls="--", label=lb)
            clip = ""
            if key in ("u", "v_hat", "vm_hat"):  # the start-up spike would hide the rest
                late = d.t >= t_clip
                both = np.concatenate((d.a[key][late, j], d.b[key][late, j]))
                lo, hi = np.min(both), np.max(both)
                pad = 0.1 * (hi - lo) + 1e-3
                a0.set_ylim(lo - pad, hi + pad)
                clip = f" (y range of t ≥ {t_clip:g} s; the start-up peak is clipped)"
            a0.set_ylabel(f"{sym} [{unit}]")
            a0.set_title(f"({chr(97 + 2 * j)}) {d.joint_names[j]}: {sym}{clip}", fontsize=9,
                         loc="left")  # fmt: skip
            err = np.abs(d.diff[key][:, j])
            if np.any(err > 0):
                a1.semilogy(d.t, np.where(err > 0, err, np.nan), color="C3", lw=0.8)
            else:
                a1.text(0.5, 0.5, "identical (difference 0)", ha="center", va="center",
                        transform=a1.transAxes)
            a1.set_ylabel(f"|Δ{sym}| [{unit}]")
            a1.set_title(f"({chr(98 + 2 * j)}) {d.joint_names[j]}: |{lb} - {la}|, log scale",
                         fontsize=9, loc="left")  # fmt: skip
            for ax in (a0, a1):
                ax.grid(alpha=0.3)
        axes[0, 0].legend(loc="upper right", fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("time [s]")
        fig.suptitle(f"{what} {sym}: {la} vs {lb}")
        fig.tight_layout()
        p = out / f"compare_{key}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths
