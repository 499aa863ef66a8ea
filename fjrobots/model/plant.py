"""The flexible-joint (Spong) robot: a rigid-body model plus motors behind joint springs.

Plant, eqs (1)-(6) of the paper, for any n::

    M(q) q'' + C(q, q') q' + G(q) = Km (qm - q) - F q'                (link side)
    J qm'' + B qm' + Km (qm - q) = u                                  (motor side)

J, B, Km and F are diagonal, stored as their diagonals of shape (n,). J sits on the motor side
of the spring, never on M's diagonal (Pinocchio's ``model.armature`` stays zero).

**The plant is written once**, as the four functions at the end of this module:
:func:`spring_torque`, :func:`link_torque` (what drives the links besides their own C q' + G),
:func:`motor_acceleration` and :func:`plant_rates` (d/dt [q, v, qm, vm] given the link
acceleration a = M^-1 (link_torque - C q' - G), which the rigid-body model computes:
Pinocchio's ``aba``). Their ``p`` is anything with J, B, Km, F. Everything else derives from
them:

- on a state, ``p`` the robot: :meth:`FlexibleJointRobot.plant_derivative`, the readable
  reference (the plain closed loop, scipy's solvers, the analytic backend), and
  :meth:`~FlexibleJointRobot.motor_position` (the link side solved for qm);
- on affine forms, ``p`` the parameters as columns (:meth:`FlexibleJointRobot.forms`): the
  plant's exact affine maps, hence its Jacobian pieces. The fused closed loop
  (:mod:`fjrobots.simulation.fused`), the compiled RK45 of the sampled loop (its kernel
  applies the maps' coefficients, :mod:`fjrobots.simulation.plant_rk`) and the linearised
  check's plant Jacobian (:mod:`fjrobots.simulation.linear_check`) are built from them, as the
  law's fast forms are from its one description (``control/law.py``).

So the functions must stay affine in state and torque (a nonlinear spring would need a column
of its own, computed outside the maps like the rigid-body term).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from fjrobots._validation import ArrayLike, per_joint
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.rigid_body import RigidBodyDynamics, RigidBodyModel

#: Largest motor inertia [kg m^2], damping [N m s/rad], stiffness [N m/rad] or link friction
#: [N m s/rad] a robot may be given: far beyond any drive, far below floating-point overflow
#: in the design and the linearised check.
MAX_ACTUATOR_VALUE = 1e9

__all__ = ["FlexibleJointRobot", "link_torque", "motor_acceleration", "plant_rates",
           "spring_torque"]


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
        for name in ("J", "B", "Km", "F"):
            if np.any(getattr(self, name) > MAX_ACTUATOR_VALUE):
                raise InvalidParameterError(
                    f"{name} is {getattr(self, name)}; a value above {MAX_ACTUATOR_VALUE:g} "
                    "is far beyond any drive (and beyond what the numerics hold).")  # fmt: skip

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
        """q'' from eq (4): M^-1 [link_torque - C v - G], shape (n,)."""
        return dyn.forward_dynamics(q, v, link_torque(self, q, v, qm))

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
        return plant_rates(self, q, v, qm, vm, u, self.link_acceleration(dyn, q, v, qm))

    def forms(self, q, v, qm, vm, u, a) -> tuple[np.ndarray, np.ndarray]:
        """The plant as affine forms, given its inputs' forms (each (n, width), e.g. a
        column layout's ``var`` in ``control/law.py``; ``a`` the link acceleration,
        an input since the rigid-body model computes it).

        The very functions of the module evaluated on the forms, each joint's row scaled by
        its own parameters: exact, as they are affine.

        Returns:
            The link torque handed to the rigid-body model (n, width) and d/dt [q, v, qm, vm]
            (4n, width).
        """
        p = SimpleNamespace(**{k: getattr(self, k).reshape(-1, 1) for k in ("J", "B", "Km", "F")})
        return link_torque(p, q, v, qm), plant_rates(p, q, v, qm, vm, u, a)

    def motor_position(
        self, dyn: RigidBodyDynamics, q: np.ndarray, v: np.ndarray, a: np.ndarray
    ) -> np.ndarray:
        """The motor position at which the links move with acceleration a at (q, v), (n,):
        the link side (4) solved for qm, link_torque(q, v, qm) = M a + C v + G (the spring
        torque is linear in qm - q)."""
        stiffness = spring_torque(self, 0.0, 1.0)  # per unit of qm - q
        return q + (dyn.inverse_dynamics(q, v, a) - link_torque(self, q, v, q)) / stiffness


# --- the flexible-joint part, written once (the module docstring says how it is used) -------
def spring_torque(p, q, qm):
    """The joint spring's torque Km (qm - q): it drives the link and holds back the motor."""
    return p.Km * (qm - q)


def link_torque(p, q, v, qm):
    """What drives the links besides their own C v + G (eq 4): the spring less the link
    friction, Km (qm - q) - F v."""
    return spring_torque(p, q, qm) - p.F * v


def motor_acceleration(p, q, qm, vm, u):
    """qm'' of eq (6): J^-1 (u - B vm - Km (qm - q))."""
    return (u - p.B * vm - spring_torque(p, q, qm)) / p.J


def plant_rates(p, q, v, qm, vm, u, a):
    """d/dt [q, v, qm, vm] (eqs 3-6) given the link acceleration a = M^-1 (link_torque - C v -
    G); (4n,) on a state, (4n, width) on forms."""
    return np.concatenate((v, a, vm, motor_acceleration(p, q, qm, vm, u)))
