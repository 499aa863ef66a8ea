"""A scenario: everything one closed-loop simulation needs, frozen and validated once."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from fjrobots._validation import ArrayLike, check_recorded_size, positive_scalar, vector
from fjrobots.control.gains import Gains
from fjrobots.exceptions import InvalidParameterError, ScenarioError
from fjrobots.options import nested, validate
from fjrobots.reference.joint import Reference, SinusoidReference
from fjrobots.simulation.loop import StartOptions
from fjrobots.simulation.methods import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL, METHODS

if TYPE_CHECKING:  # the plant pulls in Pinocchio: imported where a robot is built
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = [
    "GainRule",
    "InitialState",
    "IntegratorOptions",
    "Scenario",
    "paper_robot",
    "paper_scenario",
]


#: Smallest spacing of recorded samples [s] (:meth:`Scenario.output_times`).
MIN_SAMPLE_GAP = 1e-9

#: Section 4's flexible-joint parameters.
PAPER_J, PAPER_B, PAPER_KM = 0.5, 0.02, 15.0  # [kg m^2], [N m s/rad], [N m/rad]


@dataclass(frozen=True, kw_only=True)
class InitialState:
    """Initial plant state and observer start.

    Attributes:
        q: Link positions q(0) [rad], (n,).
        v: Link velocities [rad/s], (n,) or scalar.
        qm: Motor positions [rad]; ``None`` means qm(0) = q(0) (springs unloaded).
        vm: Motor velocities [rad/s].
        observer: Observer start: ``"zero"`` (z(0) = 0, the paper preset), ``"measured"``
            (z = [q, 0, qm, 0]: positions from the sensors, velocities assumed zero),
            ``"exact"`` (z = [q, v, qm, vm], zero estimation error) or an array (4n,).
    """

    q: ArrayLike
    v: ArrayLike = 0.0
    qm: ArrayLike | None = None
    vm: ArrayLike = 0.0
    observer: Literal["zero", "measured", "exact"] | ArrayLike = "zero"

    def resolve(self, n: int) -> dict[str, np.ndarray]:
        """The initial vectors for n joints: q, v, qm, vm (n,) and z (4n,)."""
        q = vector(self.q, n, "initial q")
        v = vector(self.v, n, "initial v")
        qm = q if self.qm is None else vector(self.qm, n, "initial qm")
        vm = vector(self.vm, n, "initial vm")
        if isinstance(self.observer, str):
            if self.observer == "zero":
                z = np.zeros(4 * n)
            elif self.observer == "exact":
                z = np.concatenate((q, v, qm, vm))
            elif self.observer == "measured":
                z = np.concatenate((q, np.zeros(n), qm, np.zeros(n)))
            else:
                raise ScenarioError(
                    f"observer start {self.observer!r} is not 'zero', 'measured', 'exact' or an "
                    f"array of {4 * n} numbers."
                )
        else:
            z = np.asarray(self.observer, dtype=float)
            if z.shape != (4 * n,) or not np.all(np.isfinite(z)):
                raise ScenarioError(
                    f"observer start has shape {z.shape}; it must be 4n = {4 * n} finite "
                    "numbers [z1, z2, z3, z4], or 'zero' / 'exact'."
                )
        return {"q": q, "v": v, "qm": qm, "vm": vm, "z": z}


@dataclass(frozen=True, kw_only=True)
class IntegratorOptions:
    """How the closed loop is integrated.

    Attributes:
        method: Radau9 (default: fjrobots' 5-stage Radau IIA, order 9, :mod:`fjrobots.radau`,
            on the fused path; where that path is not available, the analytic backend or
            ``fast=False``, scipy's 3-stage Radau runs instead at the same tolerances); Radau
            (implicit, L-stable, order 5; on the fused path fjrobots' own Radau IIA, scipy's
            method with batched stages and compiled algebra, elsewhere scipy's); or a
            ``scipy.integrate`` method: BDF, LSODA, RK45, DOP853, RK23. The implicit ones
            get the exact Jacobian on the fused path.
        rtol: Relative tolerance. The default 2e-7 (with Radau9) gives q to ~1e-11 rad and
            u to ~6e-3 N m after the first second on the paper's run, against an rtol 1e-10
            run, in ~440 steps (Radau at rtol 1e-6: 1.5e-3 N m in ~6100 steps; see
            benchmarks/README.md, "The default integrator").
        atol: Absolute tolerance.
        max_step: Largest step [s].
        divergence_bound: A state component beyond this magnitude stops the run as diverged.
        error_bound: A tracking error |q_i - q_d,i| beyond this [rad or m] stops the run as
            diverged: one number or one per joint; ``None`` (default): twice the joint's
            range (π rad / 1 m for a joint without finite limits). Both drivers (ideal and
            sampled) use it; see :mod:`fjrobots.simulation.divergence`.
        growth_check: Whether a tracking error that keeps growing over the last half of the
            run marks it as diverged (default True; see :mod:`fjrobots.simulation.divergence`).
    """

    method: str = DEFAULT_METHOD
    rtol: float = DEFAULT_RTOL
    atol: float = DEFAULT_ATOL
    max_step: float = np.inf
    divergence_bound: float = 1e8
    error_bound: float | tuple[float, ...] | None = None
    growth_check: bool = True

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InvalidParameterError(
                f"Integrator method {self.method!r} is unknown; choose one of {', '.join(METHODS)}."
            )
        positive_scalar(self.rtol, "rtol")
        positive_scalar(self.atol, "atol")
        if not self.max_step > 0:
            raise InvalidParameterError(f"max_step is {self.max_step!r}; it must be > 0.")
        positive_scalar(self.divergence_bound, "divergence_bound")
        b = self.error_bound
        if b is not None:
            arr = np.atleast_1d(np.asarray(b, dtype=float)) if _numeric(b) else None
            if arr is None or arr.ndim != 1 or not np.all(np.isfinite(arr) & (arr > 0)):
                raise InvalidParameterError(
                    f"error_bound is {b!r}; give a number > 0 [rad or m], one per joint, or "
                    "None for twice each joint's range."
                )
            object.__setattr__(self, "error_bound",
                               float(arr[0]) if np.ndim(b) == 0 else tuple(arr))
        if not isinstance(self.growth_check, bool | np.bool_):
            raise InvalidParameterError(
                f"growth_check is {self.growth_check!r}; give True or False."
            )


def _numeric(b) -> bool:
    try:
        np.asarray(b, dtype=float)
    except (TypeError, ValueError):
        return False
    return not isinstance(b, str | bool)


@dataclass(frozen=True, kw_only=True)
class GainRule:
    """Gains designed when the run starts, for the scenario's robot, reference and loop
    (:func:`fjrobots.control.design.design_gains`: every filter inside what the control rate
    allows), with ``overrides`` (gain name -> value) laid over them.

    Attributes:
        parameters: The rule's scale parameters
            (:class:`~fjrobots.control.design.DesignParameters`); None: its defaults.
        overrides: Gains set by hand, as ``((name, value), ...)`` or a mapping.
    """

    parameters: object = None
    overrides: tuple[tuple[str, object], ...] = ()

    def __post_init__(self) -> None:
        items = self.overrides.items() if isinstance(self.overrides, dict) else self.overrides
        object.__setattr__(self, "overrides", tuple((str(k), v) for k, v in items))
        if self.overrides:
            Gains.paper().replace(**dict(self.overrides))  # a bad name or value: refused now

    def design(self, robot: FlexibleJointRobot, reference: Reference,
               rate: float | None) -> Gains:  # fmt: skip
        """The gains for ``robot`` along ``reference`` at ``rate`` [Hz] (None: ideal loop)."""
        from fjrobots.control.design import design_gains

        g = design_gains(robot, reference=reference, rate=rate, parameters=self.parameters).gains
        return g.replace(**dict(self.overrides)) if self.overrides else g


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One closed-loop run.

    Attributes:
        robot: The plant, integrated as the truth.
        gains: Observer and controller gains, or a :class:`GainRule` (default): gains
            designed for the nominal model, the reference and the loop's rate. After
            construction ``gains`` always holds concrete :class:`Gains`; the rule is kept in
            :attr:`rule`, and a scenario made from this one with another loop, reference or
            robot (:meth:`replace`) is designed again for them.
        reference: q_d(t); its ``n`` must equal the robot's.
        initial: Initial state and observer start.
        t_final: Horizon [s], > 0.
        model: The nominal model used by observer and controller; ``None`` = the plant.
        integrator: Integration options.
        output_dt: Spacing of the recorded samples [s].
        fine_output_dt: Finer spacing used over the first ``fine_output_window`` seconds,
            where the torque spikes [s].
        fine_output_window: Length of that finer window [s]; 0 to disable.
        loop: ``None`` (default): the ideal continuous loop (the paper's DSC, integrated with
            ``integrator``); a :class:`~fjrobots.simulation.loop.RealisticLoop`: the sampled
            loop (its rate, sensors, actuators, mismatch and controller).
        start: How the run starts in either loop
            (:class:`~fjrobots.simulation.loop.StartOptions`: the soft start).
        name: A label for reports.
    """

    robot: FlexibleJointRobot
    reference: Reference
    initial: InitialState
    gains: Gains | GainRule = field(default_factory=GainRule)
    rule: GainRule | None = None
    designed_for: tuple = field(default=(), repr=False, compare=False)
    t_final: float = 10.0
    model: FlexibleJointRobot | None = None
    integrator: IntegratorOptions = field(default_factory=IntegratorOptions)
    output_dt: float = 1e-3
    fine_output_dt: float = 1e-5
    fine_output_window: float = 0.05
    loop: object = None
    start: StartOptions = nested(StartOptions, "how the run starts, in either loop")
    name: str = ""

    def __post_init__(self) -> None:
        n = self.robot.n
        positive_scalar(self.t_final, "t_final")
        positive_scalar(self.output_dt, "output_dt")
        positive_scalar(self.fine_output_dt, "fine_output_dt")
        positive_scalar(self.fine_output_window, "fine_output_window", allow_zero=True)
        window = min(self.fine_output_window, self.t_final)
        check_recorded_size(self.t_final / self.output_dt + window / self.fine_output_dt + 2, n,
                            f"t_final = {self.t_final:g} s at output_dt = {self.output_dt:g} s "
                            f"(fine_output_dt = {self.fine_output_dt:g} s over the first "
                            f"{window:g} s)")  # fmt: skip
        if self.reference.n != n:
            raise ScenarioError(
                f"The reference has {self.reference.n} joints but the robot has {n}."
            )
        if self.model is not None and self.model.n != n:
            raise ScenarioError(
                f"The nominal model has {self.model.n} joints but the plant has {n}."
            )
        self.initial.resolve(n)  # validate now, not mid-run
        validate(self)  # the start's type
        if self.loop is not None:
            from fjrobots.simulation.loop import RealisticLoop

            if not isinstance(self.loop, RealisticLoop):
                raise ScenarioError(
                    "loop must be None (the ideal loop) or a fjrobots RealisticLoop."
                )
            self.loop.periods(self.t_final)  # the rate must divide the horizon
        self._design()

    def _design(self) -> None:
        """Concrete gains: a :class:`GainRule` designed (again, where the nominal model, the
        reference or the rate changed since) for this scenario."""
        if isinstance(self.gains, GainRule):
            object.__setattr__(self, "rule", self.gains)
        elif not isinstance(self.gains, Gains):
            raise ScenarioError("gains must be a fjrobots Gains or a GainRule.")
        key = (self.nominal, self.reference, self.rate)
        done = self.designed_for
        if self.rule is not None and not (
            isinstance(self.gains, Gains) and len(done) == 3 and done[0] is key[0]
            and done[1] is key[1] and done[2] == key[2]
        ):  # fmt: skip
            object.__setattr__(self, "gains", self.rule.design(*key))
            object.__setattr__(self, "designed_for", key)
        self.gains.check_joints(self.robot.n, self.robot.joint_names)

    @property
    def rate(self) -> float | None:
        """The control rate [Hz] of the sampled loop, or None for the ideal loop."""
        return None if self.loop is None else self.loop.rate

    @property
    def controller(self) -> str:
        """The controller's name (the ideal loop runs the paper's DSC)."""
        return "dsc" if self.loop is None else self.loop.controller

    @property
    def nominal(self) -> FlexibleJointRobot:
        """The model the observer and controller use."""
        return self.robot if self.model is None else self.model

    def replace(self, **changes) -> Scenario:
        """A copy with ``changes``; gains given as :class:`Gains` replace the rule (they are
        kept as given), a :class:`GainRule` replaces it."""
        if "gains" in changes and "rule" not in changes:
            changes["rule"] = None
        return dataclasses.replace(self, **changes)

    def output_times(self) -> np.ndarray:
        """Recorded sample times, shape (N,), from 0 to t_final inclusive.

        Strictly increasing with no two samples closer than :data:`MIN_SAMPLE_GAP`: the fine
        and coarse grids meet where their points coincide up to rounding (0.001 vs
        100 * 1e-5), and such a pair would make finite differences of the samples blow up.
        """
        T = self.t_final
        fine_end = min(self.fine_output_window, T)
        fine = self.fine_output_dt * np.arange(math.ceil(fine_end / self.fine_output_dt))
        coarse = self.output_dt * np.arange(math.ceil(T / self.output_dt))
        t = np.concatenate((fine, coarse[coarse >= fine_end], [T]))
        t = np.unique(t[(t >= 0.0) & (t <= T)])
        keep = np.append(np.diff(t) > MIN_SAMPLE_GAP, True)  # of a close pair keep the later
        return t[keep]


def paper_robot(
    *,
    backend: Literal["pinocchio", "analytic"] = "pinocchio",
    urdf: str | os.PathLike | None = None,
    F: ArrayLike = 0.0,
    J: ArrayLike = PAPER_J,
    B: ArrayLike = PAPER_B,
    Km: ArrayLike = PAPER_KM,
) -> FlexibleJointRobot:
    """The paper's three-link flexible-joint arm.

    Args:
        backend: ``"pinocchio"`` (from the URDF) or ``"analytic"`` (Appendix II).
        urdf: A URDF to use instead of the bundled one (pinocchio backend only).
        F: Link friction [N m s/rad] (not given in the paper; 0 by default).
        J, B, Km: Motor inertia, motor damping, joint stiffness (Section 4's values).
    """
    from fjrobots.model.analytic import ThreeLinkArmModel
    from fjrobots.model.plant import FlexibleJointRobot

    if backend == "analytic":
        if urdf is not None:
            raise InvalidParameterError(
                "A URDF was given with backend 'analytic'; the analytic model has no URDF. "
                "Use backend 'pinocchio' to load a URDF."
            )
        rigid = ThreeLinkArmModel()
    elif backend == "pinocchio":
        from fjrobots.model.loading import load_rigid_model
        from fjrobots.model.urdf import paper_urdf_path

        rigid = load_rigid_model(paper_urdf_path() if urdf is None else urdf)
    else:
        raise InvalidParameterError(
            f"backend {backend!r} is unknown; choose 'pinocchio' or 'analytic'."
        )
    return FlexibleJointRobot(rigid, J=J, B=B, Km=Km, F=F)


def paper_scenario(
    *,
    backend: Literal["pinocchio", "analytic"] = "pinocchio",
    urdf: str | os.PathLike | None = None,
    t_final: float = 10.0,
    q0: ArrayLike = 0.5,
    F: ArrayLike = 0.0,
    observer: Literal["zero", "exact"] | ArrayLike = "zero",
    integrator: IntegratorOptions | None = None,
) -> Scenario:
    """Section 4's simulation: the arm at rest at q(0) = qm(0) = q0, observer started at z = 0.

    The paper's initial value was lost in extraction; 0.5 rad on every joint is used.
    """
    robot = paper_robot(backend=backend, urdf=urdf, F=F)
    if robot.n != 3:
        raise ScenarioError(
            f"The paper scenario needs a three-joint arm; {urdf} has {robot.n} controlled joints."
        )
    return Scenario(
        robot=robot,
        gains=Gains.paper(),
        reference=SinusoidReference.paper(),
        initial=InitialState(q=q0, observer=observer),
        t_final=t_final,
        integrator=IntegratorOptions() if integrator is None else integrator,
        name=f"paper ({backend})",
    )
