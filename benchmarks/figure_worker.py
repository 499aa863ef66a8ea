"""What the figure worker buys: a command with it and with the figures drawn in-process.

    python benchmarks/figure_worker.py [--repeat 8] [--idle 0.8] [--command "paper"]
    python benchmarks/figure_worker.py --command "simulate ur5 --t-final 10"

Runs the command as a user would, in a fresh interpreter each time (``python -c`` running
``fjrobots.cli.run`` after the patch of each form), the forms alternately, each round in the
other order:

- *worker*: as shipped: on a machine with two cores :mod:`fjrobots.viz.figure_pool`'s worker
  starts before the run (importing matplotlib and warming its text rendering while the
  command simulates) and draws the figures while the command writes the page;
- *in-process*: ``fjrobots.cli.figure_pool`` yields no pool: the command draws the figures
  itself (``paper_figures``), the path it takes on a single core.

With ``--idle F``, each round starts only once the machine's CPUs were idle for at least the
fraction F of one second (``/proc/stat``; Linux): on a shared machine, the rounds then
measure the command on an otherwise idle machine, as a user's own would mostly be.

All write the same files. It prints the wall and CPU (user + system, children included)
seconds of each form, best and median, and the median over the rounds of each form's wall
and CPU against the in-process form of the same round (neighbouring runs: the ratio
survives a machine whose speed drifts). The commands run with Python's bytecode cache on
(``PYTHONDONTWRITEBYTECODE`` dropped from their environment).
"""

from __future__ import annotations

import argparse
import os
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

_RUN = "import contextlib, sys\nimport fjrobots.cli as cli\n"

#: Form -> the patch applied before the command runs.
FORMS = {
    "worker": "",
    "in-process": "cli.figure_pool = lambda wanted: contextlib.nullcontext(None)\n",
}


def timed(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU seconds (user + system, the command and its children)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True, env=ENV)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def idle_fraction(seconds: float = 1.0) -> float:
    """The share of the machine's CPU time that was idle over ``seconds`` (Linux)."""

    def sample() -> tuple[int, int]:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        return fields[3] + fields[4], sum(fields)  # idle + iowait, total

    (i0, t0), _, (i1, t1) = sample(), time.sleep(seconds), sample()
    return (i1 - i0) / max(1, t1 - t0)


def wait_until_idle(fraction: float, patience: float = 180.0) -> float:
    """Wait (at most ``patience`` seconds) for a second with ``fraction`` of the CPUs idle."""
    deadline = time.monotonic() + patience
    while (idle := idle_fraction()) < fraction and time.monotonic() < deadline:
        pass
    return idle


def forms(command: list[str], out: Path) -> dict[str, list[str]]:
    args = [*command, "--out", str(out), "--quiet"]
    return {name: [sys.executable, "-c", f"{_RUN}{patch}sys.argv[0] = 'fjrobots'\ncli.run()",
                   *args] for name, patch in FORMS.items()}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=8)
    ap.add_argument("--command", default="paper", help='e.g. "simulate ur5 --t-final 10"')
    ap.add_argument("--idle", type=float, default=None, metavar="F",
                    help="start each round after a second with this share of the CPUs idle")
    args = ap.parse_args()
    command = shlex.split(args.command)
    runs: dict[str, list[tuple[float, float]]] = {name: [] for name in FORMS}
    with tempfile.TemporaryDirectory() as d:
        cmds = forms(command, Path(d) / "out")
        for cmd in cmds.values():  # warm: caches, numba's kernels, the page's meshes
            timed(cmd)
        names = list(cmds)
        idle = []
        for i in range(args.repeat):
            if args.idle is not None:
                idle.append(wait_until_idle(args.idle))
            for name in names[i % len(names):] + names[:i % len(names)]:
                runs[name].append(timed(cmds[name]))
    print(f"`fjrobots {args.command} --out X`, {args.repeat} rounds, fresh interpreter each"
          + (f"; idle share before each round {min(idle):.2f}-{max(idle):.2f}" if idle else "")
          + f"; load average after: {os.getloadavg()[0]:.1f}\n")
    print("| figures | wall best [s] | wall median [s] | CPU best [s] | CPU median [s] "
          "| wall / in-process | CPU / in-process |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    base = runs["in-process"]
    for name, rs in runs.items():
        w, c = [r[0] for r in rs], [r[1] for r in rs]
        rw = statistics.median(a[0] / b[0] for a, b in zip(rs, base))
        rc = statistics.median(a[1] / b[1] for a, b in zip(rs, base))
        print(f"| {name} | {min(w):.2f} | {statistics.median(w):.2f} | {min(c):.2f} | "
              f"{statistics.median(c):.2f} | {rw:.2f} | {rc:.2f} |")


if __name__ == "__main__":
    main()
