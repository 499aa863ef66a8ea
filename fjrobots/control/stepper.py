"""What every sampled-data (real-time) controller shares: :class:`SampledController`.

A sampled controller is called once per period from a robot loop::

    ctrl.reset(q_meas, qm_meas, t=0.0)
    while running:                      # every 1 ms
        t, q_meas, qm_meas = read_encoders()
        u = ctrl.step(t, q_meas, qm_meas)
        ctrl.applied(send_torque(u))    # the torque the drives really apply (saturated, say)

:class:`SampledController` owns the parts that are the same for every one of them:

- the checks: a reference with the robot's joints, a rate > 0, a known discretisation, an
  integer number of substeps, measurements of shape (n,), ``reset`` before ``step`` and
  ``applied``, times that do not decrease, an applied torque of shape (n,);
- the substeps: a call at t_k after t_{k-1} advances the state in
  m = ceil((t_k - t_{k-1}) substeps / dt) equal steps with the previous measurement and the
  previous applied torque held (a longer gap than 1/rate gets proportionally more steps, so
  the cost per call stays that of the nominal rate), then evaluates the law at the new
  measurement;
- ``applied(u)``: the torque an observer integrates over the next period (if the controller
  listens, ``observe_applied``; a controller with no observer ignores it);
- the one sampled step of a state w = [z (4n), ...] whose first part is the velocity observer
  (7)-(14): :class:`SampledStep`, w <- w + h S(q) ẇ (module :mod:`fjrobots.control.realtime`
  derives S: forward Euler, S = I, except that ``"semi-implicit"`` takes the observer's link
  friction at the end of the step, (M + h F)^-1 M on z2).

A subclass implements ``_evaluate`` (the law at a new measurement, returning the command) and,
if it has state, ``_start`` (what ``reset`` sets up) and ``_substep`` (one step of length h of
its state), if it listens ``_hold`` (the applied torque), and builds itself for a sampled loop
with :meth:`SampledController.from_loop`. :func:`~fjrobots.control.registry.register_controller`
names it for the sampled loop, the studies and the command line.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple, Protocol, runtime_checkable

import numpy as np

from fjrobots._validation import vector
from fjrobots.exceptions import InvalidParameterError

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = [
    "DISCRETISATIONS",
    "ImplicitFriction",
    "RealTimeController",
    "SampledController",
    "SampledStep",
    "check_reference_joints",
    "check_step_time",
    "control_period",
    "implicit_friction",
    "implicit_friction_step",
    "measured_positions",
    "sampled_step",
]

#: The ways a sampled controller may advance its state over one period (module
#: :mod:`fjrobots.control.realtime` compares them); the first is the default.
DISCRETISATIONS = ("semi-implicit", "euler", "rk4", "zoh")


@runtime_checkable
class RealTimeController(Protocol):
    """A sampled-data controller (what the sampled loop calls).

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


# -- the checks ------------------------------------------------------------------------------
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


def _substeps(substeps) -> int:
    if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
        raise InvalidParameterError(f"substeps is {substeps!r}; it must be an integer >= 1.")
    return int(substeps)


