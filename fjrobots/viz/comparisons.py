"""Figures that compare runs: two runs of one scenario, or several controllers."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from fjrobots.simulation.result import SimulationResult
from fjrobots.studies.compare import COMPARED, RunDifference
from fjrobots.viz.plotting import PNG_OPTIONS, new_figure

__all__ = ["compare_figures", "comparison_figure"]


def compare_figures(d: RunDifference, out_dir: str | os.PathLike) -> list[Path]:
    """One PNG per compared series: both runs overlaid per joint (left), |B - A| log (right)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    la, lb = d.labels
    t_clip = min(0.1, 0.2 * float(d.t[-1]))  # [s]
    for key, sym, unit, what in COMPARED:
        n = d.a[key].shape[1]
        fig = new_figure(figsize=(11, 2.3 * n + 0.8))
        axes = fig.subplots(n, 2, sharex=True, squeeze=False)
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
        fig.savefig(p, dpi=110, pil_kwargs=PNG_OPTIONS)
        paths.append(p)
    return paths


def comparison_figure(results: dict[str, SimulationResult], path: str | os.PathLike,
                      *, title: str = "") -> Path:  # fmt: skip
    """Three panels: joint-1 tracking, |q - q_d| (log) and max_j |u_j| (log), per controller.
    Written atomically to ``path`` (PNG)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = new_figure(figsize=(9, 9))
    ax = fig.subplots(3, 1, sharex=True)
    first = next(iter(results.values()))
    ax[0].plot(first.t, first.q_d[:, 0], "k--", lw=1.2, label="q_d1")
    for name, r in results.items():
        lab = name + ("" if r.success else f" ({r.status})")
        ax[0].plot(r.t, r.q[:, 0], lw=1, label=lab)
        ax[1].semilogy(r.t, np.maximum(np.linalg.norm(r.tracking_error, axis=1), 1e-12), lw=1,
                       label=lab)  # fmt: skip
        ax[2].semilogy(r.t, np.maximum(np.abs(r.u).max(axis=1), 1e-6), lw=1, label=lab)
    lim = first.torque_limit
    if lim is not None:
        ax[2].axhline(float(np.max(lim)), color="k", ls=":", lw=1, label="torque limit")
    ax[0].set_ylabel("q1 [rad]")
    ax[1].set_ylabel("|q - q_d| [rad]")
    ax[2].set_ylabel("max_j |u_j| [N m]")
    ax[2].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
    ax[0].legend(fontsize=8, ncol=3, loc="best")
    ax[2].legend(fontsize=8, ncol=3, loc="upper right")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".png")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110, pil_kwargs=PNG_OPTIONS)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
