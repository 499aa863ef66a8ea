"""Numbers that summarise a run, as in ``metrics.json``."""

from __future__ import annotations

import numpy as np

from fjrobots.simulation.result import SimulationResult

__all__ = ["compute_metrics", "rms_over", "max_abs_over"]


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


def compute_metrics(result: SimulationResult) -> dict:
    """The run's metrics, JSON-ready: per joint lists, in the joints' order.

    Keys: ``max_abs_tracking_error`` over [0, 1], [1, 2], [2, t_final] s [rad];
    ``rms_tracking_error`` over [2, t_final] [rad]; ``max_abs_observation_error_v`` and
    ``_vm`` after 1 s [rad/s]; ``peak_abs_torque`` [N m] and ``peak_torque_time`` [s]; the
    run's ``wall_time`` [s], ``method`` and ``nfev``. A window outside the run gives null.
    """
    t, e = result.t, result.tracking_error
    T = float(t[-1])

    def lst(a):
        return None if a is None else [float(x) for x in a]

    iu = np.abs(result.u).argmax(axis=0)
    return {
        "joint_names": result.joint_names,
        "t_final": T,
        "success": bool(result.success),
        "max_abs_tracking_error": {
            "0-1s": lst(max_abs_over(t, e, 0.0, 1.0)),
            "1-2s": lst(max_abs_over(t, e, 1.0, 2.0)),
            f"2-{T:g}s": lst(max_abs_over(t, e, 2.0, T)),
        },
        "rms_tracking_error": {f"2-{T:g}s": lst(rms_over(t, e, 2.0, T))},
        "max_abs_observation_error_v_after_1s": lst(
            max_abs_over(t, result.observation_error_v, 1.0)
        ),
        "max_abs_observation_error_vm_after_1s": lst(
            max_abs_over(t, result.observation_error_vm, 1.0)
        ),
        "peak_abs_torque": [float(abs(result.u[i, j])) for j, i in enumerate(iu)],
        "peak_torque_time": [float(t[i]) for i in iu],
        "wall_time": float(result.stats.get("wall_time", float("nan"))),
        "method": result.stats.get("method"),
        "nfev": result.stats.get("nfev"),
    }
