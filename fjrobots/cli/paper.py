"""``fjrobots paper``: the paper's Section 4 simulation, with metrics and figures."""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from fjrobots.cli import (
    DEFAULT_T_FINAL,
    figure_pool,
    floats,
    phase,
    progress_wanted,
    step_bar,
    write_json,
)

__all__ = ["finish_run", "format_metrics_table", "format_task_space", "register", "run_options",
           "say_warning",
           "write_outputs"]


def register(sub) -> None:
    p = sub.add_parser(
        "paper",
        help="simulate the paper's three-link arm (Section 4) and write metrics and figures",
        description="Simulate Section 4 of Yoo, Park & Choi: the three-link flexible-joint arm "
        "tracking sinusoids under output-feedback DSC. Writes metrics.json, result.npz and "
        "PNG figures into --out.",
    )
    p.add_argument("--out", default="runs/paper", help="output directory (default %(default)s)")
    p.add_argument("--t-final", type=float, default=DEFAULT_T_FINAL,
                   help="horizon [s] (default %(default)g)")
    p.add_argument(
        "--backend", choices=("pinocchio", "analytic"), default="pinocchio",
        help="rigid-body terms from Pinocchio (URDF) or the paper's Appendix II model",
    )  # fmt: skip
    p.add_argument("--urdf", default=None, help="URDF of the arm to use instead of the bundled")
    p.add_argument("--q0", type=floats, default=0.5,
                   help="initial link = motor positions [rad], one value or 3 "
                   "(default %(default)g)")
    p.add_argument("--friction", type=floats, default=0.0,
                   help="link viscous friction F [N m s/rad], one value or 3 (default %(default)g)")
    p.add_argument("--observer-start", choices=("zero", "exact"), default="zero",
                   help="observer state z(0): zero (paper preset) or exact (no initial error)")
    add_integrator_options(p)
    add_outcome_options(p)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-html", action="store_true",
                   help="skip playback.html (the standalone meshcat animation; needs meshcat)")
    p.set_defaults(func=run)


def add_integrator_options(p: argparse.ArgumentParser) -> None:
    """The ideal loop's integrator flags (not given: the scenario's own)."""
    from fjrobots.simulation.methods import DEFAULT_ATOL, DEFAULT_METHOD, DEFAULT_RTOL, METHODS

    p.add_argument("--method", choices=METHODS, default=None,
                   help=f"integrator of the ideal loop (default {DEFAULT_METHOD})")
    p.add_argument("--rtol", type=float, default=None,
                   help=f"relative tolerance (default {DEFAULT_RTOL:g})")
    p.add_argument("--atol", type=float, default=None,
                   help=f"absolute tolerance (default {DEFAULT_ATOL:g})")


def add_outcome_options(p: argparse.ArgumentParser) -> None:
    """What :func:`fjrobots.run` judges a run by: --settle, --error-bound, --force,
    --max-error (``paper``, ``simulate``, ``compare-controllers``)."""
    p.add_argument("--settle", type=float, default=None,
                   help="errors are judged after this time [s]; the metric windows are 0-t1, "
                   "t1-settle, settle-t_final with t1 = min(1, settle/2), or the second half of "
                   "a run no longer than settle (default 2)")
    p.add_argument("--error-bound", type=floats, default=None, metavar="B",
                   help="|q - q_d| [rad or m] that ends the run as diverged, one value or one "
                   "per joint (default: twice each joint's range, π rad / 1 m without limits)")
    add_check_options(p)


def add_check_options(p: argparse.ArgumentParser) -> None:
    """--force and --max-error: what the pre-run check and the verdict ask of a run."""
    p.add_argument("--force", action="store_true", default=None,
                   help="run even if the gains fail the pre-run linearised check")
    p.add_argument("--max-error", type=float, default=None, metavar="RAD",
                   help="the accuracy asked for [rad or m]: refuse (before the run) gains whose "
                   "predicted steady RMS tracking error exceeds it on some joint, and call a run "
                   "above it inaccurate (default: stability only before the run, "
                   f"{_default_accuracy():g} after it)")


