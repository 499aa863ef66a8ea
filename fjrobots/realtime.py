"""Real-time (sampled-data) controllers: ``reset(...)`` once, then ``step(t, q, qm) -> u``.

This is the interface a user calls from a robot loop running at a fixed rate. A controller
receives the time and the measured link and motor positions, returns the torque to hold until
the next call, and keeps its own state in between::

    ctrl = fjrobots.RealTimeDSC(robot, fjrobots.Gains.paper(), reference, rate=1000.0)
    ctrl.reset(q_meas, qm_meas, t=0.0)
    while running:                      # every 1 ms
        t, q_meas, qm_meas = read_encoders()
        send_torque(ctrl.step(t, q_meas, qm_meas))

:class:`RealTimeDSC` is the paper's output-feedback controller (the observer (7)-(14) and the
dynamic surface law (20)-(32)) turned into such a stepper. Its internal state
``w = [z (4n), xf (3n)]`` obeys the continuous laws with the measurements and the applied
torque held constant over a period (they are all it knows between samples). A call at
``t_k`` first advances ``w`` from ``t_{k-1}`` to ``t_k`` with the previous measurement and the
previous torque held, then evaluates the law with the new measurement. How ``w`` is advanced
(``discretisation``), measured on the paper's arm against the ideal continuous loop
(``benchmarks/README.md``, "Discretising the controller"):

``"euler"`` (default)
    one forward-Euler step of the continuous observer and filter laws per period,
    w <- w + h dw/dt(t_k-1). The filter update x_f <- x_f + (h/tau)(x̄ - x_f) has its pole at
    1 - h/tau: at 1 kHz with the paper's tau = 1 ms it is dead-beat (x_f takes the previous
    x̄, and x_f' becomes the backward difference of x̄), and it is unstable for h > 2 tau
    (below 500 Hz). Measured: the sampled loop converges to the ideal one at first order in
    h (max |q - q_ideal| over 1 s: 3.6e-3 rad at 2 kHz, 3.6e-4 at 20 kHz) and runs at 1 kHz.
``"rk4"``
    the classic Runge-Kutta 4 of the same laws, ``substeps`` per period. More accurate for
    the frozen-input ODE, but that ODE is not the continuous loop: with q, qm held, the
    filters catch up with a stale x̄ and lose the lag they have in the continuous loop
    (the h^2 term f_x f is kept, its partner f_q q' is not). Measured: unstable on the
    paper's arm below 20 kHz, and 0.65 rad off at 20 kHz. Kept for study, not for use.
``"zoh"``
    the filters discretised exactly for an input held over the period,
    x_f <- x̄ + (x_f - x̄) exp(-h/tau) (a first-order low-pass with pole exp(-h/tau)), the
    observer by forward Euler; stable for any h on its own. Measured: first-order
    convergence too, but 60 times further from the ideal loop than Euler (0.2 rad at 2 kHz).

More ``substeps`` (rk4, euler) integrate the frozen-input ODE more exactly and so, by the same
argument, make the loop worse (Euler with 4 substeps diverges at 1 kHz).
"""

from __future__ import annotations

import math
from typing import Literal, Protocol, runtime_checkable

import numpy as np

from ._validation import ArrayLike, per_joint, vector
from .controller import DynamicSurfaceController
from .exceptions import InvalidParameterError
from .gains import Gains
from .observer import ObserverEstimate, VelocityObserver
from .reference import Reference
from .robot import FlexibleJointRobot

__all__ = ["DISCRETISATIONS", "RealTimeController", "RealTimeDSC"]

#: Ways :class:`RealTimeDSC` advances its observer and filters over one period.
DISCRETISATIONS = ("euler", "rk4", "zoh")


