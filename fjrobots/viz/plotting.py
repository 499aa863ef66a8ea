"""Figures of a run, read from a :class:`~fjrobots.simulation.result.SimulationResult` (never
recomputed).

:func:`paper_figures` draws what the paper's Figs 1-5 show, plus the torque (Fig 6 here):

1. link velocity x2 and its estimate, per joint;
2. motor velocity x4 and its estimate, per joint;
3. the observation errors x̃2 and x̃4;
4. tracking: q and q_d per joint;
5. tracking errors q - q_d;
6. the torque u: |u| on a log scale over the run, and u over the first 50 ms where it spikes.

Axis labels carry the joints' units: rad, rad/s, N m, or m, m/s, N for a prismatic joint
(``result.metadata["joint_kinds"]``); an axis shared by both kinds says "rad or m".
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fjrobots.model.actuators import units_of_kind
from fjrobots.simulation.result import SimulationResult

__all__ = ["ESTIMATES_FIGURE", "FIGURES", "PNG_OPTIONS", "TASK_FIGURE",
           "RunLabels", "estimates_figure", "estimates_figures", "new_figure", "paper_figures",
           "pyplot", "task_space_figures"]  # fmt: skip

FIGURES = {
    "fig1_link_velocity.png": "x2 = q̇ and its estimate x̂2",
    "fig2_motor_velocity.png": "x4 = q̇m and its estimate x̂4",
    "fig3_observation_errors.png": "observation errors x̃2, x̃4",
    "fig4_tracking.png": "q and q_d",
    "fig5_tracking_errors.png": "q - q_d",
    "fig6_torque.png": "torque u",
}

#: ``savefig(..., pil_kwargs=PNG_OPTIONS)`` for every figure: zlib level 1 instead of PIL's
#: default 6, the same pixels in files 8-10 % larger, written in half the time.
PNG_OPTIONS = {"compress_level": 1}


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only; imported on first use)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def new_figure(**kwargs):
    """A ``matplotlib.figure.Figure`` of its own, for files only: no pyplot (its import and
    its figure registry cost a fraction of a second and serve interactive use); ``savefig``
    draws it with Agg. Nothing to close: it is freed like any object."""
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def _fixed_layout(fig, *, left=0.85, right=0.2, top=0.7, bottom=0.55, hgap=0.55, wgap=0.9):
    """Margins and gaps in inches, set once: what ``tight_layout`` found for these figures,
    without its text measurements (half the drawing time of a figure)."""
    w, h = fig.get_size_inches()
    gs = fig.axes[0].get_subplotspec().get_gridspec()
    nrows, ncols = gs.get_geometry()
    aw = (w - left - right - (ncols - 1) * wgap) / ncols
    ah = (h - top - bottom - (nrows - 1) * hgap) / nrows
    fig.subplots_adjust(left=left / w, right=1 - right / w, top=1 - top / h, bottom=bottom / h,
                        wspace=wgap / aw, hspace=hgap / ah)  # fmt: skip


def _has_offset_text(ax) -> bool:
    """Whether the y-axis will carry an offset or scale text (e.g. "1e6") over its top."""
    fmt = ax.yaxis.get_major_formatter()
    if not hasattr(fmt, "set_locs"):
        return False
    fmt.set_locs(ax.yaxis.get_major_locator()())
    return bool(fmt.get_offset())


def _pin_titles(fig, *, fontsize: float = 9) -> None:
    """Fix each Axes title (all drawn at ``fontsize``) at its default height, y = 1, unless
    a y-axis offset text (e.g. "1e6") will sit under it.

    Matplotlib otherwise places every title at draw time by measuring its Axes' tick labels
    once more (a fifth of the drawing time under cProfile) only to leave it where it is: ticks at
    the bottom never push a title up; an offset text does, so those Axes keep the automatic
    placement. The pixels are the same either way (benchmarks/figures_speed.py checks)."""
    for ax in fig.axes:
        if _has_offset_text(ax):
            continue
        for loc in ("left", "center", "right"):
            if text := ax.get_title(loc):
                ax.set_title(text, loc=loc, y=1.0, fontsize=fontsize)


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _plain_log_ticks(ax) -> None:
    """Label a log y-axis 10⁻³ in plain text: matplotlib's default (mathtext) builds its
    parser on first use, a fifth of the six figures' drawing time."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    def label(y: float, _pos) -> str:
        e = round(math.log10(y)) if y > 0 else 0
        return f"10{str(e).translate(_SUPERSCRIPT)}" if math.isclose(y, 10.0**e) else ""

    ax.yaxis.set_major_locator(LogLocator(base=10.0, numticks=8))
    ax.yaxis.set_major_formatter(FuncFormatter(label))
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda y, _pos: ""))


