"""The dynamic surface controller of eqs (20)-(32), driven by the observer's estimates, with the
anti-windup compensation's ξ terms (docs/antiwindup.md; ξ = 0: the paper's law exactly).

An explicit-state stepper: its state is the three first-order filters
``xf = [x2f, x3f, x4f]`` of shape (3n,). Each call receives the time, the measured link and motor
positions, the observer's estimate and the reference sample; it returns the torque u and dxf/dt.
It never sees the true velocities. Only known signals enter the law (docs/paper_notes.md): the terms
l1 x̃2 and l2 x̃4 of (23) and (31) belong to the analysis, not to the law.

With the compensated surfaces S̄_i = S_i - ξ_i (S1 = q - q_d; ξ = 0 unless given)::

    x̄2 = -k1 S̄1 - c1 ξ1 + q̇_d                      (20)    x2f' = (x̄2 - x2f) / tau2   (21)
    S̄2 = v_hat - x2f - ξ2                            (22)
    x̄3 = q + Km^-1 [C(q, v_hat) v_hat + G(q) + F (μ v_hat + (1 - μ) x2f) - D2 x̃1
                     + M(q) (-k2 S̄2 - c2 ξ2 + x2f')]  (24)    x3f' = (x̄3 - x3f) / tau3   (25)
    S̄3 = qm - x3f - ξ3                               (26)
    x̄4 = -k3 S̄3 - c3 ξ3 + x3f'                      (28)    x4f' = (x̄4 - x4f) / tau4   (29)
    S̄4 = vm_hat - x4f - ξ4                           (30)
    u  = B vm_hat + Km (qm - q) + J (-k4 S̄4 - c4 ξ4 - D4 x̃3 + x4f')                  (32)

    ξ1' = -c1 ξ1 + ξ2      ξ2' = -c2 ξ2 + M(q)^-1 Km ξ3      ξ3' = -c3 ξ3 + ξ4
    ξ4' = -c4 ξ4 + J^-1 (u_applied - u)

The bracket of (24) is one inverse-dynamics (RNEA) call: rnea(q, v_hat, -k2 S̄2 - c2 ξ2 + x2f').
Every ξ term is a product with ξ: with ξ = 0 each is an exact zero, and the numbers are the
paper's law's, bit for bit. This is the readable reference; the fast paths are built from
:func:`fjrobots.control.law.law_forms`, the same law written as affine forms.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from fjrobots.control.gains import Gains
from fjrobots.control.observer import ObserverEstimate
from fjrobots.reference.joint import ReferenceSample

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = ["DynamicSurfaceController", "LawTerms"]


class LawTerms(NamedTuple):
    """The law's terms at one instant, (n,) each, or (3n,) / (4n,) where stated."""

    u: np.ndarray  #: the torque command (before any limit) [N m]
    xf_dot: np.ndarray  #: (3n,) filter rates [x2f', x3f', x4f']
    x_bar: np.ndarray  #: (3n,) virtual controls [x̄2, x̄3, x̄4]
    s_bar: np.ndarray  #: (4n,) compensated surfaces [S̄1, S̄2, S̄3, S̄4] (S_i where ξ = 0)


