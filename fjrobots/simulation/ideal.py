"""The ideal loop's driver: :func:`simulate_ideal` (:func:`fjrobots.run` is the entry point that
designs, checks and judges; it calls this for a scenario without a sampled loop).

The driver owns the loop: it steps the closed loop
(:class:`~fjrobots.simulation.closed_loop.ClosedLoop`, or its fused fast form
:class:`~fjrobots.simulation.fused.FusedClosedLoop`) with fjrobots' own Radau IIA
(:mod:`fjrobots.radau`, on the fused path) or a ``scipy.integrate`` solver, records the samples from
the solver's dense output, computes the applied torque and the estimates from the same state as each
sample, shows progress, and stops with :class:`~fjrobots.exceptions.SimulationDivergedError` when a
state leaves its bound or turns NaN, or a tracking error leaves its bound; a tracking error that
keeps growing to t_final also makes the run "diverged" (:mod:`fjrobots.simulation.divergence`). It
never returns NaN arrays as results.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fjrobots import __version__
from fjrobots.control.controller import DynamicSurfaceController
from fjrobots.control.observer import VelocityObserver
from fjrobots.exceptions import SimulationDivergedError, SimulationError
from fjrobots.model.actuators import joint_kinds
from fjrobots.reference.cartesian import task_space_series
from fjrobots.reference.joint import SoftStartReference
from fjrobots.simulation.closed_loop import ClosedLoop
from fjrobots.simulation.divergence import DivergenceMonitor, divergence_record
from fjrobots.simulation.fused import FusedClosedLoop, supports_fused
from fjrobots.simulation.radau import load_kernels, radau_integrate
from fjrobots.simulation.result import SimulationResult
from fjrobots.simulation.scenario import Scenario

__all__ = [
    "build_closed_loop",
    "load_compiled",
    "progress_reporter",
    "run_metadata",
    "run_outcome",
    "simulate_ideal",
]


_log = logging.getLogger("fjrobots")


def _lapack_radau() -> type:
    """scipy's Radau with its LU going straight to LAPACK (the class is built on first use:
    scipy.integrate, with the scipy.optimize it pulls in, is slow to import and the
    default fused path never needs it)."""
    from scipy import integrate

    class _Radau(integrate.Radau):
        """scipy's Radau with LU factorisations and solves going straight to LAPACK.

        ``scipy.linalg.lu_factor``/``lu_solve`` check their inputs on every call, which for
        a 33x33 system costs several times the solve itself. The method and its step control
        are scipy's, unchanged; only these two calls are leaner.
        """

        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            if not isinstance(self.J, np.ndarray):  # sparse Jacobians keep scipy's path
                return
            from scipy.linalg import lapack

            getrf = {np.dtype(float): lapack.dgetrf, np.dtype(complex): lapack.zgetrf}
            getrs = {np.dtype(float): lapack.dgetrs, np.dtype(complex): lapack.zgetrs}

            def lu(A):
                self.nlu += 1
                lu_, piv, info = getrf[A.dtype](A, overwrite_a=True)
                if info < 0:
                    raise ValueError(f"illegal value in argument {-info} of getrf")
                return lu_, piv, getrs[A.dtype]

            def solve_lu(LU, b):
                lu_, piv, rs = LU
                x, info = rs(lu_, piv, b, overwrite_b=True)
                return x

            self.lu = lu
            self.solve_lu = solve_lu

    return _Radau


#: The scipy.integrate solvers by ``IntegratorOptions.method``, filled on first use
#: (:func:`_solver`); an entry set beforehand (a test's stand-in) is kept.
_SOLVERS: dict[str, type] = {}


def _solver(method: str) -> type:
    """The scipy.integrate solver class of ``method`` (scipy imported here, on first use)."""
    if len(_SOLVERS) < 6:
        from scipy import integrate

        _SOLVERS.setdefault("Radau", _lapack_radau())
        for name in ("BDF", "LSODA", "RK45", "DOP853", "RK23"):
            _SOLVERS.setdefault(name, getattr(integrate, name))
    return _SOLVERS[method]


def build_closed_loop(scenario: Scenario) -> ClosedLoop:
    """The closed loop of a scenario: plant = scenario.robot, observer/controller on the
    nominal model."""
    nominal = scenario.nominal
    return ClosedLoop(
        scenario.robot,
        VelocityObserver(nominal, scenario.gains),
        DynamicSurfaceController(nominal, scenario.gains),
        scenario.reference,
    )


def simulate_ideal(scenario: Scenario, *,
                   progress: bool | Callable[[float, float], None] = False,
                   fast: bool = True) -> SimulationResult:  # fmt: skip
    """Integrate the ideal closed loop of ``scenario`` from t = 0 to ``scenario.t_final``; a
    run that diverged or whose integrator failed returns the samples so far with that status
    (:func:`fjrobots.run` is the entry point; ``progress`` and ``fast`` are its options).

    ``fast``: the fused loop (:class:`~fjrobots.simulation.fused.FusedClosedLoop`, with its
    exact Jacobian) where the models allow it; False: the plain
    :class:`~fjrobots.simulation.closed_loop.ClosedLoop` (the same right-hand side).
    """
    init = scenario.initial.resolve(scenario.robot.n)
    tracked = _tracked(scenario, init["q"])
    loop = build_closed_loop(tracked)
    y0 = loop.initial_state(**init)
    fun, jac, opts = _right_hand_side(loop, y0, scenario.integrator, fast)
    monitor = DivergenceMonitor.for_scenario(tracked, state_bound=opts.divergence_bound,
                                             hint=_HINT)  # fmt: skip
    check = _step_check(monitor, loop)
    t_out = scenario.output_times()
    report, close = progress_reporter(progress, float(scenario.t_final))
    wall0 = time.perf_counter()
    try:
        if isinstance(fun, FusedClosedLoop) and opts.method in ("Radau", "Radau9"):
            ys, solver_stats, failure = _integrate_lean(fun, y0, t_out, opts, report, check)
        else:
            ys, solver_stats, failure = _integrate_scipy(fun, jac, y0, t_out, opts, report,
                                                         check)  # fmt: skip
    finally:
        close()
    k = ys.shape[0]
    result = _record(tracked, loop, t_out[:k], ys[:k], fun, task=scenario.reference)
    if failure is None:
        failure = monitor.check_growth(result["t"], result["q"] - result["q_d"])
    stats = {"nfev": int(fun.nfev), "fast": fun is not loop, **solver_stats,
             "wall_time": time.perf_counter() - wall0,  # integration and recording
             "method": opts.method, "rtol": opts.rtol, "atol": opts.atol}  # fmt: skip
    return SimulationResult(**result, **run_outcome(failure), stats=stats,
                            metadata=run_metadata(scenario))  # fmt: skip


def _tracked(scenario: Scenario, q0: np.ndarray) -> Scenario:
    """The scenario the controller tracks: under a soft start (``scenario.start``, as
    :func:`fjrobots.run` set it), its reference blended from ``q0`` at rest, the gains kept;
    the recorded q_d is that reference, as in the sampled loop."""
    T = scenario.start.soft_start or 0.0
    if T <= 0:
        return scenario
    return scenario.replace(reference=SoftStartReference(scenario.reference, q0, T),
                            gains=scenario.gains)  # fmt: skip


def _right_hand_side(loop: ClosedLoop, y0: np.ndarray, opts, fast: bool):
    """(fun, jac, opts) of the integration: the fused loop and its Jacobian where it applies
    (Radau9 needs it: without it the run uses the 3-stage Radau)."""
    if fast and supports_fused(loop):
        fun = _fused_loop(loop, y0, 5 if opts.method == "Radau9" else 3,
                          radau=opts.method in ("Radau", "Radau9"))  # fmt: skip
        return fun, fun.jac if opts.method in ("Radau", "BDF", "LSODA") else None, opts
    if opts.method == "Radau9":
        _log.debug("Radau9 needs the fused path; this run uses the 3-stage Radau")
        opts = dataclasses.replace(opts, method="Radau")
    return loop, None, opts


#: Advice appended to a divergence message of the ideal loop.
_HINT = ("Check the gains and flexible-joint parameters for this robot (see `fjrobots gains`), "
         "or set IntegratorOptions.error_bound / divergence_bound if such values are "
         "expected.")  # fmt: skip


def run_outcome(failure: Exception | None) -> dict:
    """``success``, ``status``, ``message`` and ``divergence`` of a run that ended with
    ``failure`` (None: it reached t_final)."""
    if failure is None:
        return {"success": True, "status": "success", "message": "The run reached t_final.",
                "divergence": None}  # fmt: skip
    if isinstance(failure, SimulationDivergedError):
        return {"success": False, "status": "diverged", "message": str(failure),
                "divergence": divergence_record(failure)}  # fmt: skip
    return {"success": False, "status": "failed", "message": str(failure), "divergence": None}


def _step_check(monitor: DivergenceMonitor,
                loop: ClosedLoop) -> Callable[[float, np.ndarray], None]:
    """check(t, y): the state bound, then the tracking-error bound, at an accepted step."""
    L = loop.layout
    q = L["q"]

    def check(t: float, y: np.ndarray) -> None:
        monitor.check_state(t, y, L.label)
        monitor.check_error(t, y[q])

    return check


#: Modules holding the compiled (numba, ``cache=True``) kernels.
_KERNEL_MODULES = (
    "fjrobots.control.kernels",
    "fjrobots.simulation.radau_kernels",
)


def _fused_loop(loop: ClosedLoop, y0: np.ndarray, s: int, *, radau: bool) -> FusedClosedLoop:
    """The fused loop with its compiled kernels loaded, or compiled (once after installing:
    said in one line, :func:`load_compiled`), before the run's clock starts."""
    fun = FusedClosedLoop(loop)

    def warm() -> None:
        if radau:
            load_kernels(s)
        fun(0.0, y0)  # the one-state kernels

    load_compiled(_KERNEL_MODULES, warm)
    fun.nfev = 0
    return fun


