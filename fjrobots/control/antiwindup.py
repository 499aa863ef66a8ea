"""An anti-windup output-feedback DSC (``dsc-aw``): the paper's law with compensated surfaces.

The paper's controller (20)-(32) assumes the motor applies whatever torque it asks. Under a
torque limit it does not, and the surfaces S_i it drives to zero keep the error the actuator
could not remove. Following the compensated tracking errors of command-filtered backstepping
(Farrell, Polycarpou, Sharma, Dong, IEEE TAC 54(6), 2009), an auxiliary state
ξ = [ξ1, ξ2, ξ3, ξ4] (4n) takes up the part of each surface that the saturation caused, and the
law acts on the compensated surfaces S̄_i = S_i - ξ_i (derivation: docs/antiwindup.md)::

    x̄2 = -k1 S̄1 - c1 ξ1 + q̇_d                                   S̄1 = q - q_d - ξ1
    x̄3 = q + Km^-1 [rnea(q, v̂, -k2 S̄2 - c2 ξ2 + x2f') + F v̂ - D2 x̃1]   S̄2 = v̂ - x2f - ξ2
    x̄4 = -k3 S̄3 - c3 ξ3 + x3f'                                  S̄3 = qm - x3f - ξ3
    u_c = B v̂m + Km (qm - q) + J (-k4 S̄4 - c4 ξ4 - D4 x̃3 + x4f')   S̄4 = v̂m - x4f - ξ4
    u   = sat_L(sat_R(u_c))          magnitude limit L [N m], optional rate limit R [N m/s]

    ξ1' = -c1 ξ1 + ξ2                ξ2' = -c2 ξ2 + M(q)^-1 Km ξ3
    ξ3' = -c3 ξ3 + ξ4                ξ4' = -c4 ξ4 + J^-1 (u - u_c)

with c_i = max(ρ k_i, min_j k_j) (never above k_i), ρ = ``aw_ratio`` = 0.25 by default: the
gain on the windup part drops to a quarter, but ξ never recovers slower than the paper's
slowest surface (k3 = 5 1/s on the paper's arm). The filters (21), (25), (29) and the observer
(7)-(14) are the paper's; the observer integrates the applied torque u. Then, whatever Δu =
u - u_c is, the S̄_i obey the paper's unsaturated error dynamics, and ξ is a stable linear
system driven by Δu alone: with ξ(0) = 0 and no saturation, ξ stays 0 and the torque is the
paper's ``dsc`` torque, sample by sample. Since -k_i S̄_i - c_i ξ_i = -k_i S_i + (k_i - c_i) ξ_i,
the law's gain on the part of S_i that ξ_i holds is c_i instead of k_i.

:class:`AntiWindupDSC` is the real-time stepper, advanced per period as
:class:`~fjrobots.control.realtime.RealTimeDSC` is: ``"semi-implicit"`` (default; the observer's
link friction taken at the end of the step,
:func:`~fjrobots.control.realtime.implicit_friction_step`) or ``"euler"``; the two differ only where
the link friction F is not zero. Without saturation it is then the paper's ``dsc`` of the same
discretisation, sample by sample.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from fjrobots._validation import ArrayLike, per_joint, vector
from fjrobots.control.controller import DynamicSurfaceController
from fjrobots.control.gains import Gains
from fjrobots.control.observer import ObserverEstimate, VelocityObserver
from fjrobots.control.realtime import (
    check_reference_joints,
    check_step_time,
    control_period,
    implicit_friction,
    measured_positions,
)
from fjrobots.exceptions import InvalidParameterError
from fjrobots.reference.joint import Reference, ReferenceSample

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = ["DEFAULT_AW_RATIO", "AntiWindupDSC", "AntiWindupLaw", "AntiWindupTerms"]

#: Default ρ in c_i = max(ρ k_i, min_j k_j) (benchmarks/README.md, "Effort limits": smaller
#: recovers too slowly, larger loses the arm at low limits, 1 is the plain dsc).
DEFAULT_AW_RATIO = 0.25


class AntiWindupTerms(NamedTuple):
    """The law's terms at one instant (n,) each, or (3n,) / (4n,) where stated."""

    u_c: np.ndarray  #: commanded torque, before the limits [N m]
    xf_dot: np.ndarray  #: (3n,) filter rates [x2f', x3f', x4f']
    x_bar: np.ndarray  #: (3n,) virtual controls [x̄2, x̄3, x̄4]
    s_bar: np.ndarray  #: (4n,) compensated surfaces [S̄1, S̄2, S̄3, S̄4]


