"""Adaptive output-feedback DSC (``dsc-adaptive``): the paper's law on on-line estimates of every
link's 10 inertial parameters, the link friction and the joint stiffness Km.

The derivation, and what it proves, are in ``docs/adaptive.md``. In short:

* **Certainty equivalence, on the compiled path of ``dsc``.** The law is
  :class:`~fjrobots.control.realtime.RealTimeDSC`'s fast path (built from the one description
  in :mod:`fjrobots.control.law`) with its rigid-body terms taken on the *estimated* model (the
  observer's ``aba`` and the law's ``rnea`` on a Pinocchio model holding thetâ, plus the
  estimated link friction beyond the nominal) and its compiled maps at K̂m: every coefficient
  of the law is a + b k + c / k in the joint's Km (found from the law itself at three values of
  Km, checked at a fourth, :class:`KmDependence`). Told a torque limit, it is
  :class:`~fjrobots.control.antiwindup.AntiWindupDSC`'s stepper: the law's anti-windup ξ terms
  on the estimated model.
* **Identifier: filtered regressions of the plant, no acceleration differenced.** The motor
  equation at each sample, J δ²qm + B δqm + Km (qm - q) = ū (exact to O(h²) with the torque
  held, δ²qm being the hat-weighted mean of q̈m), and the sum of the link and motor equations
  in momentum form, d/dt[M(q) q̇] + (C q̇ + g - Ṁ q̇) + F q̇ = ū - J δ²qm - B δqm, through
  ``pin.computeJointTorqueRegressor`` (:class:`Regression`); both sides of each go through
  the filter H = λ² / (s + λ)² (``filter_bandwidth``), which keeps them and low-passes the
  noise of the positions out of every term. Least squares with a forgetting factor
  (``forgetting``), a prior on the nominal and a reset rule for a payload picked up during
  the run; the physically consistent estimate is the information-metric nearest point of the
  consistent set (ADMM, warm-started, one iteration per row, its linear system refactored
  every ``REFRESH`` rows) (:class:`Identifier`). Compiled (:mod:`fjrobots.control.kernels`)
  and spread over two periods.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg

from fjrobots._validation import ArrayLike, per_joint, positive_scalar
from fjrobots.control.antiwindup import AntiWindupDSC
from fjrobots.control.gains import Gains
from fjrobots.control.inertial import InertialProjection, pseudo_inertia
from fjrobots.control.law import DEFAULT_AW_RATIO, compensation_gains
from fjrobots.control.realtime import RealTimeDSC, fast_path_program, program_maps
from fjrobots.control.registry import register_controller, resolve_torque_limit
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.model.rigid_body import PinocchioModel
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
        gamma_payload: Prior covariance of the links' parameters, >= 0 (0: the links and their
            friction fixed at the nominal) [1/(N m)²]: for each body P(0) = gamma_payload ·
            (1 kg)² Q⁻¹, Q the Frobenius metric of its scaled pseudo-inertia, and
            gamma_payload · (1 N m s/rad)² for each link friction; a residual counts with unit
            weight in N m. Default 1e4 (a spread of the order of 1 kg against residuals of the
            order of 0.01 N m).
        gamma_km: Prior covariance of the stiffness, >= 0 (0: Km fixed) [1/(N m)²]:
            P(0) = gamma_km · diag(Km_nominal²); default 1e4.
        filter_bandwidth: λ [1/s] of the filter λ² / (s + λ)² applied to both sides of the
            regressions, > 0: it does not bias them (the same linear filter on both sides of
            an equation linear in the parameters), and it low-passes the measurement noise
            out of every signal of the regression (no difference of order two is taken).
        forgetting: Time constant [s] of the least squares' forgetting factor
            exp(-h / forgetting), > 0: the data of ``forgetting`` seconds ago count e⁻¹ as much,
            so that a payload picked up during the run is learned in a few times it. The
            prior is not forgotten.
        estimate_bandwidth: Pole [1/s] of the first-order low-pass from the consistent
            identified estimate to the one the observer and the law use, > 0 (a convex
            combination: it stays consistent); its gain is scaled by the fraction of the
            forgetting window the identifier's rows fill, so that the first estimates move
            the law slowly.
        start_time: The identifier's filters start this long after ``reset`` [s], >= 0 (the
            first samples carry the start-up transient), and its least squares
            10 / filter_bandwidth later (the filters' own start).
        km_min, km_max: The interval each K̂m_i is kept in [N m/rad], scalar or (n,), with
            0 < km_min < km_max; default 0.5 and 2 times the nominal Km. The nominal must lie
            inside.
        mass_max: The largest mass [kg] each body's consistent set adds to the nominal body
            (a payload), > 0.
        reach: How far from the last joint's frame the payload may sit [m], > 0; default the
            distance of the last frame on the last joint (the tool frame) plus the nominal
            body's radius of gyration (each other body: its farthest child joint or frame).
        length_scale: L [m] of the last body's scaled pseudo-inertia; default its radius of
            gyration (:class:`~fjrobots.control.inertial.InertialProjection`).
    """

    gamma_payload: float = 1e4
    gamma_km: float = 1e4
    filter_bandwidth: float = 10.0
    forgetting: float = 1.0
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
        for name in ("filter_bandwidth", "forgetting", "estimate_bandwidth"):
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