def _colors(n):
    return [f"C{i % 10}" for i in range(n)]


@dataclass(frozen=True)
class RunLabels:
    """What a run's figures say before they show any data: its joints' names and kinds (the
    units in the axis labels)."""

    joint_names: tuple[str, ...]
    joint_kinds: tuple[str, ...]

    @classmethod
    def of(cls, result: SimulationResult) -> RunLabels:
        return cls(tuple(result.joint_names), tuple(result.joint_kinds))

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def units(self, quantity: str) -> list[str]:
        """Per-joint unit of ``quantity`` (:meth:`SimulationResult.units`)."""
        return [getattr(units_of_kind(k), quantity) for k in self.joint_kinds]

    def unit_label(self, quantity: str) -> str:
        """:meth:`SimulationResult.unit_label`."""
        return " or ".join(dict.fromkeys(self.units(quantity)))


def _true_vs_estimate(r: SimulationResult, true, est, *, symbol: str, title: str, into=None):
    """Per joint: (left) the whole run, its y-range set by t >= 0.2 s so the start-up spike
    does not flatten the rest; (right) the first 0.5 s, unclipped, where the estimate converges.

    ``into``: a figure this function drew before for the same run, redrawn with the new
    series (its Axes, ticks and texts kept: Figs 1 and 2 share the grid, and building it and
    its ticks is about a third of a figure's cost)."""
    if into is not None and any(_has_offset_text(ax) for ax in into.axes):
        into = None  # a title pinned for the last series might sit on an offset text
    fig = into
    if fig is None:
        fig = _frame_true_vs_estimate(RunLabels.of(r), symbol=symbol, title=title)
    n = r.n
    late = r.t >= min(0.2, 0.5 * r.t[-1])
    early = r.t <= min(0.5, r.t[-1])
    labels = (f"{symbol} (true)", f"{symbol} estimate")
    axes = np.reshape(fig.axes, (n, 2))
    for j in range(n):
        for ax, m in ((axes[j, 0], slice(None)), (axes[j, 1], early)):
            for line, y, label in zip(ax.get_lines(), (true, est), labels):
                line.set_data(r.t[m], y[m, j])
                line.set_label(label)
            ax.relim()
            ax.autoscale_view()
        lo, hi = true[late, j].min(), true[late, j].max()
        lo, hi = min(lo, est[late, j].min()), max(hi, est[late, j].max())
        pad = 0.15 * (hi - lo) + 1e-3
        axes[j, 0].set_ylim(lo - pad, hi + pad)
    for text, label in zip(axes[0, 0].get_legend().get_texts(), labels):
        text.set_text(label)
    fig.suptitle(title)
    _pin_titles(fig)
    return fig