class AntiWindupLaw(DynamicSurfaceController):
    """The continuous anti-windup law on a nominal model (module docstring).

    Args:
        robot: The model the controller believes in.
        gains: The paper's gains (k1..k4, tau2..tau4, D2, D4).
        aw_ratio: ρ in (0, 1]: c_i = max(ρ k_i, min_j k_j), at most k_i. 1 makes ξ pure
            bookkeeping (c = k: the law is then ``dsc``'s whatever ξ is).
    """

    def __init__(
        self, robot: FlexibleJointRobot, gains: Gains, *, aw_ratio: float = DEFAULT_AW_RATIO
    ) -> None:
        super().__init__(robot, gains)
        r = float(aw_ratio)
        if not (math.isfinite(r) and 0.0 < r <= 1.0):
            raise InvalidParameterError(
                f"aw_ratio is {aw_ratio!r}; it must be in (0, 1] (c_i = max(aw_ratio k_i, "
                "min k))."
            )
        self.aw_ratio = r
        g = gains.for_joints(self.n)
        self.k = np.array([g.k1, g.k2, g.k3, g.k4])  # (4, n)
        self.c = np.minimum(self.k, np.maximum(r * self.k, self.k.min(axis=0)))

    def terms(self, q, qm, est: ObserverEstimate, xf, xi, ref: ReferenceSample) -> AntiWindupTerms:
        """u_c, the filter rates, the virtual controls and the S̄_i at one instant."""
        n, g, r = self.n, self.gains, self.robot
        k, c = self.k, self.c
        x2f, x3f, x4f = xf[:n], xf[n : 2 * n], xf[2 * n :]
        xi1, xi2, xi3, xi4 = xi[:n], xi[n : 2 * n], xi[2 * n : 3 * n], xi[3 * n :]
        sb1 = q - ref.q - xi1
        x2_bar = -k[0] * sb1 - c[0] * xi1 + ref.v
        x2f_dot = (x2_bar - x2f) / g.tau2
        sb2 = est.v_hat - x2f - xi2
        x3_bar = self._x3_bar(q, est, -k[1] * sb2 - c[1] * xi2 + x2f_dot)
        x3f_dot = (x3_bar - x3f) / g.tau3
        sb3 = qm - x3f - xi3
        x4_bar = -k[2] * sb3 - c[2] * xi3 + x3f_dot
        x4f_dot = (x4_bar - x4f) / g.tau4
        sb4 = est.vm_hat - x4f - xi4
        u_c = r.B * est.vm_hat + r.Km * (qm - q) + r.J * (
            -k[3] * sb4 - c[3] * xi4 - g.D4 * est.qm_err + x4f_dot
        )
        return AntiWindupTerms(
            u_c=u_c,
            xf_dot=np.concatenate((x2f_dot, x3f_dot, x4f_dot)),
            x_bar=np.concatenate((x2_bar, x3_bar, x4_bar)),
            s_bar=np.concatenate((sb1, sb2, sb3, sb4)),
        )

    def xi_derivative(self, q, xi, du) -> np.ndarray:
        """dξ/dt (4n,) for the saturation error du = u - u_c [N m] (n,)."""
        n, c, r = self.n, self.c, self.robot
        xi1, xi2, xi3, xi4 = xi[:n], xi[n : 2 * n], xi[2 * n : 3 * n], xi[3 * n :]
        m_inv_km_xi3 = np.linalg.solve(self._dyn.mass_matrix(q), r.Km * xi3)
        return np.concatenate((
            -c[0] * xi1 + xi2, -c[1] * xi2 + m_inv_km_xi3, -c[2] * xi3 + xi4,
            -c[3] * xi4 + du / r.J,
        ))  # fmt: skip


