"""Reference trajectories q_d(t) with their first and second derivatives.

A reference is any object with ``n`` and ``sample(t)``; ``t`` is a float [s] or an array of
shape (N,); the sample holds q_d, q̇_d, q̈_d of shape (n,) or (N, n) (time first).
"""

from __future__ import annotations

import csv
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np

from fjrobots._validation import MAX_WAYPOINT, ArrayLike, per_joint, positive_scalar
from fjrobots.exceptions import InvalidParameterError, ScenarioError
from fjrobots.model.actuators import home_pose

__all__ = [
    "QuinticReference",
    "Reference",
    "ReferenceLimitWarning",
    "ReferenceSample",
    "SinusoidReference",
    "SoftStartReference",
    "SplineReference",
    "check_reference_limits",
    "default_reference",
    "home_pose",
    "periodicity_of",
]


class ReferenceSample(NamedTuple):
    """q_d [rad], q̇_d [rad/s], q̈_d [rad/s^2]; each (n,) or (N, n)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


@runtime_checkable
class Reference(Protocol):
    @property
    def n(self) -> int: ...

    def sample(self, t: float | np.ndarray) -> ReferenceSample: ...


def periodicity_of(reference) -> tuple[float, float] | None:
    """(period [s], from [s]) of a reference that repeats itself after ``from``, or None.

    A reference may say so with a ``periodicity`` property (the sinusoid does, and the soft
    start passes its reference's on); one that does not is taken as not periodic. Used by the
    growth test of a run (``simulation.divergence``), which compares the error period against
    period where it can.
    """
    p = getattr(reference, "periodicity", None)
    if p is None:
        return None
    period, start = float(p[0]), float(p[1])
    return (period, start) if np.isfinite(period) and period > 0 else None


@dataclass(frozen=True, init=False)
class SinusoidReference:
    """q_d,i(t) = offset_i + amplitude_i cos(omega_i t + phase_i), per joint.

    Args:
        offset: Centre of the motion [rad], (n,).
        amplitude: Amplitude [rad], (n,) or scalar.
        omega: Angular frequency [rad/s], (n,) or scalar.
        phase: Phase [rad], (n,) or scalar.
    """

    offset: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    def __init__(
        self,
        *,
        offset: ArrayLike,
        amplitude: ArrayLike,
        omega: ArrayLike,
        phase: ArrayLike = 0.0,
    ) -> None:
        n = np.size(offset)
        object.__setattr__(self, "offset", per_joint(offset, n, "offset"))
        object.__setattr__(
            self, "amplitude", per_joint(amplitude, n, "amplitude", nonnegative=True)
        )
        object.__setattr__(self, "omega", per_joint(omega, n, "omega", nonnegative=True))
        object.__setattr__(self, "phase", per_joint(phase, n, "phase"))

    @classmethod
    def paper(cls) -> SinusoidReference:
        """Section 4: q_d1 = 1 + 0.5 cos(1.5t + π/3), q_d2 = 0.7 sin(1.5t + 2π/3),
        q_d3 = 1 + 0.3 cos(1.5t). (sin(x + 2π/3) = cos(x + π/6).)"""
        return cls(
            offset=[1.0, 0.0, 1.0],
            amplitude=[0.5, 0.7, 0.3],
            omega=1.5,
            phase=[np.pi / 3, np.pi / 6, 0.0],
        )

    @property
    def n(self) -> int:
        return self.offset.shape[0]

    @property
    def periodicity(self) -> tuple[float, float] | None:
        """(period [s], from [s]): q_d(t + period) = q_d(t) for t >= from, when every moving
        joint (amplitude and omega > 0) has the same omega; else None (no common period is
        claimed, e.g. for incommensurate frequencies, or nothing moves)."""
        w = self.omega[(self.amplitude > 0) & (self.omega > 0)]
        if w.size == 0 or not np.allclose(w, w[0], rtol=1e-12, atol=0.0):
            return None
        return 2 * np.pi / float(w[0]), 0.0

    def sample(self, t: float | np.ndarray) -> ReferenceSample:
        t = np.asarray(t, dtype=float)
        arg = np.multiply.outer(t, self.omega) + self.phase
        c, s = np.cos(arg), np.sin(arg)
        return ReferenceSample(
            q=self.offset + self.amplitude * c,
            v=-self.amplitude * self.omega * s,
            a=-self.amplitude * self.omega**2 * c,
        )


# ----------------------------------------------------------------------------------------
# The default reference of a new robot
# ----------------------------------------------------------------------------------------

#: Largest amplitude of the default reference [rad] (also used for unbounded joints).
DEFAULT_AMPLITUDE = 0.3
#: Fraction of the half-range that the default reference sweeps.
DEFAULT_RANGE_FRACTION = 0.2
#: Angular frequency of the default reference [rad/s].
DEFAULT_OMEGA = 1.0


def _bounded(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Joints with finite limits spanning at most 2π (others count as unbounded)."""
    return np.isfinite(lower) & np.isfinite(upper) & (upper - lower <= 2 * np.pi)


def _limits(rigid) -> tuple[np.ndarray, np.ndarray]:
    """Joint limits of a model; a model without limits (the analytic arm) is unbounded."""
    n = rigid.nv
    lo = getattr(rigid, "lower_limits", None)
    hi = getattr(rigid, "upper_limits", None)
    if lo is None or hi is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    return np.asarray(lo, float), np.asarray(hi, float)


def default_reference(rigid) -> SinusoidReference:
    """The default reference of a new robot: a sinusoid per joint about the home pose,
    small enough to stay inside the joint limits.

    q_d,i(t) = home_i + A_i sin(omega t + i π / n), i = 0..n-1, with home_i from
    :func:`home_pose`, A_i = min(0.2 (upper_i - lower_i) / 2, 0.3) rad (0.3 rad for an
    unbounded joint) and omega = 1 rad/s. The phases spread the joints' motions over a period.

    Args:
        rigid: A model with ``nv``, ``lower_limits`` and ``upper_limits`` (e.g. a
            :class:`~fjrobots.model.rigid_body.PinocchioModel`).
    """
    n = rigid.nv
    lo, hi = _limits(rigid)
    b = _bounded(lo, hi)
    half = np.where(b, (np.where(b, hi, 0.0) - np.where(b, lo, 0.0)) / 2, np.inf)
    amp = np.minimum(DEFAULT_RANGE_FRACTION * half, DEFAULT_AMPLITUDE)
    # sin(x) = cos(x - π/2): SinusoidReference is written with cos.
    phase = np.arange(n) * np.pi / n - np.pi / 2
    return SinusoidReference(offset=home_pose(rigid), amplitude=amp, omega=DEFAULT_OMEGA,
                             phase=phase)  # fmt: skip


# ----------------------------------------------------------------------------------------
# Point-to-point: quintic
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True, init=False)
class QuinticReference:
    """Move from q0 to q1 over [t0, t1] along the minimum-jerk quintic, at rest at both ends.

    q_d(t) = q0 + (q1 - q0) s(τ), τ = (t - t0) / (t1 - t0), s = 10τ³ - 15τ⁴ + 6τ⁵, so
    q̇_d = q̈_d = 0 at t0 and t1; q_d = q0 before t0 and q1 after t1.

    Args:
        q0: Start [rad], (n,).
        q1: Goal [rad], (n,) or scalar.
        t0: Start time [s], >= 0.
        t1: End time [s], > t0.
    """

    q0: np.ndarray
    q1: np.ndarray
    t0: float
    t1: float

    def __init__(self, *, q0: ArrayLike, q1: ArrayLike, t0: float = 0.0, t1: float) -> None:
        n = np.size(q0)
        object.__setattr__(self, "q0", per_joint(q0, n, "q0"))
        object.__setattr__(self, "q1", per_joint(q1, n, "q1"))
        t0 = positive_scalar(t0, "t0", allow_zero=True)
        t1 = positive_scalar(t1, "t1")
        if not t1 > t0:
            raise InvalidParameterError(f"t1 = {t1:g} s must be after t0 = {t0:g} s.")
        object.__setattr__(self, "t0", t0)
        object.__setattr__(self, "t1", t1)

    @property
    def n(self) -> int:
        return self.q0.shape[0]

    def sample(self, t: float | np.ndarray) -> ReferenceSample:
        t = np.asarray(t, dtype=float)
        T = self.t1 - self.t0
        tau = np.clip((t - self.t0) / T, 0.0, 1.0)
        s = tau**3 * (10 - 15 * tau + 6 * tau**2)
        ds = 30 * tau**2 * (1 - tau) ** 2 / T
        dds = 60 * tau * (1 - tau) * (1 - 2 * tau) / T**2
        d = self.q1 - self.q0
        return ReferenceSample(
            q=self.q0 + np.multiply.outer(s, d),
            v=np.multiply.outer(ds, d),
            a=np.multiply.outer(dds, d),
        )


