"""A 20 cm square traced in 8 s by the tool of the Panda (fingers locked) and the UR5, under
output-feedback DSC: ideal loop (``fjrobots.simulate``) and the sampled loop at 1 kHz
(``simulate_sampled``, ``RealisticLoop(rate=1000)``, no noise).

    python benchmarks/cartesian_square.py [--out runs/cartesian_square] [--html]

The scenarios are examples/panda_square.toml and examples/ur5_square.toml (the joint reference
by pink IK of the tool's path). Prints a Markdown table of the tool's position error (max over
[0, 1] s and [1, 8] s, RMS over [1, 8] s) and orientation error, and writes each run's outputs
(metrics.json, figures; playback.html with --html) under --out/<robot>_<loop>/.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fjrobots.cli.paper import write_outputs
from fjrobots.simulation import RealisticLoop, simulate_sampled
from fjrobots.simulation.scenario_file import load_scenario_file
from fjrobots.simulation.runner import simulate

HERE = Path(__file__).resolve().parent
SCENARIOS = {"panda": HERE.parent / "examples/panda_square.toml",
             "ur5": HERE.parent / "examples/ur5_square.toml"}  # fmt: skip
#: The issue's bar: the tool within 1 mm of its path after the first second.
BAR = 1e-3


def run_one(robot: str, loop: str, out: Path, html: bool) -> dict:
    sf = load_scenario_file(SCENARIOS[robot])
    wall = time.perf_counter()
    if loop == "ideal":
        result = simulate(sf.scenario)
    else:
        result = simulate_sampled(sf.scenario, RealisticLoop(rate=1000.0))
    wall = time.perf_counter() - wall
    m = write_outputs(result, out / f"{robot}_{loop}", figures=True, html=html)
    ts = m["task_space"]
    late = next(k for k in ts["max_position_error_m"] if k.startswith("1-"))
    return {
        "robot": robot, "loop": loop, "frame": ts["frame"], "wall": wall,
        "early": ts["max_position_error_m"]["0-1s"], "late": ts["max_position_error_m"][late],
        "rms": ts["rms_position_error_m"][late],
        "rot": ts["max_orientation_error_rad"][late], "success": m["success"],
    }  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("runs/cartesian_square"))
    p.add_argument("--html", action="store_true", help="also write playback.html per run")
    p.add_argument("--robots", default="panda,ur5")
    args = p.parse_args(argv)
    rows = [run_one(r, lp, args.out, args.html) for r in args.robots.split(",")
            for lp in ("ideal", "1kHz")]  # fmt: skip
    print(
        "| robot | frame | loop | max error 0-1 s [mm] | max error 1-8 s [mm] | "
        "RMS 1-8 s [mm] | max orientation error 1-8 s [mrad] | wall [s] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['robot']} | {r['frame']} | {r['loop']} | {1e3 * r['early']:.3f} | "
              f"{1e3 * r['late']:.3f} | {1e3 * r['rms']:.3f} | {1e3 * r['rot']:.3f} | "
              f"{r['wall']:.1f} |")  # fmt: skip
    ok = all(r["success"] and r["late"] <= BAR for r in rows)
    print(f"after the first second, every run within {1e3 * BAR:g} mm: {'yes' if ok else 'NO'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