#: Rows between two refreshes of the identifier's linear system and of the estimates the
#: law uses (the rest of the work is done at every row).
REFRESH = 10
#: The least squares take the filtered rows from SETTLE / filter_bandwidth after the filters
#: start (on their inputs at ``start_time``): their start's error has decayed to
#: (1 + SETTLE) e^-SETTLE (5e-4) of itself.
SETTLE = 10.0
#: The reset rule (Identifier._changed): armed once the links' filtered regression is
#: explained to within ARM (relative residual), it drops the links' data when the residual
#: exceeds TRIP times its running mean and TRIP_MIN.
ARM, TRIP, TRIP_MIN = 0.02, 20.0, 0.005
#: ADMM iterations per row towards the consistent estimate.
ADMM_ITERATIONS = 1


def filter_coefficients(lam: float, h: float) -> np.ndarray:
    """The sample of λ² / (s + λ)² over a step h for :func:`~fjrobots.control.kernels.id_filter`,
    exact for an input linear over the step. State (x1, x2) = (H u, s H u)."""
    A = np.array([[0.0, 1.0], [-lam * lam, -2.0 * lam]])
    M = np.zeros((4, 4))
    M[:2, :2], M[:2, 2], M[2, 3] = A, (0.0, lam * lam), 1.0
    E = scipy.linalg.expm(M * h)  # [x; u; u'] over the step: Φ, Γ0 (on u), Γ1 (on u')
    phi, g0, g1 = E[:2, :2], E[:2, 2], E[:2, 3]
    # u(t) = u_prev + (t - t_k) (u_new - u_prev) / h
    return np.concatenate((phi.ravel(), g0 - g1 / h, g1 / h))


