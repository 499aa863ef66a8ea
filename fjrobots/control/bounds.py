"""Bounds of a robot's model over its joint-limit box, as the stability proof needs them.

Appendix I of the paper proves uniform ultimate boundedness under conditions written with
constants of the model (Properties 1-4 and Assumption 3):

- M_m, M_M: ``M_m <= x^T M(q) x / |x|^2 <= M_M``. The paper writes ``M_m <= |M(q)|_2``, but
  the proof uses M_m to bound ``x̃2^T M x̃2`` from below, so M_m is the smallest eigenvalue
  min_q λ_min(M(q)) and M_M the largest, max_q λ_max(M(q)) [kg m^2].
- C_M: ``|C(q, v)|_2 <= C_M |v|`` [kg m^2]. C is linear in v, so C_M is the supremum of
  |C(q, v)|_2 over q in the box and unit v (Pinocchio's Coriolis matrix, the form in which
  dM/dt - 2C is skew-symmetric).
- H_M: ``|M(q)^-1 Km|_2 <= H_M`` [1/s^2].
- f_m: the smallest link friction coefficient, min F [N m s/rad].
- ω1: a bound on the link speed |q'| [rad/s], from the URDF velocity limits
  (``|q'|_2 <= sqrt(sum_i vmax_i^2)``) or given.

The extrema over q are estimated, not proven: seeded uniform samples of the box, then a bounded
local optimisation (``scipy.optimize.minimize``, L-BFGS-B) started from the best few samples.
A sup estimated this way can only be too small (and an inf too large), so the bounds carry a
relative margin in the safe direction (:func:`estimate_bounds`); :class:`BoundEstimate`
reports how far the refinement moved each value, which says how flat the landscape is.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from fjrobots._validation import ArrayLike, per_joint, positive_scalar
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.actuators import UNLIMITED, joint_limits
from fjrobots.model.plant import FlexibleJointRobot

__all__ = ["BoundEstimate", "ModelBounds", "estimate_bounds", "joint_box"]



@dataclass(frozen=True)
class BoundEstimate:
    """One estimated extremum.

    Attributes:
        value: The estimate after refinement (the worst case found).
        sampled: The best value among the random samples alone.
        q: The joint positions where ``value`` was attained [rad], (n,).
        v: For C_M, the unit velocity direction where it was attained, (n,); else None.
        n_evaluations: Function evaluations spent (samples + refinement).
    """

    value: float
    sampled: float
    q: np.ndarray
    v: np.ndarray | None
    n_evaluations: int

    @property
    def refinement_change(self) -> float:
        """How much the local refinement moved the estimate, relative to the sampled value."""
        return abs(self.value - self.sampled) / max(abs(self.sampled), 1e-300)


@dataclass(frozen=True, kw_only=True)
class ModelBounds:
    """The model constants of Appendix I for one flexible-joint robot.

    Attributes:
        M_m: min over the box of λ_min(M(q)) [kg m^2].
        M_M: max over the box of λ_max(M(q)) [kg m^2].
        C_M: sup of |C(q, v)|_2 / |v| [kg m^2].
        H_M: sup of |M(q)^-1 Km|_2 [1/s^2].
        f_m: min of the link friction F [N m s/rad].
        omega1: link speed bound ω1 [rad/s].
        omega1_source: Where ω1 came from ("velocity limits" or "given").
        lower, upper: The box searched [rad], (n,) each (unbounded joints clipped to ±π).
        n_samples: Random samples of the box.
        seed: Seed of the sampler.
        estimates: The details of M_m, M_M, C_M, H_M (keys of those names): the search's
            own values, before the margin.
        margin: The relative margin applied: M_m = (1 - margin) estimates["M_m"].value,
            M_M, C_M, H_M = (1 + margin) × theirs.
    """

    M_m: float
    M_M: float
    C_M: float
    H_M: float
    f_m: float
    omega1: float
    omega1_source: str
    lower: np.ndarray
    upper: np.ndarray
    n_samples: int
    seed: int
    estimates: dict[str, BoundEstimate]
    margin: float = 0.0

    def as_dict(self) -> dict:
        """JSON-ready numbers."""
        return {
            "M_m": self.M_m,
            "M_M": self.M_M,
            "C_M": self.C_M,
            "H_M": self.H_M,
            "f_m": self.f_m,
            "omega1": self.omega1,
            "omega1_source": self.omega1_source,
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "n_samples": self.n_samples,
            "seed": self.seed,
            "margin": self.margin,
            "estimates": {
                k: {
                    "value": e.value,
                    "sampled": e.sampled,
                    "refinement_change": e.refinement_change,
                    "q": e.q.tolist(),
                    "v": None if e.v is None else e.v.tolist(),
                    "n_evaluations": e.n_evaluations,
                }
                for k, e in self.estimates.items()
            },
        }


def joint_box(
    rigid, *, lower: ArrayLike | None = None, upper: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The joint-limit box [rad] to search: the model's limits (``lower_limits`` /
    ``upper_limits`` when it has them), or the given ones; infinite or missing limits, and
    the ±1000π the loader gives a continuous joint, are clipped to ±π (a revolute joint's
    dynamics repeat every 2π)."""
    n, names = rigid.nv, rigid.joint_names
    model_lo, model_hi = joint_limits(rigid)
    lo = _given_or(lower, model_lo, n, "lower")
    hi = _given_or(upper, model_hi, n, "upper")
    lo = np.where(~(np.abs(lo) < UNLIMITED), -np.pi, lo)
    hi = np.where(~(np.abs(hi) < UNLIMITED), np.pi, hi)
    bad = np.flatnonzero(~(hi >= lo))
    if bad.size:
        i = int(bad[0])
        raise InvalidParameterError(
            f"Joint {names[i]!r}: lower limit {lo[i]:g} > upper limit {hi[i]:g}; give "
            "lower <= upper for every joint."
        )
    return lo, hi


