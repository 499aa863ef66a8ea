"""Real-time (sampled-data) controllers: ``reset(...)`` once, then ``step(t, q, qm) -> u``.

This is the interface a user calls from a robot loop running at a fixed rate. A controller
receives the time and the measured link and motor positions, returns the torque to hold until
the next call, and keeps its own state in between::

    ctrl = fjrobots.RealTimeDSC(robot, fjrobots.Gains.paper(), reference, rate=1000.0)
    ctrl.reset(q_meas, qm_meas, t=0.0)
    while running:                      # every 1 ms
        t, q_meas, qm_meas = read_encoders()
        u = ctrl.step(t, q_meas, qm_meas)
        ctrl.applied(send_torque(u))    # the torque the drives really apply (saturated, say)

:class:`RealTimeDSC` is the paper's output-feedback controller (the observer (7)-(14) and the
dynamic surface law (20)-(32)) turned into such a stepper. Its internal state
``w = [z (4n), xf (3n)]`` obeys the continuous laws with the measurements and the applied
torque held constant over a period (they are all it knows between samples). A call at
``t_k`` first advances ``w`` from ``t_{k-1}`` to ``t_k`` with the previous measurement and the
previous torque held, then evaluates the law with the new measurement. How ``w`` is advanced
(``discretisation``), measured on the paper's arm against the ideal continuous loop
(``benchmarks/README.md``, "Discretising the controller"):

``"semi-implicit"`` (default)
    ``"euler"`` below, except that the observer's link friction is taken at the end of the
    step. Why: eq (12) reads z2' = M(q)^-1 [-F v̂ + ...] with v̂ = z2 + l1 x̃1, so over a
    period (q held) ∂z2'/∂z2 = -M^-1 F - M^-1 ∂(C(q, v̂) v̂)/∂v̂; the first term dominates
    where a URDF's ``<dynamics damping>`` sits on a light link. For one joint of inertia m
    it is the eigenvalue -F/m (several joints: the eigenvalues of -M^-1 F, real and <= 0
    since M is symmetric positive definite and F >= 0 diagonal). Forward Euler multiplies
    that mode by 1 - hF/m per step: stable only for h < 2m/F, i.e. a rate above F/(2m),
    and oscillating (multiplier below 0) already for h > m/F. Measured F/m on URDF arms
    (``benchmarks/results/all_robots.md``, issue 10): 1.45e4 1/s on xarm7's last joint,
    9.3e3 on the hextilt arm's, 3.8e3 on the iCub arm, 1.3e3 on the z1: beyond 1 kHz. The
    rest of w is not stiff in this way (the filter constants are designed for the rate,
    :mod:`fjrobots.control.design`), so only this term is implicit. With a = z2' + M^-1 F v̂
    (the other terms, explicit) and Δz2 = z2(t_k) - z2(t_k-1)::

        Δz2 = h [a - M^-1 F (v̂ + Δz2)]   <=>   (M + h F) Δz2 = M h z2'(t_k-1)
        Δz2 = (M + h F)^-1 M · h z2'(t_k-1) = (I + h M^-1 F)^-1 · h z2'(t_k-1)

    (v̂ moves with z2 one for one; z1, x̃1 and the rest of w are advanced by forward Euler
    with the held inputs, as before). The friction mode's multiplier becomes
    1 / (1 + hF/m), in (0, 1) for every h > 0 (backward Euler on that mode), so the rate
    no longer has to outrun F/m for the observer to be stable. (That alone does not make
    such a joint track at the rate: the sampled loop keeps a slow motor-side mode there
    that the gains must outrun; ``benchmarks/README.md``, section 14.) Cost: M(q) at the
    held q (one ``crba``) and one n x n Cholesky solve of the symmetric positive definite
    M + hF per step. As h -> 0,
    (I + h M^-1 F)^-1 = I - h M^-1 F + O(h^2), so Δz2 = h z2' + O(h^2): the same
    first-order method as forward Euler with the same limit, the ideal loop; with F = 0
    it is forward Euler exactly (the same code runs, bit for bit: the paper's arm has
    F = 0). The motor side's B/J in z4' is the analogous term and stays explicit: the
    default B = 2 ζ sqrt(Km J), ζ = 0.01, makes B/J = 0.02 sqrt(Km/J), far below the rate.
``"euler"``
    one forward-Euler step of the continuous observer and filter laws per period,
    w <- w + h dw/dt(t_k-1). The filter update x_f <- x_f + (h/tau)(x̄ - x_f) has its pole at
    1 - h/tau: at 1 kHz with the paper's tau = 1 ms it is dead-beat (x_f takes the previous
    x̄, and x_f' becomes the backward difference of x̄), and it is unstable for h > 2 tau
    (below 500 Hz). Measured: the sampled loop converges to the ideal one at first order in
    h (max |q - q_ideal| over 1 s: 3.6e-3 rad at 2 kHz, 3.6e-4 at 20 kHz) and runs at 1 kHz.
    The default before the semi-implicit step (the same on robots with F = 0).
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

More ``substeps`` (rk4, euler, semi-implicit) integrate the frozen-input ODE more exactly
and so, by the same argument, make the loop worse (Euler with 4 substeps diverges at 1 kHz).

Fast path (``fast=True``, the default, for ``"semi-implicit"`` and ``"euler"``): the observer
and filter rates and the law are affine in
X = [w, q, qm, q_d, q̇_d, x2f', w_c, x3f', x4f', u_applied, w_o] with two rigid-body terms,
the observer's w_o = aba(q, v̂, τ_o) (eq 12) and the law's w_c = rnea(q, v̂, a_c) (eq 24).
The maps come from the one description of the law, :func:`fjrobots.control.law.law_forms`
(which also builds :class:`~fjrobots.simulation.fused.FusedClosedLoop`), over the layout
:data:`FAST_COLUMNS`. A call is then: one ``aba`` (the rate at the previous sample),
ẇ = E X, w += h ẇ (semi-implicit: the z2 part through (M + hF)^-1 M, one ``crba`` and a
compiled Cholesky solve), the new measurement and reference into X, the law's stages, one
``rnea``, u = U X; all in preallocated buffers. It computes the same numbers as the plain
code (``fast=False``) up to rounding (tests: 1e-12 relative over hundreds of steps; 3e-12
with friction, where a Cholesky solve meets numpy's LU).

The loop tells the controller what torque the actuators really applied after each step
(:meth:`RealTimeDSC.applied`, part of the :class:`RealTimeController` protocol); the observer
integrates that torque over the next period (or, with ``observe_applied=False``, its own
command).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np

from fjrobots._validation import vector
from fjrobots.control import law
from fjrobots.control.controller import DynamicSurfaceController
from fjrobots.control.gains import Gains
from fjrobots.control.observer import ObserverEstimate, VelocityObserver
from fjrobots.exceptions import InvalidParameterError
from fjrobots.reference.joint import Reference, SinusoidReference

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = [
    "DISCRETISATIONS",
    "FAST_COLUMNS",
    "FAST_DISCRETISATIONS",
    "RealTimeController",
    "RealTimeDSC",
    "check_reference_joints",
    "check_step_time",
    "control_period",
    "measured_positions",
    "fast_path_maps",
    "ImplicitFriction",
    "implicit_friction",
    "implicit_friction_step",
]

#: Ways :class:`RealTimeDSC` advances its observer and filters over one period (the first
#: is the default).
DISCRETISATIONS = ("semi-implicit", "euler", "rk4", "zoh")
#: The discretisations that run on the fast path.
FAST_DISCRETISATIONS = ("semi-implicit", "euler")


def implicit_friction_step(M: np.ndarray, F: np.ndarray, h: float, dz2: np.ndarray) -> np.ndarray:
    """The semi-implicit observer step from the explicit one: (M + h F)^-1 M dz2.

    Args:
        M: Nominal M(q) at the held measurement [kg m^2], (n, n), symmetric positive definite.
        F: Link friction [N m s/rad], (n,) (a diagonal), >= 0.
        h: Step [s].
        dz2: The forward-Euler increment h ż2 of the observer's z2 [rad/s], (n,) (or (n, k):
            k increments, e.g. the identity for the step's matrix).

    Returns:
        The increment with the friction -M^-1 F v̂ taken at the end of the step (module doc).
    """
    return np.linalg.solve(M + np.diag(h * np.asarray(F, dtype=float)), M @ dz2)


class ImplicitFriction(NamedTuple):
    """The link friction a stepper's semi-implicit step takes implicitly, and the nominal
    M(q) it needs (:func:`implicit_friction`)."""

    F: np.ndarray  # (n,) [N m s/rad]
    mass_matrix: Callable[[np.ndarray], np.ndarray]

    def step(self, q: np.ndarray, h: float, dz2: np.ndarray) -> np.ndarray:
        """:func:`implicit_friction_step` at the held measurement q."""
        return implicit_friction_step(self.mass_matrix(q), self.F, h, dz2)


def implicit_friction(robot: FlexibleJointRobot, discretisation: str) -> ImplicitFriction | None:
    """What ``discretisation`` takes implicitly on ``robot``: its link friction for
    ``"semi-implicit"``; None where the step is plain forward Euler (``"euler"``, or no link
    friction, where the two are the same step)."""
    F = np.broadcast_to(np.asarray(robot.F, dtype=float), (robot.n,))
    if discretisation != "semi-implicit" or not F.any():
        return None
    return ImplicitFriction(F.copy(), robot.create_dynamics().mass_matrix)


def check_step_time(previous: float | None, t: float) -> float:
    """``t`` as a float, or a clear error if the stepper was not reset or time went back."""
    if previous is None:
        raise InvalidParameterError("Call reset(q_meas, qm_meas, t) before step().")
    t = float(t)
    if t < previous:
        raise InvalidParameterError(
            f"step() time {t:.9g} s is before the previous call ({previous:.9g} s); "
            "times must not decrease (call reset() to restart)."
        )
    return t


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
        """The torque command u [N m], shape (n,), to hold from ``t`` until the next call."""

    def applied(self, u) -> None:
        """The torque [N m], (n,), the actuators really apply from the last ``step`` on (the
        command after saturation, say). The loop calls it after every ``step``; a controller
        whose state depends on the torque (an observer) integrates this one, if it is built
        to listen; without a call, the command counts as applied."""

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """Current link and motor velocity estimates (v_hat, vm_hat) [rad/s], (n,) each."""

    def internal_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(z (4n,), xf (3n,)): observer and filter states; zeros where a controller has none."""

    def parameter_estimates(self) -> dict[str, np.ndarray]:
        """Model parameters the controller estimates on line, by name (each an array; the loop
        records them as time series); ``{}`` for a controller with a fixed model."""