class DynamicSurfaceController:
    """Output-feedback DSC law (20)-(32) on a nominal robot model, with the compensation.

    Args:
        robot: The model the controller believes in (may differ from the plant).
        gains: k1..k4, tau2..tau4 and the observer's D2, D4 are used.
        compensation: The anti-windup gains c (4, n)
            (:func:`~fjrobots.control.law.compensation_gains`); None: c = k (ξ is then pure
            bookkeeping; without ξ it does not matter).
    """

    def __init__(self, robot: FlexibleJointRobot, gains: Gains, *,
                 compensation: np.ndarray | None = None) -> None:  # fmt: skip
        self.robot = robot
        self.gains = gains.check_joints(robot.n, getattr(robot, "joint_names", None))
        self.n = robot.n
        self._dyn = robot.create_dynamics()
        g = gains.for_joints(self.n)
        self.k = np.array([g.k1, g.k2, g.k3, g.k4])  # (4, n)
        self.c = self.k.copy() if compensation is None else np.asarray(compensation, float)
        self._no_xi = np.zeros(4 * self.n)

    def _x3_bar(self, q, est: ObserverEstimate, a, x2f):
        r, g = self.robot, self.gains
        friction = r.F * (g.mu * est.v_hat + (1.0 - g.mu) * x2f)
        tau = self._dyn.inverse_dynamics(q, est.v_hat, a) + friction - g.D2 * est.q_err
        return q + tau / r.Km

    def initial_state(
        self,
        q_meas: np.ndarray,
        qm_meas: np.ndarray,
        est: ObserverEstimate,
        ref: ReferenceSample,
    ) -> np.ndarray:
        """Filters started at x_jf(0) = x̄_j(0), in order (21), (25), (29), with ξ(0) = 0;
        shape (3n,)."""
        g = self.gains
        x2f = -g.k1 * (q_meas - ref.q) + ref.v
        x3f = self._x3_bar(q_meas, est, -g.k2 * (est.v_hat - x2f), x2f)
        x4f = -g.k3 * (qm_meas - x3f)
        return np.concatenate((x2f, x3f, x4f))

    def terms(self, q_meas, qm_meas, est: ObserverEstimate, xf, ref: ReferenceSample,
              xi=None) -> LawTerms:  # fmt: skip
        """The law at one instant; ``xi`` (4n,): the compensation's state (None: 0)."""
        n, g, r, k, c = self.n, self.gains, self.robot, self.k, self.c
        x2f, x3f, x4f = xf[:n], xf[n : 2 * n], xf[2 * n :]
        xi = self._no_xi if xi is None else xi
        xi1, xi2, xi3, xi4 = xi[:n], xi[n : 2 * n], xi[2 * n : 3 * n], xi[3 * n :]
        s1 = q_meas - ref.q - xi1
        x2_bar = -k[0] * s1 - c[0] * xi1 + ref.v
        x2f_dot = (x2_bar - x2f) / g.tau2
        s2 = est.v_hat - x2f - xi2
        x3_bar = self._x3_bar(q_meas, est, -k[1] * s2 - c[1] * xi2 + x2f_dot, x2f)
        x3f_dot = (x3_bar - x3f) / g.tau3
        s3 = qm_meas - x3f - xi3
        x4_bar = -k[2] * s3 - c[2] * xi3 + x3f_dot
        x4f_dot = (x4_bar - x4f) / g.tau4
        s4 = est.vm_hat - x4f - xi4
        u = r.B * est.vm_hat + r.Km * (qm_meas - q_meas) + r.J * (
            -k[3] * s4 - c[3] * xi4 - g.D4 * est.qm_err + x4f_dot
        )
        return LawTerms(u=u, xf_dot=np.concatenate((x2f_dot, x3f_dot, x4f_dot)),
                        x_bar=np.concatenate((x2_bar, x3_bar, x4_bar)),
                        s_bar=np.concatenate((s1, s2, s3, s4)))  # fmt: skip

    def control(self, q_meas: np.ndarray, qm_meas: np.ndarray, est: ObserverEstimate,
                xf: np.ndarray, ref: ReferenceSample,
                xi=None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
        """Torque u (n,) [N m] and the filters' derivative dxf/dt (3n,) (:meth:`terms`)."""
        t = self.terms(q_meas, qm_meas, est, xf, ref, xi)
        return t.u, t.xf_dot

    def xi_derivative(self, q, xi, du) -> np.ndarray:
        """dξ/dt (4n,) at the measured q for the saturation error du = u_applied - u [N m]."""
        n, c, r = self.n, self.c, self.robot
        xi1, xi2, xi3, xi4 = xi[:n], xi[n : 2 * n], xi[2 * n : 3 * n], xi[3 * n :]
        m_inv_km_xi3 = np.linalg.solve(self._dyn.mass_matrix(q), r.Km * xi3)
        return np.concatenate((
            -c[0] * xi1 + xi2, -c[1] * xi2 + m_inv_km_xi3, -c[2] * xi3 + xi4,
            -c[3] * xi4 + du / r.J,
        ))  # fmt: skip
