"""Model mismatch: a plant that differs from the model the observer and controller believe in.

:class:`ModelMismatch` turns a nominal :class:`~fjrobots.model.plant.FlexibleJointRobot` into the
"true" plant of a run: a payload (point mass) at the tip, the mass and rotational inertia of
each link scaled, J, B or Km off by a factor. The nominal model is never changed; the
controller keeps using it.

Link changes need a Pinocchio backend (they edit a copy of ``pin.Model.inertias``), or, for the
analytic three-link arm, mass scaling only (its masses and inertias are scaled together).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from fjrobots.exceptions import InvalidParameterError
from fjrobots.options import option, validate

if TYPE_CHECKING:  # the declarations are read by the command line's parser: no NumPy there
    import numpy as np
    import pinocchio as pin

    from fjrobots.model.plant import FlexibleJointRobot

__all__ = ["ModelMismatch"]


@dataclass(frozen=True, kw_only=True)
class ModelMismatch:
    """How the plant differs from the nominal model (all identity by default).

    Attributes:
        payload: Point mass added at the tip [kg], >= 0.
        payload_frame: Pinocchio frame where the payload sits; ``None`` = the last frame
            attached to the last joint (the URDF's tool/end-effector link).
        mass_scale: Factor on each link's mass and rotational inertia (centre of mass kept),
            > 0; scalar or (n,).
        J_scale: Factor on the motor inertia J, > 0; scalar or (n,).
        B_scale: Factor on the motor damping B, > 0; scalar or (n,).
        Km_scale: Factor on the joint stiffness Km, > 0; scalar or (n,).
        link_friction: Link viscous friction added to F [N m s/rad], >= 0; scalar or (n,).
    """

    payload: float = option(0.0, "payload at the tip that the controller does not know",
                            unit="kg", low=0.0)  # fmt: skip
    payload_frame: str | None = None
    mass_scale: float | Sequence[float] = option(
        1.0, "true/nominal link mass factor", kind="per_joint", low=0.0, strict=True)
    J_scale: float | Sequence[float] = option(
        1.0, "true/nominal motor inertia factor", kind="per_joint", low=0.0, strict=True)
    B_scale: float | Sequence[float] = option(
        1.0, "true/nominal motor damping factor", kind="per_joint", low=0.0, strict=True)
    Km_scale: float | Sequence[float] = option(
        1.0, "true/nominal joint stiffness factor", kind="per_joint", low=0.0, strict=True)
    link_friction: float | Sequence[float] = option(
        0.0, "link viscous friction the controller does not know", unit="N m s/rad",
        kind="per_joint", low=0.0)

    def __post_init__(self) -> None:
        validate(self)
        if self.payload_frame is not None and not isinstance(self.payload_frame, str):
            raise InvalidParameterError("payload_frame must be a frame name or None.")

    @property
    def is_identity(self) -> bool:
        """True if the plant equals the nominal model."""
        return self.payload == 0.0 and _all_zero(self.link_friction) and all(
            _all_one(getattr(self, k))
            for k in ("mass_scale", "J_scale", "B_scale", "Km_scale")
        )

    @property
    def changes_links(self) -> bool:
        return self.payload != 0.0 or not _all_one(self.mass_scale)

    def apply(self, robot: FlexibleJointRobot) -> FlexibleJointRobot:
        """The true plant: ``robot`` with this mismatch. ``robot`` itself is unchanged."""
        from fjrobots._validation import per_joint
        from fjrobots.model.plant import FlexibleJointRobot

        if self.is_identity:
            return robot
        n, names = robot.n, robot.joint_names
        per = {
            k: per_joint(getattr(self, k), n, k, positive=True, joint_names=names)
            for k in ("mass_scale", "J_scale", "B_scale", "Km_scale")
        }
        per["link_friction"] = per_joint(self.link_friction, n, "link_friction",
                                         nonnegative=True, joint_names=names)  # fmt: skip
        rigid = robot.rigid
        if self.changes_links:
            rigid = _perturbed_rigid(rigid, per["mass_scale"], self.payload, self.payload_frame)
        return FlexibleJointRobot(
            rigid,
            J=robot.J * per["J_scale"],
            B=robot.B * per["B_scale"],
            Km=robot.Km * per["Km_scale"],
            F=robot.F + per["link_friction"],
        )


def _all_one(v) -> bool:
    return all(x == 1.0 for x in (v if isinstance(v, tuple) else (v,)))


def _all_zero(v) -> bool:
    return all(x == 0.0 for x in (v if isinstance(v, tuple) else (v,)))


def _perturbed_rigid(rigid, mass_scale: np.ndarray, payload: float, frame: str | None):
    import numpy as np
    import pinocchio as pin

    from fjrobots.model.analytic import ThreeLinkArmModel
    from fjrobots.model.rigid_body import PinocchioModel

    if isinstance(rigid, ThreeLinkArmModel):
        if payload != 0.0:
            raise InvalidParameterError(
                "A payload cannot be added to the analytic three-link model (its centres of "
                "mass are fixed at a_i/2); use the Pinocchio backend (the default) instead."
            )
        return ThreeLinkArmModel(
            masses=rigid.masses * mass_scale,
            lengths=rigid.lengths,
            inertias=rigid.inertias * mass_scale,
            g=rigid.g,
        )
    if not isinstance(rigid, PinocchioModel):
        raise InvalidParameterError(
            f"Link mismatch needs a Pinocchio or analytic model; got {type(rigid).__name__}."
        )
    model = pin.Model(rigid.model)
    for j in range(1, model.njoints):  # joint j moves body j, scaled by its coordinate's
        inertia = model.inertias[j]  # scale (a mimic joint's is its leader's)
        s = float(mass_scale[model.idx_vs[j]])
        model.inertias[j] = pin.Inertia(s * inertia.mass, inertia.lever, s * inertia.inertia)
    if payload > 0.0:
        joint, placement = _tip(model, frame)
        model.inertias[joint] = model.inertias[joint] + pin.Inertia(
            payload, placement.translation, np.zeros((3, 3))
        )
    note = f"mismatch: mass x {mass_scale.tolist()}, payload {payload:g} kg"
    return PinocchioModel(model, source=rigid.source, notes=(*rigid.notes, note), spec=rigid.spec)


def _tip(model: pin.Model, frame: str | None) -> tuple[int, pin.SE3]:
    """(joint index, placement in that joint's frame) of the payload."""
    if frame is not None:
        if not model.existFrame(frame):
            names = [f.name for f in model.frames]
            raise InvalidParameterError(
                f"payload_frame {frame!r} is not a frame of {model.name!r}; frames: {names}."
            )
        f = model.frames[model.getFrameId(frame)]
        return int(f.parentJoint), f.placement
    last = max(j for j in range(1, model.njoints) if model.nvs[j] > 0)  # not a mimic
    on_last = [f for f in model.frames if f.parentJoint == last]
    f = on_last[-1]
    return last, f.placement
