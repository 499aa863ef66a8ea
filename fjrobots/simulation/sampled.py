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

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import integrate

from fjrobots._validation import check_recorded_size, per_joint
from fjrobots.control.realtime import RealTimeController
from fjrobots.exceptions import (
    InvalidParameterError,
    SimulationDivergedError,
    SimulationError,
)
from fjrobots.options import as_record
from fjrobots.reference.cartesian import task_space_series
from fjrobots.reference.joint import SoftStartReference
from fjrobots.simulation.controllers import build_controller, resolve_torque_limit
from fjrobots.simulation.divergence import DivergenceMonitor
from fjrobots.simulation.plant_rk import LeanRK45, lean_rk45_supports
from fjrobots.simulation.result import SampledResult
from fjrobots.simulation.loop import RealisticLoop
from fjrobots.simulation.scenario import Scenario
from fjrobots.simulation.ideal import (
    load_compiled,
    progress_reporter,
    run_metadata,
    run_outcome,
)

__all__ = [
    "PLANT_SOLVERS",
    "SampledResult",
    "check_start_torque",
    "run_sampled",
]

#: The scipy solvers of the plant between samples, by ``RealisticLoop.plant_method``.
PLANT_SOLVERS = {
    "RK45": integrate.RK45,
    "scipy-RK45": integrate.RK45,
    "DOP853": integrate.DOP853,
    "LSODA": integrate.LSODA,
    "Radau": integrate.Radau,
}

def run_sampled(scenario: Scenario, *, controller: RealTimeController | None = None,
                progress: bool | Callable[[float, float], None] = False) -> SampledResult:
    """Run ``scenario`` (whose ``loop`` is a :class:`RealisticLoop`, gains designed) as a
    sampled-data loop and return its result; a run that diverged or whose plant solver failed
    returns the samples so far with that status. :func:`fjrobots.run` is the entry point that
    designs, checks and judges; this is its sampled driver.

    ``controller``: a ready real-time controller instead of the one the loop names;
    ``progress``: as for :func:`fjrobots.run`.
    """
    loop = scenario.loop
    setup = _Setup.build(scenario, loop, loop.controller if controller is None else controller,
                         loop.adaptation)  # fmt: skip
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
    def soft(self) -> float:
        """The soft start [s] (0: none), as :func:`~fjrobots.simulation.runner.run` set it."""
        return self.scenario.start.soft_start or 0.0

    @classmethod
    def build(cls, scenario: Scenario, loop: RealisticLoop, controller,
              adaptation=None) -> _Setup:  # fmt: skip
        N = loop.periods(scenario.t_final)
        n = scenario.robot.n
        check_recorded_size(N + 1, n, f"t_final = {scenario.t_final:g} s at {loop.rate:g} Hz")
        plant = loop.mismatch.apply(scenario.robot)
        if (scenario.start.soft_start or 0.0) > 0 and not isinstance(controller, str):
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
            ref = SoftStartReference(self.scenario.reference, q_m, self.soft)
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
    (:func:`~fjrobots.simulation.plant_rk.lean_rk45_supports`); the other methods
    (scipy-RK45 among them), and RK45 at other tolerances, are the scipy solvers of
    :data:`PLANT_SOLVERS`.
    """

    def __init__(self, plant, loop: RealisticLoop) -> None:
        self.plant, self.loop = plant, loop
        self.dyn = plant.create_dynamics()
        self.n = plant.n
        self.solver_cls = PLANT_SOLVERS[loop.plant_method]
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
    """The loop's declared options, with the limits as the run resolved them (per joint)."""
    limit, rate_limit = setup.limit, setup.rate_limit
    return {**as_record(setup.loop),
            "torque_limit": None if limit is None else limit.tolist(),
            "torque_rate_limit": None if rate_limit is None else rate_limit.tolist()}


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
             "(StartOptions(soft_start=...), --soft-start SECONDS),")  # fmt: skip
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
