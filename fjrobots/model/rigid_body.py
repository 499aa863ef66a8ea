"""Rigid-body dynamics backends: the M(q), C(q, v), G(q) of the link side.

A backend is split the way Pinocchio splits ``Model`` and ``Data``:

- a *model* (:class:`PinocchioModel`, :class:`fjrobots.model.analytic.ThreeLinkArmModel`) is
  immutable and cheap to share;
- its *dynamics workspace*, made by ``model.create_dynamics()``, owns the scratch memory
  (``pin.Data``) and evaluates the terms. A workspace is not thread-safe: make one per thread
  or process.

Every method takes and returns float arrays: q, v, a, tau of shape (n,), matrices (n, n).
Units: [rad], [rad/s], [rad/s^2], [N m] for revolute joints ([m], [N] for prismatic ones).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin
from scipy.linalg import cho_factor, cho_solve

__all__ = ["PinocchioDynamics", "PinocchioModel", "RigidBodyDynamics", "RigidBodyModel",
           "independent_joint_names"]


def independent_joint_names(model: pin.Model) -> list[str]:
    """The names of the joints that have coordinates of their own (all but the universe and
    the mimic joints, whose coordinate is their leader's), in model order."""
    return [model.names[j] for j in range(1, model.njoints) if model.nvs[j] > 0]


@runtime_checkable
class RigidBodyDynamics(Protocol):
    """Evaluates the rigid-body terms of ``M(q) a + C(q, v) v + G(q) = tau``."""

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix M(q), symmetric positive definite, (n, n)."""

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) v + G(q), shape (n,)."""

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q), shape (n,)."""

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(q, v) in a form where dM/dt - 2C is skew-symmetric, (n, n)."""

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """M(q) a + C(q, v) v + G(q), shape (n,)."""

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """M(q)^-1 (tau - C(q, v) v - G(q)), shape (n,)."""


@runtime_checkable
class RigidBodyModel(Protocol):
    """An immutable rigid-body model of a serial chain with n actuated joints."""

    @property
    def name(self) -> str: ...

    @property
    def nv(self) -> int: ...

    @property
    def joint_names(self) -> tuple[str, ...]: ...

    @property
    def backend(self) -> str: ...

    def create_dynamics(self) -> RigidBodyDynamics: ...


