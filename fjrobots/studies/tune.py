"""Search the design's scale parameters for the smallest steady tracking error that passes
the check (``fjrobots tune``).

The search space is the four numbers of :class:`~fjrobots.control.design.DesignParameters`
that set the loop's speed, λ = ``bandwidth`` (k1), ρ = ``ratio`` (k2/k1), c = ``filter``
(k2 τ2) and κ_F = ``friction_gain`` (k2 of a joint whose friction rate is above it, off in
the rule), not the thirteen gains: every candidate is a design of the rule, so τ3, τ4, D2
keep following the robot's springs, friction and inertia. A pattern search in log space:
from the start, try each parameter times and divided by a step (κ_F from 0: 1 and 2; below
its range: back to 0), 8 candidates run in parallel worker processes, move to the best candidate
that passes the linearised check (:func:`~fjrobots.simulation.linear_check.check_design`) and
improves the objective, halve the step when none does. Objective: the largest per-joint RMS tracking
error over the second half of the horizon (ideal loop, or the sampled loop at ``rate``). A candidate
that fails the check is not simulated; one that diverges counts as infinitely bad.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fjrobots._process import check_workers, process_pool, stop_pool
from fjrobots.control.design import DesignParameters
from fjrobots.control.gains import Gains
from fjrobots.exceptions import FJRobotsError, InvalidParameterError
from fjrobots.simulation.scenario import Scenario

__all__ = ["SEARCHED", "Trial", "TuneResult", "default_workers", "evaluate", "tune"]

#: The scale parameters searched, with their bounds (``friction_gain`` may also be 0: off).
SEARCHED = {"bandwidth": (0.5, 300.0), "ratio": (1.5, 200.0), "filter": (0.05, 3.5),
            "friction_gain": (0.25, 16.0)}  # fmt: skip
#: Parameters that may be 0 (off), and the values tried from 0.
FROM_ZERO = {"friction_gain": (1.0, 2.0)}


@dataclass(frozen=True)
class Trial:
    """One evaluated design.

    Attributes:
        parameters: The scale parameters.
        gains: Their gains (``None`` if the rule refused them).
        passed: Whether the linearised check passed.
        margin: The check's margin [1/s] (nan if not checked).
        rms: Largest per-joint RMS error over the second half [rad or m]; inf if not run,
            refused or diverged.
        note: Why a trial was not simulated or failed ("" if it ran).
        peak_torque: Largest |u_i| / limit_i over the run (|u| itself without a limit).
    """

    parameters: DesignParameters
    gains: Gains | None
    passed: bool
    margin: float
    rms: float
    note: str = ""
    peak_torque: float = math.nan

    def as_dict(self) -> dict:
        return {"parameters": self.parameters.as_dict(), "passed": self.passed,
                "margin": self.margin, "rms": self.rms, "note": self.note,
                "peak_torque": self.peak_torque,
                "gains": None if self.gains is None else self.gains.as_dict()}  # fmt: skip


@dataclass(frozen=True)
class TuneResult:
    """Result of :func:`tune`: the start, the best passing trial and every trial."""

    start: Trial
    best: Trial
    trials: tuple[Trial, ...]
    rate: float | None
    t_final: float

    @property
    def improved(self) -> bool:
        return self.best.rms < self.start.rms


def evaluate(scenario: Scenario, parameters: DesignParameters, rate: float | None,
             torque_limit: np.ndarray | None = None) -> Trial:  # fmt: skip
    """Design, check and (if it passes) simulate one candidate through :func:`fjrobots.run`
    (runs in a worker); its peak torque is given relative to ``torque_limit`` [N m] if one
    is given."""
    import warnings

    from fjrobots.control.gains import Gains
    from fjrobots.simulation.loop import RealisticLoop
    from fjrobots.simulation.metrics import rms_over
    from fjrobots.simulation.runner import run
    from fjrobots.simulation.scenario import GainRule

    s = scenario.replace(gains=GainRule(parameters=parameters),
                         loop=None if rate is None else RealisticLoop(rate=rate))  # fmt: skip
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = run(s, throw=False, name_rate=False)
    except FJRobotsError as e:  # the design, or the pre-run check, refused it
        return Trial(parameters, None, False, math.nan, math.inf, f"refused: {e}")
    g = Gains(**r.metadata["gains"])
    margin = (r.metadata.get("check") or {}).get("margin", math.nan)
    T = s.t_final
    if not r.finished:
        return Trial(parameters, g, True, margin, math.inf, "diverged in simulation")
    rms = float(np.max(rms_over(r.t, r.q - r.q_d, T / 2, T)))
    u = np.abs(getattr(r, "u_command", r.u)).max(axis=0)
    peak = float(np.max(u if torque_limit is None else u / torque_limit))
    return Trial(parameters, g, True, margin, rms if math.isfinite(rms) else math.inf,
                 "", peak)  # fmt: skip


def _neighbours(p: DesignParameters, step: float) -> list[DesignParameters]:
    """Each parameter times and divided by ``step`` within its bounds (:data:`SEARCHED`); one
    that may be off (:data:`FROM_ZERO`) goes from 0 to its first values, and below its range
    back to 0."""
    out = []
    for name, (lo, hi) in SEARCHED.items():
        now = getattr(p, name)
        if now == 0.0 and name in FROM_ZERO:
            values = FROM_ZERO[name]
        else:
            values = [float(np.clip(now * f, lo, hi)) for f in (step, 1.0 / step)]
            if name in FROM_ZERO and now / step < lo:
                values[1] = 0.0
        out += [p.replace(**{name: v}) for v in values if v != now]
    return out


def tune(
    scenario: Scenario,
    *,
    rate: float | None = None,
    start: DesignParameters | None = None,
    iterations: int = 6,
    step: float = 2.0,
    workers: int = 2,
    torque_limit=None,
    progress: bool | Callable[[int, int], None] = False,
) -> TuneResult:
    """Pattern search of the design's scale parameters (see the module docstring).

    Args:
        scenario: Robot, reference, initial state and horizon (its gains are ignored).
        rate: Control rate [Hz] of the sampled loop to tune for; ``None``: the ideal loop.
        start: Where to start (default :class:`DesignParameters`).
        iterations: Rounds of (up to) 8 candidates, >= 1.
        step: Initial multiplicative step, > 1 (halved in log when a round finds nothing).
        workers: Worker processes (1: run in this process).
        torque_limit: ``None`` (no limit), a number or one per joint [N m]: designs whose
            run needs more than the limit, or than the start design if that already needs
            more, are rejected (the start-up spike grows like J k1 / τ^2).
        progress: ``True`` for a tqdm bar on stderr; a callable gets (done, total).

    Raises:
        InvalidParameterError: bad options, or no design passes (not even the start).
    """
    _check_options(iterations, step, workers)
    p0 = DesignParameters() if start is None else start
    if torque_limit is not None:
        torque_limit = np.broadcast_to(np.asarray(torque_limit, float), (scenario.robot.n,))
        if not np.all(torque_limit > 0):
            raise InvalidParameterError("torque_limit must be > 0 [N m].")
    bar, tick = _bar(progress, 1 + 2 * len(SEARCHED) * int(iterations))
    pool = process_pool(workers) if workers > 1 else None
    try:
        run = _runner(pool, scenario, rate, torque_limit)
        first = run([p0])[0]
        tick(1)
        trials, best = _search(run, first, int(iterations), step, torque_limit, tick)
    except BaseException:
        if pool is not None:
            stop_pool(pool)
        raise
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
        if bar is not None:
            bar.close()
    if not math.isfinite(best.rms):
        raise InvalidParameterError(
            f"No design passed the check and tracked: the start was refused ({first.note}). "
            + _what_would(scenario, rate, p0))  # fmt: skip
    return TuneResult(first, best, tuple(trials), rate, scenario.t_final)


def _what_would(scenario: Scenario, rate: float | None, p0: DesignParameters) -> str:
    """What would give a design that passes, when none did: in a sampled loop the lowest
    rate at which the rule's design passes its check (predicted error below 1e-3), else (and
    where none does) the robot's physically implausible values with the flags that change
    them."""
    from fjrobots.simulation.linear_check import check_design, lowest_rate
    from fjrobots.simulation.scenario import GainRule

    sc = scenario.replace(gains=GainRule(parameters=p0))
    if rate is not None:
        found = lowest_rate(sc)
        if found.rate is not None:
            return (f"The design passes its check (predicted error below {found.accuracy:g}) "
                    f"from {found.rate:g} Hz: tune with --rate {found.rate:g} or faster.")
    notes = check_design(sc, rate=rate, points=2, predict=False).notes
    if notes:
        return "What makes the robot uncontrollable here: " + "; ".join(notes) + "."
    return ("No rate up to 64 kHz makes the design pass either; change the robot's springs "
            "or friction (--Km, --F), or its motors (--J, --B).")


def _check_options(iterations, step, workers) -> None:
    if int(iterations) != iterations or iterations < 1:
        raise InvalidParameterError(f"iterations is {iterations!r}; give an integer >= 1.")
    if not step > 1.0:
        raise InvalidParameterError(f"step is {step!r}; it must be > 1.")
    check_workers(workers, 1)


def _search(run, first: Trial, iterations: int, step: float, torque_limit, tick):
    """The rounds of the pattern search from ``first``: (every trial, the best)."""
    trials, best = [first], first
    allowed = math.inf if torque_limit is None else max(1.0, first.peak_torque)
    for _ in range(iterations):
        cands = _neighbours(best.parameters, step)
        got = run(cands)
        tick(len(cands))
        trials.extend(got)
        ok = [t for t in got if t.passed and t.peak_torque <= allowed * (1 + 1e-9)]
        better = min(ok, key=lambda t: t.rms, default=None)
        if better is not None and better.rms < best.rms:
            best = better
        else:
            step = math.sqrt(step)
    return trials, best


def _runner(pool, scenario, rate, limit):
    def run(cands: list[DesignParameters]) -> list[Trial]:
        if pool is None:
            return [evaluate(scenario, c, rate, limit) for c in cands]
        futs = [pool.submit(evaluate, scenario, c, rate, limit) for c in cands]
        return [f.result() for f in futs]

    return run


def _bar(progress, total: int):
    if callable(progress):
        done = [0]

        def tick(k: int) -> None:
            done[0] += k
            progress(done[0], total)

        return None, tick
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="design", disable=None)  # disable=None: only on a tty
        return bar, bar.update
    return None, lambda k: None


def default_workers() -> int:
    """2, or 1 on a one-core machine."""
    return max(1, min(2, os.cpu_count() or 1))
