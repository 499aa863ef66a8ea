"""The whole ``fjrobots paper --out X`` command against its simulation (issue 14).

    python benchmarks/end_to_end.py [--repeat 5] [--cpu]
    python benchmarks/end_to_end.py --baseline CHECKOUT [--repeat 20]

Runs the command as a user would, in a fresh interpreter each time (``python -m fjrobots
paper --out TMP --verbose``), and reads its phases from ``--verbose``: the run's own
simulation wall (integration and recording, ``metrics.json``'s ``wall_time``), the
``simulate()`` call around it (closed loop built, compiled kernels loaded), result.npz and
metrics.json, the six figures (drawn by the worker process while the page is written: the
phase is the wait for them after the page), playback.html; what is left of the command's
wall time is the interpreter and the imports. Also ``import fjrobots`` and ``fjrobots --help``.
Best of ``--repeat`` (the least disturbed run on this shared machine) and the median; every ratio
is against the simulation wall of the same run. The commands run with Python's bytecode cache
on, as an installed package has it (``PYTHONDONTWRITEBYTECODE`` is dropped from their
environment: set, every module of a checkout is compiled from source each time, ~0.2 s).

``--baseline CHECKOUT`` (e.g. a ``git worktree`` of an earlier commit) times the whole command
of that checkout and of this one, alternately, ``--repeat`` pairs, each from an empty working
directory with the checkout first on ``PYTHONPATH``; it prints both series and the median of
the pairwise ratios, which survives a machine whose speed drifts from one minute to the next.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PHASE = re.compile(r"^fjrobots: (.+?): ([0-9.]+) s \(cpu ([0-9.]+) s\)$")
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def timed(cmd: list[str]) -> tuple[float, float, str]:
    """Wall and CPU time (user + system) of a command, and its stderr."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=ENV)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), out.stderr


def one_run(tmp: Path, cpu: bool) -> dict[str, float]:
    wall, cpu_s, err = timed([sys.executable, "-m", "fjrobots", "paper", "--out", str(tmp), "-v"])
    col = 3 if cpu else 2
    phases = {m.group(1): float(m.group(col)) for m in map(PHASE.match, err.splitlines()) if m}
    # Figures drawn by the worker process are waited for after the page: that wait is the phase.
    phases["figures"] = sum(v for k, v in phases.items() if k.startswith("figures"))
    wall = cpu_s if cpu else wall
    sim = json.loads((tmp / "metrics.json").read_text())["wall_time"]
    row = {"whole command": wall, "simulation (integration + recording), wall": sim}
    if cpu:  # the run's own clock is a wall clock: the whole simulate() call in CPU seconds
        row["simulate() call (loop, kernels loaded, run)"] = phases["simulation"]
    else:
        row["simulate() setup (loop, kernels loaded)"] = phases["simulation"] - sim
    for name in ("result.npz and metrics.json", "figures", "playback.html"):
        row[name] = phases[name]
    row["interpreter and imports, rest"] = wall - phases["simulation"] - sum(
        phases[k] for k in ("result.npz and metrics.json", "figures", "playback.html"))
    return row


def whole_command(checkout: Path, out: Path) -> tuple[float, float]:
    """Wall and CPU seconds of ``fjrobots paper`` imported from ``checkout``."""
    env = dict(ENV, PYTHONPATH=str(checkout))
    cmd = [sys.executable, "-m", "fjrobots", "paper", "--out", str(out)]  # (older: no -q)
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True, env=env, cwd=out.parent)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def against(baseline: Path, repeat: int) -> None:
    """This checkout's command against ``baseline``'s, interleaved (see the module's doc)."""
    here = Path(__file__).resolve().parent.parent
    runs: dict[str, list[tuple[float, float]]] = {"baseline": [], "this checkout": []}
    with tempfile.TemporaryDirectory() as d:
        for name, root in (("baseline", baseline), ("this checkout", here)):  # warm
            whole_command(root, Path(d) / name)
        for _ in range(repeat):
            for name, root in (("baseline", baseline), ("this checkout", here)):
                runs[name].append(whole_command(root, Path(d) / name))
    print(f"`fjrobots paper --out X`: {baseline} and {here}, {repeat} interleaved pairs\n")
    print("| checkout | wall best [s] | wall median [s] | CPU best [s] | CPU median [s] |")
    print("|---|---:|---:|---:|---:|")
    for name, rs in runs.items():
        w, c = [r[0] for r in rs], [r[1] for r in rs]
        print(f"| {name} | {min(w):.2f} | {statistics.median(w):.2f} | {min(c):.2f} | "
              f"{statistics.median(c):.2f} |")
    for k, what in ((0, "wall"), (1, "CPU")):
        ratios = [b[k] / a[k] for a, b in zip(runs["baseline"], runs["this checkout"])]
        faster = sum(x < 1 for x in ratios)
        print(f"\n{what}: this / baseline, median of the pairs {statistics.median(ratios):.2f} "
              f"(range {min(ratios):.2f}-{max(ratios):.2f}; lower in {faster} of {repeat})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline", type=Path, default=None, metavar="CHECKOUT",
                    help="time the whole command against this checkout's, interleaved")
    ap.add_argument("--cpu", action="store_true",
                    help="CPU seconds (user + system) per phase instead of wall seconds: "
                    "steadier on a loaded machine (the simulation row stays its wall time)")
    args = ap.parse_args()
    if args.baseline is not None:
        if not (args.baseline / "fjrobots" / "__init__.py").is_file():
            ap.error(f"--baseline: no fjrobots package in {args.baseline}; give a checkout")
        against(args.baseline.resolve(), args.repeat)
        return
    rows: list[dict[str, float]] = []
    imports, helps = [], []
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([sys.executable, "-m", "fjrobots", "paper", "--out", d, "-q"], check=True,
                       env=ENV)  # fmt: skip
        for _ in range(args.repeat):
            rows.append(one_run(Path(d), args.cpu))
            k = 1 if args.cpu else 0
            imports.append(timed([sys.executable, "-c", "import fjrobots"])[k])
            helps.append(timed([sys.executable, "-m", "fjrobots", "--help"])[k])
    best = min(rows, key=lambda r: r["whole command"])
    sim = best["simulation (integration + recording), wall"]
    unit = "CPU seconds" if args.cpu else "wall seconds"
    print(f"`fjrobots paper --out X`, {args.repeat} runs, fresh interpreter each, {unit}; the "
          f"best run (least disturbed) and the median of each phase\n")
    print("| phase | best run [s] | x simulation | median [s] |")
    print("|---|---:|---:|---:|")
    for k in best:
        med = statistics.median(r[k] for r in rows)
        print(f"| {k} | {best[k]:.3f} | {best[k] / sim:.1f} | {med:.3f} |")
    print(f"| `python -c 'import fjrobots'` | {min(imports):.3f} | | "
          f"{statistics.median(imports):.3f} |")
    print(f"| `fjrobots --help` | {min(helps):.3f} | | {statistics.median(helps):.3f} |")


if __name__ == "__main__":
    main()
