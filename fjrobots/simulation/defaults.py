"""The defaults for a robot that is not the paper's: initial state and whole scenario.

A new robot starts at rest on the reference, q(0) = q_d(0), with its springs pre-loaded so
that the links are in equilibrium under gravity: Km (qm - q) = G(q), i.e.
qm(0) = q(0) + G(q(0)) / Km. The observer starts from the measured positions with zero
velocities (``observer="measured"``).
"""

from __future__ import annotations

import numpy as np

from fjrobots._validation import ArrayLike, vector
from fjrobots.control.gains import Gains
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.reference.joint import Reference, check_reference_limits, default_reference
from fjrobots.simulation.scenario import GainRule, InitialState, IntegratorOptions, Scenario

__all__ = ["default_scenario", "equilibrium_initial_state"]


def equilibrium_initial_state(
    robot: FlexibleJointRobot, q0: ArrayLike, *, observer="measured"
) -> InitialState:
    """At rest at q0 [rad] with the springs holding the links against gravity.

    qm0 = q0 + G(q0) / Km, v = vm = 0; then the link-side equation (4) gives q̈ = 0.

    Args:
        robot: The plant.
        q0: Link positions [rad], (n,) or scalar.
        observer: Observer start (see :class:`~fjrobots.simulation.scenario.InitialState`).
    """
    q0 = vector(q0, robot.n, "initial q")
    G = robot.create_dynamics().gravity(np.array(q0))
    return InitialState(q=q0, qm=q0 + G / robot.Km, observer=observer)


def default_scenario(
    robot: FlexibleJointRobot,
    *,
    reference: Reference | None = None,
    gains: Gains | None = None,
    initial: InitialState | None = None,
    t_final: float = 10.0,
    integrator: IntegratorOptions | None = None,
    name: str = "",
    warn_limits: bool = True,
) -> Scenario:
    """A scenario for any robot, with the toolkit's defaults for what is not given.

    Args:
        robot: The plant (also the nominal model).
        reference: Default :func:`~fjrobots.reference.joint.default_reference` of the robot.
        gains: Default: a :class:`~fjrobots.simulation.scenario.GainRule`, the toolkit's
            design for this robot and the scenario's loop, made when the run starts.
        initial: Default :func:`equilibrium_initial_state` at q_d(0).
        t_final: Horizon [s].
        integrator: Default :class:`~fjrobots.simulation.scenario.IntegratorOptions`.
        name: A label for reports (default: the robot's name).
        warn_limits: Warn (:class:`~fjrobots.reference.joint.ReferenceLimitWarning`) if the
            reference leaves the joint limits (for models that have limits).
    """
    if reference is None:
        reference = default_reference(robot.rigid)
    if warn_limits and hasattr(robot.rigid, "lower_limits") and reference.n == robot.n:
        check_reference_limits(reference, robot.rigid, t_final)
    if initial is None:
        initial = equilibrium_initial_state(robot, np.asarray(reference.sample(0.0).q))
    return Scenario(
        robot=robot,
        gains=GainRule() if gains is None else gains,
        reference=reference,
        initial=initial,
        t_final=t_final,
        integrator=IntegratorOptions() if integrator is None else integrator,
        name=name or robot.name,
    )