@dataclass(frozen=True, init=False, eq=False)
class SoftStartReference:
    """A reference that leaves ``q_start`` at rest and blends into ``reference`` over ``settle``.

    q_r(t) = q_start + σ(τ) (q_d(t) - q_start), τ = t / settle clipped to [0, 1], with the
    ninth-order smoothstep σ = τ⁵ (126 - 420τ + 540τ² - 315τ³ + 70τ⁴), whose first four
    derivatives vanish at both ends (σ' = 630 τ⁴ (1 - τ)⁴). So q_r(0) = q_start, q̇_r(0) = 0,
    q_r = q_d for t >= settle, and q_r is C4 where q_d is: the DSC's 1 ms filters
    differentiate the reference up to its fourth derivative into the torque, and a quintic
    (C2) blend's jerk jumps at both ends cost torque spikes of J Δx̄4 / tau4 (~2000 N m on the
    paper's arm). Built from the first measured position, it asks the controller for no jump
    at the start: the torque of the start is that of a smooth motion, not of a step.

    Args:
        reference: The reference to blend into, (n joints).
        q_start: Where the robot is at t = 0 (the first measurement) [rad], (n,).
        settle: Length of the blend [s], > 0.
    """

    reference: Reference
    q_start: np.ndarray
    settle: float

    def __init__(self, reference: Reference, q_start: ArrayLike, settle: float) -> None:
        object.__setattr__(self, "reference", reference)
        object.__setattr__(self, "q_start", per_joint(q_start, reference.n, "q_start"))
        object.__setattr__(self, "settle", positive_scalar(settle, "settle"))

    @property
    def n(self) -> int:
        return self.reference.n

    @property
    def periodicity(self) -> tuple[float, float] | None:
        """The blended reference's (period, from), from no earlier than the end of the blend."""
        p = periodicity_of(self.reference)
        return None if p is None else (p[0], max(p[1], self.settle))

    def sample(self, t: float | np.ndarray) -> ReferenceSample:
        t = np.asarray(t, dtype=float)
        T = self.settle
        tau = np.clip(t / T, 0.0, 1.0)
        s = (tau**5 * (126 - 420 * tau + 540 * tau**2 - 315 * tau**3 + 70 * tau**4))[..., None]
        ds = (630 * tau**4 * (1 - tau) ** 4 / T)[..., None]
        dds = (2520 * tau**3 * (1 - tau) ** 3 * (1 - 2 * tau) / T**2)[..., None]
        r = self.reference.sample(t)
        d = r.q - self.q_start
        return ReferenceSample(
            q=self.q_start + s * d,
            v=s * r.v + ds * d,
            a=s * r.a + 2 * ds * r.v + dds * d,
        )


