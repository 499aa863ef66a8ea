"""The dynamic surface controller of eqs (20)-(32), driven by the observer's estimates.

An explicit-state stepper: its state is the three first-order filters
``xf = [x2f, x3f, x4f]`` of shape (3n,). Each call receives the time, the measured link and motor
positions, the observer's estimate and the reference sample; it returns the torque u and dxf/dt.
It never sees the true velocities. Only known signals enter the law (docs/paper_notes.md): the terms
l1 x̃2 and l2 x̃4 of (23) and (31) belong to the analysis, not to the law.

With S1 = q - q_d::

    x̄2 = -k1 S1 + q̇_d                              (20)    x2f' = (x̄2 - x2f) / tau2   (21)
    S2 = v_hat - x2f                                 (22)
    x̄3 = q + Km^-1 [C(q, v_hat) v_hat + G(q) + F v_hat - D2 x̃1
                     + M(q) (-k2 S2 + x2f')]        (24)    x3f' = (x̄3 - x3f) / tau3   (25)
    S3 = qm - x3f                                    (26)
    x̄4 = -k3 S3 + x3f'                              (28)    x4f' = (x̄4 - x4f) / tau4   (29)
    S4 = vm_hat - x4f                                (30)
    u  = B vm_hat + Km (qm - q) + J (-k4 S4 - D4 x̃3 + x4f')                          (32)

The bracket of (24) is one inverse-dynamics (RNEA) call: rnea(q, v_hat, -k2 S2 + x2f').
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from fjrobots.control.gains import Gains
from fjrobots.control.observer import ObserverEstimate
from fjrobots.reference.joint import ReferenceSample

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = ["DynamicSurfaceController"]


class DynamicSurfaceController:
    """Output-feedback DSC law (20)-(32) on a nominal robot model.

    Args:
        robot: The model the controller believes in (may differ from the plant).
        gains: k1..k4, tau2..tau4 and the observer's D2, D4 are used.
    """

    def __init__(self, robot: FlexibleJointRobot, gains: Gains) -> None:
        self.robot = robot
        self.gains = gains.check_joints(robot.n, getattr(robot, "joint_names", None))
        self.n = robot.n
        self._dyn = robot.create_dynamics()

    def _x3_bar(self, q, est: ObserverEstimate, a):
        r, g = self.robot, self.gains
        tau = self._dyn.inverse_dynamics(q, est.v_hat, a) + r.F * est.v_hat - g.D2 * est.q_err
        return q + tau / r.Km

    def initial_state(
        self,
        q_meas: np.ndarray,
        qm_meas: np.ndarray,
        est: ObserverEstimate,
        ref: ReferenceSample,
    ) -> np.ndarray:
        """Filters started at x_jf(0) = x̄_j(0), in order (21), (25), (29); shape (3n,)."""
        g = self.gains
        x2f = -g.k1 * (q_meas - ref.q) + ref.v
        x3f = self._x3_bar(q_meas, est, -g.k2 * (est.v_hat - x2f))
        x4f = -g.k3 * (qm_meas - x3f)
        return np.concatenate((x2f, x3f, x4f))

    def control(
        self,
        q_meas: np.ndarray,
        qm_meas: np.ndarray,
        est: ObserverEstimate,
        xf: np.ndarray,
        ref: ReferenceSample,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Torque u (n,) [N m] and the filters' derivative dxf/dt (3n,)."""
        n, g, r = self.n, self.gains, self.robot
        x2f, x3f, x4f = xf[:n], xf[n : 2 * n], xf[2 * n :]
        x2_bar = -g.k1 * (q_meas - ref.q) + ref.v
        x2f_dot = (x2_bar - x2f) / g.tau2
        s2 = est.v_hat - x2f
        x3_bar = self._x3_bar(q_meas, est, -g.k2 * s2 + x2f_dot)
        x3f_dot = (x3_bar - x3f) / g.tau3
        x4_bar = -g.k3 * (qm_meas - x3f) + x3f_dot
        x4f_dot = (x4_bar - x4f) / g.tau4
        s4 = est.vm_hat - x4f
        u = r.B * est.vm_hat + r.Km * (qm_meas - q_meas) + r.J * (
            -g.k4 * s4 - g.D4 * est.qm_err + x4f_dot
        )
        return u, np.concatenate((x2f_dot, x3f_dot, x4f_dot))