def _default_accuracy() -> float:
    from fjrobots.simulation.methods import DEFAULT_ACCURACY

    return DEFAULT_ACCURACY


def say_warning(line: str) -> None:
    """A run's warning, one line on stderr."""
    print(f"fjrobots: warning: {line}", file=sys.stderr)


def run_options(args: argparse.Namespace, given: dict | None = None) -> dict:
    """The keyword arguments of :func:`fjrobots.run` from the flags, over ``given`` (a
    scenario file's ``[check]`` table)."""
    opts = dict(given or {})
    for key in ("force", "max_error", "settle"):
        if getattr(args, key, None) is not None:
            opts[key] = getattr(args, key)
    opts.setdefault("settle", 2.0)
    return opts


def integrator_from_args(args, base=None):
    """``base``'s :class:`IntegratorOptions` (default: the defaults) with the flags given."""
    import dataclasses

    from fjrobots.simulation.scenario import IntegratorOptions

    base = IntegratorOptions() if base is None else base
    given = {k: getattr(args, k) for k in ("method", "rtol", "atol", "error_bound")
             if getattr(args, k, None) is not None}  # fmt: skip
    if isinstance(given.get("error_bound"), list):
        given["error_bound"] = tuple(given["error_bound"])
    return dataclasses.replace(base, **given)


#: What a run writes into --out (names and patterns): each must be a file there, if anything.
OUTPUT_FILES = ("result.npz", "metrics.json", "playback.html", "*.png")


def run(args: argparse.Namespace) -> int:
    from fjrobots._io import check_output_dir
    from fjrobots.simulation.metrics import metric_windows
    from fjrobots.simulation.scenario import paper_scenario

    opts = run_options(args)
    metric_windows(args.t_final, opts["settle"])  # a bad --settle fails before the run
    check_output_dir(args.out, files=OUTPUT_FILES)  # so does a --out that cannot be written
    # The figure worker starts first: it imports matplotlib while this process loads the arm
    # and the compiled kernels (a bad --urdf stops it again, before it has written anything).
    with figure_pool(not args.no_figures) as pool:
        scenario = paper_scenario(
            backend=args.backend,
            urdf=args.urdf,
            t_final=args.t_final,
            q0=args.q0,
            F=args.friction,
            observer=args.observer_start,
            integrator=integrator_from_args(args),
        )
        from fjrobots.simulation.runner import run as run_scenario

        with phase(args, "simulation"):
            result = run_scenario(scenario, progress=progress_wanted(args), throw=False,
                                  report=say_warning, **opts)  # fmt: skip
        return finish_run(result, Path(args.out), figures=not args.no_figures,
                          html=not args.no_html, quiet=args.quiet, settle=opts["settle"],
                          args=args, pool=pool)  # fmt: skip


def finish_run(result, out: Path, *, figures: bool, html: bool, quiet: bool,
               settle: float = 2.0, args: argparse.Namespace | None = None,
               package_dirs: dict | None = None, pool=None) -> int:  # fmt: skip
    """Write the outputs of a run and report it; return the exit code.

    A successful run prints the metrics table and "wrote ..." (unless ``quiet``); exit 0.
    An inaccurate one does too, after a line ``fjrobots: warning: inaccurate: ...``; exit 0
    (the command did its job; metrics.json says ``status``). A run that diverged or failed
    prints one line ``fjrobots: error: ...`` (what happened,
    when, which joint) and exits 2; its outputs are still written, for diagnosis (metrics.json
    and result.npz say ``status``; the arrays end where the run stopped), unless it stopped
    before a second sample, when nothing is written. ``args``, ``package_dirs``: see
    :func:`write_outputs`.
    """
    kw = {"figures": figures, "html": html, "settle": settle, "args": args,
          "package_dirs": package_dirs, "pool": pool}  # fmt: skip
    if result.finished:
        if not result.success:
            print(f"fjrobots: warning: {result.status}: {result.message}", file=sys.stderr)
        write_outputs(result, out, quiet=quiet, **kw)
        return 0
    if result.t.size >= 2:
        write_outputs(result, out, quiet=True, **kw)
        where = f" Outputs written to {out}/ for diagnosis (status {result.status!r})."
    else:
        where = " No outputs written (the run stopped at its first sample)."
    print(f"fjrobots: error: {result.message}{where}", file=sys.stderr)
    return 2