def _limits(value, n: int, name: str, unit: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InvalidParameterError(
            f"{name} is {np.asarray(value).tolist()!r}; every limit must be a finite number "
            f"> 0 [{unit}] (leave it out for no limit)."
        )
    return np.array(per_joint(value, n, name, positive=True))


class AntiWindupDSC:
    """The anti-windup DSC as a real-time stepper: ``reset`` once, then ``step`` each period.

    Its state is w = [z (4n), xf (3n), ξ (4n)], advanced by one step of the continuous laws per
    period (forward Euler, the observer's friction implicit unless ``discretisation="euler"``)
    with the previous measurement and the previous *applied* torque held, then the law is
    evaluated at the new measurement. ``step`` returns the command u_c (the
    :class:`~fjrobots.control.realtime.RealTimeController` protocol); the torque it
    integrates is the one the loop reports through :meth:`applied`, by default its own
    saturated u = sat_L(sat_R(u_c)) (never above the limits, :attr:`limited`).

    Args:
        robot: The nominal model.
        gains: The paper's gains.
        reference: q_d(t) with q̇_d(t).
        rate: Nominal call rate [Hz] (a longer gap is covered with more Euler substeps).
        torque_limit: |u_i| <= L_i [N m], scalar or (n,); None: no magnitude limit.
        rate_limit: |du_i/dt| <= R_i [N m/s], scalar or (n,); None: no rate limit. The first
            torque after ``reset`` has no previous one and is limited in magnitude only.
        aw_ratio: ρ of c_i = max(ρ k_i, min_j k_j) (:class:`AntiWindupLaw`).
        discretisation: ``"semi-implicit"`` (default) or ``"euler"``, as for
            :class:`~fjrobots.control.realtime.RealTimeDSC`.
    """

    name = "dsc-aw"
    uses_true_velocity = False

    def __init__(
        self,
        robot: FlexibleJointRobot,
        gains: Gains,
        reference: Reference,
        *,
        rate: float = 1000.0,
        torque_limit: ArrayLike | None = None,
        rate_limit: ArrayLike | None = None,
        aw_ratio: float = DEFAULT_AW_RATIO,
        discretisation: str = "semi-implicit",
    ) -> None:
        check_reference_joints(robot, reference)
        if discretisation not in ("semi-implicit", "euler"):
            raise InvalidParameterError(
                f"dsc-aw steps its observer and filters 'semi-implicit' or 'euler', not "
                f"{discretisation!r}; choose one of those.")  # fmt: skip
        self.discretisation = discretisation
        self._friction = implicit_friction(robot, discretisation)  # None: plain forward Euler
        self.robot, self.gains, self.reference = robot, gains, reference
        self.n = n = robot.n
        self.dt = control_period(rate)
        self.observer = VelocityObserver(robot, gains)
        self.law = AntiWindupLaw(robot, gains, aw_ratio=aw_ratio)
        self.torque_limit = _limits(torque_limit, n, "torque_limit", "N m")
        self.rate_limit = _limits(rate_limit, n, "rate_limit", "N m/s")
        self._t: float | None = None

    # -- state -------------------------------------------------------------------------------
    def reset(self, q_meas, qm_meas, t: float = 0.0, *, z: np.ndarray | None = None) -> None:
        """Start at time ``t`` from the measured positions; ξ(0) = 0, filters at x̄_j(0).

        Args:
            z: Observer start (4n,); default [q_meas, 0, qm_meas, 0] (the first measurement).
        """
        n = self.n
        q = np.array(vector(q_meas, n, "q_meas"))
        qm = np.array(vector(qm_meas, n, "qm_meas"))
        z = self.observer.initial_state(q, qm) if z is None else np.array(z, dtype=float)
        if z.shape != (4 * n,):
            raise InvalidParameterError(f"z has shape {z.shape}; it must be (4n,) = ({4 * n},).")
        est = self.observer.estimate(z, q, qm)
        xf = self.law.initial_state(q, qm, est, self.reference.sample(float(t)))
        self._z, self._xf, self._xi = z, xf, np.zeros(4 * n)
        self._t = float(t)
        self._u_prev = None
        self._evaluate(self._t, q, qm)

    def _evaluate(self, t: float, q: np.ndarray, qm: np.ndarray) -> None:
        """The law at (t, w, q, qm): u_c, the applied u (limits) and what the next Euler step
        needs."""
        self._q, self._qm = q, qm
        self._est = self.observer.estimate(self._z, q, qm)
        self._terms = self.law.terms(q, qm, self._est, self._xf, self._xi, self.reference.sample(t))
        u = self._terms.u_c
        if self.rate_limit is not None and self._u_prev is not None:
            du_max = self.rate_limit * (t - self._t_prev)
            u = np.clip(u, self._u_prev - du_max, self._u_prev + du_max)
        if self.torque_limit is not None:
            u = np.clip(u, -self.torque_limit, self.torque_limit)
        self._u = self._limited = u
        self._t_prev = t

    def applied(self, u) -> None:
        """The torque the actuators really applied at the last call [N m] (n,): the observer
        and ξ integrate it over the next period (default: the controller's own saturated u)."""
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n,):
            raise InvalidParameterError(
                f"applied torque must have shape ({self.n},); got {u.shape}."
            )
        self._u = u.copy()

    def _rates(self, terms: AntiWindupTerms, est: ObserverEstimate, u: np.ndarray):
        q, qm = self._q, self._qm
        zdot = self.observer.derivative(self._z, q, qm, u, est)
        xidot = self.law.xi_derivative(q, self._xi, u - terms.u_c)
        return zdot, terms.xf_dot, xidot

    def _advance(self, t0: float, t1: float) -> None:
        m = max(1, math.ceil((t1 - t0) / self.dt - 1e-9))
        h = (t1 - t0) / m
        u = self._u
        for i in range(m):
            if i > 0:  # the law again at the held q, qm (the applied torque stays held)
                t = t0 + i * h
                self._est = self.observer.estimate(self._z, self._q, self._qm)
                self._terms = self.law.terms(self._q, self._qm, self._est, self._xf, self._xi,
                                             self.reference.sample(t))  # fmt: skip
            zdot, xfdot, xidot = self._rates(self._terms, self._est, u)
            dz = h * zdot
            if self._friction is not None:  # z2's increment with the friction implicit
                n = self.n
                dz[n : 2 * n] = self._friction.step(self._q, h, dz[n : 2 * n])
            self._z = self._z + dz
            self._xf = self._xf + h * xfdot
            self._xi = self._xi + h * xidot

    # -- the real-time call ----------------------------------------------------------------
    def step(self, t: float, q_meas, qm_meas) -> np.ndarray:
        """Advance to ``t`` [s] and return the command u_c [N m] (n,) for the new
        measurement (:attr:`limited` is the same within the limits)."""
        t = check_step_time(self._t, t)
        q, qm = measured_positions(self.n, q_meas, qm_meas)
        if t > self._t:
            self._advance(self._t, t)
            self._u_prev = self._u
            self._t = t
        self._evaluate(t, q, qm)
        return self._terms.u_c.copy()

    @property
    def limited(self) -> np.ndarray:
        """sat_L(sat_R(u_c)) at the last call [N m] (n,): the torque to send to drives that
        do not limit it themselves (what the controller integrates unless told otherwise)."""
        return self._limited.copy()

    @property
    def last_command(self) -> np.ndarray:
        """u_c at the last call, before the limits [N m] (n,) (what ``step`` returned)."""
        return self._terms.u_c.copy()

    @property
    def estimate(self) -> ObserverEstimate:
        """The observer's estimate at the last call."""
        return self._est

    @property
    def terms(self) -> AntiWindupTerms:
        """The law's terms at the last call (u_c, filter rates, x̄_j, S̄_i)."""
        return self._terms

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        return self._est.v_hat.copy(), self._est.vm_hat.copy()

    def internal_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._z.copy(), self._xf.copy()

    def parameter_estimates(self) -> dict[str, np.ndarray]:
        """No model parameter is estimated on line: ``{}``."""
        return {}

    def aux_state(self) -> np.ndarray:
        """ξ (4n,) at the last call."""
        return self._xi.copy()