def _frame_true_vs_estimate(lab: RunLabels, *, symbol: str, title: str):
    n = lab.n
    labels = (f"{symbol} (true)", f"{symbol} estimate")
    fig = new_figure(figsize=(11, 2.2 * n + 0.6))
    axes = fig.subplots(n, 2, squeeze=False, gridspec_kw={"width_ratios": [2, 1]})
    for j in range(n):
        for ax in axes[j]:
            ax.plot([], [], color="k", lw=1.4, label=labels[0])
            ax.plot([], [], color="C3", lw=1.0, ls="--", label=labels[1])
            ax.grid(alpha=0.3)
        axes[j, 0].set_ylabel(f"joint {j + 1} [{lab.units('velocity')[j]}]")
        axes[j, 0].set_title(f"({chr(97 + j)}) {lab.joint_names[j]}: whole run "
                             "(y-range from t ≥ 0.2 s)", fontsize=9, loc="left")  # fmt: skip
        axes[j, 1].set_title(f"({chr(97 + j)}) first 0.5 s", fontsize=9, loc="left")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    axes[-1, 1].set_xlabel("time [s]")
    fig.suptitle(title)
    _fixed_layout(fig)
    return fig


def _errors(r: SimulationResult, series, *, ylabel: str, title: str, labels):
    """Two panels per series: linear, and |.| on a log scale (the steady state)."""
    fig = _frame_errors(RunLabels.of(r), ylabel=ylabel, title=title, labels=labels)
    axes = np.reshape(fig.axes, (len(series), 2))
    for row, x in enumerate(series):
        for j, (lin, log) in enumerate(zip(axes[row, 0].get_lines(), axes[row, 1].get_lines())):
            lin.set_data(r.t, x[:, j])
            log.set_data(r.t, np.abs(x[:, j]) + 1e-16)
        for ax in axes[row]:
            ax.relim()
            ax.autoscale_view()
    _pin_titles(fig)
    return fig


def _frame_errors(lab: RunLabels, *, ylabel, title: str, labels):
    fig = new_figure(figsize=(11, 3.0 * len(labels) + 0.6))
    axes = fig.subplots(len(labels), 2, squeeze=False)
    for row, (lab_, yl) in enumerate(zip(labels, ylabel)):
        for j, c in enumerate(_colors(lab.n)):
            axes[row, 0].plot([], [], color=c, lw=1.0, label=lab.joint_names[j])
            axes[row, 1].semilogy([], [], color=c, lw=0.8)
        _plain_log_ticks(axes[row, 1])
        axes[row, 0].set_ylabel(yl)
        axes[row, 1].set_ylabel("|" + yl.split(" [")[0] + "| [" + yl.split(" [")[1])
        axes[row, 0].set_title(f"({chr(97 + 2 * row)}) {lab_}", fontsize=9, loc="left")
        axes[row, 1].set_title(f"({chr(98 + 2 * row)}) |{lab_}|, log scale", fontsize=9,
                               loc="left")
        for ax in axes[row]:
            ax.grid(alpha=0.3)
            ax.set_xlabel("time [s]")
        axes[row, 0].legend(fontsize=8)
    fig.suptitle(title)
    _fixed_layout(fig, hgap=0.75)
    return fig


def _tracking(r: SimulationResult):
    fig = _frame_tracking(RunLabels.of(r))
    for j, ax in enumerate(fig.axes):
        ref, link = ax.get_lines()
        ref.set_data(r.t, r.q_d[:, j])
        link.set_data(r.t, r.q[:, j])
        ax.relim()
        ax.autoscale_view()
    _pin_titles(fig)
    return fig


def _frame_tracking(lab: RunLabels):
    n = lab.n
    fig = new_figure(figsize=(8, 2.2 * n + 0.6))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)
    for j, ax in enumerate(axes[:, 0]):
        ax.plot([], [], color="k", lw=1.4, label="q_d (reference)")
        ax.plot([], [], color="C0", lw=1.0, ls="--", label="q (link)")
        ax.set_ylabel(f"joint {j + 1} [{lab.units('position')[j]}]")
        ax.set_title(f"({chr(97 + j)}) {lab.joint_names[j]}", fontsize=9, loc="left")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("Fig. 4: tracking")
    _fixed_layout(fig, hgap=0.35)
    return fig


