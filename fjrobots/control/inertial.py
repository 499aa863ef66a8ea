"""Physically consistent inertial parameters: the pseudo-inertia matrix and a projection onto it.

A rigid body's 10 standard inertial parameters, in Pinocchio's order
(``pin.Inertia.toDynamicParameters``), are

    theta = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]

with the rotational inertia Ī about the *body frame origin* (not the centre of mass). They are
physically consistent (some mass distribution has them) exactly when the 4 x 4 pseudo-inertia

    J(theta) = [[Σ, h], [hᵀ, m]],   Σ = ½ tr(Ī) I - Ī,   h = m c

is positive semidefinite (Wensing, Kim, Slotine, "Linear matrix inequalities for physically
consistent inertial parameter identification", IEEE RA-L 2018). J ≻ 0 means m > 0 and a
positive-definite inertia about the centre of mass that satisfies the triangle inequalities
strictly (the Schur complement Σ - h hᵀ/m is the Σ of the centre of mass). J is linear and
one-to-one in theta, and J = ∫ [r; 1][r; 1]ᵀ dm, so tr J = ∫ (1 + |r|²) dm.

:class:`InertialProjection` keeps an estimate inside the compact convex set

    K = { theta : J_s(theta) ⪰ eps I,  tr J_s(theta) <= T },
    J_s = S J S,  S = diag(1/L, 1/L, 1/L, 1)

(L a length scale, so that every entry of J_s is in kg). Both conditions depend on the
eigenvalues of J_s only, so the projection in the Frobenius norm of J_s is exact and cheap:
project the 4 eigenvalues onto {λ_i >= eps, Σ λ_i <= T} and rebuild (Lewis, "Convex analysis on
the Hermitian matrices", 1996). An adaptive law whose Lyapunov function is the same Frobenius
norm, V = ‖J̃_s‖² / (2γ), keeps V non-increasing under this projection (K is convex): the
metric of the update law is :attr:`InertialProjection.metric`.
"""

from __future__ import annotations

import numpy as np

from fjrobots.exceptions import InvalidParameterError

__all__ = [
    "InertialProjection",
    "dynamic_parameters",
    "is_physically_consistent",
    "pseudo_inertia",
]


