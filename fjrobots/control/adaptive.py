"""Adaptive output-feedback DSC (``dsc-adaptive``): the paper's law on on-line estimates of the
last body's 10 inertial parameters (a payload) and of the joint stiffness Km.

The derivation, and what its stability argument covers, are in ``docs/adaptive.md``. In short,
with phi = [theta (10), km (n)] and phi~ = phi - phî:

* **Certainty equivalence.** The observer (7)-(14) and the DSC (20)-(32) run unchanged on the
  *estimated* model: Pinocchio's model with the last body's inertia set to thetâ (the observer's
  M̂, Ĉ, Ĝ in (12), the RNEA of x̄3 in (24)) and K̂m in (12), (14), x̄3 (24) and u (32).
* **Where the error goes.** The surfaces S2, S4 are defined on the observer's states, whose
  dynamics use the estimates, so phi~ does not appear in the surface dynamics (45)-(48): it
  enters only the observation-error dynamics, as a known regressor times phi~::

      M x̃2' = (34) - Phi_l phi~,   Phi_l = [Y_p(q, x̂2, â), diag(q - qm)]
      J x̃4' = J (36) - Phi_m phi~,   Phi_m = [0, diag(qm - q)]

  where Y_p is the last body's 10 columns of ``pin.computeJointTorqueRegressor`` and â the
  observer's model acceleration. Only x̃1 and x̃3 of that error are measured. (The filter's
  link input adds Y_M(q, l1 D1 x̃1_lp), the regressor of M(q) w: M - M̂ acting on the
  quasi-steady acceleration error, which makes the regression exact at rest.)
* **Identifier (swapping).** A matrix filter Upsilon = [U1..U4] (each n x p) copies the
  linear part of the error dynamics (33)-(36) (Coriolis difference to first order, (37)) with
  Phi as input, so that x̃1 ≈ U1 phi~ and x̃3 ≈ U3 phi~ once the observer's own start error has decayed. The update is normalised
  least squares on that prediction error, as a cascade (K̂m from the motor side, where theta
  does not enter; thetâ from the link side), projected after every step::

      phî' = P Uᵀ e / m²,  P' = -P Uᵀ U P / m²,  m² = 1 + tr(U P Uᵀ) / rho,  P(0) = Gamma

  thetâ stays in a compact set of physically consistent parameters
  (:class:`~fjrobots.control.inertial.InertialProjection`), each K̂m_i in [km_min_i, km_max_i].

The stepper advances everything by forward Euler over each period with the measurement and the
applied torque held (as :class:`~fjrobots.control.realtime.RealTimeDSC` does, ``"euler"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fjrobots._validation import ArrayLike, per_joint, positive_scalar, vector
from fjrobots.control.controller import DynamicSurfaceController
from fjrobots.control.gains import Gains
from fjrobots.control.inertial import InertialProjection, pseudo_inertia
from fjrobots.control.observer import ObserverEstimate, VelocityObserver
from fjrobots.control.realtime import (
    check_reference_joints,
    check_step_time,
    control_period,
    measured_positions,
)
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.model.rigid_body import PinocchioDynamics, PinocchioModel
from fjrobots.reference.joint import Reference

__all__ = ["AdaptationGains", "AdaptiveDSC"]


def _nonnegative(value, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(f"{name} must be a number, got {value!r}.") from e
    if not math.isfinite(x) or x < 0.0:
        raise InvalidParameterError(
            f"{name} is {value!r}; an adaptation gain must be a finite number >= 0 "
            "(0 turns that part of the adaptation off)."
        )
    return x


@dataclass(frozen=True, kw_only=True)
class AdaptationGains:
    """Options of the adaptation in :class:`AdaptiveDSC` (docs/adaptive.md).

    Attributes:
        gamma_payload: Initial gain of the inertial-parameter update, >= 0 (0: no payload
            adaptation) [1/(rad² s)]: P(0) = gamma_payload · (1 kg)² Q⁻¹, Q the Frobenius
            metric of the scaled pseudo-inertia.
        gamma_km: Initial gain of the stiffness update, >= 0 (0: Km fixed) [1/(rad² s)]:
            P(0) = gamma_km · diag(Km_nominal²).
        max_rate: rho [1/s], > 0: the normalisation m² = 1 + tr(U P Uᵀ) / rho bounds the
            update's rate by rho, whatever the signal size. Default min(D1, D3) (5/s with the
            paper's gains), the observer's slowest error mode, so that the estimates do not
            chase the observer's transients (measured on the paper's arm with a 1 kg payload
            on a constant reference: rho = 10/s and 20/s diverge, 5/s does not).
        start_time: Adaptation starts this long after ``reset`` [s], >= 0: the observer's own
            transient (its start error) is not a parameter error.
        km_min, km_max: The interval each K̂m_i is kept in [N m/rad], scalar or (n,), with
            0 < km_min < km_max; default 0.5 and 2 times the nominal Km. The nominal must lie
            inside.
        mass_max: The largest payload [kg] the inertial set must allow, > 0.
        reach: How far from the last joint's frame the payload may sit [m], > 0; default the
            distance of the last frame on the last joint (the tool frame) plus the nominal
            body's radius of gyration.
        length_scale: L [m] of the scaled pseudo-inertia; default the nominal body's radius of
            gyration (:class:`~fjrobots.control.inertial.InertialProjection`).
    """

    gamma_payload: float = 2e8
    gamma_km: float = 2e6
    max_rate: float | None = None
    start_time: float = 1.0
    km_min: ArrayLike | None = None
    km_max: ArrayLike | None = None
    mass_max: float = 10.0
    reach: float | None = None
    length_scale: float | None = None

    def __post_init__(self) -> None:
        for name in ("gamma_payload", "gamma_km"):
            object.__setattr__(self, name, _nonnegative(getattr(self, name), name))
        if self.max_rate is not None:
            object.__setattr__(self, "max_rate", positive_scalar(self.max_rate, "max_rate"))
        object.__setattr__(self, "start_time",
                           positive_scalar(self.start_time, "start_time", allow_zero=True))  # fmt: skip
        object.__setattr__(self, "mass_max", positive_scalar(self.mass_max, "mass_max"))
        for name in ("reach", "length_scale"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, positive_scalar(getattr(self, name), name))
        lo, hi = self.km_min, self.km_max
        if lo is not None and hi is not None and np.ndim(lo) == 0 and np.ndim(hi) == 0:
            _check_interval(np.array([float(lo)]), np.array([float(hi)]))

    def km_interval(self, robot: FlexibleJointRobot) -> tuple[np.ndarray, np.ndarray]:
        """(km_min, km_max), each (n,), checked against the nominal Km of ``robot``."""
        n, names = robot.n, robot.joint_names
        lo = 0.5 * robot.Km if self.km_min is None else per_joint(
            self.km_min, n, "km_min", positive=True, joint_names=names)  # fmt: skip
        hi = 2.0 * robot.Km if self.km_max is None else per_joint(
            self.km_max, n, "km_max", positive=True, joint_names=names)  # fmt: skip
        _check_interval(np.asarray(lo), np.asarray(hi))
        for i, (a, b, k) in enumerate(zip(lo, hi, robot.Km)):
            if not a <= k <= b:
                raise InvalidParameterError(
                    f"The nominal Km[{i}] = {k:g} N m/rad is outside the Km interval "
                    f"[{a:g}, {b:g}]; the estimate starts at the nominal, so widen the interval."
                )
        return np.array(lo, dtype=float), np.array(hi, dtype=float)


def _check_interval(lo: np.ndarray, hi: np.ndarray) -> None:
    for i, (a, b) in enumerate(zip(lo, hi)):
        if not (math.isfinite(a) and math.isfinite(b)) or a <= 0.0:
            raise InvalidParameterError(
                f"The Km interval [{a:g}, {b:g}] (joint {i}) must have finite bounds > 0 N m/rad."
            )
        if a > b:
            raise InvalidParameterError(
                f"The Km interval is inverted: km_min = {a:g} > km_max = {b:g} N m/rad (joint "
                f"{i}); give km_min < km_max."
            )
        if a == b:
            raise InvalidParameterError(
                f"The Km interval [{a:g}, {b:g}] N m/rad (joint {i}) is empty (no room to "
                "adapt); give km_min < km_max, or gamma_km = 0 to keep Km fixed."
            )


class _EstimatedRobot:
    """The model the observer and controller use, with the current estimates: the attributes
    :class:`VelocityObserver` and :class:`DynamicSurfaceController` read (n, J, B, F, Km and
    ``create_dynamics``), over a private ``pin.Model`` whose last body holds thetâ."""

    def __init__(self, robot: FlexibleJointRobot) -> None:
        self.n, self.J, self.B, self.F = robot.n, robot.J, robot.B, robot.F
        self.Km = np.array(robot.Km, dtype=float)
        self.model = pin.Model(robot.rigid.model)
        self.body = self.model.njoints - 1

    def create_dynamics(self) -> PinocchioDynamics:
        return PinocchioDynamics(self.model)  # holds the model by reference: sees thetâ

    def set(self, theta: np.ndarray, km: np.ndarray) -> None:
        self.model.inertias[self.body] = pin.Inertia.FromDynamicParameters(theta)
        self.Km[:] = km


class AdaptiveDSC:
    """The output-feedback DSC with payload and stiffness adaptation, as a real-time stepper.

    Args:
        robot: The nominal model (Pinocchio backend); the estimates start at its last body's
            inertial parameters and its Km.
        gains: Observer and controller gains (as for :class:`RealTimeDSC`).
        reference: q_d(t) with q̇_d(t).
        adaptation: :class:`AdaptationGains` (default: the defaults).
        rate: Nominal call rate [Hz] (the Euler step is 1/rate).
        observe_applied: As for :class:`RealTimeDSC`: whether the observer integrates the
            torque reported by :meth:`applied` (the actuators' one) instead of the command.

    ``step(t, q_meas, qm_meas) -> u`` as :class:`~fjrobots.control.realtime.RealTimeController`;
    :meth:`parameter_estimates` gives the current estimates.
    """

    name = "dsc-adaptive"
    uses_true_velocity = False

    def __init__(self, robot: FlexibleJointRobot, gains: Gains, reference: Reference, *,
                 adaptation: AdaptationGains | None = None, rate: float = 1000.0,
                 observe_applied: bool = True) -> None:  # fmt: skip
        if not isinstance(robot.rigid, PinocchioModel):
            raise InvalidParameterError(
                "dsc-adaptive needs a Pinocchio model (it uses Pinocchio's joint-torque "
                f"regressor); this robot's backend is {robot.backend!r}. Use backend 'pinocchio'."
            )
        check_reference_joints(robot, reference)
        a = AdaptationGains() if adaptation is None else adaptation
        if not isinstance(a, AdaptationGains):
            raise InvalidParameterError("adaptation must be a fjrobots.control.AdaptationGains.")
        self.robot, self.gains, self.reference, self.adaptation = robot, gains, reference, a
        self.n = n = robot.n
        self.dt = control_period(rate)
        self.p = 10 + n
        self.observe_applied = bool(observe_applied)
        self.est_robot = _EstimatedRobot(robot)
        self.observer = VelocityObserver(self.est_robot, gains)
        self.controller = DynamicSurfaceController(self.est_robot, gains)
        self._data = self.est_robot.model.createData()
        # a zero-gravity copy for the regressor of M(q) w (a regressor reads only kinematics)
        self._model0g = pin.Model(self.est_robot.model)
        self._model0g.gravity.linear[:] = 0.0
        self._data0g = self._model0g.createData()
        m = robot.rigid.model
        self.theta0 = m.inertias[m.njoints - 1].toDynamicParameters().copy()
        self.km_min, self.km_max = a.km_interval(robot)
        reach = a.reach
        if reach is None:
            tip = [f for f in m.frames if f.parentJoint == m.njoints - 1][-1]
            r_g = math.sqrt(
                max(np.trace(pseudo_inertia(self.theta0)[:3, :3]) / self.theta0[0], 0.0)
            )
            reach = float(np.linalg.norm(tip.placement.translation)) + r_g
        self.projection = InertialProjection(self.theta0, mass_max=a.mass_max, reach=reach,
                                             length_scale=a.length_scale)  # fmt: skip
        self._gamma = np.zeros((self.p, self.p))  # blockdiag(gamma_p Q^-1, gamma_k Km^2)
        self._gamma[:10, :10] = a.gamma_payload * self.projection.metric_inverse
        self._gamma[10:, 10:] = np.diag(a.gamma_km * np.asarray(robot.Km) ** 2)
        self.max_rate = a.max_rate if a.max_rate is not None else min(gains.D1, gains.D3)
        self._t: float | None = None

    # -- the estimates -----------------------------------------------------------------------
    @property
    def theta(self) -> np.ndarray:
        """Current estimate of the last body's 10 inertial parameters (Pinocchio order)."""
        return self._phi[:10].copy()

    @property
    def km(self) -> np.ndarray:
        """Current estimate of Km [N m/rad], (n,)."""
        return self._phi[10:].copy()

    def parameter_estimates(self) -> dict[str, np.ndarray]:
        """{"inertial": thetâ (10,), "Km": K̂m (n,)} at the last call."""
        return {"inertial": self.theta, "Km": self.km}

    def _project(self, phi: np.ndarray) -> np.ndarray:
        out = np.empty_like(phi)
        out[:10] = self.projection.project(phi[:10])
        out[10:] = np.clip(phi[10:], self.km_min, self.km_max)
        return out

    # -- state -------------------------------------------------------------------------------
    def reset(self, q_meas, qm_meas, t: float = 0.0, *, z: np.ndarray | None = None) -> None:
        """Start at ``t`` from the measured positions: estimates at the nominal, P = Gamma, the
        swapping filter at zero, the DSC filters at their virtual controls. ``z``: observer
        start (4n,), default [q_meas, 0, qm_meas, 0]."""
        n = self.n
        q = np.array(vector(q_meas, n, "q_meas"))
        qm = np.array(vector(qm_meas, n, "qm_meas"))
        self._phi = np.concatenate((self.theta0, self.robot.Km))
        self.est_robot.set(self._phi[:10], self._phi[10:])
        z = self.observer.initial_state(q, qm) if z is None else np.array(z, dtype=float)
        if z.shape != (4 * n,):
            raise InvalidParameterError(f"z has shape {z.shape}; it must be (4n,) = ({4 * n},).")
        est = self.observer.estimate(z, q, qm)
        xf = self.controller.initial_state(q, qm, est, self.reference.sample(float(t)))
        self._w = np.concatenate((z, xf))
        self._ups = np.zeros((4, n, self.p))
        self._P = self._gamma.copy()
        self._x1f = np.zeros(n)
        self._t0 = self._t = float(t)
        self._q, self._qm = q, qm
        self._law(self._t)

    def _law(self, t: float) -> None:
        n = self.n
        self._est = self.observer.estimate(self._w[: 4 * n], self._q, self._qm)
        u, self._xf_dot = self.controller.control(self._q, self._qm, self._est, self._w[4 * n :],
                                                  self.reference.sample(t))  # fmt: skip
        self._u = u  # the torque the observer integrates until applied() says otherwise

    def _rates(self, t: float):
        """(dw/dt, dUpsilon/dt, dphi/dt) at the last call's values, inputs held."""
        n, g, r = self.n, self.gains, self.est_robot
        q, qm, e = self._q, self._qm, self._est
        zdot = self.observer.derivative(self._w[: 4 * n], q, qm, self._u, e)
        a_hat = zdot[n : 2 * n] - g.l1 * g.D1 * e.q_err  # the observer's model acceleration
        model, data = r.model, self._data
        phi_l = self._link_regressor(q, qm, e, a_hat)
        Minv = pin.computeMinverse(model, data, q)
        Minv = np.triu(Minv) + np.triu(Minv, 1).T
        # (37): C(x2) x2 - C(x̂2) x̂2 ≈ 2 C(x̂2) x̃2 to first order
        Cm = pin.computeCoriolisMatrix(model, data, q, e.v_hat)
        U1, U2, U3, U4 = self._ups
        dU = np.empty_like(self._ups)
        dU[0] = U2 - g.D1 * U1
        dU[1] = -g.l1 * U2 - Minv @ (r.F[:, None] * U2 + 2.0 * Cm @ U2 + g.D2 * U1 + phi_l)
        dU[2] = U4 - g.D3 * U3
        dU[3] = -(g.l2 + (r.B / r.J)[:, None]) * U4 - g.D4 * U3
        dU[3][:, 10:] -= np.diag((qm - q) / r.J)
        dphi, dP = np.zeros(self.p), np.zeros((self.p, self.p))
        if t - self._t0 >= self.adaptation.start_time:
            # the cascade: K̂m from the motor side (no theta there), thetâ from the link side
            dphi[:10], dP[:10, :10] = self._rls(U1[:, :10], e.q_err, self._P[:10, :10])
            dphi[10:], dP[10:, 10:] = self._rls(U3[:, 10:], e.qm_err, self._P[10:, 10:])
        return np.concatenate((zdot, self._xf_dot)), dU, dphi, dP

    def _link_regressor(self, q, qm, e: ObserverEstimate, a_hat) -> np.ndarray:
        """Phi_l' (n, p): [Y_p(q, x̂2, â) + Y_M(q, l1 D1 x̃1_lp), diag(q - qm)].

        Y_M is the regressor of M(q) w (zero gravity): M - M̂ = M(theta~) acting on the
        quasi-steady acceleration error l1 D1 x̃1, with x̃1 low-passed (pole rho/5) so that it
        is exact at rest while the fast part of x̃1 is not fed back (docs/adaptive.md)."""
        g = self.gains
        Y = pin.computeJointTorqueRegressor(self.est_robot.model, self._data, q, e.v_hat, a_hat)
        Y_M = pin.computeJointTorqueRegressor(
            self._model0g, self._data0g, q, 0.0 * q, g.l1 * g.D1 * self._x1f
        )
        self._dx1f = 0.2 * self.max_rate * (e.q_err - self._x1f)
        return np.hstack((Y[:, -10:] + Y_M[:, -10:], np.diag(q - qm)))

    def _rls(self, U: np.ndarray, err: np.ndarray, P: np.ndarray):
        """Normalised least squares: (P Uᵀ err / m², -P Uᵀ U P / m²), m² = 1 + tr(U P Uᵀ)/rho."""
        PU = P @ U.T
        m2 = 1.0 + np.einsum("ij,ji->", U, PU) / self.max_rate
        return PU @ err / m2, -(PU @ PU.T) / m2

    def step(self, t: float, q_meas, qm_meas) -> np.ndarray:
        """Advance to ``t`` [s] (forward Euler, inputs held) and return u [N m] (n,)."""
        t = check_step_time(self._t, t)
        q, qm = measured_positions(self.n, q_meas, qm_meas)
        if t > self._t:
            m = max(1, math.ceil((t - self._t) / self.dt - 1e-9))
            h = (t - self._t) / m
            for i in range(m):
                if i > 0:
                    self._law(self._t)
                dw, dU, dphi, dP = self._rates(self._t)
                self._P = self._P + h * dP
                self._x1f = self._x1f + h * self._dx1f
                self._P = 0.5 * (self._P + self._P.T)
                self._w = self._w + h * dw
                self._ups = self._ups + h * dU
                self._phi = self._project(self._phi + h * dphi)
                self.est_robot.set(self._phi[:10], self._phi[10:])
                self._t += h
            self._t = t
        self._q, self._qm = q.copy(), qm.copy()
        self._law(t)
        return self._u.copy()

    def applied(self, u) -> None:
        """The torque the actuators apply from the last call on [N m], (n,): the observer
        integrates it over the next period instead of the command (if ``observe_applied``)."""
        if self._t is None:
            raise InvalidParameterError("Call reset(q_meas, qm_meas, t) before applied().")
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n,):
            raise InvalidParameterError(
                f"applied torque must have shape ({self.n},); got {u.shape}."
            )
        if self.observe_applied:
            self._u = u.copy()

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        return self._est.v_hat.copy(), self._est.vm_hat.copy()

    def internal_state(self) -> tuple[np.ndarray, np.ndarray]:
        n4 = 4 * self.n
        return self._w[:n4].copy(), self._w[n4:].copy()

    @property
    def estimate(self) -> ObserverEstimate:
        """The observer's estimate at the last call."""
        return self._est
