"""The one entry point: :func:`run` runs any scenario, in the ideal or the sampled loop.

Every door (the command line's ``paper``, ``simulate``, ``compare-controllers``, ``sweep`` and
``tune``, the notebook, the Python API) calls it, so what a run needs happens here once:

1. **The design for the loop**: a :class:`~fjrobots.simulation.scenario.GainRule` is designed
   for the scenario's robot, reference and control rate (None for the ideal loop) when the
   scenario is made, and again when its loop changes.
2. **The pre-run check** (:func:`~fjrobots.simulation.linear_check.require_passing`) for
   every controller it can linearise (the DSC family, :func:`covered_by_check`); a failing
   design is refused in one line unless ``force``; a controller it cannot linearise is named
   in a warning.
3. **The start** (:func:`soft_start_for`): the soft start the scenario gets, in either loop.
4. **The run**: the ideal driver (:mod:`fjrobots.simulation.ideal`) or the sampled one
   (:mod:`fjrobots.simulation.sampled`).
5. **Limit warnings**: a command above the URDF's effort limits, in either loop.
6. **The verdict** (:mod:`fjrobots.simulation.verdict`): ``success``, ``inaccurate``,
   ``diverged`` or ``failed``, with the message saying why.

Warnings are issued as :class:`~fjrobots.exceptions.RunWarning` (or handed to ``report``), one
line each, as they happen, and kept in ``result.warnings``.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import numpy as np

from fjrobots.exceptions import (
    CheckFailedError,
    InvalidParameterError,
    RunWarning,
    SimulationDivergedError,
    SimulationError,
)
from fjrobots.simulation.metrics import DEFAULT_SETTLE, effort_limit_excess, metric_windows
from fjrobots.simulation.result import SimulationResult
from fjrobots.simulation.scenario import Scenario
from fjrobots.simulation.verdict import judge

__all__ = ["DEFAULT_SOFT_START", "WARN_PREDICTED_ERROR", "covered_by_check", "pre_run_check",
           "run", "simulate", "simulate_sampled", "soft_start_for"]

#: Predicted steady RMS tracking error [rad or m] above which a run warns (``max_error``
#: refuses instead): the default design's accuracy goal.
WARN_PREDICTED_ERROR = 1e-3

#: The soft start [s] a run of designed gains gets on a robot with URDF effort limits, in
#: either loop: from rest on a moving reference the design asks several times those limits
#: within 0.1 s of the start, within them with a 1 s blend (benchmarks/README.md).
DEFAULT_SOFT_START = 1.0


def soft_start_for(scenario: Scenario, controller=None) -> float:
    """The soft start [s] ``scenario`` runs with (``scenario.start.soft_start``, or its
    default): :data:`DEFAULT_SOFT_START` for designed gains (``scenario.rule``) on a robot
    with URDF effort limits, a controller given by name and the observer started from the
    measurement, which the soft start does too; else 0 (given gains such as the paper's, a
    ready controller object, an exact or zero observer start)."""
    given = scenario.start.soft_start
    if given is not None:
        return float(given)
    eff = getattr(scenario.robot.rigid, "effort_limits", None)
    limited = eff is not None and bool(np.any(np.isfinite(eff) & (np.asarray(eff) > 0)))
    named = controller is None or isinstance(controller, str)
    measured = isinstance(scenario.initial.observer, str) and \
        scenario.initial.observer == "measured"  # another observer start is kept
    designed = scenario.rule is not None and limited and named and measured
    return DEFAULT_SOFT_START if designed else 0.0


def run(
    scenario: Scenario,
    *,
    controller=None,
    progress: bool | Callable[[float, float], None] = False,
    force: bool = False,
    max_error: float | None = None,
    settle: float = DEFAULT_SETTLE,
    throw: bool = True,
    fast: bool = True,
    report: Callable[[str], None] | None = None,
    name_rate: bool = True,
) -> SimulationResult:
    """Run ``scenario`` from t = 0 to ``scenario.t_final`` in its loop (module doc).

    Args:
        scenario: What to run; ``scenario.loop`` None is the ideal continuous loop, a
            :class:`~fjrobots.simulation.loop.RealisticLoop` the sampled one.
        controller: A ready real-time controller (sampled loop only) instead of the one the
            loop names; the pre-run check does not cover it.
        progress: ``True`` for a progress bar on stderr, or ``progress(t, t_final)``.
        force: Run even if the design fails the pre-run check (a warning says so).
        max_error: The accuracy asked for [rad or m]: refuse a design whose predicted
            steady RMS error is above it, and judge the run against it (default 1e-2).
        settle: Errors are judged after this time [s] (the metrics' steady window).
        throw: A run that diverged or failed raises (default); False returns it.
        fast: The ideal loop's fused fast path where the models allow it (False: the plain
            loop, the same right-hand side).
        report: Called with each warning line instead of a RunWarning (the CLI prints them).
        name_rate: A sampled refusal of designed gains names the lowest rate that passes.

    Raises:
        InvalidParameterError: bad options; :class:`~fjrobots.exceptions.CheckFailedError`,
            a design that fails the pre-run check (unless ``force``).
        SimulationDivergedError, SimulationError: with ``throw``, a run that diverged/failed.
    """
    metric_windows(scenario.t_final, settle)  # a bad settle fails before the run
    if controller is not None and scenario.loop is None:
        raise InvalidParameterError("a ready controller runs in the sampled loop: give the "
                                    "scenario a RealisticLoop.")  # fmt: skip
    said: list[str] = []

    def warn(line: str) -> None:
        said.append(line)
        if report is not None:
            report(line)
        else:
            warnings.warn(line, RunWarning, stacklevel=3)

    check = pre_run_check(scenario, force=force, max_error=max_error, warn=warn,
                          custom=controller is not None, name_rate=name_rate)  # fmt: skip
    start = scenario.start.replace(soft_start=soft_start_for(scenario, controller))
    result = _drive(scenario.replace(start=start), controller, progress, fast)
    for line in effort_warnings(result, scenario):
        warn(line)
    result = judge(result, scenario, check=check, max_error=max_error, settle=settle, warn=warn)
    result = dataclasses.replace(result, metadata={**result.metadata, "warnings": said, "check":
                                                   None if check is None else check.as_dict()})
    if throw and result.status in ("diverged", "failed"):
        raise _failure(result)
    return result


def _drive(scenario: Scenario, controller, progress, fast: bool) -> SimulationResult:
    if scenario.loop is None:
        from fjrobots.simulation.ideal import simulate_ideal

        return simulate_ideal(scenario, progress=progress, fast=fast)
    from fjrobots.simulation.sampled import run_sampled

    return run_sampled(scenario, controller=controller, progress=progress)


def covered_by_check(name: str) -> bool:
    """Whether the pre-run check linearises the controller ``name`` (the DSC family)."""
    from fjrobots.simulation.controllers import controller_info

    return controller_info(name).checked


def pre_run_check(scenario: Scenario, *, force: bool = False, max_error: float | None = None,
                  warn: Callable[[str], None] = print, custom: bool = False,
                  name_rate: bool = True):  # fmt: skip
    """The pre-run check of a designed scenario: the :class:`LoopCheck`, or None where it does
    not apply (a controller it cannot linearise, a non-Pinocchio model); a failing design
    raises :class:`InvalidParameterError` unless ``force`` (then a warning). First, a periodic
    reference that needs more than the URDF's effort limits is said
    (:func:`reference_effort_warnings`)."""
    from fjrobots.simulation.linear_check import LINEARISED, require_passing

    for line in reference_effort_warnings(scenario):
        warn(line)
    loop, name = scenario.loop, scenario.controller
    if custom or not covered_by_check(name):
        what = "a ready controller object" if custom else f"the controller {name!r}"
        warn(f"the pre-run check does not cover {what} (it linearises the DSC family: "
             f"dsc, dsc-aw, dsc-adaptive); the run is judged by its records only")  # fmt: skip
        return None
    if getattr(scenario.robot.rigid, "has_mimic", False):
        warn("the pre-run check cannot linearise a robot with mimic joints (Pinocchio's ABA "
             "derivatives take none); the run is judged by its records only")  # fmt: skip
        return None
    if loop is not None and loop.discretisation not in LINEARISED:
        warn(f"the pre-run check linearises the {', '.join(LINEARISED)} discretisations, not "
             f"{loop.discretisation!r}; the run is judged by its records only")  # fmt: skip
        return None
    try:
        check = require_passing(scenario, rate=scenario.rate, max_error=max_error, predict=True,
                                discretisation="semi-implicit" if loop is None
                                else loop.discretisation)  # fmt: skip
    except CheckFailedError as e:
        if not force:
            raise (_with_lowest_rate(e, scenario, max_error) if name_rate else e) from None
        warn(f"{e} (running anyway: forced)")
        return None
    if check is not None and max_error is None and check.predicted_rms > WARN_PREDICTED_ERROR:
        warn(_predicted_error_line(scenario, check))
    return check


def _with_lowest_rate(error: CheckFailedError, scenario: Scenario,
                      max_error: float | None) -> CheckFailedError:
    """A sampled design's refusal, with the lowest rate at which the design for it passes
    (:func:`~fjrobots.simulation.linear_check.lowest_rate`, the accuracy ``max_error`` or
    :data:`WARN_PREDICTED_ERROR`); the refusal as it is for the ideal loop or given gains."""
    from fjrobots.simulation.linear_check import lowest_rate

    if scenario.loop is None or scenario.rule is None:
        return error
    found = lowest_rate(scenario, accuracy=max_error or WARN_PREDICTED_ERROR)
    text = str(error).removesuffix(" Run anyway with --force.")
    if found.rate is None:
        more = (f" No rate up to 64 kHz passes it with a predicted error below "
                f"{found.accuracy:g}: {found.reason}.")  # fmt: skip
    else:
        more = (f" The design for the rate passes (predicted error below {found.accuracy:g}) "
                f"from {found.rate:g} Hz: use --rate {found.rate:g} or faster.")  # fmt: skip
    return CheckFailedError(f"{text}{more} Run anyway with --force.")


def _predicted_error_line(scenario: Scenario, check) -> str:
    from fjrobots.model.actuators import joint_units

    j = int(np.argmax(check.predicted_error))
    unit = joint_units(scenario.robot.rigid)[j].position
    rate = scenario.rate
    at = "" if rate is None else f" at {rate:g} Hz"
    tune = "fjrobots tune (same robot options" + (f", --rate {rate:g})" if rate else ")")
    return (f"the pre-run check predicts a steady tracking error of {check.predicted_rms:.3g} "
            f"{unit} RMS on joint {check.names[j]!r}{at}; --max-error "
            f"{WARN_PREDICTED_ERROR:g} refuses such gains, {tune} searches for better ones")


def reference_effort_warnings(scenario: Scenario, points: int = 16) -> list[str]:
    """One line per joint whose URDF effort limit is below the torque exact tracking of a
    periodic reference needs (:func:`~fjrobots.simulation.linear_check.reference_torque` at
    ``points`` times over its period): no controller follows it within the limit. Nothing
    where the model has no limits or is not Pinocchio's, or the reference does not repeat."""
    from fjrobots.model.actuators import joint_units
    from fjrobots.reference.joint import periodicity_of
    from fjrobots.simulation.linear_check import reference_torque

    eff = getattr(scenario.robot.rigid, "effort_limits", None)
    per = periodicity_of(scenario.reference)
    if eff is None or per is None or scenario.robot.backend != "pinocchio":
        return []
    eff = np.asarray(eff, float)
    u = np.abs(reference_torque(scenario, np.linspace(0.0, per[0], points))).max(axis=0)
    names, units = scenario.robot.joint_names, joint_units(scenario.robot.rigid)
    out = []
    for j in np.flatnonzero(np.isfinite(eff) & (eff > 0) & (u > eff)):
        e = units[j].effort
        out.append(f"joint {names[j]}: the reference itself needs {u[j]:.4g} {e} against its "
                   f"URDF effort limit {eff[j]:.4g} {e} ({u[j] / eff[j]:.3g}x): no controller "
                   "follows it within the limit (slow the reference, or give the drive more "
                   "effort)")  # fmt: skip
    return out