def check_reference_joints(robot, reference) -> None:
    """Refuse a reference whose joint count is not the robot's."""
    if reference.n != robot.n:
        raise InvalidParameterError(
            f"The reference has {reference.n} joints but the robot has {robot.n}."
        )


def measured_positions(n: int, q_meas, qm_meas) -> tuple[np.ndarray, np.ndarray]:
    """The measured link and motor positions [rad] as float arrays of shape (n,) each."""
    q = np.array(q_meas, dtype=float)
    qm = np.array(qm_meas, dtype=float)
    if q.shape != (n,) or qm.shape != (n,):
        raise InvalidParameterError(
            f"q_meas and qm_meas must have shape ({n},); got {q.shape} and {qm.shape}."
        )
    return q, qm


def control_period(rate: float) -> float:
    """The control period 1/rate [s] of a rate [Hz] > 0."""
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
        discretisation: ``"semi-implicit"`` (default), ``"euler"``, ``"rk4"`` or ``"zoh"``
            (module docstring).
        substeps: Integration steps per nominal period (rk4, euler, semi-implicit), >= 1.
        observe_applied: Whether the observer integrates the torque reported by
            :meth:`applied` (True: a controller told what the actuators did, e.g. after
            saturation) or always its own command, ignoring :meth:`applied` (False: the
            paper's controller, which knows nothing of limits).
        fast: Run ``"semi-implicit"`` and ``"euler"`` on the preallocated affine fast path
            (module docstring); False runs the plain observer/controller code (the reference
            the fast path is tested against). ``"rk4"`` and ``"zoh"`` always run the plain
            code.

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
        discretisation: Literal["semi-implicit", "euler", "rk4", "zoh"] = "semi-implicit",
        substeps: int = 1,
        observe_applied: bool = True,
        fast: bool = True,
    ) -> None:
        if discretisation not in DISCRETISATIONS:
            raise InvalidParameterError(
                f"discretisation {discretisation!r} is unknown; choose one of "
                f"{', '.join(DISCRETISATIONS)}."
            )
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
            raise InvalidParameterError(f"substeps is {substeps!r}; it must be an integer >= 1.")
        check_reference_joints(robot, reference)
        self.robot, self.gains, self.reference = robot, gains, reference
        self.n = robot.n
        self.dt = control_period(rate)
        self.discretisation = discretisation
        self.substeps = int(substeps)
        self.observer = VelocityObserver(robot, gains)
        self.controller = DynamicSurfaceController(robot, gains)
        self._tau = np.concatenate(
            [np.full(self.n, gains.tau2), np.full(self.n, gains.tau3), np.full(self.n, gains.tau4)]
        )
        self.observe_applied = bool(observe_applied)
        self._nz = 4 * self.n  # observer part of the internal state w
        self._t: float | None = None
        self._friction = implicit_friction(robot, discretisation)  # None: plain Euler
        self.fast = bool(fast) and discretisation in FAST_DISCRETISATIONS
        self._fp = _FastPath(self) if self.fast else None
        self._live: str | None = None  # which code holds the state: "fast", "plain" (reset)

    # -- state -------------------------------------------------------------------------------
    def reset(
        self,
        q_meas,
        qm_meas,
        t: float = 0.0,
        *,
        z: np.ndarray | None = None,
        xf: np.ndarray | None = None,
    ) -> None:
        """Start at time ``t`` from the measured positions.

        Args:
            q_meas, qm_meas: Measured link and motor positions [rad], (n,).
            t: Start time [s].
            z: Observer start (4n,); default ``[q_meas, 0, qm_meas, 0]`` (positions from the
                sensors, velocities assumed zero: what a real robot at rest gives).
            xf: Filter start [x2f, x3f, x4f] (3n,) (e.g. from :meth:`internal_state`);
                default: each filter on its input (the law's own start).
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
        if xf is None:
            xf = self.controller.initial_state(q, qm, est, self.reference.sample(float(t)))
        xf = np.array(xf, dtype=float)
        if xf.shape != (3 * n,):
            raise InvalidParameterError(f"xf has shape {xf.shape}; it must be (3n,) = ({3 * n},).")
        self._w = np.concatenate((z, xf))
        self._t = float(t)
        self._q, self._qm = q, qm
        if self.fast:
            self._live = "fast"
            self._fp.reset(self._t, self._w, q, qm)
            return
        self._live = "plain"
        self._u, self._est = self._law(self._t, self._w, q, qm)

    def _law(self, t: float, w: np.ndarray, q: np.ndarray, qm: np.ndarray):
        n = self.n
        est = self.observer.estimate(w[: 4 * n], q, qm)
        u, xf_dot = self.controller.control(q, qm, est, w[4 * n :], self.reference.sample(t))
        self._xf_dot = xf_dot  # = the filters' rate at (t, w, q, qm): reused by _advance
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
            elif self.discretisation in FAST_DISCRETISATIONS:  # euler, semi-implicit
                dw = h * k1
                if self._friction is not None and self._nz:
                    n = self.n
                    dw[n : 2 * n] = self._friction.step(q, h, dw[n : 2 * n])
                w = w + dw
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
        t = check_step_time(self._t, t)
        q, qm = measured_positions(self.n, q_meas, qm_meas)
        if self._live == "fast":
            u = self._fp.step(self._t, t, q, qm, self.dt, self.substeps)
            self._t = t
            return u
        if t > self._t:
            self._advance(self._t, t)
            self._t = t
        self._q, self._qm = q.copy(), qm.copy()
        self._u, self._est = self._law(t, self._w, self._q, self._qm)
        return self._u.copy()

    def applied(self, u) -> None:
        """The torque the actuators apply from the last call on [N m], (n,): the observer
        integrates it over the next period instead of the command (if ``observe_applied``).
        """
        if self._t is None:
            raise InvalidParameterError("Call reset(q_meas, qm_meas, t) before applied().")
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n,):
            raise InvalidParameterError(
                f"applied torque must have shape ({self.n},); got {u.shape}."
            )
        if not self.observe_applied:
            return
        if self._live == "fast":
            self._fp.u[:] = u
        else:
            self._u = u.copy()

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        e = self.estimate
        return e.v_hat.copy(), e.vm_hat.copy()

    def internal_state(self) -> tuple[np.ndarray, np.ndarray]:
        n4 = 4 * self.n
        w = self._fp.w if self._live == "fast" else self._w
        return w[:n4].copy(), w[n4:].copy()

    def parameter_estimates(self) -> dict[str, np.ndarray]:
        """No model parameter is estimated on line: ``{}``."""
        return {}

    @property
    def estimate(self) -> ObserverEstimate:
        """The observer's estimate at the last call."""
        if self._live == "fast":
            fp = self._fp
            return self.observer.estimate(fp.w[: 4 * self.n].copy(), fp.q.copy(), fp.qm.copy())
        return self._est