@dataclass(frozen=True, eq=False)
class PinocchioModel:
    """A Pinocchio model of a serial chain with nq == nv (one coordinate per joint).

    It may hold mimic joints (``pin.JointModelMimic``): a body on one follows a controlled
    joint, q_mimic = multiplier * q_leader + offset, and has no coordinate of its own.

    Attributes:
        model: The ``pin.Model``. Treat it as read-only; fjrobots keeps its own copy.
        source: Where it came from (URDF path or robot name), for reports.
        notes: What the loader changed (locked joints, converted continuous joints...).
        spec: How to load it again (``source``, ``urdf``, ``lock``, ``root``, ``tip``), as
            :func:`fjrobots.load_rigid_model` takes them; recorded in results so that
            playback can rebuild the same model with its geometry. ``None`` if unknown.
        visual_model: The visual ``pin.GeometryModel`` of a model given as Pinocchio objects
            (:func:`fjrobots.load_rigid_model` of a ``RobotWrapper`` or a ``pin.Model``), for
            playback; ``None`` for a URDF (its geometry is rebuilt from ``spec``).
    """

    model: pin.Model
    source: str = ""
    notes: tuple[str, ...] = ()
    spec: dict | None = None
    visual_model: object | None = field(default=None, repr=False)
    _joint_names: tuple[str, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        m = pin.Model(self.model)  # our own copy: nobody else can mutate it
        if m.nq != m.nv:
            from fjrobots.exceptions import ModelLoadError

            raise ModelLoadError(
                f"Model {m.name!r} has nq={m.nq} != nv={m.nv} (continuous or free joints). "
                "Load it with fjrobots.load_rigid_model, which converts continuous joints "
                "into unbounded revolute ones and locks or refuses the others."
            )
        if np.any(m.armature != 0.0):
            # J is the motor's inertia, on the motor side of the spring: never on M's diagonal.
            m.armature = np.zeros(m.nv)
        object.__setattr__(self, "model", m)
        object.__setattr__(self, "_joint_names", tuple(independent_joint_names(m)))

    def __getstate__(self) -> dict:
        # A visual model pickles its meshes' triangles (100+ MB for a UR5): a copy sent to
        # another process (a sweep's workers) leaves it behind; dynamics need none.
        state = dict(self.__dict__)
        state["visual_model"] = None
        return state

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self._joint_names

    @property
    def backend(self) -> str:
        return "pinocchio"

    @property
    def has_mimic(self) -> bool:
        """True if the model holds mimic joints: Pinocchio's ABA (``pin.aba``,
        ``abaInParallel``) and its derivatives take none, so the fast paths that call them
        step aside and :meth:`PinocchioDynamics.forward_dynamics` solves with M(q)."""
        return len(self.model.mimicking_joints) > 0

    @property
    def lower_limits(self) -> np.ndarray:
        return np.array(self.model.lowerPositionLimit)

    @property
    def upper_limits(self) -> np.ndarray:
        return np.array(self.model.upperPositionLimit)

    @property
    def effort_limits(self) -> np.ndarray:
        return np.array(self.model.effortLimit)

    def create_dynamics(self) -> PinocchioDynamics:
        return PinocchioDynamics(self.model)


class PinocchioDynamics:
    """Workspace evaluating rigid-body terms with Pinocchio's RNEA, CRBA and ABA."""

    __slots__ = ("_model", "_data", "_mimic", "_crba")

    def __init__(self, model: pin.Model) -> None:
        self._model = model
        self._data = model.createData()
        self._mimic = len(model.mimicking_joints) > 0
        # With mimic joints, Pinocchio 4.1's CRBA in its default (local) convention adds to
        # the mimic rows of the M it computed last; its world-frame variant does not.
        self._crba = functools.partial(pin.crba, model, self._data,
                                       convention=pin.Convention.WORLD) if self._mimic \
            else functools.partial(pin.crba, model, self._data)  # fmt: skip

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = self._crba(q)  # upper triangle only
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return pin.nonLinearEffects(self._model, self._data, q, v).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self._model, self._data, q).copy()

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        if not self._mimic:
            return pin.computeCoriolisMatrix(self._model, self._data, q, v).copy()
        return self._christoffel_coriolis(np.asarray(q, float), np.asarray(v, float))

    def _christoffel_coriolis(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C from the Christoffel symbols of M, C_ij = ½ Σ_k (∂_k M_ij + ∂_j M_ik − ∂_i M_jk)
        v_k, ∂M/∂q by central differences of CRBA: Pinocchio's Coriolis matrix is wrong on
        a model with mimic joints (its C v + G differs from its RNEA). dM/dt − 2C = Bᵀ − B
        is skew-symmetric by construction."""
        n = len(q)
        D = np.empty((n, n, n))  # D[k] = ∂M/∂q_k
        for k in range(n):
            dq = np.zeros(n)
            dq[k] = 1e-6 * max(1.0, abs(q[k]))
            D[k] = (self.mass_matrix(q + dq) - self.mass_matrix(q - dq)) / (2 * dq[k])
        B = np.einsum("jik,k->ij", D, v)  # B_ij = Σ_k ∂_j M_ik v_k
        return 0.5 * (np.einsum("kij,k->ij", D, v) + B - B.T)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return pin.rnea(self._model, self._data, q, v, a).copy()

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Pinocchio's ABA; with mimic joints, which its ABA does not take, the solve
        M(q) a = tau - nle(q, v) (CRBA and RNEA take them: a mimic body's inertia moves with
        its leader), by Cholesky: M is symmetric positive definite."""
        if not self._mimic:
            return pin.aba(self._model, self._data, q, v, tau).copy()
        rhs = tau - pin.nonLinearEffects(self._model, self._data, q, v)
        return cho_solve(cho_factor(self._crba(q), lower=False), rhs)  # upper triangle
