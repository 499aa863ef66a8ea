"""The flexible-joint (Spong) robot: a rigid-body model plus motors behind joint springs.

Plant, eqs (1)-(6) of the paper, for any n::

    M(q) q'' + C(q, q') q' + G(q) + F q' + Km (q - qm) = 0          (link side)
    J qm'' + B qm' + Km (qm - q) = u                                  (motor side)

J, B, Km and F are diagonal, stored as their diagonals of shape (n,). J sits on the motor side
of the spring, never on M's diagonal (Pinocchio's ``model.armature`` stays zero).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fjrobots._validation import ArrayLike, per_joint
from fjrobots.model.rigid_body import RigidBodyDynamics, RigidBodyModel

__all__ = ["FlexibleJointRobot"]


@dataclass(frozen=True, eq=False)
class FlexibleJointRobot:
    """An immutable flexible-joint robot.

    Args:
        rigid: The link-side rigid-body model (Pinocchio or analytic backend).
        J: Motor (rotor) inertia reflected to the joint, > 0 [kg m^2]; scalar or (n,).
        B: Motor viscous damping, >= 0 [N m s/rad]; scalar or (n,).
        Km: Joint stiffness, > 0 [N m/rad]; scalar or (n,).
        F: Link viscous friction, >= 0 [N m s/rad]; scalar or (n,).
    """

    rigid: RigidBodyModel
    J: np.ndarray
    B: np.ndarray
    Km: np.ndarray
    F: np.ndarray

    def __init__(
        self,
        rigid: RigidBodyModel,
        *,
        J: ArrayLike,
        B: ArrayLike,
        Km: ArrayLike,
        F: ArrayLike = 0.0,
    ) -> None:
        n, names = rigid.nv, rigid.joint_names
        object.__setattr__(self, "rigid", rigid)
        object.__setattr__(self, "J", per_joint(J, n, "J", positive=True, joint_names=names))
        object.__setattr__(self, "B", per_joint(B, n, "B", nonnegative=True, joint_names=names))
        object.__setattr__(self, "Km", per_joint(Km, n, "Km", positive=True, joint_names=names))
        object.__setattr__(self, "F", per_joint(F, n, "F", nonnegative=True, joint_names=names))

    @property
    def n(self) -> int:
        """Number of controlled joints."""
        return self.rigid.nv

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.rigid.joint_names

    @property
    def name(self) -> str:
        return self.rigid.name

    @property
    def backend(self) -> str:
        return self.rigid.backend

    def create_dynamics(self) -> RigidBodyDynamics:
        """A fresh rigid-body workspace for this robot (one per thread/process)."""
        return self.rigid.create_dynamics()

    def replace(self, **changes) -> FlexibleJointRobot:
        """A copy with some of rigid, J, B, Km, F replaced."""
        kw = {k: getattr(self, k) for k in ("J", "B", "Km", "F")}
        rigid = changes.pop("rigid", self.rigid)
        unknown = set(changes) - set(kw)
        if unknown:
            from fjrobots.exceptions import InvalidParameterError

            raise InvalidParameterError(
                f"Unknown field(s) {sorted(unknown)}; FlexibleJointRobot has rigid, J, B, Km, F."
            )
        kw.update(changes)
        return FlexibleJointRobot(rigid, **kw)

    def link_acceleration(
        self, dyn: RigidBodyDynamics, q: np.ndarray, v: np.ndarray, qm: np.ndarray
    ) -> np.ndarray:
        """q'' from eq (4): M^-1 [-C v - G - F v - Km (q - qm)], shape (n,)."""
        return dyn.forward_dynamics(q, v, -self.F * v - self.Km * (q - qm))

    def motor_acceleration(
        self, q: np.ndarray, qm: np.ndarray, vm: np.ndarray, u: np.ndarray
    ) -> np.ndarray:
        """qm'' from eq (6): J^-1 [-B vm - Km (qm - q) + u], shape (n,)."""
        return (u - self.B * vm - self.Km * (qm - q)) / self.J

    def plant_derivative(
        self,
        dyn: RigidBodyDynamics,
        q: np.ndarray,
        v: np.ndarray,
        qm: np.ndarray,
        vm: np.ndarray,
        u: np.ndarray,
    ) -> np.ndarray:
        """d/dt [q, v, qm, vm] of eqs (3)-(6), shape (4n,)."""
        return np.concatenate(
            (v, self.link_acceleration(dyn, q, v, qm), vm, self.motor_acceleration(q, qm, vm, u))
        )