def _given_or(given, model_value: np.ndarray, n: int, label: str) -> np.ndarray:
    if given is None:
        return model_value
    return np.array(per_joint(given, n, label, joint_names=None), dtype=float)


def velocity_limits(rigid) -> np.ndarray | None:
    """Per-joint velocity limits [rad/s] of the model, or None if it has none."""
    vals = getattr(rigid, "velocity_limits", None)
    if vals is None:
        model = getattr(rigid, "model", None)
        vals = getattr(model, "velocityLimit", None)
    if vals is None:
        return None
    arr = np.array(vals, dtype=float)
    if arr.shape != (rigid.nv,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        return None
    return arr


#: Default relative margin on the estimated bounds (see :func:`estimate_bounds`).
DEFAULT_MARGIN = 1e-2


def estimate_bounds(
    robot: FlexibleJointRobot,
    *,
    lower: ArrayLike | None = None,
    upper: ArrayLike | None = None,
    velocity_bound: float | None = None,
    n_samples: int = 2000,
    n_refine: int = 4,
    seed: int = 0,
    margin: float = DEFAULT_MARGIN,
) -> ModelBounds:
    """Estimate M_m, M_M, C_M, H_M, f_m and ω1 over the joint-limit box.

    The search (random samples, then local refinement) finds an extremum from inside: an
    estimated infimum can only be too large, a supremum too small (measured on the Panda:
    M_m over by 5e-4, C_M under by 9e-4, relative, against a much longer search). The proof
    needs the other direction, so the reported bounds carry a relative ``margin``:
    M_m = (1 - margin) × the smallest λ_min found, and M_M, C_M, H_M = (1 + margin) × the
    largest values found. The unmodified search results stay in ``estimates``.

    Args:
        robot: The flexible-joint robot (its rigid model, Km and F are used).
        lower, upper: Box to search [rad]; default the model's joint limits, unbounded and
            continuous joints clipped to ±π.
        velocity_bound: ω1 [rad/s]; default ``sqrt(sum vmax_i^2)`` from the model's velocity
            limits (required when the model has none).
        n_samples: Uniform random samples of the box (each bound gets this many).
        n_refine: Local refinements, started from the best samples, per bound.
        seed: Seed of the sampler (the result is reproducible).
        margin: Relative safety margin, 0 <= margin < 1 (default 1e-2, ten times the error
            measured on the Panda).

    Raises:
        InvalidParameterError: bad box, no velocity bound available, bad counts or margin.
    """
    n_samples, n_refine, margin = _check_counts(n_samples, n_refine, margin)
    lo, hi = joint_box(robot.rigid, lower=lower, upper=upper)
    omega1, source = _omega1(robot, velocity_bound)
    rng = np.random.default_rng(seed)
    n = robot.n
    Q = lo + (hi - lo) * rng.random((n_samples, n))
    W = rng.standard_normal((n_samples, n))
    W /= np.linalg.norm(W, axis=1, keepdims=True)
    estimates = _search(_bound_functions(robot), Q, W, lo, hi, n_refine)
    lower_factor, upper_factor = 1.0 - margin, 1.0 + margin
    return ModelBounds(
        M_m=lower_factor * estimates["M_m"].value,
        M_M=upper_factor * estimates["M_M"].value,
        C_M=upper_factor * estimates["C_M"].value,
        H_M=upper_factor * estimates["H_M"].value,
        f_m=float(np.min(robot.F)),
        omega1=omega1,
        omega1_source=source,
        lower=lo,
        upper=hi,
        n_samples=n_samples,
        seed=int(seed),
        estimates=estimates,
        margin=margin,
    )


def _check_counts(n_samples, n_refine, margin) -> tuple[int, int, float]:
    if int(n_samples) != n_samples or n_samples < 1:
        raise InvalidParameterError(f"n_samples is {n_samples!r}; it must be an integer >= 1.")
    if int(n_refine) != n_refine or n_refine < 0:
        raise InvalidParameterError(f"n_refine is {n_refine!r}; it must be an integer >= 0.")
    m = positive_scalar(margin, "margin", allow_zero=True)
    if not m < 1.0:
        raise InvalidParameterError(f"margin is {margin!r}; it must be in [0, 1) (relative).")
    return int(n_samples), int(n_refine), m


def _omega1(robot: FlexibleJointRobot, velocity_bound) -> tuple[float, str]:
    """ω1 and where it came from: the given bound, or the norm of the velocity limits."""
    if velocity_bound is not None:
        return positive_scalar(velocity_bound, "velocity_bound"), "given"
    vmax = velocity_limits(robot.rigid)
    if vmax is None:
        raise InvalidParameterError(
            f"Robot {robot.name!r} has no velocity limits to bound |q'|; pass "
            "velocity_bound=ω1 [rad/s] (e.g. the largest link speed you expect)."
        )
    return float(np.linalg.norm(vmax)), "velocity limits"


def _bound_functions(robot: FlexibleJointRobot) -> dict[str, Callable[[np.ndarray], float]]:
    """The functions whose extrema are the bounds: λ_min(M), λ_max(M), |M^-1 Km|_2 of q,
    and |C(q, w/|w|)|_2 of x = [q, w]."""
    dyn = robot.create_dynamics()
    Km = np.diag(np.asarray(robot.Km))
    n = robot.n

    def c_norm(x):
        q, w = x[:n], x[n:]
        nw = np.linalg.norm(w)
        return 0.0 if nw == 0.0 else float(np.linalg.norm(dyn.coriolis_matrix(q, w / nw), 2))

    return {
        "M_m": lambda q: float(np.linalg.eigvalsh(dyn.mass_matrix(q))[0]),
        "M_M": lambda q: float(np.linalg.eigvalsh(dyn.mass_matrix(q))[-1]),
        "H_M": lambda q: float(np.linalg.norm(np.linalg.solve(dyn.mass_matrix(q), Km), 2)),
        "C_M": c_norm,
    }


def _search(f: dict, Q, W, lo, hi, n_refine: int) -> dict[str, BoundEstimate]:
    """The extrema of the bound functions over the samples, refined (no margin yet)."""
    n = Q.shape[1]
    m_m = _extremum(f["M_m"], Q, lo, hi, n_refine, maximise=False)
    h_m = _extremum(f["H_M"], Q, lo, hi, n_refine, maximise=True)
    if n_refine:
        # M^-1 Km is largest where M is nearly singular: each optimum is a good start for the
        # other (this catches basins the samples missed, e.g. on long chains).
        m_m = _extremum(f["M_m"], Q, lo, hi, n_refine, maximise=False, extra=(h_m.q,), prev=m_m)
        h_m = _extremum(f["H_M"], Q, lo, hi, n_refine, maximise=True, extra=(m_m.q,), prev=h_m)
    return {
        "M_m": m_m,
        "M_M": _extremum(f["M_M"], Q, lo, hi, n_refine, maximise=True),
        "H_M": h_m,
        "C_M": _extremum(f["C_M"], np.hstack((Q, W)), np.r_[lo, -np.ones(n) * np.inf],
                         np.r_[hi, np.ones(n) * np.inf], n_refine, maximise=True, n_q=n),
    }  # fmt: skip


def _extremum(
    f: Callable[[np.ndarray], float],
    X: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    n_refine: int,
    *,
    maximise: bool,
    n_q: int | None = None,
    extra: tuple[np.ndarray, ...] = (),
    prev: BoundEstimate | None = None,
) -> BoundEstimate:
    """Best of f over the sample rows X, then L-BFGS-B from the ``n_refine`` best rows.

    With ``prev`` (an earlier estimate over the same samples), only the ``extra`` starting
    points are refined, and the result keeps ``prev``'s sampled value and evaluation count.
    """
    sign = -1.0 if maximise else 1.0
    bounds = list(zip(np.where(np.isfinite(lo), lo, None), np.where(np.isfinite(hi), hi, None)))
    if prev is None:
        vals = np.array([sign * f(x) for x in X])
        order = np.argsort(vals)
        best_i = int(order[0])
        best_x, best_val = X[best_i].copy(), float(vals[best_i])
        sampled = sign * best_val
        nev = X.shape[0]
        starts = [X[i] for i in order[:n_refine]]
    else:
        best_x = prev.q.copy() if prev.v is None else np.r_[prev.q, prev.v]
        best_val, sampled, nev = sign * prev.value, prev.sampled, prev.n_evaluations
        starts = []
    starts += [np.asarray(x, dtype=float) for x in extra]
    for x0 in starts:
        res = optimize.minimize(
            lambda x: sign * f(x), x0, method="L-BFGS-B", bounds=bounds,
            options={"maxiter": 200},
        )  # fmt: skip
        nev += int(res.nfev)
        x = np.clip(res.x, lo, hi)
        val = sign * f(x)  # re-evaluate at the clipped point: never report an unchecked value
        nev += 1
        if val < best_val:
            best_val, best_x = val, x
    n_q = X.shape[1] if n_q is None else n_q
    v = None
    if n_q < X.shape[1]:
        w = best_x[n_q:]
        v = w / np.linalg.norm(w)
    return BoundEstimate(
        value=sign * best_val, sampled=sampled, q=best_x[:n_q].copy(), v=v, n_evaluations=nev
    )