def _torque(r: SimulationResult):
    fig = _frame_torque(RunLabels.of(r))
    a0, a1 = fig.axes
    window = r.t <= min(0.05, r.t[-1])
    for j, (log, lin) in enumerate(zip(a0.get_lines(), a1.get_lines())):
        log.set_data(r.t, np.abs(r.u[:, j]) + 1e-12)
        lin.set_data(1e3 * r.t[window], r.u[window, j])
    for ax in (a0, a1):
        ax.relim()
        ax.autoscale_view()
    _pin_titles(fig)
    return fig


def _frame_torque(lab: RunLabels):
    fig = new_figure(figsize=(11, 3.8))
    a0, a1 = fig.subplots(1, 2)
    for j, c in enumerate(_colors(lab.n)):
        a0.semilogy([], [], color=c, lw=0.8, label=lab.joint_names[j])
        a1.plot([], [], color=c, lw=1.0, label=lab.joint_names[j])
    _plain_log_ticks(a0)
    a0.set_title("(a) |u| over the run, log scale", fontsize=9, loc="left")
    a0.set_ylabel(f"|u| [{lab.unit_label('effort')}]")
    a0.set_xlabel("time [s]")
    a1.set_title("(b) u over the first 50 ms", fontsize=9, loc="left")
    a1.set_ylabel(f"u [{lab.unit_label('effort')}]")
    a1.set_xlabel("time [ms]")
    for ax in (a0, a1):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Torque (not shown in the paper)")
    _fixed_layout(fig)
    return fig


#: Figs 1 and 2: the symbol and the title.
_FIG1 = ("x2", "Fig. 1: link velocity x2 and its estimate")
_FIG2 = ("x4", "Fig. 2: motor velocity x4 and its estimate")


def _obs_texts(lab):
    """Fig 3's texts (its frame's and its filling's arguments)."""
    unit = lab.unit_label("velocity")
    return {"ylabel": [f"x̃2 [{unit}]", f"x̃4 [{unit}]"],
            "labels": ["x̃2 = x2 - x̂2", "x̃4 = x4 - x̂4"], "title": "Fig. 3: observation errors"}


def _err_texts(lab):
    """Fig 5's texts."""
    return {"ylabel": [f"q - q_d [{lab.unit_label('position')}]"],
            "labels": ["tracking error q - q_d"], "title": "Fig. 5: tracking errors"}


def paper_figures(
    result: SimulationResult,
    out_dir: str | os.PathLike,
    *,
    progress: Callable[[str], None] | None = None,
    only: Iterable[str] | None = None,
) -> list[Path]:
    """Write the six PNG figures of :data:`FIGURES` into ``out_dir``; return their paths.

    ``progress(name)`` is called after each figure is written. ``only``: the names (keys of
    :data:`FIGURES`) to write, default all."""
    wanted = set(FIGURES) if only is None else set(only)
    if unknown := wanted - set(FIGURES):
        from fjrobots.exceptions import InvalidParameterError

        raise InvalidParameterError(f"no such figure: {', '.join(sorted(unknown))}; the "
                                    f"figures are {', '.join(FIGURES)}.")  # fmt: skip
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    r = result
    lab = RunLabels.of(r)
    fig = None  # the figure last written (Fig 2 redraws Fig 1's)
    figs = {  # drawn one at a time: each is written before the next is built
        "fig1_link_velocity.png": lambda: _true_vs_estimate(
            r, r.v, r.v_hat, symbol=_FIG1[0], title=_FIG1[1]),
        "fig2_motor_velocity.png": lambda: _true_vs_estimate(  # Fig 1's grid, redrawn
            r, r.vm, r.vm_hat, symbol=_FIG2[0], title=_FIG2[1], into=fig),
        "fig3_observation_errors.png": lambda: _errors(
            r, [r.observation_error_v, r.observation_error_vm], **_obs_texts(lab)),
        "fig4_tracking.png": lambda: _tracking(r),
        "fig5_tracking_errors.png": lambda: _errors(r, [r.tracking_error], **_err_texts(lab)),
        "fig6_torque.png": lambda: _torque(r),
    }
    paths = []
    for name, draw in figs.items():
        if name not in wanted:
            continue
        p = out / name
        fig = draw()
        fig.savefig(p, dpi=110, pil_kwargs=PNG_OPTIONS)
        paths.append(p)
        if progress is not None:
            progress(name)
    return paths


