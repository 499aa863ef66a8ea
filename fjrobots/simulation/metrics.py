"""Numbers that summarise a run, as in ``metrics.json``.

The windows follow the horizon T (the last sample) and the settling time S
(:func:`metric_windows`): with s = S if S < T, else T/2 (a run too short to settle is judged
on its second half), and t1 = min(1 s, s/2):

- transient [0, t1], settling [t1, s], steady [s, T].

The paper's 10 s run with S = 2 s gets 0-1, 1-2 and 2-10 s, its published windows; a 2 s run
gets 0-0.5, 0.5-1 and 1-2 s (never a "2-2 s" window, never an RMS over no samples).
"""

from __future__ import annotations

import math

import numpy as np

from fjrobots.exceptions import InvalidParameterError
from fjrobots.simulation.result import SimulationResult

__all__ = ["DEFAULT_SETTLE", "compute_metrics", "effort_limit_excess", "max_abs_over",
           "metric_windows", "rms_over", "summary_metrics", "task_space_metrics",
           "window_label"]  # fmt: skip

#: Default settling time [s]: errors are judged after it (the paper's figures: 2 s).
DEFAULT_SETTLE = 2.0


def _window(t: np.ndarray, t0: float, t1: float | None) -> np.ndarray:
    m = t >= t0
    if t1 is not None:
        m &= t <= t1
    return m


def max_abs_over(t: np.ndarray, x: np.ndarray, t0: float, t1: float | None = None):
    """Per-column max |x| over t0 <= t <= t1, shape (n,); ``None`` if the window is empty."""
    m = _window(t, t0, t1)
    return np.abs(x[m]).max(axis=0) if m.any() else None


def rms_over(t: np.ndarray, x: np.ndarray, t0: float, t1: float | None = None):
    """Per-column time-weighted RMS (trapezoid) over [t0, t1]; ``None`` if < 2 samples."""
    m = _window(t, t0, t1)
    if m.sum() < 2:
        return None
    tt, xx = t[m], x[m]
    return np.sqrt(np.trapezoid(xx**2, tt, axis=0) / (tt[-1] - tt[0]))


def metric_windows(t_final: float,
                   settle: float = DEFAULT_SETTLE) -> dict[str, tuple[float, float]]:
    """The transient, settling and steady windows [s] of a run ending at ``t_final``
    (module doc): ``{"transient": (0, t1), "settling": (t1, s), "steady": (s, t_final)}``.

    Raises:
        InvalidParameterError: ``settle`` or ``t_final`` is not a finite number > 0.
    """
    for name, v in (("settle", settle), ("t_final", t_final)):
        if not (isinstance(v, int | float | np.floating | np.integer) and math.isfinite(v)
                and v > 0):  # fmt: skip
            raise InvalidParameterError(
                f"{name} is {v!r}; it must be a time > 0 [s] (errors are judged after settle)."
            )
    T = float(t_final)
    s = float(settle) if settle < T else 0.5 * T
    t1 = min(1.0, 0.5 * s)
    return {"transient": (0.0, t1), "settling": (t1, s), "steady": (s, T)}


def window_label(window: tuple[float, float]) -> str:
    """``"2-10s"``: the key of a window in ``metrics.json``."""
    return f"{window[0]:g}-{window[1]:g}s"


def _lst(a):
    return None if a is None else [float(x) for x in a]


def compute_metrics(result: SimulationResult, *, settle: float = DEFAULT_SETTLE) -> dict:
    """The run's metrics, JSON-ready: per joint lists, in the joints' order.

    Keys (windows from :func:`metric_windows` on the run's last sample time, labelled like
    ``"2-10s"``):

    - ``joint_names``, ``units`` (per joint ``position`` "rad"/"m", ``velocity``, ``effort``
      "N m"/"N"), ``t_final`` [s] (the last sample), ``settle`` (s above) and ``windows``
      (name -> [t0, t1]);
    - ``status`` ("success", "diverged", "failed"), ``success``, ``message``, ``divergence``
      (see :class:`~fjrobots.simulation.result.SimulationResult`);
    - ``max_abs_tracking_error``: {transient, settling, steady label: per joint} [rad or m];
    - ``rms_tracking_error``: {steady label: per joint} [rad or m];
    - ``max_abs_observation_error_v`` and ``_vm``: {settling+steady label "t1-T s": per
      joint} [rad/s or m/s];
    - ``peak_abs_torque`` [N m or N] and ``peak_torque_time`` [s]; the run's ``wall_time``
      [s], ``method`` and ``nfev``.
    """
    t, e = result.t, result.tracking_error
    T = float(t[-1])
    w = metric_windows(T if T > 0 else 1.0, settle)
    (_, t1), (_, s) = w["transient"], w["settling"]
    after = (t1, T)
    iu = np.abs(result.u).argmax(axis=0)
    return task_space_metrics(result) | {
        "joint_names": result.joint_names,
        "units": {k: result.units(k) for k in ("position", "velocity", "effort")},
        "t_final": T,
        "settle": s,
        "windows": {k: list(v) for k, v in w.items()},
        "status": result.status,
        "success": bool(result.success),
        "message": result.message,
        "divergence": result.divergence,
        "warnings": list(result.warnings),
        "max_abs_tracking_error": {
            window_label(v): _lst(max_abs_over(t, e, *v)) for v in w.values()
        },
        "rms_tracking_error": {window_label(w["steady"]): _lst(rms_over(t, e, *w["steady"]))},
        "max_abs_observation_error_v": {
            window_label(after): _lst(max_abs_over(t, result.observation_error_v, *after))
        },
        "max_abs_observation_error_vm": {
            window_label(after): _lst(max_abs_over(t, result.observation_error_vm, *after))
        },
        "peak_abs_torque": [float(abs(result.u[i, j])) for j, i in enumerate(iu)],
        "peak_torque_time": [float(t[i]) for i in iu],
        "wall_time": float(result.stats.get("wall_time", float("nan"))),
        "method": result.stats.get("method"),
        "nfev": result.stats.get("nfev"),
        "soft_start": result.metadata.get("soft_start"),
    }


