"""The velocity observer of eqs (7)-(14): link and motor velocities from positions only.

The observer is an explicit-state stepper. It receives what a real controller receives (the
measured link and motor positions and the torque it applied) and its own state
``z = [z1, z2, z3, z4]`` of shape (4n,); it never sees the true velocities.

With x̃1 = q - z1 and x̃3 = qm - z3, the estimates are (7)-(10)::

    v_hat  = z2 + l1 x̃1,        vm_hat = z4 + l2 x̃3

and the observer dynamics (11)-(14), with D̄2 = D2 + l1 M(q) D1 and D̄4 = D4 + l2 D3::

    z1' = v_hat + D1 x̃1
    z2' = M^-1 [-C(q, v_hat) v_hat - G(q) - F v_hat - Km (q - qm) + D2 x̃1] + l1 D1 x̃1
    z3' = vm_hat + D3 x̃3
    z4' = J^-1 [-B vm_hat + u - Km (qm - q)] + (D4 + l2 D3) x̃3
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fjrobots._validation import ArrayLike, vector
from fjrobots.control.gains import Gains

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = ["ObserverEstimate", "VelocityObserver"]


@dataclass(frozen=True)
class ObserverEstimate:
    """What the observer knows at one instant; every array has shape (n,).

    Attributes:
        q_err: x̃1 = q_meas - z1, known since q is measured [rad].
        v_hat: x̂2, link velocity estimate [rad/s].
        qm_err: x̃3 = qm_meas - z3 [rad].
        vm_hat: x̂4, motor velocity estimate [rad/s].
    """

    q_err: np.ndarray
    v_hat: np.ndarray
    qm_err: np.ndarray
    vm_hat: np.ndarray


class VelocityObserver:
    """Observer (7)-(14) built on a nominal robot model.

    Args:
        robot: The model the observer believes in (may differ from the plant).
        gains: l1, l2, D1..D4 are used.
    """

    def __init__(self, robot: FlexibleJointRobot, gains: Gains) -> None:
        self.robot = robot
        self.gains = gains.check_joints(robot.n, getattr(robot, "joint_names", None))
        self.n = robot.n
        self._dyn = robot.create_dynamics()

    def initial_state(
        self,
        q_meas: ArrayLike,
        qm_meas: ArrayLike,
        *,
        z1: ArrayLike | None = None,
        z2: ArrayLike = 0.0,
        z3: ArrayLike | None = None,
        z4: ArrayLike = 0.0,
    ) -> np.ndarray:
        """Observer state z(0), shape (4n,). Positions default to the measured ones."""
        n = self.n
        q = vector(q_meas, n, "q_meas")
        qm = vector(qm_meas, n, "qm_meas")
        parts = (
            q if z1 is None else vector(z1, n, "z1"),
            vector(z2, n, "z2"),
            qm if z3 is None else vector(z3, n, "z3"),
            vector(z4, n, "z4"),
        )
        return np.concatenate(parts)

    def estimate(self, z: np.ndarray, q_meas: np.ndarray, qm_meas: np.ndarray) -> ObserverEstimate:
        """Estimates (7)-(10) from the state and the measured positions.

        Also works on whole recordings: z of shape (N, 4n), q_meas and qm_meas (N, n)."""
        n, g = self.n, self.gains
        q_err = q_meas - z[..., :n]
        qm_err = qm_meas - z[..., 2 * n : 3 * n]
        return ObserverEstimate(
            q_err=q_err,
            v_hat=z[..., n : 2 * n] + g.l1 * q_err,
            qm_err=qm_err,
            vm_hat=z[..., 3 * n :] + g.l2 * qm_err,
        )

    def derivative(
        self,
        z: np.ndarray,
        q_meas: np.ndarray,
        qm_meas: np.ndarray,
        u: np.ndarray,
        est: ObserverEstimate | None = None,
    ) -> np.ndarray:
        """dz/dt of (11)-(14), shape (4n,). ``est`` may be passed to avoid recomputing it."""
        g, r = self.gains, self.robot
        e = self.estimate(z, q_meas, qm_meas) if est is None else est
        tau = -r.F * e.v_hat - r.Km * (q_meas - qm_meas) + g.D2 * e.q_err
        z2dot = self._dyn.forward_dynamics(q_meas, e.v_hat, tau) + g.l1 * g.D1 * e.q_err
        z4dot = (u - r.B * e.vm_hat - r.Km * (qm_meas - q_meas)) / r.J + (
            g.D4 + g.l2 * g.D3
        ) * e.qm_err
        return np.concatenate(
            (e.v_hat + g.D1 * e.q_err, z2dot, e.vm_hat + g.D3 * e.qm_err, z4dot)
        )
