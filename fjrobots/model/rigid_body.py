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

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

__all__ = ["PinocchioDynamics", "PinocchioModel", "RigidBodyDynamics", "RigidBodyModel"]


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
        object.__setattr__(self, "_joint_names", tuple(m.names[1:]))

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

    __slots__ = ("_model", "_data")

    def __init__(self, model: pin.Model) -> None:
        self._model = model
        self._data = model.createData()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        M = pin.crba(self._model, self._data, q)  # upper triangle only
        return np.triu(M) + np.triu(M, 1).T

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return pin.nonLinearEffects(self._model, self._data, q, v).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return pin.computeGeneralizedGravity(self._model, self._data, q).copy()

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return pin.computeCoriolisMatrix(self._model, self._data, q, v).copy()

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return pin.rnea(self._model, self._data, q, v, a).copy()

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return pin.aba(self._model, self._data, q, v, tau).copy()