def write_outputs(result, out: Path, *, figures: bool = True, html: bool = False,
                  settle: float = 2.0, quiet: bool = True,
                  args: argparse.Namespace | None = None,
                  package_dirs: dict | None = None, pool=None) -> dict:  # fmt: skip
    """result.npz, metrics.json and (optionally) the figures and playback.html into ``out``:
    all of them, or (on any error) none (written beside ``out``, moved in at the end);
    unless ``quiet``, print the metrics table and what was written.

    With ``args`` (the command's), a progress bar over the steps on a terminal and, with
    --verbose, each phase's time. Without meshcat installed, ``html=True`` warns and skips
    the HTML. ``result`` is a run of this process, so the URDF its metadata names is the
    user's own (trusted for the page); ``package_dirs`` name the folders of its
    ``package://`` meshes.
    """
    from fjrobots._io import staged_dir

    args = argparse.Namespace(quiet=quiet) if args is None else args
    with staged_dir(out) as tmp:
        metrics = _write_outputs(result, tmp, figures=figures, html=html, settle=settle,
                                 args=args, package_dirs=package_dirs, pool=pool)  # fmt: skip
    if not quiet:
        print(format_metrics_table(metrics))
        if "task_space" in metrics:
            print(format_task_space(metrics["task_space"]))
        print(f"wrote {out}/ (metrics.json, result.npz" + (", figures" if figures else "")
              + (", playback.html" if html else "") + ")")  # fmt: skip
    return metrics


def _write_outputs(result, out: Path, *, figures: bool, html: bool, settle: float,
                   args: argparse.Namespace, package_dirs, pool) -> dict:  # fmt: skip
    from fjrobots.simulation.metrics import compute_metrics
    from fjrobots.viz.plotting import FIGURES

    steps = 2 + (len(FIGURES) if figures else 0) + (1 if html else 0)
    with step_bar(args, steps, "writing outputs") as bar:
        with phase(args, "result.npz and metrics.json"):
            bar.set_description("metrics")
            metrics = compute_metrics(result, settle=settle)
            result.save(out / "result.npz")
            write_json(out / "metrics.json", metrics)
            bar.update(2)
        pending = pool.submit(result, out) if figures and pool is not None else None
        if figures and pool is None:
            from fjrobots.viz.plotting import (
                estimates_figures,
                paper_figures,
                task_space_figures,
            )

            with phase(args, "figures"):
                bar.set_description("figures")
                paper_figures(result, out, progress=lambda _name: bar.update())
                task_space_figures(result, out)
                estimates_figures(result, out)
        if html:
            with phase(args, "playback.html"):
                bar.set_description("playback.html")
                _write_html(result, out, package_dirs)
                bar.update()
        if pending is not None:
            with phase(args, "figures (worker process, after the page)" if html else
                       "figures (worker process)"):  # fmt: skip
                bar.set_description("figures")
                pending.wait(progress=lambda _name: bar.update())
    return metrics


def _run_urdf_dirs(result) -> list[Path]:
    """The folder of the URDF a run of this process was made with (for the playback page)."""
    meta = result.metadata
    spec = meta.get("robot_spec") or {}
    names = [spec.get("urdf"), meta.get("source")]
    return [Path(x).resolve().parent for x in names if isinstance(x, str) and Path(x).is_file()]