@runtime_checkable
class RealTimeController(Protocol):
    """A sampled-data controller.

    Attributes:
        name: Short name used in tables.
        n: Number of joints.
        uses_true_velocity: True only for the full-state baseline, which is handed the true
            velocities (``step(..., v=, vm=)``); every other controller sees positions only.
    """

    name: str
    n: int
    uses_true_velocity: bool

    def reset(self, q_meas, qm_meas, t: float = 0.0, **start) -> None:
        """Start (or restart) at time ``t`` [s] from the measured positions [rad]."""

    def step(self, t: float, q_meas, qm_meas) -> np.ndarray:
        """Torque u [N m], shape (n,), to hold from ``t`` until the next call."""

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """Current link and motor velocity estimates (v_hat, vm_hat) [rad/s], (n,) each."""

    def internal_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(z (4n,), xf (3n,)): observer and filter states; zeros where a controller has none."""


def _period(rate: float) -> float:
    try:
        r = float(rate)
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(f"rate must be a number [Hz], got {rate!r}.") from e
    if not math.isfinite(r) or r <= 0:
        raise InvalidParameterError(f"rate is {rate!r}; the control rate must be > 0 Hz.")
    return 1.0 / r


class RealTimeDSC:
    """The output-feedback dynamic surface controller as a real-time stepper.

    Args:
        robot: The nominal model (what the controller believes in).
        gains: Observer and controller gains.
        reference: q_d(t) with q̇_d(t) (q̈_d is not used by the law).
        rate: Nominal call rate [Hz]; sets the substep length (h = 1/rate / substeps).
        discretisation: ``"rk4"``, ``"zoh"`` or ``"euler"`` (module docstring).
        substeps: Integration steps per nominal period (rk4, euler), >= 1.
        torque_limit: The actuators' limits [N m], scalar or (n,), or None. When given, the
            controller clips its own command and its observer integrates the clipped torque
            (the one the motor really applies), not the command; ``last_command`` keeps the
            unclipped law output.

    ``step`` accepts any increasing times; a longer gap than 1/rate is covered with
    proportionally more substeps, so the cost per call is fixed at the nominal rate.
    """

    name = "dsc"
    uses_true_velocity = False

    def __init__(
        self,
        robot: FlexibleJointRobot,
        gains: Gains,
        reference: Reference,
        *,
        rate: float = 1000.0,
        discretisation: Literal["rk4", "zoh", "euler"] = "euler",
        substeps: int = 1,
        torque_limit: ArrayLike | None = None,
    ) -> None:
        if discretisation not in DISCRETISATIONS:
            raise InvalidParameterError(
                f"discretisation {discretisation!r} is unknown; choose one of "
                f"{', '.join(DISCRETISATIONS)}."
            )
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
            raise InvalidParameterError(f"substeps is {substeps!r}; it must be an integer >= 1.")
        if reference.n != robot.n:
            raise InvalidParameterError(
                f"The reference has {reference.n} joints but the robot has {robot.n}."
            )
        self.robot, self.gains, self.reference = robot, gains, reference
        self.n = robot.n
        self.dt = _period(rate)
        self.discretisation = discretisation
        self.substeps = int(substeps)
        self.observer = VelocityObserver(robot, gains)
        self.controller = DynamicSurfaceController(robot, gains)
        self._tau = np.concatenate(
            [np.full(self.n, gains.tau2), np.full(self.n, gains.tau3), np.full(self.n, gains.tau4)]
        )
        self._limit = (
            None
            if torque_limit is None
            else np.array(per_joint(torque_limit, self.n, "torque_limit", positive=True))
        )
        self._nz = 4 * self.n  # observer part of the internal state w
        self._t: float | None = None

    # -- state -------------------------------------------------------------------------------
    def reset(
        self,
        q_meas,
        qm_meas,
        t: float = 0.0,
        *,
        z: np.ndarray | None = None,
    ) -> None:
        """Start at time ``t`` from the measured positions.

        Args:
            q_meas, qm_meas: Measured link and motor positions [rad], (n,).
            t: Start time [s].
            z: Observer start (4n,); default ``[q_meas, 0, qm_meas, 0]`` (positions from the
                sensors, velocities assumed zero: what a real robot at rest gives).
        """
        n = self.n
        q = np.array(vector(q_meas, n, "q_meas"))
        qm = np.array(vector(qm_meas, n, "qm_meas"))
        if z is None:
            z = self.observer.initial_state(q, qm)
        z = np.array(z, dtype=float)
        if z.shape != (4 * n,):
            raise InvalidParameterError(f"z has shape {z.shape}; it must be (4n,) = ({4 * n},).")
        est = self.observer.estimate(z, q, qm)
        xf = self.controller.initial_state(q, qm, est, self.reference.sample(float(t)))
        self._w = np.concatenate((z, xf))
        self._t = float(t)
        self._q, self._qm = q, qm
        self._u, self._est = self._law(self._t, self._w, q, qm)

    def _law(self, t: float, w: np.ndarray, q: np.ndarray, qm: np.ndarray):
        n = self.n
        est = self.observer.estimate(w[: 4 * n], q, qm)
        u, xf_dot = self.controller.control(q, qm, est, w[4 * n :], self.reference.sample(t))
        self._xf_dot = xf_dot  # = the filters' rate at (t, w, q, qm): reused by _advance
        self.last_command = u
        if self._limit is not None:
            u = np.clip(u, -self._limit, self._limit)
        return u, est

    def _rhs_now(self) -> np.ndarray:
        """dw/dt at the last call's (t, w, q, qm, u), from the values the law computed."""
        z = self._w[: self._nz]
        zdot = self.observer.derivative(z, self._q, self._qm, self._u, self._est)
        return np.concatenate((zdot, self._xf_dot))

    def _rhs(self, t: float, w: np.ndarray, q, qm, u) -> np.ndarray:
        """dw/dt of the continuous observer and filters with q, qm and u held."""
        n = self.n
        z = w[: 4 * n]
        est = self.observer.estimate(z, q, qm)
        _, xf_dot = self.controller.control(q, qm, est, w[4 * n :], self.reference.sample(t))
        return np.concatenate((self.observer.derivative(z, q, qm, u, est), xf_dot))

    def _advance(self, t0: float, t1: float) -> None:
        h_total = t1 - t0
        q, qm, u, w = self._q, self._qm, self._u, self._w
        m = max(1, math.ceil(h_total / self.dt * self.substeps - 1e-9))
        if self.discretisation == "zoh":
            m = max(1, math.ceil(h_total / self.dt - 1e-9))
        h = h_total / m
        t = t0
        for i in range(m):
            k1 = self._rhs_now() if i == 0 else self._rhs(t, w, q, qm, u)
            if self.discretisation == "rk4":
                k2 = self._rhs(t + h / 2, w + h / 2 * k1, q, qm, u)
                k3 = self._rhs(t + h / 2, w + h / 2 * k2, q, qm, u)
                k4 = self._rhs(t + h, w + h * k3, q, qm, u)
                w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            elif self.discretisation == "euler":
                w = w + h * k1
            else:  # zoh: exact low-pass for held x̄, Euler for the observer
                d = k1
                n4 = self._nz
                xf, xf_dot = w[n4:], d[n4:]
                x_bar = xf + self._tau * xf_dot
                w = np.concatenate(
                    (w[:n4] + h * d[:n4], x_bar + (xf - x_bar) * np.exp(-h / self._tau))
                )
            t += h
        self._w = w

    # -- the real-time call ----------------------------------------------------------------
    def step(self, t: float, q_meas, qm_meas) -> np.ndarray:
        """Advance to ``t`` [s] and return the torque u [N m] (n,) for the new measurement."""
        if self._t is None:
            raise InvalidParameterError("Call reset(q_meas, qm_meas, t) before step().")
        t = float(t)
        if t < self._t:
            raise InvalidParameterError(
                f"step() time {t:.9g} s is before the previous call ({self._t:.9g} s); "
                "times must not decrease (call reset() to restart)."
            )
        q = np.asarray(q_meas, dtype=float)
        qm = np.asarray(qm_meas, dtype=float)
        if q.shape != (self.n,) or qm.shape != (self.n,):
            raise InvalidParameterError(
                f"q_meas and qm_meas must have shape ({self.n},); got {q.shape} and {qm.shape}."
            )
        if t > self._t:
            self._advance(self._t, t)
            self._t = t
        self._q, self._qm = q.copy(), qm.copy()
        self._u, self._est = self._law(t, self._w, self._q, self._qm)
        return self._u.copy()

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        return self._est.v_hat.copy(), self._est.vm_hat.copy()

    def internal_state(self) -> tuple[np.ndarray, np.ndarray]:
        n4 = 4 * self.n
        return self._w[:n4].copy(), self._w[n4:].copy()

    @property
    def estimate(self) -> ObserverEstimate:
        """The observer's estimate at the last call."""
        return self._est