#: Blocks of the fast path's X, n each, in the order they are filled: controller state w,
#: measurement, reference; the filter rates x2f', x3f', x4f' and the law's rigid-body term
#: w_c (filled in stages, each read only by later stages); the applied torque and the
#: observer's rigid-body term w_o. The blocks named like signals of the law cut it there
#: (:mod:`fjrobots.control.law`).
FAST_COLUMNS = ("z1", "z2", "z3", "z4", "x2f", "x3f", "x4f", "q", "qm", "q_d", "v_d",
                "x2f_dot", "w_c", "x3f_dot", "x4f_dot", "u_applied", "w_o")  # fmt: skip


def fast_path_maps(gains: Gains, robot: FlexibleJointRobot) -> dict[str, np.ndarray]:
    """The real-time fast path's stage maps over :data:`FAST_COLUMNS`, from the one
    description of the law (:func:`fjrobots.control.law.law_forms`).

    Returns:
        ``P`` [v̂, τ_o] and ``A`` a_c (the rigid-body inputs), ``S`` [x3f', x4f'] and ``U`` u
        (each restricted to the blocks filled before it), ``E`` the rates of w (7n, 17n).
    """
    layout = law.ColumnLayout(robot.n, FAST_COLUMNS)
    forms = law.law_forms(layout, gains, robot)
    ro, ex = layout.reads_only, forms.expr
    return {
        "P": ro(np.vstack([ex["v_hat"], ex["tau_o"]]), "x2f_dot"),
        "A": ro(ex["a_c"], "w_c"),
        "S": ro(forms.stack(("x3f_dot", "x4f_dot"), values=False), "u_applied"),
        "U": ro(ex["u"], "u_applied"),
        "E": forms.stack(law.OBSERVER_RATES + law.FILTER_RATES),
    }