def format_task_space(ts: dict) -> str:
    """One line: the frame's largest position and orientation errors after the first second."""
    late = next(k for k in ts["max_position_error_m"] if not k.startswith("0-"))
    e_p, e_r = ts["max_position_error_m"][late], ts["max_orientation_error_rad"][late]
    if e_p is None:
        return f"frame {ts['frame']!r}: the run is too short for the {late} window"
    return (f"frame {ts['frame']!r}, {late}: max |p - p_d| = {1e3 * e_p:.3g} mm, "
            f"max orientation error = {1e3 * e_r:.3g} mrad")  # fmt: skip


def _write_html(result, out: Path, package_dirs: dict | None) -> None:
    from fjrobots.exceptions import OptionalDependencyError
    from fjrobots.viz.playback import write_html

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            write_html(result, out / "playback.html", package_dirs=package_dirs,
                       trusted_dirs=_run_urdf_dirs(result))
        except OptionalDependencyError as e:
            print(f"fjrobots: warning: playback.html skipped: {e}", file=sys.stderr)
    for w in caught:  # ours, one line each, without the source-line noise
        if issubclass(w.category, UserWarning):
            print(f"fjrobots: warning: {w.message}", file=sys.stderr)


def format_metrics_table(m: dict) -> str:
    """A short per-joint table of the headline metrics, over the windows ``m`` was computed
    with (``m["windows"]``); units per joint (rad/N m, or m/N for a prismatic joint)."""
    names = m["joint_names"]
    units = m.get("units") or {}
    pos = " or ".join(dict.fromkeys(units.get("position", ["rad"])))
    vel = " or ".join(dict.fromkeys(units.get("velocity", ["rad/s"])))
    eff = " or ".join(dict.fromkeys(units.get("effort", ["N m"])))
    rows = []
    for key, label in (("transient", "max|q-q_d|"), ("settling", "max|q-q_d|"),
                       ("steady", "max|q-q_d|")):  # fmt: skip
        a, b = m["windows"][key]
        rows.append((f"{label} {a:g}-{b:g} s [{pos}]",
                     m["max_abs_tracking_error"][f"{a:g}-{b:g}s"]))
    a, b = m["windows"]["steady"]
    rows.append((f"RMS q-q_d {a:g}-{b:g} s [{pos}]", m["rms_tracking_error"][f"{a:g}-{b:g}s"]))
    (after, v2), = m["max_abs_observation_error_v"].items()
    rows.append((f"max|x̃2| {after[:-1]} s [{vel}]", v2))
    rows.append((f"max|x̃4| {after[:-1]} s [{vel}]", m["max_abs_observation_error_vm"][after]))
    rows.append((f"peak |u| [{eff}]", m["peak_abs_torque"]))
    rows.append(("peak |u| at [s]", m["peak_torque_time"]))
    w = max(len(r[0]) for r in rows)
    cols = max(10, *(len(nm) for nm in names))
    head = " " * w + "  " + "  ".join(f"{nm:>{cols}}" for nm in names)
    lines = [head]
    if len(set(units.get("position", ["rad"]))) > 1:
        lines.append(f"{'unit (q; u)':<{w}}  " + "  ".join(
            f"{p + '; ' + u:>{cols}}"
            for p, u in zip(units["position"], units["effort"])))  # fmt: skip
    for label, val in rows:
        cells = ["n/a".rjust(cols)] * len(names) if val is None else [
            f"{x:>{cols}.3e}" for x in val]  # fmt: skip
        lines.append(f"{label:<{w}}  " + "  ".join(cells))
    lines.append(f"run: {m['method']}, {m['nfev']} rhs evaluations, wall {m['wall_time']:.2f} s")
    if m.get("soft_start"):
        lines.append(f"start: soft, from the first measurement into q_d over "
                     f"{m['soft_start']:g} s (the default for designed gains on a robot with "
                     "URDF effort limits; --soft-start 0 starts on the reference)")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
