"""Run several controllers on one scenario through the sampled loop; one table, one figure."""

from __future__ import annotations

from fjrobots.exceptions import InvalidParameterError
from fjrobots.simulation.controllers import CONTROLLERS
from fjrobots.simulation.metrics import summary_metrics
from fjrobots.simulation.sampled import RealisticLoop, SampledResult, simulate_sampled
from fjrobots.simulation.scenario import Scenario

__all__ = ["compare_controllers", "format_comparison_table"]


def compare_controllers(
    scenario: Scenario,
    loop: RealisticLoop | None = None,
    controllers: tuple[str, ...] | None = None,
    *,
    settle: float = 2.0,
    progress: bool = False,
    adaptation=None,
) -> tuple[dict[str, SampledResult], dict[str, dict]]:
    """Simulate each controller on ``scenario`` with ``loop``; return (results, metrics).
    ``adaptation``: :class:`~fjrobots.control.adaptive.AdaptationGains` of ``dsc-adaptive``
    (it must be among the controllers).

    A controller whose run diverges is reported with ``success=False`` and its metrics up to
    the failure (its row says so); it does not stop the others.
    """
    names = tuple(CONTROLLERS) if controllers is None else tuple(controllers)
    for c in names:
        if c not in CONTROLLERS:
            raise InvalidParameterError(
                f"controller {c!r} is unknown; choose among {', '.join(CONTROLLERS)}."
            )
    if adaptation is not None and "dsc-adaptive" not in names:
        raise InvalidParameterError(
            "adaptation gains apply to dsc-adaptive, which is not among the controllers "
            f"({', '.join(names)}); add it or drop the gains."
        )
    results, metrics = {}, {}
    for c in names:
        a = adaptation if c == "dsc-adaptive" else None
        r = simulate_sampled(scenario, loop, controller=c, throw=False, progress=progress,
                             adaptation=a)  # fmt: skip
        results[c] = r
        metrics[c] = summary_metrics(r, settle=settle)
        metrics[c]["message"] = r.message
        metrics[c]["t_end"] = float(r.t[-1])
    return results, metrics


def format_comparison_table(metrics: dict[str, dict], *, markdown: bool = False) -> str:
    """One row per controller: RMS and max |q - q_d| after settling, peak and RMS |u|, time
    saturated (largest over the joints). A diverged run shows ``-`` for the errors after
    settling and its other numbers up to the divergence."""
    any_m = next(iter(metrics.values()))
    head = (
        "controller",
        f"RMS err >{any_m['settle']:g}s [rad]",
        f"max err >{any_m['settle']:g}s [rad]",
        "max err all [rad]",
        "peak |u| [N m]",
        "RMS u [N m]",
        "saturated [s]",
        "note",
    )
    rows = []
    for name, m in metrics.items():
        note = "" if m["success"] else f"diverged at {m['t_end']:.3g} s"
        # a diverged run has no steady state: its window errors would be of its last moments
        rms, mx = ((f"{m['rms_tracking_error']:.3e}", f"{m['max_abs_tracking_error']:.3e}")
                   if m["success"] else ("-", "-"))  # fmt: skip
        rows.append((
            name, rms, mx, f"{m['max_abs_tracking_error_all']:.3e}",
            f"{m['peak_abs_torque']:.3e}", f"{m['rms_torque']:.3e}",
            f"{m['time_saturated_max']:.3f}", note,
        ))  # fmt: skip
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    w = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    fmt = lambda r: "  ".join(f"{c:<{w[i]}}" if i in (0, 7) else f"{c:>{w[i]}}"
                              for i, c in enumerate(r)).rstrip()  # fmt: skip
    return "\n".join([fmt(head), *(fmt(r) for r in rows)])
