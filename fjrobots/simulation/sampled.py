"""The sampled-data ("realistic") loop: a real-time controller at a fixed rate, a continuous plant.

At each sample time t_k = k / rate the positions are measured (optionally with Gaussian noise,
encoder quantisation and a delay of whole samples), the controller's ``step`` returns a torque,
the torque is clipped to the joint limits and held (zero-order hold) while the plant alone is
integrated in continuous time over [t_k, t_k+1] (restarted at every sample, since u jumps
there) with scipy's RK45 method compiled around one ``pin.aba`` per evaluation
(:mod:`fjrobots.simulation.plant_rk`: the same steps as ``scipy.integrate.RK45``) or another
``scipy.integrate`` solver. Everything is optional; :meth:`RealisticLoop.paper`
(the defaults) has no noise, no quantisation, no delay, no limit and no mismatch.

The controller sees only what a real one would: the (corrupted) measured positions; only the
full-state baseline, which says so (``uses_true_velocity``), is also handed the true
velocities, delayed like the positions.

Entry point: :func:`simulate_sampled` returns a :class:`SampledResult`, a
:class:`~fjrobots.simulation.result.SimulationResult` whose ``u`` is the held torque actually
applied, plus the commanded torque, the measurements and the time each joint spent saturated.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy import integrate

from fjrobots._validation import check_recorded_size, per_joint, positive_scalar
from fjrobots.control.realtime import DISCRETISATIONS, RealTimeController
from fjrobots.exceptions import (
    InvalidParameterError,
    ScenarioError,
    SimulationDivergedError,
    SimulationError,
)
from fjrobots.model.mismatch import ModelMismatch
from fjrobots.reference.cartesian import task_space_series
from fjrobots.reference.joint import SoftStartReference
from fjrobots.simulation.controllers import build_controller, resolve_torque_limit
from fjrobots.simulation.divergence import DivergenceMonitor
from fjrobots.simulation.plant_rk import LeanRK45, lean_rk45_supports
from fjrobots.simulation.result import SampledResult
from fjrobots.simulation.scenario import Scenario
from fjrobots.simulation.simulate import (
    load_compiled,
    progress_reporter,
    run_metadata,
    run_outcome,
)

__all__ = [
    "PLANT_METHODS",
    "RealisticLoop",
    "SampledResult",
    "check_start_torque",
    "simulate_sampled",
]

#: Solvers accepted for the plant between samples.
PLANT_METHODS = {
    "RK45": integrate.RK45,
    "DOP853": integrate.DOP853,
    "LSODA": integrate.LSODA,
    "Radau": integrate.Radau,
}

#: Relative slack allowed when checking that the rate divides the horizon.
_DIVIDE_TOL = 1e-9


@dataclass(frozen=True, kw_only=True)
class RealisticLoop:
    """Options of the sampled-data loop. The defaults are the paper preset: all effects off.

    Attributes:
        rate: Control rate [Hz]: the observer and controller run every 1/rate s; the horizon
            must be a whole number of periods.
        noise_q: Standard deviation of the Gaussian noise on the measured link positions
            [rad], >= 0.
        noise_qm: Same for the motor positions [rad], >= 0.
        counts_per_rev: Encoder resolution [counts per revolution]; the measured positions
            are rounded to multiples of 2 pi / counts_per_rev (after the noise is added).
            ``None``: no quantisation.
        delay: Measurement delay in whole samples, >= 0: the controller at t_k receives the
            measurement taken at t_{k-delay} (the one at t = 0 before that).
        torque_limit: |u_i| <= limit_i applied to the plant [N m]: ``None`` (no limit), a
            positive number, a list of n positive numbers, or ``"urdf"`` (the URDF's
            ``effort`` limits, Pinocchio backend).
        limit_known: Whether the DSC (built by name) listens to the applied torque. The
            loop clips the command to the limit and reports the result to every controller
            (``applied``). False (default, the paper's controller, which knows nothing of
            limits): the DSC's observer integrates its unclipped command. True: it integrates
            the clipped torque (the true one). A ready controller object keeps its own
            setting (``RealTimeDSC(observe_applied=...)``). Measured on the paper's arm
            (benchmarks/README.md), True is *less* robust: with a correct motor-velocity
            estimate the saturated law winds up (its filters and surfaces keep demanding) and
            diverges for limits of 300-1000 N m, where the unaware one, whose observer
            believes the motor obeyed, recovers.
        torque_rate_limit: |du_i/dt| <= R_i applied to the plant [N m/s]: ``None`` (no limit),
            a positive number or n of them. The actuator moves the held torque by at most
            R_i / rate per sample (the first sample is limited in magnitude only).
            ``dsc-aw`` knows it (and the magnitude limit); the other controllers do not.
        soft_start: Settle time of the soft start [s]; 0 (default, the paper's start): off.
            > 0: the controller is built on a reference that leaves the first measured
            position at rest and blends into q_d over this time
            (:class:`~fjrobots.reference.joint.SoftStartReference`), and its observer starts
            from the first measurement (z = [q, 0, qm, 0]) instead of the scenario's start.
        mismatch: How the plant differs from the nominal model, applied to
            ``scenario.robot`` (the nominal model stays ``scenario.nominal``).
        seed: Seed of the noise generator (``numpy.random.default_rng``): the same seed gives
            the same run bit for bit.
        discretisation: How the DSC's observer and filters are advanced over a period:
            ``"semi-implicit"`` (default: forward Euler with the observer's link friction
            implicit), ``"euler"``, ``"rk4"`` or ``"zoh"`` (see
            :mod:`fjrobots.control.realtime`, which says why).
        substeps: Integration steps per period for the DSC internal state, >= 1.
        plant_method: Solver for the plant between samples (RK45, DOP853, LSODA, Radau).
        plant_rtol, plant_atol: Its tolerances.
        divergence_bound: A plant state beyond this magnitude stops the run as diverged.
    """

    rate: float = 1000.0
    noise_q: float = 0.0
    noise_qm: float = 0.0
    counts_per_rev: int | None = None
    delay: int = 0
    torque_limit: float | Sequence[float] | Literal["urdf"] | None = None
    limit_known: bool = False
    torque_rate_limit: float | Sequence[float] | None = None
    soft_start: float = 0.0
    mismatch: ModelMismatch = field(default_factory=ModelMismatch)
    seed: int = 0
    discretisation: Literal["semi-implicit", "euler", "rk4", "zoh"] = "semi-implicit"
    substeps: int = 1
    plant_method: str = "RK45"
    plant_rtol: float = 1e-8
    plant_atol: float = 1e-10
    divergence_bound: float = 1e8

    def __post_init__(self) -> None:
        rate = positive_scalar(self.rate, "rate")
        object.__setattr__(self, "rate", rate)
        for name in ("noise_q", "noise_qm"):
            v = getattr(self, name)
            try:
                x = float(v)
            except (TypeError, ValueError) as e:
                raise InvalidParameterError(f"{name} must be a number [rad], got {v!r}.") from e
            if not math.isfinite(x) or x < 0:
                raise InvalidParameterError(
                    f"{name} is {v!r}; a noise standard deviation must be >= 0 [rad] "
                    "(0 for no noise)."
                )
            object.__setattr__(self, name, x)
        c = self.counts_per_rev
        if c is not None and (isinstance(c, bool) or not isinstance(c, int | np.integer) or c < 1):
            raise InvalidParameterError(
                f"counts_per_rev is {c!r}; it must be a whole number of encoder counts per "
                "revolution >= 1, or None for no quantisation."
            )
        d = self.delay
        if isinstance(d, bool) or not isinstance(d, int | np.integer) or d < 0:
            raise InvalidParameterError(
                f"delay is {d!r}; it must be a whole number of samples >= 0."
            )
        lim = self.torque_limit
        if lim is not None and not (isinstance(lim, str) and lim == "urdf"):
            if isinstance(lim, str):
                raise InvalidParameterError(
                    f"torque_limit {lim!r} is unknown; give a number, a list, 'urdf' or None."
                )
            arr = np.atleast_1d(np.asarray(lim, dtype=float))
            if arr.ndim != 1 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise InvalidParameterError(
                    f"torque_limit is {lim!r}; every limit must be a finite number > 0 [N m] "
                    "(use None for no limit)."
                )
            object.__setattr__(
                self, "torque_limit", float(arr[0]) if np.ndim(lim) == 0 else tuple(arr)
            )
        rl = self.torque_rate_limit
        if rl is not None:
            arr = np.atleast_1d(np.asarray(rl, dtype=float)) if not isinstance(rl, str) else None
            if arr is None or arr.ndim != 1 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise InvalidParameterError(
                    f"torque_rate_limit is {rl!r}; every rate limit must be a finite number > 0 "
                    "[N m/s] (leave it out for no rate limit)."
                )
            object.__setattr__(
                self, "torque_rate_limit", float(arr[0]) if np.ndim(rl) == 0 else tuple(arr)
            )
        object.__setattr__(
            self, "soft_start", positive_scalar(self.soft_start, "soft_start", allow_zero=True)
        )
        if not isinstance(self.limit_known, bool | np.bool_):
            raise InvalidParameterError(f"limit_known is {self.limit_known!r}; give True or False.")
        if not isinstance(self.mismatch, ModelMismatch):
            raise InvalidParameterError("mismatch must be a fjrobots.ModelMismatch.")
        if self.discretisation not in DISCRETISATIONS:
            raise InvalidParameterError(
                f"discretisation {self.discretisation!r} is unknown; choose one of "
                f"{', '.join(DISCRETISATIONS)}."
            )
        s = self.substeps
        if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 1:
            raise InvalidParameterError(f"substeps is {s!r}; it must be an integer >= 1.")
        if self.plant_method not in PLANT_METHODS:
            raise InvalidParameterError(
                f"plant_method {self.plant_method!r} is unknown; choose one of "
                f"{', '.join(PLANT_METHODS)}."
            )
        positive_scalar(self.plant_rtol, "plant_rtol")
        positive_scalar(self.plant_atol, "plant_atol")
        positive_scalar(self.divergence_bound, "divergence_bound")

    @classmethod
    def paper(cls, *, rate: float = 1000.0) -> RealisticLoop:
        """The paper's assumptions at a sampled rate: no noise, limit, delay or mismatch."""
        return cls(rate=rate)

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate

    @property
    def quantum(self) -> float | None:
        """Encoder step [rad], or None."""
        return None if self.counts_per_rev is None else 2.0 * math.pi / self.counts_per_rev

    def replace(self, **changes) -> RealisticLoop:
        import dataclasses

        return dataclasses.replace(self, **changes)

    def periods(self, t_final: float) -> int:
        """Number of control periods in ``t_final``; raises if it is not a whole number."""
        x = t_final * self.rate
        k = round(x)
        if k < 1 or abs(x - k) > _DIVIDE_TOL * max(1.0, x):
            lo, hi = math.floor(x), math.ceil(x)
            raise ScenarioError(
                f"t_final = {t_final:g} s is {x:.6g} control periods at {self.rate:g} Hz, not a "
                f"whole number: choose t_final = {max(lo, 1) / self.rate:g} or "
                f"{max(hi, 1) / self.rate:g} s, or a rate that divides the horizon."
            )
        return k


def simulate_sampled(
    scenario: Scenario,
    loop: RealisticLoop | None = None,
    *,
    controller: str | RealTimeController = "dsc",
    progress: bool | Callable[[float, float], None] = False,
    throw: bool = True,
    adaptation=None,
) -> SampledResult:
    """Run ``scenario`` as a sampled-data loop.

    Args:
        scenario: Plant (``scenario.robot``), nominal model, gains, reference, initial state,
            horizon. Of ``scenario.integrator`` only ``error_bound`` and ``growth_check`` are used
            (the divergence checks); it and the output spacings are otherwise unused: the
            plant solver is ``loop.plant_method`` and one row is recorded per sample.
        loop: Sampling, sensor, limit and mismatch options; default :meth:`RealisticLoop.paper`.
        controller: A name from :data:`fjrobots.simulation.controllers.CONTROLLERS` (built on
            the nominal model with the scenario's gains and reference, at ``loop.rate``) or a ready
            :class:`~fjrobots.control.realtime.RealTimeController`.
        progress: ``True`` for a tqdm bar on stderr, or a callable ``progress(t, t_final)``.
        throw: If False, a diverging run returns the samples so far with ``success=False``
            and ``status="diverged"``.
        adaptation: :class:`~fjrobots.control.adaptive.AdaptationGains` for the controller
            named ``dsc-adaptive`` (default: its defaults); refused with another controller.

    Raises:
        ScenarioError: the horizon is not a whole number of control periods.
        InvalidParameterError: an unknown controller name or a bad option.
        SimulationDivergedError: the plant state left ``loop.divergence_bound`` or became
            NaN, a tracking error left ``scenario.integrator.error_bound`` or kept growing
            (the checks of :mod:`fjrobots.simulation.divergence`, shared with the ideal loop).
    """

    loop = RealisticLoop.paper() if loop is None else loop
    if not isinstance(loop, RealisticLoop):
        raise InvalidParameterError("loop must be a fjrobots.RealisticLoop.")
    setup = _Setup.build(scenario, loop, controller, adaptation)
    rec = _Recorder(setup.N + 1, setup.n)
    sensor = _Sensor(loop, setup.n)
    plant = _PlantStepper(setup.plant, loop)
    report, close = progress_reporter(progress, float(scenario.t_final))
    wall0 = time.perf_counter()
    try:
        failure = _run(setup, rec, sensor, plant, report)
    finally:
        close()
    wall = time.perf_counter() - wall0
    k = rec.rows_done
    ts = setup.t_grid[:k]
    if failure is None:
        failure = setup.monitor.check_growth(ts, rec.X[:k, : setup.n] - setup.q_d_grid[:k])
    failure = _explain_rate_limit(setup, rec, failure)
    if failure is not None and throw:
        raise failure
    return _result(setup, rec, ts, failure, nfev=plant.nfev, wall=wall)


@dataclass(eq=False)
class _Setup:
    """What a sampled run is made of, checked before it starts (the controller and the tracked
    scenario are replaced at the first sample under a soft start)."""

    scenario: Scenario
    tracked: Scenario
    loop: RealisticLoop
    controller: str | RealTimeController
    adaptation: object
    ctrl: RealTimeController
    plant: object
    limit: np.ndarray | None
    rate_limit: np.ndarray | None
    init: dict
    t_grid: np.ndarray
    q_d_grid: np.ndarray
    monitor: DivergenceMonitor
    rate_bound: np.ndarray | bool = False

    @property
    def n(self) -> int:
        return self.scenario.robot.n

    @property
    def N(self) -> int:
        return self.t_grid.size - 1

    @property
    def soft(self) -> bool:
        return self.loop.soft_start > 0

    @classmethod
    def build(cls, scenario: Scenario, loop: RealisticLoop, controller,
              adaptation=None) -> _Setup:  # fmt: skip
        N = loop.periods(scenario.t_final)
        n = scenario.robot.n
        check_recorded_size(N + 1, n, f"t_final = {scenario.t_final:g} s at {loop.rate:g} Hz")
        plant = loop.mismatch.apply(scenario.robot)
        if loop.soft_start > 0 and not isinstance(controller, str):
            raise InvalidParameterError(
                "soft_start builds the controller on the first measurement; give the "
                "controller by name, or wrap your reference in SoftStartReference yourself."
            )
        if adaptation is not None and not isinstance(controller, str):
            raise InvalidParameterError(
                "adaptation gains go with a controller given by name (dsc-adaptive); a ready "
                "controller object holds its own."
            )
        ctrl = (build_controller(controller, scenario, loop, adaptation=adaptation)
                if isinstance(controller, str) else controller)  # fmt: skip
        if ctrl.n != n:
            raise InvalidParameterError(
                f"The controller has {ctrl.n} joints but the robot has {n}."
            )
        limit = resolve_torque_limit(loop, plant)
        init = scenario.initial.resolve(n)
        check_start_torque(limit, plant, init["q"])
        rate_limit = (
            None if loop.torque_rate_limit is None
            else np.array(per_joint(loop.torque_rate_limit, n, "torque_rate_limit",
                                    positive=True))
        )  # fmt: skip
        t_grid = np.arange(N + 1) * loop.dt
        t_grid[-1] = scenario.t_final
        q_d = np.asarray(scenario.reference.sample(t_grid).q, dtype=float).reshape(N + 1, n)
        monitor = DivergenceMonitor.for_scenario(scenario, state_bound=loop.divergence_bound,
                                                 hint=_HINT)  # fmt: skip
        return cls(scenario=scenario, tracked=scenario, loop=loop, controller=controller,
                   adaptation=adaptation,
                   ctrl=ctrl, plant=plant, limit=limit, rate_limit=rate_limit, init=init,
                   t_grid=t_grid, q_d_grid=q_d, monitor=monitor)  # fmt: skip

    def start(self, t: float, q_m, qm_m, v_true, vm_true) -> None:
        """At the first sample: a soft start's reference leaves the first measurement (and the
        controller is built on it); the controller is reset from the measurement."""
        if self.soft:
            ref = SoftStartReference(self.scenario.reference, q_m, self.loop.soft_start)
            self.tracked = self.scenario.replace(reference=ref)
            self.ctrl = build_controller(self.controller, self.tracked, self.loop,
                                         adaptation=self.adaptation)  # fmt: skip
            self.q_d_grid = np.asarray(ref.sample(self.t_grid).q, dtype=float).reshape(
                self.N + 1, self.n)  # fmt: skip
            self.monitor.reference = ref  # its errors, and its periodicity, are against ref
        if self.ctrl.uses_true_velocity:
            self.ctrl.reset(q_m, qm_m, t, v=v_true, vm=vm_true)
        else:
            self.ctrl.reset(q_m, qm_m, t, **({} if self.soft else {"z": self.init["z"]}))

    def limited(self, u_cmd: np.ndarray, u_hold: np.ndarray, first: bool) -> np.ndarray:
        """The torque the actuators apply for the command ``u_cmd``: the rate limit (against
        the torque held so far, not at the first sample), then the magnitude limit.
        :attr:`rate_bound` (n,) says where the rate limit changed the command."""
        u = u_cmd
        if self.rate_limit is not None and not first:
            du = self.rate_limit * self.loop.dt
            u = np.clip(u, u_hold - du, u_hold + du)
            self.rate_bound = u != u_cmd
        if self.limit is not None:
            u = np.clip(u, -self.limit, self.limit)
        return u


class _Sensor:
    """The encoders: noise, quantisation and a delay of whole samples (the true velocities go
    through the same delay, for the full-state baseline only)."""

    def __init__(self, loop: RealisticLoop, n: int) -> None:
        self.loop, self.n = loop, n
        self.rng = np.random.default_rng(loop.seed)
        self.quantum = loop.quantum
        self.buf: deque = deque(maxlen=loop.delay + 1)  # the last delay + 1 measurements

    def measure(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """(q, qm, v, vm) as the controller receives them at this sample (taken delay samples
        ago; the first measurement until then)."""
        n, loop = self.n, self.loop
        q, qm = x[:n], x[2 * n : 3 * n]
        if loop.noise_q > 0:
            q = q + self.rng.normal(0.0, loop.noise_q, n)
        if loop.noise_qm > 0:
            qm = qm + self.rng.normal(0.0, loop.noise_qm, n)
        if self.quantum is not None:
            q = np.round(q / self.quantum) * self.quantum
            qm = np.round(qm / self.quantum) * self.quantum
        self.buf.append((q, qm, x[n : 2 * n].copy(), x[3 * n :].copy()))
        return self.buf[0]


class _PlantStepper:
    """The plant alone over one sample period under a held torque (an integrator restarted at
    each sample, since u jumps there; its last step size seeds the next period's first).

    RK45 (the default) is :class:`~fjrobots.simulation.plant_rk.LeanRK45`: scipy's method and
    steps, compiled, around one ``pin.aba`` per evaluation, where it takes the tolerances
    (:func:`~fjrobots.simulation.plant_rk.lean_rk45_supports`); the other methods, and RK45
    at other tolerances, are the scipy solvers.
    """

    def __init__(self, plant, loop: RealisticLoop) -> None:
        self.plant, self.loop = plant, loop
        self.dyn = plant.create_dynamics()
        self.n = plant.n
        self.solver_cls = PLANT_METHODS[loop.plant_method]
        self.nfev, self.h_first = 0, None
        self.lean = None
        if loop.plant_method == "RK45" and lean_rk45_supports(loop.plant_rtol, loop.plant_atol):
            self.lean = LeanRK45(plant, loop.plant_rtol, loop.plant_atol)
            load_compiled(("fjrobots.simulation.plant_rk_kernels",),
                          lambda: self.lean.derivative(np.zeros(4 * plant.n)),
                          "sampled loop's plant kernel")  # fmt: skip
        # the held torque: the lean stepper's own buffer, written in place by the loop
        self.u_hold = np.zeros(plant.n) if self.lean is None else self.lean.u

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        n = self.n
        return self.plant.plant_derivative(self.dyn, x[:n], x[n : 2 * n], x[2 * n : 3 * n],
                                           x[3 * n :], self.u_hold)  # fmt: skip

    def advance(self, t: float, t1: float, x: np.ndarray) -> np.ndarray:
        """The plant state at t1 from x at t under :attr:`u_hold`."""
        if self.lean is not None:
            return self._advance_lean(t, t1, x)
        loop = self.loop
        first = {"first_step": min(self.h_first, t1 - t)} if self.h_first else {}
        solver = self.solver_cls(self.rhs, t, x, t1, rtol=loop.plant_rtol, atol=loop.plant_atol,
                                 **first)  # fmt: skip
        while solver.status == "running":
            msg = solver.step()
            if solver.status == "failed":
                raise self._failure(solver.t, msg)
        self.nfev += solver.nfev
        self.h_first = solver.step_size if loop.plant_method != "LSODA" else None
        return solver.y.copy()

    def _advance_lean(self, t: float, t1: float, x: np.ndarray) -> np.ndarray:
        """:meth:`advance` with the lean RK45 (the same first step as scipy would be given)."""
        lean = self.lean
        ok = lean.advance(t, t1, x, min(self.h_first, t1 - t) if self.h_first else None)
        if not ok:
            raise self._failure(lean.t, lean.message)
        self.nfev += lean.nfev
        self.h_first = lean.step_size
        return lean.y.copy()

    def _failure(self, t: float, msg: str | None) -> SimulationError:
        return SimulationError(
            f"The plant integrator ({self.loop.plant_method}) failed at t = "
            f"{t:.6g} s: {msg} Try plant_method='Radau' or looser tolerances."
        )


class _Recorder:
    """One row per sample of everything a :class:`SampledResult` holds."""

    def __init__(self, rows: int, n: int) -> None:
        self.rows, self.n = rows, n
        self.X = np.empty((rows, 4 * n))
        self.U, self.UC, self.QM, self.QMM = (np.empty((rows, n)) for _ in range(4))
        self.VH, self.VMH = np.empty((rows, n)), np.empty((rows, n))
        self.Z, self.XF = np.empty((rows, 4 * n)), np.empty((rows, 3 * n))
        self.EST: dict[str, np.ndarray] = {}
        self.sat_time = np.zeros(n)
        self.rate_time = np.zeros(n)  # time the rate limit bound [s]
        self.rows_done = 0

    def record(self, k: int, x, u_app, u_cmd, q_m, qm_m, ctrl: RealTimeController) -> None:
        self.X[k], self.U[k], self.UC[k], self.QM[k], self.QMM[k] = x, u_app, u_cmd, q_m, qm_m
        self.VH[k], self.VMH[k] = ctrl.estimates()
        self.Z[k], self.XF[k] = ctrl.internal_state()
        for name, val in ctrl.parameter_estimates().items():
            self.EST.setdefault(name, np.empty((self.rows, np.size(val))))[k] = val
        self.rows_done = k + 1


def _run(setup: _Setup, rec: _Recorder, sensor: _Sensor, plant: _PlantStepper,
         report: Callable[[float], None]) -> SimulationError | None:  # fmt: skip
    """The sampled loop itself: measure, step the controller, limit, record, hold, integrate.
    Returns the failure that ended it early (divergence, a failed plant solver), or None."""
    n, N, dt = setup.n, setup.N, setup.loop.dt
    limited = setup.limit is not None or setup.rate_limit is not None
    x = np.concatenate((setup.init["q"], setup.init["v"], setup.init["qm"], setup.init["vm"]))
    try:
        for k in range(N + 1):
            t = float(setup.t_grid[k])
            setup.monitor.check_state(t, x, lambda i: f"{('q', 'v', 'qm', 'vm')[i // n]}[{i % n}]")
            q_m, qm_m, v_true, vm_true = sensor.measure(x)
            if k == 0:
                setup.start(t, q_m, qm_m, v_true, vm_true)
            ctrl = setup.ctrl
            if ctrl.uses_true_velocity:
                u_cmd = ctrl.step(t, q_m, qm_m, v=v_true, vm=vm_true)
            else:
                u_cmd = ctrl.step(t, q_m, qm_m)
            _check_command(u_cmd, t)
            u_app = setup.limited(u_cmd, plant.u_hold, first=k == 0)
            ctrl.applied(u_app)  # what the actuators do: an observer may integrate it
            rec.record(k, x, u_app, u_cmd, q_m, qm_m, ctrl)
            setup.monitor.check_error(t, x[:n], setup.q_d_grid[k])  # after recording: row k
            if k == N:
                break
            if limited:
                rec.sat_time += dt * (u_app != u_cmd)
                rec.rate_time += dt * setup.rate_bound
            plant.u_hold[:] = u_app
            t1 = float(setup.t_grid[k + 1])
            x = plant.advance(t, t1, x)
            report(t1)
    except SimulationError as e:
        return e
    return None


def _check_command(u_cmd: np.ndarray, t: float) -> None:
    if not np.all(np.isfinite(u_cmd)):
        i = int(np.argmin(np.isfinite(u_cmd)))
        raise SimulationDivergedError(
            f"The controller returned a non-finite torque u[{i}] = {u_cmd[i]} at "
            f"t = {t:.6g} s. Check the gains, the rate and the discretisation.",
            t=t, variable=f"u[{i}]", value=float(u_cmd[i]),
        )  # fmt: skip


def _loop_metadata(setup: _Setup) -> dict:
    loop, limit, rate_limit = setup.loop, setup.limit, setup.rate_limit
    return {
        "rate": loop.rate,
        "noise_q": loop.noise_q,
        "noise_qm": loop.noise_qm,
        "counts_per_rev": loop.counts_per_rev,
        "delay": loop.delay,
        "torque_limit": None if limit is None else limit.tolist(),
        "limit_known": loop.limit_known,
        "torque_rate_limit": None if rate_limit is None else rate_limit.tolist(),
        "soft_start": loop.soft_start,
        "seed": loop.seed,
        "discretisation": loop.discretisation,
        "substeps": loop.substeps,
        "mismatch": {
            "payload": loop.mismatch.payload,
            "mass_scale": loop.mismatch.mass_scale,
            "J_scale": loop.mismatch.J_scale,
            "B_scale": loop.mismatch.B_scale,
            "Km_scale": loop.mismatch.Km_scale,
        },
    }


def _result(setup: _Setup, rec: _Recorder, ts: np.ndarray, failure, *, nfev: int,
            wall: float) -> SampledResult:  # fmt: skip
    scenario, loop, ctrl, n = setup.scenario, setup.loop, setup.ctrl, setup.n
    k = ts.size
    ref = setup.tracked.reference.sample(ts)
    meta = run_metadata(scenario)
    meta.update(
        controller=ctrl.name,
        sampled=True,
        loop=_loop_metadata(setup),
        nominal_model_differs=scenario.model is not None or not loop.mismatch.is_identity,
    )
    stats = {
        "nfev": int(nfev),
        "nsteps": int(max(k - 1, 0)),
        "wall_time": wall,
        "method": f"sampled {loop.rate:g} Hz + {loop.plant_method}",
        "rtol": loop.plant_rtol,
        "atol": loop.plant_atol,
        "time_saturated": rec.sat_time.tolist(),
        "time_rate_limited": rec.rate_time.tolist(),
    }
    X = rec.X
    return SampledResult(
        t=ts,
        q=X[:k, :n],
        v=X[:k, n : 2 * n],
        qm=X[:k, 2 * n : 3 * n],
        vm=X[:k, 3 * n :],
        v_hat=rec.VH[:k],
        vm_hat=rec.VMH[:k],
        q_d=np.asarray(ref.q).reshape(k, n),
        v_d=np.asarray(ref.v).reshape(k, n),
        u=rec.U[:k],
        z=rec.Z[:k],
        xf=rec.XF[:k],
        **run_outcome(failure),
        stats=stats,
        metadata=meta,
        task=task_space_series(scenario.reference, ts, X[:k, :n]),
        robot=scenario.robot,
        u_command=rec.UC[:k],
        q_meas=rec.QM[:k],
        qm_meas=rec.QMM[:k],
        torque_limit=setup.limit,
        time_saturated=rec.sat_time,
        controller=ctrl.name,
        estimates={name: a[:k] for name, a in rec.EST.items()} or None,
    )


def _explain_rate_limit(setup: _Setup, rec: _Recorder, failure):
    """A divergence under a torque rate limit that bound: the same error, its message saying
    so and what to do (a start the actuators cannot follow is the usual cause: the paper's
    start asks 7e6 N m in its first millisecond). Anything else is returned as it is."""
    if not isinstance(failure, SimulationDivergedError) or setup.rate_limit is None:
        return failure
    j = int(np.argmax(rec.rate_time))
    if rec.rate_time[j] <= 0:
        return failure
    names = setup.scenario.robot.joint_names
    start = ("" if setup.soft else " start from the measured state with the soft start "
             "(RealisticLoop(soft_start=...), --soft-start SECONDS),")  # fmt: skip
    msg = (f"{failure} The torque rate limit ({setup.rate_limit[j]:g} N m/s on joint "
           f"'{names[j]}') bound for {rec.rate_time[j]:.3g} s of the {failure.t:.3g} s: the "
           "actuators could not change the torque as fast as the controller needed (likely: "
           f"from this start the reference is not feasible under that rate limit);{start} "
           "raise the rate limit, or lower the gains.")  # fmt: skip
    return SimulationDivergedError(msg, t=failure.t, variable=failure.variable,
                                   value=failure.value, joint=failure.joint,
                                   reason=failure.reason, bound=failure.bound)  # fmt: skip


#: Advice appended to a divergence message of the sampled loop.
_HINT = "Check the gains, the control rate and the torque limit."


def check_start_torque(limit: np.ndarray | None, plant, q0: np.ndarray) -> None:
    """Raise if a torque limit [N m] (n,) cannot even hold the links against gravity at the
    start pose q0 [rad]: |G_i(q0)| > limit_i (G from the plant's rigid-body model)."""
    if limit is None:
        return
    G = plant.create_dynamics().gravity(np.array(q0, dtype=float))
    bad = np.flatnonzero(np.abs(G) > limit)
    if bad.size:
        i = int(bad[0])
        raise InvalidParameterError(
            f"torque limit {limit[i]:g} N m on joint {plant.joint_names[i]} is below the "
            f"{abs(G[i]):.4g} N m that gravity needs at the start pose (|G(q0)|); raise the "
            "limit or start from a pose the actuators can hold."
        )