#: The task-space figure of a run with a Cartesian reference (:func:`task_space_figures`).
TASK_FIGURE = "fig7_task_space.png"


def _task_space(r: SimulationResult):
    """(a) the frame's path against the desired one in 3D; (b) its top view (x-y) with the
    error magnified; (c) position error [mm] and (d) orientation error [mrad], log scale."""
    task = r.task
    p, pd = 1e3 * np.asarray(task["p"]), 1e3 * np.asarray(task["p_d"])
    e_p = np.linalg.norm(p - pd, axis=1)
    e_r = 1e3 * np.asarray(task["angle_error"])
    fig = new_figure(figsize=(12, 7.5))
    a0 = fig.add_subplot(2, 2, 1, projection="3d")
    a0.plot(*pd.T, color="k", lw=1.6, label="desired p_d")
    a0.plot(*p.T, color="C3", lw=1.0, ls="--", label="actual p")
    a0.scatter(*pd[0], color="k", s=18)
    centre = (pd.max(axis=0) + pd.min(axis=0)) / 2  # equal scales: the path's true shape
    half = max(float(np.ptp(pd, axis=0).max()) / 2, 1.0) * 1.05
    for setter, c in zip((a0.set_xlim, a0.set_ylim, a0.set_zlim), centre):
        setter(c - half, c + half)
    a0.set_box_aspect((1, 1, 1))
    a0.set_xlabel("x [mm]")
    a0.set_ylabel("y [mm]")
    a0.set_zlabel("z [mm]")
    a0.set_title(f"(a) path of frame {task['frame']!r}", fontsize=9, loc="left")
    a0.legend(fontsize=8)
    a1 = fig.add_subplot(2, 2, 2)
    gain = 100.0
    a1.plot(pd[:, 0], pd[:, 1], color="k", lw=1.6, label="desired p_d")
    a1.plot(*(pd + gain * (p - pd))[:, :2].T, color="C3", lw=1.0, ls="--",
            label=f"p_d + {gain:g} (p - p_d)")  # fmt: skip
    a1.set_aspect("equal", adjustable="datalim")
    a1.set_xlabel("x [mm]")
    a1.set_ylabel("y [mm]")
    a1.set_title(f"(b) top view, error magnified {gain:g} times", fontsize=9, loc="left")
    a1.legend(fontsize=8)
    a2 = fig.add_subplot(2, 2, 3)
    a2.semilogy(r.t, e_p + 1e-9, color="C0", lw=1.0)
    a2.axhline(1.0, color="k", lw=0.8, ls=":", label="1 mm")
    a2.set_ylim(bottom=max(1e-3 * e_p.max(), 1e-9))
    a2.legend(fontsize=8)
    a2.set_ylabel("|p - p_d| [mm]")
    a2.set_title("(c) position error", fontsize=9, loc="left")
    a3 = fig.add_subplot(2, 2, 4, sharex=a2)
    a3.semilogy(r.t, e_r + 1e-9, color="C1", lw=1.0)
    a3.set_ylim(bottom=max(1e-3 * e_r.max(), 1e-9))
    a3.set_ylabel("|Log(R_dᵀ R)| [mrad]")
    a3.set_title("(d) orientation error", fontsize=9, loc="left")
    for ax in (a1, a2, a3):
        ax.grid(alpha=0.3)
    for ax in (a2, a3):
        ax.set_xlabel("time [s]")
    fig.suptitle("Task space: the frame's path and its errors")
    fig.tight_layout()
    return fig