# ----------------------------------------------------------------------------------------
# Waypoints: cubic spline
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True, init=False, eq=False)
class SplineReference:
    """Waypoints through a cubic spline (scipy ``CubicSpline``): C² between the first and
    the last waypoint, held constant before the first and after the last.

    ``bc_type="clamped"`` (default) puts zero velocity at both ends, so holding the last
    waypoint keeps q̇_d continuous (q̈_d jumps there); ``"natural"`` puts zero acceleration
    at both ends instead (then q̇_d jumps at the ends).

    Args:
        times: Waypoint times [s], (K,), strictly increasing, K >= 2.
        positions: Waypoints [rad], (K, n).
        bc_type: ``"clamped"`` or ``"natural"``.
    """

    times: np.ndarray
    positions: np.ndarray
    bc_type: str

    def __init__(
        self,
        *,
        times: ArrayLike,
        positions: ArrayLike,
        bc_type: Literal["clamped", "natural"] = "clamped",
    ) -> None:
        from scipy.interpolate import CubicSpline

        t = np.array(times, dtype=float)
        q = np.array(positions, dtype=float)
        if q.ndim == 1:
            q = q[:, None]
        if t.ndim != 1 or t.shape[0] < 2 or q.shape[0] != t.shape[0]:
            raise InvalidParameterError(
                f"a spline needs K >= 2 times and a (K, n) array of waypoints; got times "
                f"{t.shape} and positions {q.shape}."
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
            raise InvalidParameterError("spline waypoints must be finite numbers.")
        big = np.flatnonzero((np.abs(t) > MAX_WAYPOINT) | np.any(np.abs(q) > MAX_WAYPOINT, axis=1))
        if big.size:
            k = int(big[0])
            raise InvalidParameterError(
                f"waypoint {k + 1} (time {t[k]:g} s, positions {', '.join(f'{x:g}' for x in q[k])})"
                f" is absurdly large; times and positions must be within ±{MAX_WAYPOINT:g}."
            )
        bad = np.flatnonzero(np.diff(t) <= 0)
        if bad.size:
            k = int(bad[0])
            raise InvalidParameterError(
                f"waypoint times must increase strictly; waypoint {k + 2} (t = {t[k + 1]:g} s) "
                f"does not come after waypoint {k + 1} (t = {t[k]:g} s)."
            )
        if bc_type not in ("clamped", "natural"):
            raise InvalidParameterError(
                f"bc_type {bc_type!r} is unknown; choose 'clamped' or 'natural'."
            )
        t.setflags(write=False)
        q.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", q)
        object.__setattr__(self, "bc_type", bc_type)
        object.__setattr__(self, "_spline", CubicSpline(t, q, axis=0, bc_type=bc_type))

    @classmethod
    def from_csv(
        cls, path: str | os.PathLike, *, bc_type: Literal["clamped", "natural"] = "clamped"
    ) -> SplineReference:
        """Waypoints from a CSV file: first column the time [s], then one column per joint
        [rad]; an optional header line (any non-numeric first line) is skipped.

        Raises:
            ScenarioError: missing file, non-numeric cell, ragged rows or non-monotone time
                (the message gives the line).
        """
        p = Path(path)
        if not p.is_file():
            raise ScenarioError(f"waypoint CSV file not found: {str(p)!r}. Check the path.")
        rows: list[list[float]] = []
        width = None
        with open(p, newline="") as f:
            for lineno, row in enumerate(csv.reader(f), start=1):
                cells = [c.strip() for c in row]
                if not cells or all(c == "" for c in cells) or cells[0].startswith("#"):
                    continue
                try:
                    vals = [float(c) for c in cells]
                except ValueError:
                    if not rows and width is None:
                        width = len(cells)  # the header
                        continue
                    raise ScenarioError(
                        f"{p}, line {lineno}: {row!r} is not a row of numbers."
                    ) from None
                if width is None:
                    width = len(vals)
                if len(vals) != width:
                    raise ScenarioError(
                        f"{p}, line {lineno}: {len(vals)} columns, but the file has {width} "
                        "(time, then one column per joint)."
                    )
                if rows and not vals[0] > rows[-1][0]:
                    raise ScenarioError(
                        f"{p}, line {lineno}: time {vals[0]:g} s is not after the previous "
                        f"row's {rows[-1][0]:g} s; times must increase strictly."
                    )
                rows.append(vals)
        if len(rows) < 2 or width is None or width < 2:
            raise ScenarioError(
                f"{p}: needs at least 2 rows of time plus one column per joint; found "
                f"{len(rows)} row(s) of {width or 0} column(s)."
            )
        a = np.array(rows)
        try:
            return cls(times=a[:, 0], positions=a[:, 1:], bc_type=bc_type)
        except InvalidParameterError as e:
            raise ScenarioError(f"{p}: {e}") from e

    @property
    def n(self) -> int:
        return self.positions.shape[1]

    def sample(self, t: float | np.ndarray) -> ReferenceSample:
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, self.times[0], self.times[-1])
        inside = ((t >= self.times[0]) & (t <= self.times[-1]))[..., None]
        sp = self._spline
        return ReferenceSample(
            q=sp(tc),
            v=np.where(inside, sp(tc, 1), 0.0),
            a=np.where(inside, sp(tc, 2), 0.0),
        )


