"""Adaptive output-feedback DSC (``dsc-adaptive``): the paper's law on on-line estimates of the
last body's 10 inertial parameters (a payload) and of the joint stiffness Km.

The derivation, and what its stability argument covers, are in ``docs/adaptive.md``. In short,
with phi = [theta (10), km (n)]:

* **Certainty equivalence.** The observer (7)-(14) and the DSC (20)-(32) run unchanged on the
  *estimated* model: Pinocchio's model with the last body's inertia set to thetâ (the observer's
  M̂, Ĉ, Ĝ in (12), the RNEA of x̄3 in (24)) and K̂m in (12), (14), x̄3 (24) and u (32).
* **Identifier (an exact linear regression of the measured positions).** The plant (1)-(6) is
  linear in phi, and at a sample t_k its velocities and accelerations are given, to O(h²), by
  central differences of the measured positions at t_{k-1}, t_k, t_{k+1} (one sample of
  delay): with q̇ ≈ δq, q̈ ≈ δ²q (and the same for qm),

      link:   Y_p(q, δq, δ²q) theta - diag(qm - q) km = -Y_o(q, δq, δ²q) theta_o - F δq
      motor:  diag(qm - q) km = ū - J δ²qm - B δqm

  Y_p, Y_o the last body's and the other bodies' columns of ``pin.computeJointTorqueRegressor``
  (theta_o known), ū the held torque averaged with the weights of the second difference. No
  observer state enters: the regression is exact up to the differencing error, whatever the
  estimates. Both sides are low-passed row by row (the same filter on W and y keeps W phi = y),
  and a recursive least-squares update with prior P(0) = Gamma follows at every sample
  (the least-squares estimate itself is not projected; next item)::

      S = I + W P Wᵀ,  K = P Wᵀ S⁻¹,  phî_ls ← phî_ls + K (y - W phî_ls),
      P ← (I - K W) P

* **Consistency in the information metric.** The least-squares estimate is not projected
  itself: directions the motion does not excite (on a planar arm, I_yy and I_zz) keep their
  prior coupling and can make it inconsistent. The applied estimate is the point of the
  consistent set nearest to phî_ls in the metric P⁻¹ (a few warm-started ADMM iterations per
  sample, each through the exact pseudo-inertia projection), so the projection moves what the
  data leave free and keeps what they fix; the pseudo-inertia-nearest point instead moved the
  identified mass by 6 % (paper's arm, 2 kg). Low-passed (``estimate_bandwidth``) it drives
  the observer and the law. thetâ stays in a compact set of physically consistent parameters
  (:class:`~fjrobots.control.inertial.InertialProjection`), each K̂m_i in [km_min_i, km_max_i].

The stepper advances the observer and the DSC filters over each period with the measurement
and the applied torque held, as :class:`~fjrobots.control.realtime.RealTimeDSC` does:
``"semi-implicit"`` (default: forward Euler with the observer's link friction taken at the end
of the step, through the estimated model's M̂(q),
:class:`~fjrobots.control.stepper.SampledStep`) or ``"euler"``; the two differ only where F is
not zero (the checks, the substeps and ``applied`` come from
:class:`~fjrobots.control.stepper.SampledController`). Then it updates the estimates with the
new sample.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fjrobots._validation import ArrayLike, per_joint, positive_scalar
from fjrobots.control.controller import DynamicSurfaceController
from fjrobots.control.gains import Gains
from fjrobots.control.inertial import InertialProjection, pseudo_inertia
from fjrobots.control.observer import ObserverEstimate, VelocityObserver
from fjrobots.control.registry import register_controller
from fjrobots.control.stepper import SampledController, sampled_step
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
        gamma_payload: Prior covariance of the inertial parameters, >= 0 (0: no payload
            adaptation) [1/(N m)²]: P(0) = gamma_payload · (1 kg)² Q⁻¹, Q the Frobenius
            metric of the scaled pseudo-inertia; the residual of one sample's regression counts with
            unit weight in N m, so gamma_payload = (prior spread [kg] / residual [N m])². Default
            1e4: a payload of the order of 1 kg, a residual of the order of 0.01 N m.
        gamma_km: Prior covariance of the stiffness, >= 0 (0: Km fixed) [1/(N m)²]:
            P(0) = gamma_km · diag(Km_nominal²); default 1e4 (a spread of the order of the
            nominal, a residual of the order of 0.01 N m).
        filter_bandwidth: Pole [1/s] of the first-order low-pass applied to each regression
            row and its right-hand side, > 0: it does not bias the regression (the same filter
            on both sides of W phi = y), and it averages measurement noise out of the
            differenced positions. Noise in a sample enters both W (the stretch qm - q) and y
            (its second difference); after the filter their correlation, hence the bias of
            least squares, grows like the square of the filter's pole times the sample
            period. Default 1/s: the lowest pole that keeps the noiseless error unchanged
            (``benchmarks/README.md``, ``adaptive.py``).
        estimate_bandwidth: Pole [1/s] of the first-order low-pass from the consistent
            identified estimate to the one the observer and the law use, > 0: smooths the
            estimate's first jumps (a convex combination: it stays consistent).
        start_time: The update starts this long after ``reset`` [s], >= 0: the first samples
            carry the start-up torque spike, whose differences are the least accurate.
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

    gamma_payload: float = 1e4
    gamma_km: float = 1e4
    filter_bandwidth: float = 1.0
    estimate_bandwidth: float = 20.0
    start_time: float = 0.2
    km_min: ArrayLike | None = None
    km_max: ArrayLike | None = None
    mass_max: float = 10.0
    reach: float | None = None
    length_scale: float | None = None

    def __post_init__(self) -> None:
        for name in ("gamma_payload", "gamma_km"):
            object.__setattr__(self, name, _nonnegative(getattr(self, name), name))
        for name in ("filter_bandwidth", "estimate_bandwidth"):
            object.__setattr__(self, name, positive_scalar(getattr(self, name), name))
        start = positive_scalar(self.start_time, "start_time", allow_zero=True)
        object.__setattr__(self, "start_time", start)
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
    :class:`VelocityObserver` and :class:`DynamicSurfaceController` read (n, joint_names, J,
    B, F, Km and ``create_dynamics``), over a private ``pin.Model`` whose last body holds thetâ."""

    def __init__(self, robot: FlexibleJointRobot) -> None:
        self.n, self.J, self.B, self.F = robot.n, robot.J, robot.B, robot.F
        self.joint_names = robot.joint_names
        self.Km = np.array(robot.Km, dtype=float)
        self.model = pin.Model(robot.rigid.model)
        self.body = self.model.njoints - 1

    def create_dynamics(self) -> PinocchioDynamics:
        return PinocchioDynamics(self.model)  # holds the model by reference: sees thetâ

    def set(self, theta: np.ndarray, km: np.ndarray) -> None:
        self.model.inertias[self.body] = pin.Inertia.FromDynamicParameters(theta)
        self.Km[:] = km