def load_compiled(modules, warm: Callable[[], object], what: str = "simulation kernels") -> float:
    """Run ``warm`` (the first calls of the numba kernels of ``modules``) and return its
    seconds. Where numba's disk cache holds none of them (the first run after installing),
    the ``fjrobots`` logger says so in one line, "compiling the WHAT
    (once after installing) ... done in 9.8 s"; where it compiled some anyway (a stale
    cache), one line after the fact; else nothing above debug."""
    import importlib
    import importlib.util

    import numba

    dispatchers = []
    for name in modules:
        if importlib.util.find_spec(name) is not None:
            mod = importlib.import_module(name)
            dispatchers += [d for d in vars(mod).values()
                            if isinstance(d, numba.core.dispatcher.Dispatcher)]  # fmt: skip
    cached = any(_has_cache(d) for d in dispatchers)  # (inlined helpers have none)

    def misses() -> int:  # numba counts them per process: compare before and after
        return sum(sum(d.stats.cache_misses.values()) for d in dispatchers)

    misses_before = misses()
    if not cached:
        _log.info("compiling the %s (once after installing) ...", what, extra={"end": ""})
    t0 = time.perf_counter()
    warm()
    dt = time.perf_counter() - t0
    if not cached:
        _log.info(" done in %.1f s", dt, extra={"continued": True})
    elif misses() > misses_before:
        _log.info("compiled the %s in %.1f s (once after installing)", what, dt)
    else:
        _log.debug("compiled %s loaded: %.2f s", what, dt)
    return dt