# -- the sampled step ------------------------------------------------------------------------
def implicit_friction_step(M: np.ndarray, F: np.ndarray, h: float, dz2: np.ndarray) -> np.ndarray:
    """The semi-implicit observer step from the explicit one: (M + h F)^-1 M dz2.

    Args:
        M: Nominal M(q) at the held measurement [kg m^2], (n, n), symmetric positive definite.
        F: Link friction [N m s/rad], (n,) (a diagonal), >= 0.
        h: Step [s].
        dz2: The forward-Euler increment h ż2 of the observer's z2 [rad/s], (n,) (or (n, k):
            k increments, e.g. the identity for the step's matrix).

    Returns:
        The increment with the friction -M^-1 F v̂ taken at the end of the step
        (:mod:`fjrobots.control.realtime` derives it).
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


class SampledStep:
    """One step of a sampled controller's state w = [z (4n), rest] with the measurement held:
    w <- w + h S(q) ẇ, where S = I (forward Euler) except on the observer's z2 (w[n:2n]),
    where ``"semi-implicit"`` takes the link friction at the end of the step:
    S_z2 = (M(q) + h F)^-1 M(q), M the nominal model's mass matrix at the held q.

    Args:
        robot: The model the observer believes in (its F and M(q); read when the step is
            taken, so a model whose parameters change on line is followed).
        discretisation: ``"semi-implicit"`` or ``"euler"`` (on a robot with F = 0 the two are
            one step, bit for bit).
    """

    def __init__(self, robot: FlexibleJointRobot, discretisation: str) -> None:
        self.n = robot.n
        self.friction = implicit_friction(robot, discretisation)  # None: forward Euler

    @property
    def implicit(self) -> bool:
        """Whether any term is taken implicitly (False: forward Euler, S = I)."""
        return self.friction is not None

    def increment(self, q: np.ndarray, h: float, rate: np.ndarray) -> np.ndarray:
        """h S(q) ẇ for the rate ``rate`` = ẇ (m,) (or (m, k): k rates at once), m >= 2n."""
        dw = h * np.asarray(rate, dtype=float)
        if self.friction is not None:
            n = self.n
            dw[n : 2 * n] = self.friction.step(q, h, dw[n : 2 * n])
        return dw

    def matrix(self, q: np.ndarray, h: float, size: int) -> np.ndarray:
        """S(q) (size, size): the identity but (M + h F)^-1 M on the z2 block."""
        S = np.eye(size)
        if self.friction is not None:
            n = self.n
            S[n : 2 * n, n : 2 * n] = self.friction.step(q, h, np.eye(n))
        return S


def sampled_step(robot: FlexibleJointRobot, discretisation: str) -> SampledStep:
    """The one sampled step of an observer-based controller's state on ``robot`` for
    ``discretisation`` (:class:`SampledStep`): what the steppers take, and what a
    linearisation of the sampled loop must take."""
    return SampledStep(robot, discretisation)


# -- the base class --------------------------------------------------------------------------
class SampledController:
    """The base of the sampled controllers (module docstring).

    Args:
        robot: The nominal model (what the controller believes in).
        reference: q_d(t) (with q̇_d, q̈_d where the law uses them).
        rate: Nominal call rate [Hz]: the step is h = 1/rate / substeps.
        discretisation: How the state is advanced over a period, one of
            :attr:`discretisations` (None: the first).
        substeps: Steps per nominal period, >= 1.
        observe_applied: Whether the torque reported by :meth:`applied` is the one the state
            integrates (True) or the report is ignored (False: the controller integrates its
            own command).
    """

    #: The registered name (:func:`~fjrobots.control.registry.register_controller` sets it).
    name: str = ""
    #: True only for a controller handed the true velocities (``step(..., v=, vm=)``).
    uses_true_velocity = False
    #: The discretisations this controller advances its state by; the first is the default.
    discretisations: tuple[str, ...] = ("semi-implicit", "euler")

    def __init__(self, robot: FlexibleJointRobot, reference, *, rate: float = 1000.0,
                 discretisation: str | None = None, substeps: int = 1,
                 observe_applied: bool = True) -> None:  # fmt: skip
        check_reference_joints(robot, reference)
        self.robot, self.reference, self.n = robot, reference, robot.n
        self.dt = control_period(rate)
        self.discretisation = self._check_discretisation(discretisation)
        self.substeps = _substeps(substeps)
        self.observe_applied = bool(observe_applied)
        self._t: float | None = None

    def _check_discretisation(self, d: str | None) -> str:
        allowed = self.discretisations
        if d is None:
            return allowed[0]
        if d not in DISCRETISATIONS:
            raise InvalidParameterError(
                f"discretisation {d!r} is unknown; choose one of {', '.join(DISCRETISATIONS)}."
            )
        if d not in allowed:
            raise InvalidParameterError(
                f"{self.name or type(self).__name__} steps its state "
                f"{' or '.join(map(repr, allowed))}, not {d!r}; choose one of those."
            )
        return d

    @classmethod
    def loop_options(cls, loop) -> dict:
        """The constructor options a sampled ``loop`` sets (a
        :class:`~fjrobots.simulation.sampled.RealisticLoop`): its rate, discretisation,
        substeps, and whether the controller listens to the applied torque
        (``loop.limit_known``)."""
        return {"rate": loop.rate, "discretisation": loop.discretisation,
                "substeps": loop.substeps, "observe_applied": loop.limit_known}  # fmt: skip

    @classmethod
    def from_loop(cls, model, gains, reference, loop, **options):
        """The controller on the nominal ``model`` with ``gains`` tracking ``reference`` in the
        sampled ``loop``; ``options``: the class's own keyword options (none here)."""
        return cls(model, gains, reference, **cls.loop_options(loop), **options)

    # -- the calls -----------------------------------------------------------------------------
    def reset(self, q_meas, qm_meas, t: float = 0.0, **start) -> None:
        """Start (or restart) at time ``t`` [s] from the measured positions [rad], (n,) each;
        ``start``: the subclass's start options (an observer start ``z``, say)."""
        q = np.array(vector(q_meas, self.n, "q_meas"))
        qm = np.array(vector(qm_meas, self.n, "qm_meas"))
        self._t = float(t)
        self._start(self._t, q, qm, **start)

    def step(self, t: float, q_meas, qm_meas, **measured) -> np.ndarray:
        """Advance to ``t`` [s] with the previous inputs held, then return the torque u [N m]
        (n,) for the new measurement (a copy: the caller may keep it)."""
        t = check_step_time(self._t, t)
        q, qm = measured_positions(self.n, q_meas, qm_meas)
        if t > self._t:
            self._advance(self._t, t)
        self._t = t
        return self._evaluate(t, q, qm, **measured)

    def substeps_over(self, span: float, per_period: int | None = None) -> tuple[int, float]:
        """(m, h): the number of equal steps over ``span`` [s] and their length (m >= 1, the
        steps no longer than dt / ``per_period``, default :attr:`substeps`)."""
        k = self.substeps if per_period is None else per_period
        m = max(1, math.ceil(span / self.dt * k - 1e-9))
        return m, span / m

    def _advance(self, t0: float, t1: float) -> None:
        """The state from t0 to t1 in :meth:`substeps_over` steps, inputs held."""
        m, h = self.substeps_over(t1 - t0)
        for i in range(m):
            self._substep(t0 + i * h, h, i)

    def applied(self, u) -> None:
        """The torque the actuators apply from the last call on [N m], (n,): integrated over
        the next period instead of the command, if the controller listens
        (``observe_applied``)."""
        if self._t is None:
            raise InvalidParameterError("Call reset(q_meas, qm_meas, t) before applied().")
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n,):
            raise InvalidParameterError(
                f"applied torque must have shape ({self.n},); got {u.shape}."
            )
        self._hold(u)

    def _hold(self, u: np.ndarray) -> None:
        """Take the reported applied torque (:meth:`applied`); default: ignore it."""

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """Current link and motor velocity estimates (v_hat, vm_hat) [rad/s], (n,) each;
        zeros where a controller has none."""
        return np.zeros(self.n), np.zeros(self.n)

    def internal_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(z (4n,), xf (3n,)): observer and filter states; zeros where there are none."""
        return np.zeros(4 * self.n), np.zeros(3 * self.n)

    def parameter_estimates(self) -> dict[str, np.ndarray]:
        """No model parameter is estimated on line: ``{}``."""
        return {}

    # -- what a subclass implements --------------------------------------------------------------
    def _start(self, t: float, q: np.ndarray, qm: np.ndarray, **start) -> None:
        """Set the state up at ``reset`` (t, the measured positions, the start options);
        default: nothing (a controller with no state)."""

    def _evaluate(self, t: float, q: np.ndarray, qm: np.ndarray, **measured) -> np.ndarray:
        """The law at the new measurement: the command u [N m] (n,)."""
        raise NotImplementedError

    def _substep(self, t: float, h: float, i: int) -> None:
        """One step of length h from t with the inputs held (i: its index in the call; from
        i = 1 on the law is evaluated again at the held inputs first); default: nothing (a
        controller with no state between calls)."""
