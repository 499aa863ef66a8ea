"""``fjrobots paper``: the paper's Section 4 simulation, with metrics and figures."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from fjrobots.cli import floats, write_json

__all__ = ["register", "write_outputs", "format_metrics_table"]


def register(sub) -> None:
    p = sub.add_parser(
        "paper",
        help="simulate the paper's three-link arm (Section 4) and write metrics and figures",
        description="Simulate Section 4 of Yoo, Park & Choi: the three-link flexible-joint arm "
        "tracking sinusoids under output-feedback DSC. Writes metrics.json, result.npz and "
        "PNG figures into --out.",
    )
    p.add_argument("--out", default="runs/paper", help="output directory (default runs/paper)")
    p.add_argument("--t-final", type=float, default=10.0, help="horizon [s] (default 10)")
    p.add_argument(
        "--backend", choices=("pinocchio", "analytic"), default="pinocchio",
        help="rigid-body terms from Pinocchio (URDF) or the paper's Appendix II model",
    )  # fmt: skip
    p.add_argument("--urdf", default=None, help="URDF of the arm to use instead of the bundled")
    p.add_argument("--q0", type=floats, default=0.5,
                   help="initial link = motor positions [rad], one value or 3 (default 0.5)")
    p.add_argument("--friction", type=floats, default=0.0,
                   help="link viscous friction F [N m s/rad], one value or 3 (default 0)")
    p.add_argument("--observer-start", choices=("zero", "exact"), default="zero",
                   help="observer state z(0): zero (paper preset) or exact (no initial error)")
    add_integrator_options(p)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-html", action="store_true",
                   help="skip playback.html (the standalone meshcat animation; needs meshcat)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no table")
    p.set_defaults(func=run)


def add_integrator_options(p: argparse.ArgumentParser) -> None:
    from fjrobots.simulation.scenario import METHODS, IntegratorOptions

    d = IntegratorOptions()
    p.add_argument("--method", choices=METHODS, default=d.method,
                   help=f"integrator (default {d.method})")
    p.add_argument("--rtol", type=float, default=d.rtol, help=f"relative tolerance ({d.rtol:g})")
    p.add_argument("--atol", type=float, default=d.atol, help=f"absolute tolerance ({d.atol:g})")


def integrator_from_args(args):
    from fjrobots.simulation.scenario import IntegratorOptions

    return IntegratorOptions(method=args.method, rtol=args.rtol, atol=args.atol)


def run(args: argparse.Namespace) -> int:
    from fjrobots.simulation.scenario import paper_scenario
    from fjrobots.simulation.simulate import simulate

    scenario = paper_scenario(
        backend=args.backend,
        urdf=args.urdf,
        t_final=args.t_final,
        q0=args.q0,
        F=args.friction,
        observer=args.observer_start,
        integrator=integrator_from_args(args),
    )
    result = simulate(scenario, progress=not args.quiet)
    metrics = write_outputs(result, Path(args.out), figures=not args.no_figures,
                            html=not args.no_html)
    if not args.quiet:
        print(format_metrics_table(metrics))
        print(f"wrote {args.out}/ (metrics.json, result.npz"
              + ("" if args.no_figures else ", figures")
              + ("" if args.no_html else ", playback.html") + ")")  # fmt: skip
    return 0


def write_outputs(result, out: Path, *, figures: bool = True, html: bool = False) -> dict:
    """result.npz, metrics.json and (optionally) the figures and playback.html into ``out``.

    Without meshcat installed, ``html=True`` warns and skips the HTML.
    """
    from fjrobots.simulation.metrics import compute_metrics

    metrics = compute_metrics(result)
    result.save(out / "result.npz")
    write_json(out / "metrics.json", metrics)
    if figures:
        from fjrobots.viz.plotting import paper_figures

        paper_figures(result, out)
    if html:
        from fjrobots.exceptions import OptionalDependencyError
        from fjrobots.viz.playback import write_html

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                write_html(result, out / "playback.html")
            except OptionalDependencyError as e:
                print(f"fjrobots: warning: playback.html skipped: {e}", file=sys.stderr)
        for w in caught:  # ours, one line each, without the source-line noise
            if issubclass(w.category, UserWarning):
                print(f"fjrobots: warning: {w.message}", file=sys.stderr)
    return metrics


def format_metrics_table(m: dict) -> str:
    """A short per-joint table of the headline metrics."""
    names = m["joint_names"]
    rows = []
    for label, key, sub in (
        ("max|q-q_d| 0-1 s [rad]", "max_abs_tracking_error", "0-1s"),
        ("max|q-q_d| 1-2 s [rad]", "max_abs_tracking_error", "1-2s"),
        (f"max|q-q_d| 2-{m['t_final']:g} s [rad]", "max_abs_tracking_error", None),
        (f"RMS q-q_d 2-{m['t_final']:g} s [rad]", "rms_tracking_error", None),
        ("max|x̃2| after 1 s [rad/s]", "max_abs_observation_error_v_after_1s", ""),
        ("max|x̃4| after 1 s [rad/s]", "max_abs_observation_error_vm_after_1s", ""),
        ("peak |u| [N m]", "peak_abs_torque", ""),
        ("peak |u| at [s]", "peak_torque_time", ""),
    ):
        val = m[key]
        if isinstance(val, dict):
            val = val[sub] if sub else next(iter(v for k, v in val.items() if k.startswith("2-")))
        rows.append((label, val))
    w = max(len(r[0]) for r in rows)
    cols = max(10, *(len(nm) for nm in names))
    head = " " * w + "  " + "  ".join(f"{nm:>{cols}}" for nm in names)
    lines = [head]
    for label, val in rows:
        cells = ["n/a".rjust(cols)] * len(names) if val is None else [
            f"{x:>{cols}.3e}" for x in val]  # fmt: skip
        lines.append(f"{label:<{w}}  " + "  ".join(cells))
    lines.append(f"run: {m['method']}, {m['nfev']} rhs evaluations, wall {m['wall_time']:.2f} s")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
