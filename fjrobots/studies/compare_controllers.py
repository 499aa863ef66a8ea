"""Run several controllers on one scenario through the sampled loop; one table."""

from __future__ import annotations

from fjrobots.exceptions import CheckFailedError, InvalidParameterError
from fjrobots.simulation.controllers import CONTROLLERS, controller_info
from fjrobots.simulation.loop import RealisticLoop
from fjrobots.simulation.metrics import summary_metrics
from fjrobots.simulation.result import SimulationResult
from fjrobots.simulation.runner import run
from fjrobots.simulation.scenario import Scenario

__all__ = ["compare_controllers", "format_comparison_table"]


def compare_controllers(
    scenario: Scenario,
    loop: RealisticLoop | None = None,
    controllers: tuple[str, ...] | None = None,
    *,
    settle: float = 2.0,
    progress: bool = False,
    **options,
) -> tuple[dict[str, SimulationResult], dict[str, dict]]:
    """Run each controller on ``scenario`` in the sampled ``loop`` (default the scenario's, or
    :meth:`RealisticLoop.paper`) through :func:`fjrobots.run`: the same design, check,
    warnings and verdict as a single run. Return (results, metrics).

    A run that diverged, or that its pre-run check refused, is reported with its status (its
    row says so); it does not stop the others. ``options``: as for :func:`fjrobots.run`.
    """
    loop = loop or scenario.loop or RealisticLoop()
    names = tuple(CONTROLLERS) if controllers is None else tuple(controllers)
    for c in names:
        controller_info(c)  # an unknown name: refused before any run
    if loop.adaptation is not None and "dsc-adaptive" not in names:
        raise InvalidParameterError(
            "adaptation gains apply to dsc-adaptive, which is not among the controllers "
            f"({', '.join(names)}); add it or drop the gains."
        )
    results, metrics = {}, {}
    report = options.pop("report", None)
    for c in names:
        each = loop.replace(controller=c, adaptation=loop.adaptation if c == "dsc-adaptive"
                            else None)  # fmt: skip
        try:
            r = run(scenario.replace(loop=each), throw=False, progress=progress, settle=settle,
                    report=None if report is None else _named(report, c), **options)  # fmt: skip
        except CheckFailedError as e:  # refused by its pre-run check
            metrics[c] = {"status": "refused", "message": str(e), "success": False}
            continue
        results[c] = r
        metrics[c] = summary_metrics(r, settle=settle)
        metrics[c].update(message=r.message, t_end=float(r.t[-1]), warnings=list(r.warnings))
    return results, metrics


def _named(report, name: str):
    return lambda line: report(f"{name}: {line}")


def format_comparison_table(metrics: dict[str, dict], *, markdown: bool = False,
                            settle: float = 2.0) -> str:  # fmt: skip
    """One row per controller: its status, RMS and max |q - q_d| after ``settle``, over the
    whole run, peak and RMS |u|, time saturated (largest over the joints). A run that did not
    reach t_final shows ``-`` for the errors after settling (it has no steady state) and its
    other numbers up to where it stopped; a refused one only its status."""
    head = ("controller", "status", f"RMS err >{settle:g}s", f"max err >{settle:g}s",
            "max err all", "peak |u| [N m]", "RMS u [N m]", "saturated [s]", "note")  # fmt: skip
    rows = [(name, _status(m), *_numbers(m), _note(m)) for name, m in metrics.items()]
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    w = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    fmt = lambda r: "  ".join(f"{c:<{w[i]}}" if i in (0, 1, 8) else f"{c:>{w[i]}}"
                              for i, c in enumerate(r)).rstrip()  # fmt: skip
    return "\n".join([fmt(head), *(fmt(r) for r in rows)])


def _status(m: dict) -> str:
    return m.get("status") or ("success" if m.get("success") else "diverged")


def _numbers(m: dict) -> tuple[str, ...]:
    if _status(m) == "refused":
        return ("-",) * 6
    steady = _status(m) in ("success", "inaccurate")
    rms, mx = ((f"{m['rms_tracking_error']:.3e}", f"{m['max_abs_tracking_error']:.3e}")
               if steady else ("-", "-"))  # fmt: skip
    return (rms, mx, f"{m['max_abs_tracking_error_all']:.3e}", f"{m['peak_abs_torque']:.3e}",
            f"{m['rms_torque']:.3e}", f"{m['time_saturated_max']:.3f}")  # fmt: skip


def _note(m: dict) -> str:
    if _status(m) == "refused":
        return "refused by the pre-run check (--force runs it)"
    if _status(m) in ("diverged", "failed"):
        return f"{_status(m)} at {m['t_end']:.3g} s"
    return ""
