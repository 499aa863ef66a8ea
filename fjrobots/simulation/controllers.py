"""The registry of controllers a sampled run can use, by name (``dsc``, ``motor-pd``, ...).

Each name maps to a one-line summary; :func:`build_controller` makes the real-time stepper for
a scenario (its nominal model, gains and reference) and a sampled loop (rate, discretisation,
torque limit). Studies and the command line list and pick controllers through this module.
The controllers themselves (and NumPy) are imported when one is built: the command line's
help lists the names without them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

from fjrobots.exceptions import InvalidParameterError

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    import numpy as np

    from fjrobots.control.realtime import RealTimeController
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = ["CONTROLLERS", "build_controller", "controller_info", "resolve_torque_limit"]


#: Controller names accepted by :func:`build_controller` and the CLI, with one-line summaries.
CONTROLLERS = {
    "dsc": "output-feedback DSC with the velocity observer (the paper)",
    "dsc-aw": "the DSC with anti-windup: knows the torque (and rate) limits, compensated surfaces",
    "dsc-adaptive": "the DSC with on-line payload (last body) and joint-stiffness estimates",
    "dsc-full-state": "the same DSC with the true velocities (full-state feedback)",
    "motor-pd": "motor-side PD + gravity compensation, filtered motor-encoder velocity",
    "rigid-ct": "rigid-joint computed torque on the motor position (ignores flexibility)",
}


class ControllerInfo(NamedTuple):
    """A registered controller: its name, summary, whether the pre-run check linearises it,
    and whether its run is slow (left out of compare-controllers' default set)."""

    name: str
    summary: str
    checked: bool
    slow: bool


def controller_info(name: str) -> ControllerInfo:
    """The registry's entry for ``name``."""
    if name not in CONTROLLERS:
        raise InvalidParameterError(
            f"controller {name!r} is unknown; choose one of {', '.join(CONTROLLERS)}."
        )
    return ControllerInfo(name, CONTROLLERS[name], name in ("dsc", "dsc-aw", "dsc-adaptive"),
                          name == "dsc-adaptive")  # fmt: skip


def build_controller(name: str, scenario, loop, *, adaptation=None) -> RealTimeController:
    """The controller ``name`` for ``scenario`` (nominal model, gains, reference) and ``loop``
    (rate, discretisation; ``loop.limit_known``: the DSC's observer integrates the applied,
    clipped torque the loop reports through ``applied``, else its own command). ``dsc-aw``
    always knows the loop's torque limit and torque rate limit: that is its design.
    ``adaptation``: :class:`~fjrobots.control.adaptive.AdaptationGains` of ``dsc-adaptive``
    (default its defaults); given with another controller it is refused."""
    if name not in CONTROLLERS:
        raise InvalidParameterError(
            f"controller {name!r} is unknown; choose one of {', '.join(CONTROLLERS)}."
        )
    if adaptation is not None and name != "dsc-adaptive":
        raise InvalidParameterError(
            f"adaptation gains apply to dsc-adaptive only, not to {name!r}; drop them or "
            "choose dsc-adaptive."
        )
    from fjrobots.control.antiwindup import AntiWindupDSC
    from fjrobots.control.baselines import FullStateDSC, MotorPD, RigidComputedTorque
    from fjrobots.control.realtime import RealTimeDSC

    robot, gains, ref = scenario.nominal, scenario.gains, scenario.reference
    if name in ("dsc", "dsc-full-state"):
        cls = RealTimeDSC if name == "dsc" else FullStateDSC
        return cls(robot, gains, ref, rate=loop.rate, discretisation=loop.discretisation,
                   substeps=loop.substeps, observe_applied=loop.limit_known)  # fmt: skip
    if name == "dsc-aw":
        return AntiWindupDSC(robot, gains, ref, rate=loop.rate,
                             torque_limit=resolve_torque_limit(loop, robot),
                             rate_limit=loop.torque_rate_limit,
                             discretisation=loop.discretisation)  # fmt: skip
    if name == "dsc-adaptive":
        from fjrobots.control.adaptive import AdaptiveDSC  # Pinocchio: not at CLI start-up

        return AdaptiveDSC(robot, gains, ref, adaptation=adaptation, rate=loop.rate,
                           observe_applied=loop.limit_known,
                           discretisation=loop.discretisation)  # fmt: skip
    if name == "motor-pd":
        return MotorPD(robot, ref)
    return RigidComputedTorque(robot, ref)


def resolve_torque_limit(loop, plant: FlexibleJointRobot) -> np.ndarray | None:
    """The per-joint torque limits [N m] (n,) of ``loop`` (its ``torque_limit``: None, a number,
    one per joint, or ``"urdf"``) for ``plant``, or None."""
    import numpy as np

    from fjrobots._validation import per_joint

    lim = loop.torque_limit
    if lim is None:
        return None
    if isinstance(lim, str):  # "urdf"
        eff = getattr(plant.rigid, "effort_limits", None)
        if eff is None:
            raise InvalidParameterError(
                "torque_limit='urdf' needs a URDF (Pinocchio) model; this robot has none. "
                "Give the limits as numbers."
            )
        eff = np.asarray(eff, dtype=float)
        if not np.all(np.isfinite(eff)) or np.any(eff <= 0):
            raise InvalidParameterError(
                f"The URDF's effort limits {eff.tolist()} are not all finite and > 0; give "
                "torque_limit as numbers."
            )
        return eff
    return np.array(per_joint(lim, plant.n, "torque_limit", positive=True,
                              joint_names=plant.joint_names))  # fmt: skip
