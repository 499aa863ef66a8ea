"""When a run has diverged: one check shared by the ideal and the sampled drivers.

A run ends with status ``"diverged"`` (and ``success`` False) when any of these happens:

1. **A state is non-finite or beyond the sanity bound** (``IntegratorOptions.divergence_bound``
   or ``RealisticLoop.divergence_bound``, 1e8 by default): checked at every accepted step
   (ideal loop) or sample (sampled loop); the run stops there.
2. **A tracking error leaves its bound**: |q_i - q_d,i| > b_i, checked at the same points;
   the run stops there. The default b_i is :data:`ERROR_BOUND_FACTOR` (2) times the joint's
   range (upper - lower limit), or times π rad for a joint without finite limits (a continuous
   joint, the analytic arm) and 1 m for a prismatic one without limits: a link that is
   further from its reference than twice its whole range has left any sensible motion.
   ``IntegratorOptions.error_bound`` sets b (one number or one per joint, [rad or m]).
3. **The tracking error keeps growing** (checked once the run reached t_final; the time
   reported is t_final, the run was not stopped; ``IntegratorOptions.growth_check`` False
   disables it): split [t_a, t_final], t_a = max(t_final/2, :data:`GROWTH_START` = 1 s, past
   the start-up transient), into :data:`GROWTH_SEGMENTS` (4) equal segments (skipped if that
   span is shorter than :data:`GROWTH_MIN_SPAN` = 0.5 s); a joint whose peak |q_i - q_d,i|
   sets a new record in every segment, whose last record is at least :data:`GROWTH_FACTOR`
   (2) times the first segment's peak and at least :data:`GROWTH_FLOOR` (1e-3 rad or m), is
   diverging. A converging error does not set four records in a row; one that doubles over
   the last half does. But a bounded periodic error whose period is longer than that window
   can rise through it (the Z1 arm at 1 kHz did). So where the reference repeats itself with
   period P (:func:`~fjrobots.reference.joint.periodicity_of`) and the run holds one period
   past its first second and the reference's own start plus GROWTH_MIN_SPAN, the growth
   must also show **period against period**: over the last span s = min(P, what the run
   holds), split in four, each quarter's peak above its twin's one period earlier, the
   span's peak at least twice the earlier span's. A stable loop driven by a P-periodic
   reference settles to a P-periodic error, whose twins are equal whatever its shape. A run
   too short for that comparison is not called diverging on growth alone (the verdict,
   :mod:`fjrobots.simulation.verdict`, warns instead).

The result records ``status``, ``success``, ``message`` and ``divergence`` (``t``, ``joint``,
``variable``, ``value``, ``bound``, ``reason``), as ``solve_ivp``'s ``status``/``success``/
``message`` do.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from fjrobots._validation import per_joint
from fjrobots.exceptions import SimulationDivergedError
from fjrobots.model.actuators import joint_kinds, joint_limits, joint_units
from fjrobots.reference.joint import periodicity_of

__all__ = [
    "ERROR_BOUND_FACTOR",
    "GROWTH_FACTOR",
    "GROWTH_FLOOR",
    "GROWTH_SEGMENTS",
    "DivergenceMonitor",
    "default_error_bounds",
    "growth_divergence",
    "period_span",
]

#: Default tracking-error bound as a multiple of the joint's range.
ERROR_BOUND_FACTOR = 2.0
#: Range used for a revolute joint without finite limits [rad], and a prismatic one [m].
UNBOUNDED_RANGE = {"revolute": np.pi, "prismatic": 1.0}
#: Segments of the last half of the run the growth test compares.
GROWTH_SEGMENTS = 4
#: Growth (last record / first segment's peak) that counts as diverging.
GROWTH_FACTOR = 2.0
#: Smallest error [rad or m] whose growth counts.
GROWTH_FLOOR = 1e-3
#: Fewest samples in the last half of a run for the growth test to apply.
GROWTH_MIN_SAMPLES = 8
#: The growth test never looks before this time [s]: the start-up transient.
GROWTH_START = 1.0
#: Shortest span [s] the growth test looks at.
GROWTH_MIN_SPAN = 0.5


def default_error_bounds(rigid) -> np.ndarray:
    """b_i = 2 × (range of joint i), π rad or 1 m for a joint without finite limits, (n,)."""
    kinds = joint_kinds(rigid)
    lo, hi = joint_limits(rigid)
    finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    span = np.where(finite, hi - lo, [UNBOUNDED_RANGE[k] for k in kinds])
    return ERROR_BOUND_FACTOR * span


def growth_divergence(t: np.ndarray, e: np.ndarray, *, floor: float = GROWTH_FLOOR,
                      periodicity: tuple[float, float] | None = None):
    """The joint whose |e| keeps growing (see module doc), or None.

    Args:
        t: Sample times [s], (N,). e: Tracking errors, (N, n).
        floor: Smallest last peak that counts [rad or m].
        periodicity: (period, from) [s] of the reference, or None (not periodic).

    Returns:
        (joint index, its last peak) of the joint with the largest growth, or None.
    """
    T = float(t[-1])
    mid = max(0.5 * T, GROWTH_START)
    if T - mid < GROWTH_MIN_SPAN:
        return None
    peaks = _segment_peaks(t, e, mid, T)
    if peaks is None:
        return None
    hit, growth = _growing(peaks[:-1], peaks[1:], peaks[0], peaks[-1], floor)
    span = period_span(T, periodicity)
    if periodicity is not None and span is None:
        return None  # a periodic error can rise through a window shorter than its period
    if span is not None and hit.any():  # confirmed period against period
        period = periodicity[0]
        late = _segment_peaks(t, e, T - span, T)
        early = _segment_peaks(t, e, T - span - period, T - period)
        if late is not None and early is not None:
            hit &= _growing(early, late, early.max(axis=0), late.max(axis=0), floor)[0]
    if not hit.any():
        return None
    j = int(np.argmax(np.where(hit, growth, -np.inf)))
    return j, float(peaks[-1, j])


def period_span(T: float, periodicity) -> float | None:
    """The span [s] the period-against-period form compares for a run ending at T, or None
    where it does not apply (no period, or the run too short for it)."""
    if periodicity is None:
        return None
    period, start = periodicity
    span = min(period, T - period - max(start, GROWTH_START))
    return span if span >= GROWTH_MIN_SPAN else None


def _segment_peaks(t, e, a: float, b: float) -> np.ndarray | None:
    """Peak |e| over each of the GROWTH_SEGMENTS equal segments of [a, b], (S, n); None when
    the window holds too few samples or a segment none."""
    m = (t >= a) & (t <= b)
    if m.sum() < GROWTH_MIN_SAMPLES:
        return None
    tt, ee = t[m], np.abs(e[m])
    edges = np.linspace(a, b, GROWTH_SEGMENTS + 1)
    seg = np.clip(np.searchsorted(edges, tt, side="right") - 1, 0, GROWTH_SEGMENTS - 1)
    if np.unique(seg).size < GROWTH_SEGMENTS:
        return None
    return np.array([ee[seg == k].max(axis=0) for k in range(GROWTH_SEGMENTS)])


def _growing(before, after, first, last, floor: float):
    """(hit, growth) per joint: every ``after`` peak above its ``before`` twin, and
    ``last`` at least GROWTH_FACTOR times ``first`` and at least ``floor``."""
    growth = last / np.maximum(first, 1e-300)
    hit = np.all(after > before, axis=0) & (growth >= GROWTH_FACTOR) & (last >= floor)
    return hit, growth


class DivergenceMonitor:
    """The checks of the module doc for one run.

    Args:
        joint_names: Names of the n joints.
        units: Position unit of each joint ("rad" or "m"), for messages.
        reference: q_d(t) (``reference.sample(t).q``).
        error_bound: b_i [rad or m], (n,).
        state_bound: Sanity bound of any state component.
        growth_check: Whether :meth:`check_growth` looks for growth.
        hint: The advice appended to every message.
    """

    def __init__(self, *, joint_names: Sequence[str], units: Sequence[str], reference,
                 error_bound: np.ndarray, state_bound: float, growth_check: bool = True,
                 hint: str = "") -> None:  # fmt: skip
        self.joint_names = tuple(joint_names)
        self.units = tuple(units)
        self.reference = reference
        self.error_bound = np.asarray(error_bound, dtype=float)
        self.state_bound = float(state_bound)
        self.growth_check = bool(growth_check)
        self.hint = hint

    @classmethod
    def for_scenario(cls, scenario, *, state_bound: float, hint: str = "") -> DivergenceMonitor:
        """The monitor of ``scenario``: bounds from ``scenario.integrator`` (error_bound,
        growth_check) and the robot's limits."""
        robot = scenario.robot
        opts = scenario.integrator
        if opts.error_bound is None:
            bound = default_error_bounds(robot.rigid)
        else:
            bound = per_joint(opts.error_bound, robot.n, "error_bound", positive=True,
                              joint_names=robot.joint_names)  # fmt: skip
        return cls(joint_names=robot.joint_names,
                   units=[u.position for u in joint_units(robot.rigid)],
                   reference=scenario.reference, error_bound=bound, state_bound=state_bound,
                   growth_check=opts.growth_check, hint=hint)  # fmt: skip

    def check_state(self, t: float, y: np.ndarray, label: Callable[[int], str]) -> None:
        """Raise if a component of ``y`` is non-finite or beyond the state bound."""
        if np.abs(y).max() <= self.state_bound:  # False for NaN too
            return
        finite = np.isfinite(y)
        i = int(np.argmin(finite)) if not finite.all() else int(np.argmax(np.abs(y)))
        name = label(i)
        what = ("is not finite" if not np.isfinite(y[i])
                else f"exceeds the bound {self.state_bound:g}")
        raise self._error(
            t, f"state {name} = {y[i]:.3g} {what}", variable=name, value=float(y[i]),
            bound=self.state_bound, reason="state bound", joint=None,
        )  # fmt: skip

    def check_error(self, t: float, q: np.ndarray, q_d: np.ndarray | None = None) -> None:
        """Raise if |q - q_d(t)| leaves the error bound on some joint."""
        if q_d is None:
            q_d = np.asarray(self.reference.sample(float(t)).q, dtype=float).reshape(-1)
        e = np.abs(q - q_d)
        over = e > self.error_bound
        if not over.any():
            return
        j = int(np.argmax(np.where(over, e / self.error_bound, -np.inf)))
        u = self.units[j]
        raise self._error(
            t, f"joint {self.joint_names[j]!r}: |q - q_d| = {e[j]:.3g} {u} exceeds the error "
            f"bound {self.error_bound[j]:.3g} {u}", variable=f"q[{j}] - q_d[{j}]",
            value=float(e[j]), bound=float(self.error_bound[j]), reason="error bound",
            joint=self.joint_names[j],
        )  # fmt: skip

    def check_growth(self, t: np.ndarray, e: np.ndarray) -> SimulationDivergedError | None:
        """The error (not raised) for an error that keeps growing (module doc), or None."""
        if not self.growth_check:
            return None
        periodicity = periodicity_of(self.reference)
        g = growth_divergence(t, e, periodicity=periodicity)
        if g is None:
            return None
        j, peak = g
        u = self.units[j]
        also = ("; and period against period (P = {:.3g} s), each quarter above its twin one "
                "period earlier".format(periodicity[0])
                if period_span(float(t[-1]), periodicity) is not None else "")
        return self._error(
            float(t[-1]), f"joint {self.joint_names[j]!r}: |q - q_d| kept growing over the "
            f"last half of the run (after 1 s), to {peak:.3g} {u} (each quarter a new peak, at "
            f"least {GROWTH_FACTOR:g} times the first{also})",
            variable=f"q[{j}] - q_d[{j}]", value=peak,
            bound=float(self.error_bound[j]), reason="growing error", joint=self.joint_names[j],
            verb="was diverging by",
        )  # fmt: skip

    def _error(self, t, what, *, variable, value, bound, reason, joint, verb="diverged at"):
        msg = (f"The closed loop {verb} t = {t:.6g} s: {what}."
               + (f" {self.hint}" if self.hint else ""))
        return SimulationDivergedError(msg, t=float(t), variable=variable, value=value,
                                       joint=joint, reason=reason, bound=bound)  # fmt: skip


def divergence_record(err: SimulationDivergedError) -> dict:
    """The ``divergence`` entry of a result, JSON-ready."""
    return {"t": err.t, "joint": err.joint, "variable": err.variable, "value": err.value,
            "bound": err.bound, "reason": err.reason}  # fmt: skip