class _FastPath:
    """Preallocated buffers and affine maps of one :class:`RealTimeDSC` ("euler" or
    "semi-implicit").

    X (17n) holds the blocks :data:`FAST_COLUMNS`; each stage below is one compiled kernel
    over X (:mod:`fjrobots.control.kernels`, ``rt_*``) between the two Pinocchio calls. The law
    at a sample, in stages (maps from :func:`fast_path_maps`)::

        [v̂, τ_o] = P @ X     x̄2 = -k1 (q - q_d) + q̇_d     x2f' = (x̄2 - x2f) / tau2
        a_c = A @ X     w_c = rnea(q, v̂, a_c)  (eq 24)     x3f' then x4f' = S @ X
        u = U @ X  (also the applied torque until ``applied`` says otherwise)

    x̄2 and x2f' are computed with the plain law's very operations: the law amplifies their
    rounding most (x2f' by ~J M / (Km tau2 tau3 tau4), 3e7 on the paper's arm), and a filter
    started at x̄2 must have x2f' = 0 exactly, as in the plain code. The rest is affine.

    The rate of w with u_applied held: ``w_o = aba(q, v̂, τ_o)`` (eq 12), ẇ = E @ X.
    """

    def __init__(self, c: RealTimeDSC) -> None:
        from fjrobots.control import kernels  # numba: imported on first use

        n, g = c.n, c.gains
        self.n, self.K = n, kernels
        # The stages as compiled kernels over X's blocks (every block of the maps is
        # diagonal: gains and flexible-joint parameters act joint by joint).
        self.C = {k: kernels.block_diagonal(M, n) for k, M in fast_path_maps(g, c.robot).items()}
        gj = g.for_joints(n)  # per joint (n,), a scalar gain broadcast
        self.neg_k1, self.tau2 = -gj.k1, gj.tau2
        self.idx = tuple(FAST_COLUMNS.index(k) for k in ("q", "q_d", "v_d", "x2f", "x2f_dot"))
        self.first_s, self.first_u = (FAST_COLUMNS.index(k) for k in ("x3f_dot", "u_applied"))
        self._buffers()
        self.aba, self.rnea = _rigid_body_calls(c.robot)
        self._reference(c.reference)
        self.F_implicit = None if c._friction is None else c._friction.F  # None: forward Euler
        if self.F_implicit is not None:
            self.mass = _mass_matrix_call(c.robot)
            self.S, self.b = np.zeros((n, n)), np.zeros(n)

    def _buffers(self) -> None:
        n = self.n
        X = self.X = np.zeros(len(FAST_COLUMNS) * n)
        blk = {k: X[i * n : (i + 1) * n] for i, k in enumerate(FAST_COLUMNS)}
        self.w = X[: 7 * n]
        self.q, self.qm, self.q_d, self.v_d = blk["q"], blk["qm"], blk["q_d"], blk["v_d"]
        self.u, self.w_o, self.w_c = blk["u_applied"], blk["w_o"], blk["w_c"]
        self.X3 = X.reshape(1, len(FAST_COLUMNS), n)
        self.p = np.zeros((3, n))
        self.v_hat, self.tau_o, self.a_c = self.p
        self.dw = np.zeros(7 * n)
        self.u_cmd = np.zeros(n)

    def _reference(self, ref: Reference) -> None:
        n = self.n
        self.reference = ref
        self.sinusoid = type(ref) is SinusoidReference
        if self.sinusoid:  # q_d = offset + A cos(ω t + φ), q̇_d = (-A ω) sin(ω t + φ)
            self.omega, self.phase, self.offset = ref.omega, ref.phase, ref.offset
            self.amp = ref.amplitude * np.ones(n)
            self.neg_amp_omega = -ref.amplitude * ref.omega * np.ones(n)

    def sample(self, t: float) -> None:
        """q_d(t), q̇_d(t) into X (the same arithmetic as SinusoidReference.sample)."""
        if self.sinusoid:
            self.K.rt_sinusoid(self.X3, t, self.omega, self.phase, self.offset, self.amp,
                               self.neg_amp_omega, self.idx[1], self.idx[2])  # fmt: skip
        else:
            s = self.reference.sample(t)
            self.q_d[:] = s.q
            self.v_d[:] = s.v

    def rates(self) -> None:
        """The law's stages up to [x3f', x4f'] at X's (w, q, qm, q_d, v_d)."""
        C = self.C
        self.K.rt_rates(self.X3, C["P"], C["A"], self.neg_k1, self.tau2, *self.idx, self.p)
        self.w_c[:] = self.rnea(self.q, self.v_hat, self.a_c)
        self.K.rt_stage(self.X3, C["S"], self.first_s)

    def law(self, t: float) -> None:
        """The law at t with w, q, qm in X: the stages and the command u_cmd (also taken as
        the applied torque until :meth:`applied` says otherwise)."""
        self.sample(t)
        self.rates()
        self.K.rt_stage(self.X3, self.C["U"], self.first_u)
        self.u_cmd[:] = self.u

    def reset(self, t: float, w: np.ndarray, q: np.ndarray, qm: np.ndarray) -> None:
        self.w[:] = w
        self.q[:] = q
        self.qm[:] = qm
        self.law(t)

    def euler(self, h: float) -> None:
        """w += h ẇ, with ẇ at X (p and the stages must be those of X); semi-implicit: the
        z2 increment through (M + h F)^-1 M (:func:`implicit_friction_step`)."""
        self.w_o[:] = self.aba(self.q, self.v_hat, self.tau_o)
        if self.F_implicit is None:
            self.K.rt_euler(self.X3, self.C["E"], h, self.dw)
            return
        self.K.rt_semi_implicit(self.X3, self.C["E"], h, self.dw, self.mass(self.q),
                                self.F_implicit, self.S, self.b)  # fmt: skip

    def step(self, t0: float, t1: float, q, qm, dt: float, substeps: int) -> np.ndarray:
        """RealTimeDSC.step for 'euler' and 'semi-implicit': advance w from t0 to t1 with
        the held inputs, then the law at t1 with the new measurement. Returns a copy of the
        command."""
        if t1 > t0:
            h_total = t1 - t0
            m = max(1, math.ceil(h_total / dt * substeps - 1e-9))
            h = h_total / m
            t = t0
            for i in range(m):
                if i > 0:  # the rates at an intermediate time: the law again (held q, qm, u)
                    self.sample(t)
                    self.rates()
                self.euler(h)
                t += h
        self.q[:] = q
        self.qm[:] = qm
        self.law(t1)
        return self.u_cmd.copy()


def _mass_matrix_call(robot: FlexibleJointRobot):
    """M(q) of the nominal model: Pinocchio's crba on its own data when it is a Pinocchio
    model (its upper triangle is all :func:`~fjrobots.control.kernels.rt_semi_implicit`
    reads), else the backend's."""
    from fjrobots.model.rigid_body import PinocchioModel

    if isinstance(robot.rigid, PinocchioModel):
        import functools

        import pinocchio as pin

        model = robot.rigid.model
        return functools.partial(pin.crba, model, model.createData())
    return robot.create_dynamics().mass_matrix


def _rigid_body_calls(robot: FlexibleJointRobot):
    """(aba, rnea) of the nominal model: Pinocchio's own functions when it is a Pinocchio
    model (no wrapper in the hot loop), else the backend's."""
    from fjrobots.model.rigid_body import PinocchioModel

    if isinstance(robot.rigid, PinocchioModel):
        import functools

        import pinocchio as pin

        model = robot.rigid.model
        data = model.createData()
        return functools.partial(pin.aba, model, data), functools.partial(pin.rnea, model, data)
    dyn = robot.create_dynamics()
    return dyn.forward_dynamics, dyn.inverse_dynamics
