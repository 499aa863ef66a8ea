"""The verdict on a run that reached its end: ``success`` or ``inaccurate``.

A run is ``diverged`` when it left its bounds (:mod:`fjrobots.simulation.divergence`: a state
non-finite or beyond its sanity bound, a tracking error beyond twice the joint's range); the
drivers stop it there. A run that reached t_final is judged on its records:

- **inaccurate** if its tracking error kept growing over the last half (the divergence
  module's growth test): bounded so far, but not tracking;
- **inaccurate** if, over the steady window (after ``settle``, the metrics' window; a run no
  longer than ``settle`` has none), some joint's RMS tracking error is above the accuracy
  asked for (``max_error``, default :data:`DEFAULT_ACCURACY`), or if its peak error bursts
  far above what the pre-run check predicted (:data:`BURST_FACTOR` times the predicted peak,
  and above the accuracy): a bounded run that tracks badly is not a success, and not a
  divergence;
- **success** otherwise.

What the verdict cannot see: anything between the records (one per sample or output step),
an error that would start growing after t_final, and, for a periodic reference, growth in a
run too short to compare one period with the next (a warning says so and names the horizon
that would tell).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

from fjrobots.reference.joint import periodicity_of
from fjrobots.simulation.divergence import (
    GROWTH_MIN_SPAN,
    GROWTH_START,
    growth_divergence,
    period_span,
)
from fjrobots.simulation.methods import DEFAULT_ACCURACY
from fjrobots.simulation.metrics import max_abs_over, metric_windows, rms_over

__all__ = ["BURST_FACTOR", "DEFAULT_ACCURACY", "judge"]

#: A steady peak error this many times the check's predicted peak (√2 × its RMS) is a burst.
BURST_FACTOR = 10.0


def judge(result, scenario, *, check=None, max_error: float | None = None,
          settle: float = 2.0, warn: Callable[[str], None] = lambda s: None):  # fmt: skip
    """``result`` with its verdict: the status and message of a run that reached t_final
    (module doc); a run that left its bounds or failed is returned as it is."""
    if result.status == "diverged" and (result.divergence or {}).get("reason") == "growing error":
        return dataclasses.replace(result, status="inaccurate", divergence=None)
    if result.status != "success":
        return result
    _warn_unconfirmed_growth(result, scenario, warn)
    T = float(result.t[-1])
    if T <= settle:
        return result
    reason = _inaccuracy(result, check, max_error, metric_windows(T, settle)["steady"])
    if reason is None:
        return result
    return dataclasses.replace(result, status="inaccurate", message=f"The run reached t_final "
                               f"but tracked poorly: {reason}.")  # fmt: skip


def _inaccuracy(result, check, max_error, window) -> str | None:
    t, e = result.t, result.q - result.q_d
    rms = rms_over(t, e, *window)
    peak = max_abs_over(t, e, *window)
    if rms is None or peak is None:
        return None
    bound = DEFAULT_ACCURACY if max_error is None else float(max_error)
    names, units = result.joint_names, result.units("position")
    j = int(np.argmax(rms))
    if rms[j] > bound:
        return (f"joint {names[j]!r} has an RMS error of {rms[j]:.3g} {units[j]} over "
                f"{window[0]:g}-{window[1]:g} s, above the accuracy {bound:g} {units[j]}"
                + ("" if max_error is not None else " (give max_error / --max-error to change it)"))
    predicted = () if check is None else check.predicted_error
    if len(predicted) == e.shape[1]:
        expected = BURST_FACTOR * np.sqrt(2.0) * np.asarray(predicted)
        over = (peak > expected) & (peak > bound)
        if over.any():
            j = int(np.argmax(np.where(over, peak / expected, -np.inf)))
            return (f"joint {names[j]!r} bursts to {peak[j]:.3g} {units[j]} over "
                    f"{window[0]:g}-{window[1]:g} s, {peak[j] / expected[j] * BURST_FACTOR:.3g} "
                    f"times the peak the pre-run check predicted")
    return None


def _warn_unconfirmed_growth(result, scenario, warn) -> None:
    """A periodic reference's error that rose over the last half of a run too short to
    compare period with period is not called diverging; say so, and what would tell."""
    periodicity = periodicity_of(scenario.reference)
    if periodicity is None or not scenario.integrator.growth_check:
        return
    T = float(result.t[-1])
    if period_span(T, periodicity) is not None:
        return  # the drivers' growth test compared period with period
    period, start = periodicity
    needed = period + max(start, GROWTH_START) + GROWTH_MIN_SPAN
    g = growth_divergence(result.t, result.q - result.q_d)
    if g is None:
        return
    j, peak = g
    warn(f"joint {result.joint_names[j]!r}: the tracking error rose over the last half of the "
         f"run (to {peak:.3g}); a {T:g} s run is too short to tell a bounded periodic error "
         f"from a growing one (the reference's period is {period:.3g} s): run {needed:.3g} s "
         "or longer to tell")