def task_space_figures(result: SimulationResult, out_dir: str | os.PathLike) -> list[Path]:
    """Write :data:`TASK_FIGURE` into ``out_dir`` if the run followed a Cartesian reference
    (``result.task``); return the paths written (none otherwise)."""
    if not getattr(result, "task", None):
        return []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig = _task_space(result)
    path = out / TASK_FIGURE
    fig.savefig(path, dpi=110, pil_kwargs=PNG_OPTIONS)
    return [path]


#: The parameter-estimates figure of an adaptive run (:func:`estimates_figures`).
ESTIMATES_FIGURE = "fig8_parameter_estimates.png"


def estimates_figures(result: SimulationResult, out_dir: str | os.PathLike) -> list[Path]:
    """Write :data:`ESTIMATES_FIGURE` into ``out_dir`` if the run has parameter estimates
    (``dsc-adaptive``); return the paths written (none otherwise)."""
    if not getattr(result, "estimates", None):
        return []
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [estimates_figure(result, out / ESTIMATES_FIGURE)]


def estimates_figure(result, path: str | os.PathLike, *,
                     truth: dict[str, np.ndarray] | None = None) -> Path:  # fmt: skip
    """The parameter estimates of an adaptive run (``result.estimates``) over time, into ``path``.

    Panels: (a) the last body's mass, (b) its centre of mass (first moments / mass), (c) K̂m_i
    over its starting (nominal) value, per joint. ``truth``: the true ``"inertial"`` (10,) and
    ``"Km"`` (n,), drawn as dashed lines (a result does not know the true plant).
    """
    est = getattr(result, "estimates", None)
    if not est or "inertial" not in est or "Km" not in est:
        from fjrobots.exceptions import InvalidParameterError

        raise InvalidParameterError(
            "This result has no parameter estimates; run it with controller='dsc-adaptive'."
        )
    th, km, t = est["inertial"], est["Km"], result.t
    fig = new_figure(figsize=(14, 3.8))
    a0, a1, a2 = fig.subplots(1, 3)
    a0.plot(t, th[:, 0], color="C0", label="estimate")
    com = th[:, 1:4] / th[:, :1]
    for i, c in enumerate("xyz"):
        a1.plot(t, com[:, i], color=f"C{i}", label=f"c_{c} estimate")
    km0 = km[0]
    for j, c in enumerate(_colors(km.shape[1])):
        a2.plot(t, km[:, j] / km0[j], color=c, lw=1.0, label=result.joint_names[j])
    if truth is not None:
        tt = np.asarray(truth["inertial"], dtype=float)
        a0.axhline(tt[0], color="k", ls="--", lw=1.0, label="true")
        for i in range(3):
            a1.axhline(tt[1 + i] / tt[0], color=f"C{i}", ls="--", lw=0.8)
        for j, c in enumerate(_colors(km.shape[1])):
            a2.axhline(np.asarray(truth["Km"])[j] / km0[j], color=c, ls="--", lw=0.8)
    dashed = " (dashed: true)" if truth is not None else ""  # the truth only where given
    a0.set_title("(a) mass of the last body (with payload)", fontsize=9, loc="left")
    a0.set_ylabel("[kg]")
    a1.set_title(f"(b) its centre of mass{dashed}", fontsize=9, loc="left")
    a1.set_ylabel("[m]")
    a2.set_title(f"(c) K̂m / nominal Km{dashed}", fontsize=9, loc="left")
    for ax in (a0, a1, a2):
        ax.grid(alpha=0.3)
        ax.set_xlabel("time [s]")
        ax.legend(fontsize=7)
    fig.suptitle(f"Parameter estimates ({result.metadata.get('robot_name', '')}, "
                 f"{getattr(result, 'controller', '')})")  # fmt: skip
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100, pil_kwargs=PNG_OPTIONS)
    return path