def summary_metrics(result: SimulationResult, *, settle: float = DEFAULT_SETTLE) -> dict:
    """The run in a few numbers over all joints, for tables, comparisons and sweep rows; the
    same quantities and names as :func:`compute_metrics`, aggregated over the joints, judged on
    its steady window (:func:`metric_windows`: [settle, T], or the second half of a run no
    longer than ``settle``). JSON-ready.

    Keys: ``rms_tracking_error`` (RMS of q - q_d over all joints, steady window) [rad or m],
    ``max_abs_tracking_error`` (max over joints, steady window), ``max_abs_tracking_error_all``
    (from t = 0), ``peak_abs_torque`` (max |u| over joints and time) [N m or N],
    ``rms_torque`` (RMS of u over all joints, whole run), ``time_saturated`` (per joint [s],
    a sampled run's) and ``time_saturated_max`` [s], per joint ``rms_tracking_error_joint``
    and ``peak_abs_torque_joint``, ``settle`` (the window's start), ``success``, ``status``.
    """
    t, e, u = result.t, result.tracking_error, result.u
    T = float(t[-1])
    t0 = metric_windows(T, settle)["steady"][0] if T > 0 else 0.0
    m = t >= t0
    rms_j = rms_over(t, e, t0, T)
    rms_u = rms_over(t, u, 0.0, T)
    sat = getattr(result, "time_saturated", None)
    sat = np.zeros(result.n) if sat is None else np.asarray(sat)
    return {
        "settle": t0,
        "rms_tracking_error": (float(np.sqrt(np.mean(rms_j**2))) if rms_j is not None
                               else float("nan")),  # fmt: skip
        "max_abs_tracking_error": float(np.abs(e[m]).max()),
        "max_abs_tracking_error_all": float(np.abs(e).max()),
        "peak_abs_torque": float(np.abs(u).max()),
        "rms_torque": float(np.sqrt(np.mean(rms_u**2))) if rms_u is not None else float("nan"),
        "time_saturated_max": float(sat.max()),
        "time_saturated": [float(x) for x in sat],
        "rms_tracking_error_joint": None if rms_j is None else [float(x) for x in rms_j],
        "peak_abs_torque_joint": [float(x) for x in np.abs(u).max(axis=0)],
        "success": bool(result.success),
        "status": result.status,
    }


def task_space_metrics(result: SimulationResult, *, after: float = 1.0) -> dict:
    """The frame's task-space errors of a run with a Cartesian reference; {} otherwise.

    ``task_space``: ``frame``; ``max_position_error_m`` (|p - p_d|, Euclidean) and
    ``max_orientation_error_rad`` (|Log(R_dᵀ R)|) over [0, after] and [after, t_final] s;
    ``rms_position_error_m`` over [after, t_final] s. A window outside the run gives null.
    """
    task = getattr(result, "task", None)
    if not task:
        return {}
    t = result.t
    T = float(t[-1])
    e_p = np.linalg.norm(task["p"] - task["p_d"], axis=1)[:, None]
    e_r = np.asarray(task["angle_error"])[:, None]

    def one(a):
        return None if a is None else float(a[0])

    early, late = f"0-{after:g}s", f"{after:g}-{T:g}s"
    return {
        "task_space": {
            "frame": task["frame"],
            "max_position_error_m": {early: one(max_abs_over(t, e_p, 0.0, after)),
                                     late: one(max_abs_over(t, e_p, after, T))},
            "rms_position_error_m": {late: one(rms_over(t, e_p, after, T))},
            "max_orientation_error_rad": {early: one(max_abs_over(t, e_r, 0.0, after)),
                                          late: one(max_abs_over(t, e_r, after, T))},
        }
    }  # fmt: skip


def effort_limit_excess(result: SimulationResult, effort_limits) -> list[str]:
    """One line per joint whose torque ``result.u`` exceeds its effort limit [N m] (n,):
    peak / limit and the time spent above it (trapezoid weights of the samples). An empty list
    if none does, or if there are no limits (``None``)."""
    if effort_limits is None:
        return []
    lim = np.asarray(effort_limits, dtype=float)
    t, u = result.t, np.abs(result.u)
    w = np.gradient(t) if t.size > 1 else np.zeros_like(t)  # each sample's share of time
    names = result.joint_names or tuple(f"joint {i}" for i in range(result.n))
    out = []
    known = np.isfinite(lim) & (lim > 0)  # URDFs write effort="0" for "not given"
    for i in np.flatnonzero(known & (u.max(axis=0) > np.where(known, lim, np.inf))):
        above = float(w[u[:, i] > lim[i]].sum())
        out.append(
            f"joint {names[i]}: the command peaks at {u[:, i].max():.4g} N m against its URDF "
            f"effort limit {lim[i]:.4g} N m ({u[:, i].max() / lim[i]:.3g}x), above it for "
            f"{above:.3g} s; a real drive would clip it (try --torque-limit urdf "
            "--controller dsc-aw)."
        )
    return out
