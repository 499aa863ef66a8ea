"""What the six paper figures cost, and what each of their savings buys (issue 14).

    python benchmarks/figures_speed.py [--repeat 5] [--robot panda --tip panda_hand]

Simulates the paper arm (or ``--robot``) once, then writes its six figures
(:func:`fjrobots.viz.plotting.paper_figures`) in this process, interleaved and best of
``--repeat`` (CPU seconds, the ratio survives a loaded machine):

- as written now;
- with each saving switched off in turn: titles placed by matplotlib at draw time (no
  ``_pin_titles``), Fig 2 built afresh (no redraw of Fig 1's grid), PNG zlib level 6 (PIL's
  default) instead of 1;
- with all three off (the figures as they were written before).

Every variant's PNGs are compared with the current ones pixel by pixel (they must be
identical: the savings change the cost, not the picture). The simulation's own wall time is
printed beside them, so the figures read as a multiple of the run.
"""

from __future__ import annotations

import argparse
import contextlib
import tempfile
import time
from pathlib import Path

import numpy as np

import fjrobots as fj
from fjrobots.viz import plotting

VARIANTS = ("pinned titles", "Fig 2 redraws Fig 1", "zlib level 1")


@contextlib.contextmanager
def without(off: set[str]):
    """The figure writer with the savings named in ``off`` switched off."""
    from matplotlib.figure import Figure

    saved = plotting._pin_titles, plotting._true_vs_estimate, Figure.savefig
    draw = plotting._true_vs_estimate
    if "pinned titles" in off:
        plotting._pin_titles = lambda fig, **kw: None
    if "Fig 2 redraws Fig 1" in off:
        plotting._true_vs_estimate = lambda *a, into=None, **kw: draw(*a, **kw)
    if "zlib level 1" in off:
        save = Figure.savefig

        def savefig(self, *a, pil_kwargs=None, **kw):
            return save(self, *a, **kw)

        Figure.savefig = savefig
    try:
        yield
    finally:
        plotting._pin_titles, plotting._true_vs_estimate, Figure.savefig = saved


def pixels(folder: Path) -> dict[str, np.ndarray]:
    from PIL import Image

    return {p.name: np.asarray(Image.open(p)) for p in sorted(folder.glob("*.png"))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--robot", default=None,
                    help="an example-robot-data name (default: the paper arm)")
    ap.add_argument("--tip", default=None, help="the chain's tip link (e.g. panda_hand)")
    ap.add_argument("--t-final", type=float, default=10.0)
    args = ap.parse_args()
    if args.robot is None:
        scenario = fj.paper_scenario(t_final=args.t_final)
    else:
        robot = fj.load_robot(args.robot, tip=args.tip)
        scenario = fj.default_scenario(robot, t_final=args.t_final)
    result = fj.simulate(scenario)
    cases = {"as now": set(), **{f"without {v}": {v} for v in VARIANTS},
             "before (all three off)": set(VARIANTS)}  # fmt: skip
    times: dict[str, list[float]] = {k: [] for k in cases}
    with tempfile.TemporaryDirectory() as d:
        dirs = {k: Path(d) / str(i) for i, k in enumerate(cases)}
        plotting.paper_figures(result, Path(d) / "warm")  # fonts, caches
        for _ in range(args.repeat):
            for k, off in cases.items():
                with without(off):
                    t0 = time.process_time()
                    plotting.paper_figures(result, dirs[k])
                    times[k].append(time.process_time() - t0)
        ref = pixels(dirs["as now"])
        same = {k: all(np.array_equal(a, ref[n]) for n, a in pixels(dirs[k]).items())
                for k in cases}  # fmt: skip
        size = {k: sum(p.stat().st_size for p in dirs[k].glob("*.png")) / 1e6 for k in cases}
    sim = result.stats["wall_time"]
    now = min(times["as now"])
    print(f"{scenario.robot.n} joints, {result.t.size} samples; simulation wall {sim:.3f} s; "
          f"best of {args.repeat}, CPU seconds\n")
    print("| figures written | six figures [s] | / as now | x simulation | PNGs [MB] "
          "| pixels as now |")
    print("|---|---:|---:|---:|---:|---|")
    for k in cases:
        b = min(times[k])
        print(f"| {k} | {b:.3f} | {b / now:.2f} | {b / sim:.1f} | {size[k]:.2f} "
              f"| {'identical' if same[k] else 'DIFFERENT'} |")


if __name__ == "__main__":
    main()