def effort_warnings(result: SimulationResult, scenario: Scenario) -> list[str]:
    """One line per joint whose torque exceeds the URDF's effort limit, in either loop: the
    torque applied to the plant (in the sampled loop, after the loop's own limit, if any)."""
    return effort_limit_excess(result, getattr(scenario.robot.rigid, "effort_limits", None))


def _failure(result: SimulationResult) -> SimulationError:
    if result.status == "diverged" and result.divergence:
        return SimulationDivergedError(result.message, **result.divergence)
    return SimulationError(result.message)


#: The entry point under its other name.
simulate = run


def simulate_sampled(scenario: Scenario, loop=None, *, controller="dsc", adaptation=None,
                     **options) -> SimulationResult:  # fmt: skip
    """:func:`run` of ``scenario`` in the sampled ``loop`` (default
    :meth:`RealisticLoop.paper`), with ``controller`` by name or a ready real-time stepper and
    ``adaptation`` the gains of ``dsc-adaptive``; ``options`` as for :func:`run`."""
    from fjrobots.simulation.loop import RealisticLoop

    loop = RealisticLoop() if loop is None else loop
    if not isinstance(loop, RealisticLoop):
        raise InvalidParameterError("loop must be a fjrobots.RealisticLoop.")
    by_name = isinstance(controller, str)
    changes = {"controller": controller} if by_name else {}
    if adaptation is not None:
        changes["adaptation"] = adaptation
    return run(scenario.replace(loop=loop.replace(**changes)),
               controller=None if by_name else controller, **options)  # fmt: skip