def _has_cache(dispatcher) -> bool:
    """Whether numba's on-disk cache (``cache=True``) holds an index for the kernel: its
    files are named after the function in ``stats.cache_path``."""
    name = dispatcher.py_func.__qualname__
    module = dispatcher.py_func.__module__.rsplit(".", 1)[-1]
    return any(Path(dispatcher.stats.cache_path).glob(f"{module}.{name}-*.nbi"))


def _integrate_lean(fun: FusedClosedLoop, y0, t_out, opts, report, check):
    """The fused loop with fjrobots' own Radau IIA (:mod:`fjrobots.radau`: scipy's method,
    batched stages, compiled algebra). Returns what :func:`_integrate_scipy` returns."""

    def on_step(t: float, y: np.ndarray) -> None:
        check(t, y)
        report(t)

    failure = None
    try:
        check(0.0, y0)
    except SimulationDivergedError as e:
        return y0[None, :], {"njev": 0, "nlu": 0, "nsteps": 0}, e
    s = 5 if opts.method == "Radau9" else 3
    res = radau_integrate(fun, fun.jac, y0, t_out, rtol=opts.rtol, atol=opts.atol,
                          max_step=opts.max_step, stages=fun.stages, on_step=on_step,
                          s=s)  # fmt: skip
    if res.error is not None:
        if not isinstance(res.error, SimulationDivergedError):
            raise res.error
        failure = res.error
    elif not res.success:
        failure = SimulationError(
            f"The integrator ({opts.method}) failed at t = {t_out[res.y.shape[0] - 1]:.6g} s: "
            f"{res.message} Try a tighter rtol/atol, another method (BDF), or check the gains."
        )
    stats = {k: res.stats[k] for k in ("njev", "nlu", "nsteps", "nrejected")}
    stats["integrator"] = f"fjrobots.radau ({s} stages)"
    return res.y, stats, failure