class Regression:
    """The plant's equations, filtered by H = λ²/(s + λ)², at the middle t_k of the last three
    samples (docs/adaptive.md):

        links:  W theta_f = b,  W = [sH[Y_p] + H[Y_0 - Y_Ṁ], H[diag q̇]]  (n rows)
        motors: diag(a) km = b,  a = H[qm - q]
        b = H[ū] - J H[δ²qm] - B H[δqm]

    theta_f = [every body's 10 parameters, the link friction (n)], Y_p theta = M(q) q̇,
    Y_0 theta = C(q, q̇) q̇ + g(q), Y_Ṁ theta = Ṁ q̇ (``pin.computeJointTorqueRegressor``), q̇
    the central difference; δqm, δ²qm the central differences of qm and ū the torques held
    over [t_k-1, t_k+1] weighted as the second difference weighs them: the motor equation
    J δ²qm + B δqm + Km (qm - q) = ū holds at each sample to O(h²) even where the torque
    steps at every sample (δ²qm is exactly the hat-weighted mean of q̈m). Every input is
    filtered alike (first-order hold, exact for λ²/(s + λ)²), so each equation holds
    filtered. The motor bank takes every sample (the noise of qm in a and in δ²qm then
    cancels to O(λ³ h) in least squares: docs/adaptive.md); the link bank, whose inputs are
    smooth, may take fewer (:meth:`links`), and none if ``links`` is False."""

    def __init__(self, robot: FlexibleJointRobot, lam: float, links: bool = True) -> None:
        m = robot.rigid.model
        self.model, self.data = m, m.createData()
        self.still = pin.Model(m)  # no gravity: its regressor at (q, 0, v) is that of M(q) v
        self.still.gravity = pin.Motion.Zero()
        self.still_data = self.still.createData()
        self.n, self.nb, self.lam, self.links_on = robot.n, m.njoints - 1, lam, links
        self.J, self.B = np.asarray(robot.J, float), np.asarray(robot.B, float)
        n, cols = self.n, 10 * self.nb if links else 0
        # the link bank [Y_p, Y_0 - Y_Ṁ, q̇] and the motor bank [qm - q, δqm, δ²qm, ū]
        self.link = [np.zeros(2 * n * cols + n) for _ in range(4)]  # x1, x2, prev, new
        self.motor = [np.zeros(4 * n) for _ in range(4)]
        self.W = np.zeros((n, cols + n if links else n))
        self.a, self.b = np.zeros(n), np.zeros(n)
        #: the first column of each row of W that is not always zero (the bodies before a
        #: joint do not move its torque)
        self.first = _first_columns(m) if links else np.zeros(n, dtype=np.int64)
        self.t_last = {"link": None, "motor": None}  # each bank's last time (None: not started)
        self._c: dict[int, np.ndarray] = {}
        self.zero, self.v = np.zeros(n), np.zeros(n)

    @property
    def started(self) -> bool:
        return self.t_last["motor"] is not None

    def restart(self) -> None:
        """Both banks start again on their next inputs."""
        self.t_last = {"link": None, "motor": None}

    def _filter(self, bank: str, t: float, kernels) -> None:
        x1, x2, prev, new = getattr(self, bank)
        last, self.t_last[bank] = self.t_last[bank], t
        if last is None:  # at rest on the inputs: x1 = H u = u, x2 = s H u = 0
            prev[:] = x1[:] = new
            x2[:] = 0.0
            return
        h = float(t - last)
        key = int(h * 1e9 + 0.5)  # [ns]: the grid's rounding aside
        if key not in self._c:
            self._c[key] = filter_coefficients(self.lam, h)
        kernels.id_filter(x1, x2, prev, new, self._c[key])

    def motors(self, t, q, qm, u0, u1, kernels) -> None:
        """The motor bank to t[1] from the samples t (3,), q, qm (3, n) and the torques u0, u1
        held over [t0, t1), [t1, t2)."""
        kernels.id_motor_inputs(self.motor[3], q, qm, u0, u1, t[1] - t[0], t[2] - t[1])
        self._filter("motor", t[1], kernels)

    def links(self, t, q, kernels) -> None:
        """The link bank to t[1] from the samples t (3,), q (3, n) (three regressors)."""
        h1, h2 = t[1] - t[0], t[2] - t[1]
        v = self.v
        kernels.id_velocity(q, h1, h2, v)
        if self.links_on:
            still, sd, z = self.still, self.still_data, self.zero
            shape = (self.n, 10 * self.nb)  # (one joint: Pinocchio gives a vector)
            ap = pin.computeJointTorqueRegressor(still, sd, q[2], z, v).reshape(shape)
            am = pin.computeJointTorqueRegressor(still, sd, q[0], z, v).reshape(shape)
            y0 = pin.computeJointTorqueRegressor(self.model, self.data, q[1], v, z).reshape(shape)
            kernels.id_link_inputs(self.link[3], am, ap, y0, v, h1, h2)
        self._filter("link", t[1], kernels)

    def rows(self, kernels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(W (n, 10 nb + n), a (n,), b (n,)) of the filtered regressions (class docstring),
        both banks at the same time."""
        kernels.id_rows(self.link[0], self.link[1], self.motor[0], self.J, self.B, self.W,
                        self.a, self.b)  # fmt: skip
        return self.W, self.a, self.b


def _first_columns(model) -> np.ndarray:
    """The first column of each row of the joint-torque regressor that is not zero at random
    states (n,), ints."""
    data, rng = model.createData(), np.random.default_rng(0)
    Y = sum(np.abs(pin.computeJointTorqueRegressor(model, data, pin.randomConfiguration(model),
                                                   *rng.normal(size=(2, model.nv))))
            for _ in range(5)).reshape(model.nv, -1)  # fmt: skip
    return np.array([int(np.flatnonzero(row)[0]) if row.any() else Y.shape[1] for row in Y],
                    dtype=np.int64)  # fmt: skip


def _body_reach(model, j: int, theta: np.ndarray) -> float:
    """How far from body j's frame a payload may sit: its farthest child joint or frame plus
    its radius of gyration [m]."""
    pts = [model.jointPlacements[i].translation for i in range(1, model.njoints)
           if model.parents[i] == j]  # fmt: skip
    pts += [f.placement.translation for f in model.frames if f.parentJoint == j]
    r_g = math.sqrt(max(np.trace(pseudo_inertia(theta)[:3, :3]) / max(theta[0], 1e-12), 0.0))
    return max((float(np.linalg.norm(p)) for p in pts), default=0.0) + r_g


class ConsistentSet:
    """The set the links' estimate is kept in: each body's 10 parameters in its
    :class:`~fjrobots.control.inertial.InertialProjection` set (a body whose nominal is not
    consistent is held at it), each link friction >= 0; its metric G (each body's Q, then 1
    per friction) and the compiled projection's data."""

    def __init__(self, robot: FlexibleJointRobot, a: AdaptationGains) -> None:
        m = robot.rigid.model
        nb, n = m.njoints - 1, robot.n
        self.theta0 = np.concatenate([m.inertias[j].toDynamicParameters()
                                      for j in range(1, nb + 1)])  # fmt: skip
        self.p = 10 * nb + n
        self.G = np.eye(self.p)
        self.scale, self.eps, self.total = np.ones((nb, 4)), np.zeros(nb), -np.ones(nb)
        self.held = np.zeros(nb, dtype=bool)
        for j in range(nb):
            th = self.theta0[10 * j : 10 * j + 10]
            last = j == nb - 1
            reach = a.reach if (last and a.reach is not None) else _body_reach(m, j + 1, th)
            try:
                pr = InertialProjection(th, mass_max=a.mass_max, reach=reach,
                                        length_scale=a.length_scale if last else None)  # fmt: skip
            except InvalidParameterError:
                self.held[j] = True  # e.g. a massless body: it keeps its nominal parameters
                continue
            self.G[10 * j : 10 * j + 10, 10 * j : 10 * j + 10] = pr.metric
            self.scale[j] = pr.scale
            self.eps[j], self.total[j] = pr.eps, pr.trace_max
        self.lo = np.zeros(n)
        self.hi = np.full(n, np.inf)


class Identifier:
    """The estimates from the filtered regressions (:class:`Regression`, docs/adaptive.md):

    * links: theta_f minimises ½ (theta_f - theta_f0)ᵀ R0 (theta_f - theta_f0)
      + ½ Σ_k μ^(N-k) |W_k theta_f - b_k|² over the consistent set (:class:`ConsistentSet`):
      the information R = Σ μ^(N-k) W_kᵀ W_k and r = Σ μ^(N-k) W_kᵀ b_k at every sample, then
      ADMM iterations on the last refreshed system (R0 + R + ρG) x = R0 theta_f0 + r + ...;
    * each Km_i: the same scalar least squares on its motor row, clipped into its interval
      (the exact constrained minimiser in one dimension).
    """

    def __init__(self, robot: FlexibleJointRobot, a: AdaptationGains) -> None:
        from fjrobots.control import kernels  # numba: imported on first use

        self.K, self.robot, self.a = kernels, robot, a
        self.links, self.kms = a.gamma_payload > 0.0, a.gamma_km > 0.0
        self.set = cs = ConsistentSet(robot, a)
        n = robot.n
        self.phi0 = np.concatenate((cs.theta0, np.broadcast_to(robot.F, (n,))))
        R0 = cs.G / max(a.gamma_payload, 1e-300)  # P(0) = gamma Q^-1, gamma per friction
        for j in np.flatnonzero(cs.held):
            R0[10 * j : 10 * j + 10, 10 * j : 10 * j + 10] = 1e12 * np.eye(10)
        self.R0, self.c0 = R0, R0 @ self.phi0
        self.km0 = np.asarray(robot.Km, dtype=float)
        self.rk0 = 1.0 / (max(a.gamma_km, 1e-300) * self.km0**2)
        self.km_lo, self.km_hi = a.km_interval(robot)

    def reset(self) -> None:
        """Estimates at the nominal, no data, the filters restarted."""
        n, p = self.robot.n, self.set.p
        self.regression = Regression(self.robot, self.a.filter_bandwidth, links=self.links)
        self.R, self.r, self.c = np.zeros((p, p)), np.zeros(p), self.c0.copy()
        self.Rk, self.rk = np.zeros(n), np.zeros(n)
        self.z, self.w, self.L, self.rho = self.phi0.copy(), np.zeros(p), np.zeros((p, p)), 0.0
        self.km = self.km0.copy()
        self.count, self.resets, self.armed, self.residual = 0, 0, False, float("nan")
        self.filled = 0.0  # how much of the forgetting window the rows fill, 1 - μ^rows
        self.c0 = self.R0 @ self.phi0

    def regress(self, t, q, qm, u0, u1, links: bool) -> bool:
        """The first part of a sample's work: take the samples t (3,), q, qm (3, n) and the
        torques u0, u1 held over [t0, t1), [t1, t2) into the motor filters, and with
        ``links`` into the link filters too and the rows out of both. True when the rows are
        ready for :meth:`learn` (from SETTLE / filter_bandwidth after the filters start)."""
        reg = self.regression
        if not reg.started:
            self.t_start = self.t_rows = t[1]
        reg.motors(t, q, qm, u0, u1, self.K)
        if not links:
            return False
        reg.links(t, q, self.K)
        self.h, self.t_rows = t[1] - self.t_rows, t[1]
        if t[1] - self.t_start < SETTLE / self.a.filter_bandwidth:  # the filters' start
            return False
        reg.rows(self.K)
        return True

    def learn(self) -> bool:
        """The second part: the filtered rows into the least squares, one ADMM iteration, and
        every :data:`REFRESH` of them the reset rule and the refreshed linear system. True at
        a refresh: the estimates are then worth applying."""
        reg = self.regression
        W, a, b = reg.W, reg.a, reg.b
        if not np.isfinite(b).all():  # a sample no equation holds for: skipped
            return False
        mu = math.exp(-self.h / self.a.forgetting)
        if self.kms:
            self.K.id_motor(self.Rk, self.rk, a, b, mu)
        if self.links:
            self.K.id_information(self.R, self.r, W, b, mu, self.regression.first)
            if self.rho > 0.0:
                cs = self.set
                self.K.id_admm(self.L, self.c, cs.G, self.rho, self.z, self.w, cs.scale, cs.eps,
                               cs.total, cs.lo, cs.hi, ADMM_ITERATIONS)  # fmt: skip
        self.count += 1
        self.filled = 1.0 - mu * (1.0 - self.filled)
        if self.count % REFRESH:
            return False
        if self.kms:
            k = (self.rk0 * self.km0 + self.rk) / (self.rk0 + self.Rk)
            self.km = np.clip(k, self.km_lo, self.km_hi)
        if self.links and not self._changed(W, b, mu**REFRESH):
            self._refactor()
        return True

    def _changed(self, W: np.ndarray, b: np.ndarray, mu: float) -> bool:
        """The reset rule, at each refresh: once the links' estimate explains the filtered
        torque to within ``ARM`` (relative residual e), a residual above TRIP times its running
        mean (and above ``TRIP_MIN``) means the links changed (a payload picked up): the links'
        data are dropped (the prior recentred on the estimate) and the filters restarted.
        True at a reset."""
        e = float(np.linalg.norm(W @ self.z - b) / max(np.linalg.norm(b), 1e-12))
        if self.rho > 0.0 and e < ARM and not self.armed:
            self.armed, self.residual = True, e
        if not self.armed:
            return False
        if e <= max(TRIP * self.residual, TRIP_MIN):
            self.residual = mu * self.residual + (1.0 - mu) * e
            return False
        self.armed = False
        self.R[:], self.r[:], self.rho, self.w[:] = 0.0, 0.0, 0.0, 0.0
        self.c0 = self.R0 @ self.z
        self.regression.restart()
        self.resets, self.filled = self.resets + 1, 0.0
        return True

    def _refactor(self) -> None:
        """L Lᵀ = R0 + R + ρG and c = R0 theta_f0 + r at the data so far; ρ the geometric mean
        of the extreme ratios diag(R0 + R) / diag(G) (the scaled dual follows ρ)."""
        A = self.R0 + self.R
        d = np.diag(A) / np.diag(self.set.G)
        rho = math.sqrt(d.min() * d.max())
        if self.rho > 0.0:
            self.w *= self.rho / rho
        self.rho = rho
        if not self.K.id_cholesky(A + rho * self.set.G, self.L):
            raise InvalidParameterError("the identifier's information lost definiteness")
        self.c = self.c0 + self.r

    @property
    def links_estimate(self) -> np.ndarray:
        """The consistent estimate theta_f (10 nb + n,): every body's parameters, then the
        link friction."""
        return self.z


class KmDependence:
    """The fast path's compiled maps (:func:`~fjrobots.control.realtime.program_maps`) as
    functions of Km: every entry of joint i is a + b s_i + c / s_i, s_i = Km_i / Km_nominal_i
    (Km enters the law as Km and as Km⁻¹, :mod:`fjrobots.control.law`). The three coefficients
    are solved from the law's maps at s = 1, 2, ½ and checked at s = 1.3."""

    def __init__(self, ctrl: RealTimeDSC, maps: list[np.ndarray]) -> None:
        r = ctrl.robot
        at = {s: self._maps(ctrl, s) for s in (1.0, 2.0, 0.5, 1.3)}
        inv = np.linalg.inv(np.array([[1.0, 1.0, 1.0], [1.0, 2.0, 0.5], [1.0, 0.5, 2.0]]))
        self.coef = []
        for i, m in enumerate(maps):
            f = np.stack([at[s][i] for s in (1.0, 2.0, 0.5)])
            abc = np.tensordot(inv, f, axes=1)
            check = abc[0] + 1.3 * abc[1] + abc[2] / 1.3
            if not np.allclose(check, at[1.3][i], rtol=1e-9, atol=1e-9 * np.abs(f).max()):
                raise ValueError("the law's maps are not a + b Km + c / Km in each joint's Km")
            self.coef.append(abc)
        self.maps, self.km0 = maps, np.asarray(r.Km, dtype=float)

    @staticmethod
    def _maps(ctrl: RealTimeDSC, s: float) -> list[np.ndarray]:
        r = ctrl.robot
        robot = FlexibleJointRobot(r.rigid, J=r.J, B=r.B, Km=s * np.asarray(r.Km), F=r.F)
        prog = fast_path_program(ctrl.gains, robot, ctrl.compensation)
        return program_maps(prog, exact_observer=ctrl.exact_observer)

    def set(self, km: np.ndarray) -> None:
        """The maps, in place, at Km = ``km`` (n,)."""
        s = np.asarray(km, dtype=float) / self.km0
        for m, (a, b, c) in zip(self.maps, self.coef):
            m[...] = a + b * s + c / s


@register_controller(
    "dsc-adaptive", checked=True, slow=True, options=("adaptation",),  # checked: at its nominal
    summary="the DSC with on-line estimates of every link's inertia and friction and of Km")
class AdaptiveDSC(AntiWindupDSC):
    """The output-feedback DSC with link and stiffness adaptation, as a real-time stepper.

    Args:
        robot: The nominal model (Pinocchio backend); the estimates start at its links'
            inertial parameters, its link friction F and its Km.
        gains: Observer and controller gains (as for :class:`RealTimeDSC`).
        reference: q_d(t) with q̇_d(t).
        adaptation: :class:`AdaptationGains` (default: the defaults).
        rate: Nominal call rate [Hz] (the step is 1/rate).
        observe_applied: As for :class:`RealTimeDSC`: whether the observer *and the
            identifier* take the torque reported by :meth:`applied` (the actuators' one, a
            controller told of the limit) instead of the command.
        torque_limit, rate_limit, aw_ratio: As for
            :class:`~fjrobots.control.antiwindup.AntiWindupDSC`. Given either limit, the law
            carries the anti-windup compensation ξ (the law's one description, on the
            estimated model) and the torque it integrates is limited; neither: the paper's law.
        discretisation: ``"semi-implicit"`` (default) or ``"euler"``, as for
            :class:`~fjrobots.control.realtime.RealTimeDSC` (its fast path).
        substeps: Steps of the observer and filters per period, >= 1 (the estimates are
            updated once per call).

    ``step(t, q_meas, qm_meas) -> u`` as :class:`~fjrobots.control.realtime.RealTimeController`;
    :meth:`parameter_estimates` gives the current estimates.
    """

    def __init__(self, robot: FlexibleJointRobot, gains: Gains, reference: Reference, *,
                 adaptation: AdaptationGains | None = None, rate: float = 1000.0,
                 observe_applied: bool = True, torque_limit: ArrayLike | None = None,
                 rate_limit: ArrayLike | None = None, aw_ratio: float = DEFAULT_AW_RATIO,
                 discretisation: str = "semi-implicit", substeps: int = 1) -> None:  # fmt: skip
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
        a = AdaptationGains() if adaptation is None else adaptation
        if not isinstance(a, AdaptationGains):
            raise InvalidParameterError("adaptation must be a fjrobots.control.AdaptationGains.")
        self.adaptation = a
        self.est_model = pin.Model(robot.rigid.model)  # the links at their estimates
        self.dF = np.zeros(robot.n)  # the estimated link friction beyond the nominal F
        super().__init__(robot, gains, reference, rate=rate, torque_limit=torque_limit,
                         rate_limit=rate_limit, aw_ratio=aw_ratio, discretisation=discretisation,
                         substeps=substeps, observe_applied=observe_applied)  # fmt: skip
        self.identifier = Identifier(robot, a)
        self.km_dependence = KmDependence(self, self._fp.maps)
        self.nb = self.est_model.njoints - 1

    @classmethod
    def from_loop(cls, model, gains, reference, loop, **options) -> AdaptiveDSC:
        """Told the loop's limits (and so compensated) only when ``loop.limit_known``."""
        known = {"torque_limit": resolve_torque_limit(loop, model),
                 "rate_limit": loop.torque_rate_limit} if loop.limit_known else {}  # fmt: skip
        return cls(model, gains, reference, **cls.loop_options(loop), **known, **options)

    def _compensation(self) -> np.ndarray | None:
        if self.torque_limit is None and self.rate_limit is None:
            return None
        return compensation_gains(self.gains, self.n, self.aw_ratio)

    def rigid_body_calls(self):
        """(aba, rnea, crba) on the estimated links: the friction beyond the nominal (dF q̇)
        joins the link's torque, as F q̇ does in the plant."""
        m, dF = self.est_model, self.dF
        d_o, d_c = m.createData(), m.createData()

        def aba(q, v, tau):
            return pin.aba(m, d_o, q, v, tau - dF * v)

        def rnea(q, v, acc):
            return pin.rnea(m, d_c, q, v, acc) + dF * v

        return aba, rnea, functools.partial(pin.crba, m, m.createData())

    # -- the estimates -----------------------------------------------------------------------
    @property
    def theta(self) -> np.ndarray:
        """The last body's 10 inertial parameters (Pinocchio order) the law uses."""
        return self._phi[10 * (self.nb - 1) : 10 * self.nb].copy()

    @property
    def km(self) -> np.ndarray:
        """The Km [N m/rad] (n,) the law uses."""
        return self._km.copy()

    def parameter_estimates(self) -> dict[str, np.ndarray]:
        """The estimates the law uses: {"inertial": the last body's 10 parameters, "links":
        every body's (10 nb,), "F": the link friction (n,), "Km": (n,)}."""
        nb = self.nb
        return {"inertial": self.theta, "links": self._phi[: 10 * nb].copy(),
                "F": self._phi[10 * nb :].copy(), "Km": self.km}  # fmt: skip

    def _apply(self, phi: np.ndarray, km: np.ndarray) -> None:
        """The law's model at the estimates: the links, their friction, the maps at Km."""
        self._phi, self._km = phi, km
        for j in range(self.nb):
            self.est_model.inertias[j + 1] = pin.Inertia.FromDynamicParameters(
                phi[10 * j : 10 * j + 10])  # fmt: skip
        self.dF[:] = phi[10 * self.nb :] - self.robot.F
        self.km_dependence.set(km)

    # -- state -------------------------------------------------------------------------------
    def _start(self, t: float, q, qm, **start) -> None:
        """``reset(q_meas, qm_meas, t, *, z=None, xf=None)`` as :class:`RealTimeDSC`, with the
        estimates at the nominal and the identifier restarted."""
        ident = self.identifier
        ident.reset()
        self._apply(ident.phi0.copy(), ident.km0.copy())
        self._t0, self._count, self._phase, self._ready = t, 0, 0, False
        self._ts, self._qs, self._qms = np.full(3, t), np.tile(q, (3, 1)), np.tile(qm, (3, 1))
        self._u_before = None  # the torque held over the step before the last
        super()._start(t, q, qm, **start)

    def _evaluate(self, t: float, q: np.ndarray, qm: np.ndarray) -> np.ndarray:
        """A new sample: into the identifier (the torque applied over the last step: the
        reported one if the controller listens, else its command), then the law."""
        if t > self._ts[2]:
            self._identify(t, q, qm, self._fp.u_applied.copy())
        return super()._evaluate(t, q, qm)

    def _identify(self, t: float, q: np.ndarray, qm: np.ndarray, u_last: np.ndarray) -> None:
        """Shift the sample (t, q, qm) into the last three; the identifier takes them with the
        torques held over the two steps between them (its regression is at the middle
        sample): the motor filters at every sample, the link filters and the rows at every
        other one, and the least squares on those rows at the sample after: its work spread
        over two periods."""
        for buf, new in ((self._ts, t), (self._qs, q), (self._qms, qm)):
            buf[:2] = buf[1:]
            buf[2] = new
        u0, u1 = self._u_before, u_last
        self._u_before = u_last
        self._count += 1
        a, age = self.adaptation, self._ts[1] - self._t0
        if self._count < 2 or age < a.start_time:  # the filters start after the start-up
            return
        ident = self.identifier
        self._phase = 1 - self._phase  # the identifier's work, spread over two periods
        rows = ident.regress(self._ts, self._qs, self._qms, u0, u1, links=self._phase == 1)
        learn, self._ready = self._ready, rows
        if learn and ident.learn():
            # the applied estimate: a low-pass of the identified one (convex: consistent)
            alpha = -math.expm1(-a.estimate_bandwidth * REFRESH * ident.h) * ident.filled
            self._apply(self._phi + alpha * (ident.links_estimate - self._phi),
                        self._km + alpha * (ident.km - self._km))  # fmt: skip