def pseudo_inertia(theta: np.ndarray) -> np.ndarray:
    """The pseudo-inertia J (4, 4) of the 10 standard parameters ``theta`` (module docstring)."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = np.asarray(theta, dtype=float)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    J = np.empty((4, 4))
    J[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    J[:3, 3] = J[3, :3] = (hx, hy, hz)
    J[3, 3] = m
    return J


def dynamic_parameters(J: np.ndarray) -> np.ndarray:
    """The inverse of :func:`pseudo_inertia`: theta (10,) of a symmetric J (4, 4)."""
    J = 0.5 * (np.asarray(J, dtype=float) + np.asarray(J, dtype=float).T)
    sigma = J[:3, :3]
    inertia = np.trace(sigma) * np.eye(3) - sigma  # tr Σ = ½ tr Ī, so Ī = tr(Σ) I - Σ
    return np.array([
        J[3, 3], J[0, 3], J[1, 3], J[2, 3],
        inertia[0, 0], inertia[0, 1], inertia[1, 1], inertia[0, 2], inertia[1, 2], inertia[2, 2],
    ])  # fmt: skip


def is_physically_consistent(theta: np.ndarray, *, tol: float = 0.0) -> bool:
    """True if J(theta) ⪰ -tol I: mass >= 0, the inertia about the centre of mass positive
    semidefinite and satisfying the triangle inequality (module docstring)."""
    return bool(np.linalg.eigvalsh(pseudo_inertia(theta)).min() >= -tol)


def _project_eigenvalues(lam: np.ndarray, eps: float, total: float) -> np.ndarray:
    """Euclidean projection of ``lam`` onto {x_i >= eps, Σ x_i <= total} (total >= len * eps)."""
    x = np.maximum(lam, eps)
    if x.sum() <= total:
        return x
    # x_i = max(lam_i - s, eps) with the s > 0 that makes Σ x_i = total (KKT of the
    # projection); Σ max(lam_i - s, eps) decreases in s: bisection, robust at the boundary
    lo, hi = 0.0, float(lam.max() - eps)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.maximum(lam - mid, eps).sum() > total:
            lo = mid
        else:
            hi = mid
    return np.maximum(lam - hi, eps)


class InertialProjection:
    """Projection of 10 inertial parameters onto a compact set of consistent ones.

    Args:
        nominal: The nominal parameters theta (10,) of the body; must be consistent.
        mass_max: The largest extra mass [kg] (payload) the set must contain, > 0.
        reach: The farthest distance [m] from the body frame origin at which that mass may sit.
        length_scale: L [m] of J_s = S J S; default the nominal's radius of gyration about the
            origin, sqrt(tr Σ / m), at least 1 cm.
        margin: eps is ``margin`` times the smallest eigenvalue of the nominal J_s, so that
            every estimate is strictly consistent and the nominal (and the nominal plus any
            payload) lies inside.

    The set contains the nominal body plus any mass up to ``mass_max`` within ``reach`` of
    the origin: T = tr J_s(nominal) + mass_max (1 + reach² / L²) (tr J_s = ∫ (1 + |r|²/L²) dm).
    """

    def __init__(self, nominal: np.ndarray, *, mass_max: float, reach: float,
                 length_scale: float | None = None, margin: float = 0.01) -> None:  # fmt: skip
        nominal = np.asarray(nominal, dtype=float)
        if nominal.shape != (10,) or not np.all(np.isfinite(nominal)):
            raise InvalidParameterError(
                "The nominal inertial parameters must be 10 finite numbers."
            )
        J0 = pseudo_inertia(nominal)
        if np.linalg.eigvalsh(J0).min() <= 0.0:
            raise InvalidParameterError(
                f"The nominal last body (mass {nominal[0]:g} kg) is not physically consistent "
                "(its pseudo-inertia is not positive definite); fix its inertia in the URDF."
            )
        if length_scale is None:
            length_scale = max(np.sqrt(np.trace(J0[:3, :3]) / nominal[0]), 0.01)
        self.length_scale = float(length_scale)
        s = np.array([1.0 / self.length_scale] * 3 + [1.0])
        self.scale = s  # J_s = diag(scale) J diag(scale)
        self._S = np.diag(s)
        self._S_inv = np.diag(1.0 / s)
        Js0 = self._S @ J0 @ self._S
        self.eps = float(margin * np.linalg.eigvalsh(Js0).min())
        self.trace_max = float(np.trace(Js0) + mass_max * (1.0 + (reach / self.length_scale) ** 2))
        # theta -> vec(J_s) is linear: A (16, 10); the Frobenius metric of J_s is A^T A
        A = np.column_stack([(self._S @ pseudo_inertia(e) @ self._S).ravel() for e in np.eye(10)])
        self.metric = A.T @ A
        self.metric_inverse = np.linalg.inv(self.metric)

    def scaled(self, theta: np.ndarray) -> np.ndarray:
        """J_s(theta) (4, 4), every entry in kg."""
        return self._S @ pseudo_inertia(theta) @ self._S

    def contains(self, theta: np.ndarray, *, rtol: float = 1e-9) -> bool:
        """True if theta is in the set (up to a relative tolerance)."""
        lam = np.linalg.eigvalsh(self.scaled(theta))
        tol = rtol * self.trace_max
        return bool(lam.min() >= self.eps - tol and lam.sum() <= self.trace_max + tol)

    def project(self, theta: np.ndarray) -> np.ndarray:
        """The nearest parameters in the set, in the Frobenius norm of J_s, (10,)."""
        lam, V = np.linalg.eigh(self.scaled(theta))
        if lam.min() >= self.eps and lam.sum() <= self.trace_max:
            return np.asarray(theta, dtype=float).copy()
        Js = (V * _project_eigenvalues(lam, self.eps, self.trace_max)) @ V.T
        return dynamic_parameters(self._S_inv @ Js @ self._S_inv)