def central_differences(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ẏ, ÿ) at t[1] from three samples ``y`` (3, n) at times ``t`` (3,) (any spacing):
    the derivatives of the parabola through them, exact for a parabola, O(h²) for a smooth
    signal on an even grid. ÿ is the second divided difference, the average of the true ÿ
    with the hat weights of :func:`hat_weights`."""
    h1, h2 = t[1] - t[0], t[2] - t[1]
    y0, y1, y2 = y
    v = (-h2 / (h1 * (h1 + h2))) * y0 + ((h2 - h1) / (h1 * h2)) * y1 + (h1 / (h2 * (h1 + h2))) * y2
    a = 2.0 * (y0 / (h1 * (h1 + h2)) - y1 / (h1 * h2) + y2 / (h2 * (h1 + h2)))
    return v, a


def hat_weights(t: np.ndarray) -> tuple[float, float]:
    """The weights (w0, w1) of [t0, t1] and [t1, t2] in the second divided difference: a
    signal held at u0 then u1 enters it as w0 u0 + w1 u1 (the hat's areas, summing to 1)."""
    h1, h2 = t[1] - t[0], t[2] - t[1]
    return h1 / (h1 + h2), h2 / (h1 + h2)


class _Regression:
    """The plant's equations as a linear regression W phi = y (2n rows: link, then motor), at
    the middle of the last three measurements, low-passed row by row (docs/adaptive.md)."""

    def __init__(self, robot: FlexibleJointRobot, bandwidth: float) -> None:
        m = robot.rigid.model
        self.model, self.data = m, m.createData()
        self.theta_other = np.concatenate(
            [m.inertias[i].toDynamicParameters() for i in range(1, m.njoints - 1)]
        )
        self.robot, self.n, self.bandwidth = robot, robot.n, bandwidth
        self.W = np.zeros((2 * robot.n, 10 + robot.n))
        self.y = np.zeros(2 * robot.n)

    def rows(self, t, q, qm, u_held) -> tuple[np.ndarray, np.ndarray]:
        """(W (2n, p), y (2n,)) at t[1] from positions ``q``, ``qm`` (3, n) at ``t`` (3,) and the
        torques ``u_held`` (2, n) held over [t0, t1) and [t1, t2)."""
        n, r = self.n, self.robot
        v, a = central_differences(t, q)
        vm, am = central_differences(t, qm)
        w0, w1 = hat_weights(t)
        Y = pin.computeJointTorqueRegressor(self.model, self.data, q[1], v, a)
        stretch = np.diag(qm[1] - q[1])
        W = np.zeros((2 * n, 10 + n))
        W[:n, :10], W[:n, 10:], W[n:, 10:] = Y[:, -10:], -stretch, stretch
        y = np.concatenate((-Y[:, :-10] @ self.theta_other - r.F * v,
                            w0 * u_held[0] + w1 * u_held[1] - r.J * am - r.B * vm))  # fmt: skip
        return W, y

    def update(self, t, q, qm, u_held) -> tuple[np.ndarray, np.ndarray]:
        """Low-pass the new rows into the filtered regression (step t[2] - t[1]) and return it."""
        W, y = self.rows(t, q, qm, u_held)
        alpha = -math.expm1(-self.bandwidth * (t[2] - t[1]))
        self.W += alpha * (W - self.W)
        self.y += alpha * (y - self.y)
        return self.W, self.y


def least_squares_step(phi, P, W, y) -> tuple[np.ndarray, np.ndarray]:
    """One recursive least-squares step on W phi = y (unit residual weight): the new (phi, P),
    P updated in Joseph form (stays symmetric positive semidefinite)."""
    PW = P @ W.T
    S = W @ PW + np.eye(W.shape[0])
    K = np.linalg.solve(S, PW.T).T
    IKW = np.eye(P.shape[0]) - K @ W
    return phi + K @ (y - W @ phi), IKW @ P @ IKW.T + K @ K.T


@register_controller(
    "dsc-adaptive", checked=True, slow=True, options=("adaptation",),  # checked: at its nominal
    summary="the DSC with on-line payload (last body) and joint-stiffness estimates")
class AdaptiveDSC(SampledController):
    """The output-feedback DSC with payload and stiffness adaptation, as a real-time stepper.

    Args:
        robot: The nominal model (Pinocchio backend); the estimates start at its last body's
            inertial parameters and its Km.
        gains: Observer and controller gains (as for :class:`RealTimeDSC`).
        reference: q_d(t) with q̇_d(t).
        adaptation: :class:`AdaptationGains` (default: the defaults).
        rate: Nominal call rate [Hz] (the step is 1/rate).
        observe_applied: As for :class:`RealTimeDSC`: whether the observer integrates the
            torque reported by :meth:`applied` (the actuators' one) instead of the command.
        discretisation: ``"semi-implicit"`` (default) or ``"euler"``, as for
            :class:`~fjrobots.control.realtime.RealTimeDSC` (module docstring).
        substeps: Steps of the observer and filters per period, >= 1 (the estimates are
            updated once per call).

    ``step(t, q_meas, qm_meas) -> u`` as :class:`~fjrobots.control.realtime.RealTimeController`;
    :meth:`parameter_estimates` gives the current estimates.
    """

    def __init__(self, robot: FlexibleJointRobot, gains: Gains, reference: Reference, *,
                 adaptation: AdaptationGains | None = None, rate: float = 1000.0,
                 observe_applied: bool = True, discretisation: str = "semi-implicit",
                 substeps: int = 1) -> None:  # fmt: skip
        if getattr(robot.rigid, "has_mimic", False):
            raise InvalidParameterError(
                "dsc-adaptive takes no mimic joint (Pinocchio's joint-torque regressor does "
                "not): lock the mimic joint's leader (--lock LEADER=VALUE) or choose another "
                "controller.")  # fmt: skip
        if not isinstance(robot.rigid, PinocchioModel):
            raise InvalidParameterError(
                "dsc-adaptive needs a Pinocchio model (it uses Pinocchio's joint-torque "
                f"regressor); this robot's backend is {robot.backend!r}. Use backend 'pinocchio'."
            )
        super().__init__(robot, reference, rate=rate, discretisation=discretisation,
                         substeps=substeps, observe_applied=observe_applied)  # fmt: skip
        a = AdaptationGains() if adaptation is None else adaptation
        if not isinstance(a, AdaptationGains):
            raise InvalidParameterError("adaptation must be a fjrobots.control.AdaptationGains.")
        self.gains, self.adaptation, self.p = gains, a, 10 + self.n
        self.est_robot = _EstimatedRobot(robot)
        # the observer's step takes M̂(q) of the estimated model (it sees the estimates)
        self._sampled = sampled_step(self.est_robot, self.discretisation)
        self.observer = VelocityObserver(self.est_robot, gains)
        self.controller = DynamicSurfaceController(self.est_robot, gains)
        m = robot.rigid.model
        self.theta0 = m.inertias[m.njoints - 1].toDynamicParameters().copy()
        self.km_min, self.km_max = a.km_interval(robot)
        self.projection = InertialProjection(self.theta0, mass_max=a.mass_max,
                                             reach=self._reach(a.reach),
                                             length_scale=a.length_scale)  # fmt: skip
        self._metrics()
        self.regression = _Regression(robot, a.filter_bandwidth)

    def _reach(self, reach: float | None) -> float:
        """How far the payload may sit [m]: given, or the tool frame's distance from the last
        joint plus the nominal body's radius of gyration."""
        if reach is not None:
            return reach
        m = self.robot.rigid.model
        tip = [f for f in m.frames if f.parentJoint == m.njoints - 1][-1]
        r_g = math.sqrt(max(np.trace(pseudo_inertia(self.theta0)[:3, :3]) / self.theta0[0], 0.0))
        return float(np.linalg.norm(tip.placement.translation)) + r_g

    def _metrics(self) -> None:
        """The prior covariance Gamma, the projection's metric G and its active part."""
        a, n, Km = self.adaptation, self.n, np.asarray(self.robot.Km, dtype=float)
        self._gamma = np.zeros((self.p, self.p))  # blockdiag(gamma_p Q^-1, gamma_k Km^2)
        self._gamma[:10, :10] = a.gamma_payload * self.projection.metric_inverse
        self._gamma[10:, 10:] = np.diag(a.gamma_km * Km**2)
        # G: the metric the projection is nearest in (Q for theta, any diagonal for the box)
        self._G = np.zeros((self.p, self.p))
        self._G[:10, :10] = self.projection.metric
        self._G[10:, 10:] = np.diag(1.0 / Km**2)
        self._active = act = np.concatenate((np.full(10, a.gamma_payload > 0.0),
                                             np.full(n, a.gamma_km > 0.0)))  # fmt: skip
        self._G_act = self._G[np.ix_(act, act)]
        ev, V = np.linalg.eigh(self._G_act) if act.any() else (np.ones(0), np.zeros((0, 0)))
        self._G_act_inv_sqrt = (V / np.sqrt(ev)) @ V.T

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
    def _start(self, t: float, q, qm, *, z: np.ndarray | None = None) -> None:
        """``reset(q_meas, qm_meas, t, *, z=None)``: start at ``t`` from the measured positions:
        estimates at the nominal, P = Gamma, the filtered regression at zero, the DSC filters
        at their virtual controls. ``z``: observer start (4n,), default [q_meas, 0, qm_meas, 0]."""
        n = self.n
        self._phi = np.concatenate((self.theta0, self.robot.Km))
        self._phi_ls = self._phi.copy()  # the least-squares estimate (not projected)
        self._phi_c = self._phi.copy()  # its consistent counterpart (information metric)
        self._admm_w, self._admm_rho = np.zeros(int(self._active.sum())), 0.0
        self.est_robot.set(self._phi[:10], self._phi[10:])
        z = self.observer.initial_state(q, qm) if z is None else np.array(z, dtype=float)
        if z.shape != (4 * n,):
            raise InvalidParameterError(f"z has shape {z.shape}; it must be (4n,) = ({4 * n},).")
        est = self.observer.estimate(z, q, qm)
        xf = self.controller.initial_state(q, qm, est, self.reference.sample(t))
        self._w = np.concatenate((z, xf))
        self._P = self._gamma.copy()
        self._R = self._information()
        self.regression = _Regression(self.robot, self.adaptation.filter_bandwidth)
        self._t0 = t
        self._q, self._qm = q, qm
        self._samples = deque([(t, q, qm)], maxlen=3)  # (t, q, qm) of the last samples
        self._torques: deque = deque(maxlen=2)  # the torques held since the sample before
        self._law(t)
        self._u_held = self._u.copy()

    def _information(self) -> np.ndarray:
        """The information matrix P^-1 on the adapted parameters at the start: Gamma^-1."""
        act, a, n = self._active, self.adaptation, self.n
        R = np.zeros((self.p, self.p))
        gam = np.where(act, np.concatenate((np.full(10, a.gamma_payload),
                                            np.full(n, a.gamma_km))), 1.0)  # fmt: skip
        R[np.ix_(act, act)] = (self._G / np.sqrt(np.outer(gam, gam)))[np.ix_(act, act)]
        return R

    def _law(self, t: float) -> None:
        n = self.n
        self._est = self.observer.estimate(self._w[: 4 * n], self._q, self._qm)
        u, self._xf_dot = self.controller.control(self._q, self._qm, self._est, self._w[4 * n :],
                                                  self.reference.sample(t))  # fmt: skip
        self._u = u  # the torque the observer integrates until applied() says otherwise

    def _rates(self) -> np.ndarray:
        """dw/dt (observer, DSC filters) at the last call's values, inputs held."""
        n = self.n
        zdot = self.observer.derivative(self._w[: 4 * n], self._q, self._qm, self._u, self._est)
        return np.concatenate((zdot, self._xf_dot))

    def _identify(self, t: float, q: np.ndarray, qm: np.ndarray) -> None:
        """Take the sample (t, q, qm): a new regression row at the previous sample, then (after
        ``start_time``) one least-squares step, projected (module docstring)."""
        self._samples.append((t, q, qm))
        self._torques.append(self._u_held)
        if len(self._samples) < 3:
            return
        ts = np.array([s[0] for s in self._samples])
        W, y = self.regression.update(ts, np.array([s[1] for s in self._samples]),
                                      np.array([s[2] for s in self._samples]),
                                      np.array(self._torques))  # fmt: skip
        if t - self._t0 < self.adaptation.start_time:
            return
        self._phi_ls, self._P = least_squares_step(self._phi_ls, self._P, W, y)
        self._P = 0.5 * (self._P + self._P.T)
        act = self._active
        self._R[np.ix_(act, act)] += (W.T @ W)[np.ix_(act, act)]
        self._phi_c = self._consistent()
        # the applied estimate: a low-pass of the consistent one; a convex combination of two
        # points of the convex set, so it stays consistent
        alpha = -math.expm1(-self.adaptation.estimate_bandwidth * (ts[2] - ts[1]))
        self._phi = self._phi + alpha * (self._phi_c - self._phi)
        self.est_robot.set(self._phi[:10], self._phi[10:])

    def _consistent(self, iterations: int = 3) -> np.ndarray:
        """The consistent estimate: a few ADMM iterations, warm-started from the last sample's,
        towards the point of the consistent set nearest to the least-squares estimate in the
        information metric R = P⁻¹::

            argmin ½ (phi - phî_ls)ᵀ R (phi - phî_ls)  over phi in K x [km_min, km_max]

        (splitting phi = z: x ← (R + ρG)⁻¹ (R phî_ls + ρ G (z - w)), z ← Proj(x + w),
        w ← w + x - z, with the projection nearest in G, the pseudo-inertia's Frobenius metric,
        and ρ the geometric mean of the extreme eigenvalues of G⁻¹R). Unlike the G-nearest
        point of phî_ls, it moves the parameters the data fix the least (on the paper's planar
        arm: I_yy, I_zz) and keeps the identified ones (mass, first moments, I_xx) where the
        data put them. Returns z, which is in the set."""
        act = self._active
        if not act.any():
            return self._phi_c
        R, G, Gh = self._R[np.ix_(act, act)], self._G_act, self._G_act_inv_sqrt
        lam = np.linalg.eigvalsh(Gh @ R @ Gh)
        rho = math.sqrt(max(lam[0], 1e-12 * lam[-1]) * lam[-1])
        w = self._admm_w * (self._admm_rho / rho if self._admm_rho else 0.0)  # scaled dual
        z = self._phi_c.copy()
        A = R + rho * G
        b0 = R @ self._phi_ls[act]
        for _ in range(iterations):
            x = np.linalg.solve(A, b0 + rho * G @ (z[act] - w))
            v = z.copy()
            v[act] = x + w
            z = self._project(v)
            w = w + x - z[act]
        self._admm_w, self._admm_rho = w, rho
        return z

    def _substep(self, t: float, h: float, i: int) -> None:
        if i > 0:  # the law again at the held inputs
            self._law(t)
        self._w = self._w + self._sampled.increment(self._q, h, self._rates())

    def _evaluate(self, t: float, q: np.ndarray, qm: np.ndarray) -> np.ndarray:
        """Take the new sample into the estimates (if time moved on), then the law at it."""
        if t > self._samples[-1][0]:
            self._identify(t, q.copy(), qm.copy())
        self._q, self._qm = q, qm
        self._law(t)
        self._u_held = self._u.copy()
        return self._u.copy()

    def _hold(self, u: np.ndarray) -> None:
        """The applied torque: what the identifier's motor equation sees; the observer
        integrates it too if ``observe_applied``."""
        self._u_held = u.copy()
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