def _integrate_scipy(fun, jac, y0, t_out, opts, report, check):
    """Step a ``scipy.integrate`` solver, filling the output samples from its dense output.

    Returns (ys (k, m), stats, failure or None); ys holds the samples reached."""
    extra = {} if jac is None else {"jac": jac}
    T = float(t_out[-1])
    solver = _solver(opts.method)(
        fun, 0.0, y0, T, rtol=opts.rtol, atol=opts.atol, max_step=opts.max_step, **extra
    )
    ys = np.empty((t_out.size, y0.size))
    ys[0] = y0
    k, nsteps, failure = 1, 0, None  # k: next output sample to fill
    try:
        check(0.0, y0)
        while solver.status == "running":
            t_prev = solver.t
            msg = solver.step()
            if solver.status == "failed":
                failure = SimulationError(
                    f"The integrator ({opts.method}) failed at t = {t_prev:.6g} s: {msg} "
                    "Try a tighter rtol/atol, another method (Radau, BDF), or check the gains."
                )
                break
            nsteps += 1
            check(solver.t, solver.y)
            j = int(np.searchsorted(t_out, solver.t, side="right"))
            if j > k:
                ys[k:j] = solver.dense_output()(t_out[k:j]).T
                k = j
            report(solver.t)
    except SimulationDivergedError as e:
        failure = e
    stats = {"njev": int(getattr(solver, "njev", 0)), "nlu": int(getattr(solver, "nlu", 0)),
             "nsteps": nsteps, "integrator": f"scipy.integrate.{opts.method}"}  # fmt: skip
    return ys[:k], stats, failure


def _record(scenario: Scenario, loop: ClosedLoop, t: np.ndarray, ys: np.ndarray, fun, *,
            task) -> dict:
    """The recorded series; u from the same state as each row (with the fused path's torque
    where the run used it: the same law, tested equal to the plain controller's); the task
    space of the reference ``task``."""
    L, n = loop.layout, loop.layout.n
    N = t.size
    if isinstance(fun, FusedClosedLoop):
        u = fun.torques(t, ys)
    else:
        u = np.empty((N, n))
        for i in range(N):
            u[i] = loop.control(float(t[i]), ys[i])[0]
    est = loop.observer.estimate(ys[:, L.observer()], ys[:, L["q"]], ys[:, L["qm"]])
    v_hat, vm_hat = est.v_hat, est.vm_hat
    ref = scenario.reference.sample(t)
    return {
        "t": t,
        "q": ys[:, L["q"]],
        "v": ys[:, L["v"]],
        "qm": ys[:, L["qm"]],
        "vm": ys[:, L["vm"]],
        "v_hat": v_hat,
        "vm_hat": vm_hat,
        "q_d": np.asarray(ref.q).reshape(N, n),
        "v_d": np.asarray(ref.v).reshape(N, n),
        "u": u,
        "z": ys[:, L.observer()],
        "xf": ys[:, L.filters()],
        "task": task_space_series(task, t, ys[:, L["q"]]),
        "robot": scenario.robot,
    }


def run_metadata(s: Scenario) -> dict:
    """The JSON-able description of ``s`` saved with its result (robot, gains, start)."""
    r = s.robot
    init = s.initial.resolve(r.n)
    rigid = r.rigid
    return {
        "fjrobots_version": __version__,
        "scenario": s.name,
        "robot_name": r.name,
        "backend": r.backend,
        "source": getattr(rigid, "source", ""),
        "robot_spec": getattr(rigid, "spec", None),
        "robot_notes": list(getattr(rigid, "notes", ())),
        "joint_names": list(r.joint_names),
        "joint_kinds": list(joint_kinds(rigid)),
        "n": r.n,
        "J": r.J.tolist(),
        "B": r.B.tolist(),
        "Km": r.Km.tolist(),
        "F": r.F.tolist(),
        "gains": s.gains.as_dict(),
        "initial": {k: v.tolist() for k, v in init.items()},
        "t_final": s.t_final,
        "reference": type(s.reference).__name__,
        "nominal_model_differs": s.model is not None,
        "soft_start": s.start.soft_start,
    }


def progress_reporter(progress, T: float):
    """``(report(t), close())`` for a run of ``T`` s: ``progress`` is a bool (a tqdm bar) or a
    callable ``progress(t, T)``."""
    if callable(progress):
        return (lambda t: progress(t, T)), (lambda: None)
    if not progress:
        return (lambda t: None), (lambda: None)
    from tqdm import tqdm

    bar = tqdm(total=T, unit="s sim", bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s "
               "[{elapsed}<{remaining}]", leave=False, disable=None)  # fmt: skip
    state = {"last": 0.0}

    def report(t: float) -> None:
        if t - state["last"] >= 0.01 * T or t >= T:
            bar.update(t - state["last"])
            state["last"] = t

    return report, bar.close