# ----------------------------------------------------------------------------------------
# Joint limits
# ----------------------------------------------------------------------------------------


class ReferenceLimitWarning(UserWarning):
    """A reference leaves the joint limits of the robot."""


def check_reference_limits(
    reference: Reference, rigid, t_final: float, *, dt: float = 1e-3
) -> list[tuple[str, float]]:
    """Warn if q_d leaves the joint limits on [0, t_final]; name each joint and its first time.

    The reference is sampled every ``dt`` [s] (and at t_final; at most a million samples: a
    longer horizon is sampled more coarsely). Returns the offending
    ``(joint, first time [s])`` pairs (empty if none) and issues one
    :class:`ReferenceLimitWarning` listing them.
    """
    t_final = positive_scalar(t_final, "t_final")
    dt = max(dt, t_final / 1e6)
    t = np.union1d(np.arange(0.0, t_final, dt), [t_final])
    q = np.asarray(reference.sample(t).q).reshape(t.size, -1)
    lo, hi = np.asarray(rigid.lower_limits, float), np.asarray(rigid.upper_limits, float)
    out = (q < lo) | (q > hi)
    found = []
    for i in np.flatnonzero(out.any(axis=0)):
        k = int(np.argmax(out[:, i]))
        found.append((rigid.joint_names[i], float(t[k]), float(q[k, i]), lo[i], hi[i]))
    if found:
        warnings.warn(
            "the reference leaves the joint limits: "
            + "; ".join(
                f"joint {name!r} at t = {tk:.4g} s (q_d = {qk:.4g}, limits [{a:.4g}, {b:.4g}])"
                for name, tk, qk, a, b in found
            )
            + ". Change the reference, or accept that the robot is driven past its limits.",
            ReferenceLimitWarning,
            stacklevel=2,
        )
    return [(name, tk) for name, tk, *_ in found]
