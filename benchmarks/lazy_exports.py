"""What the lazy package names buy: ``import fjrobots`` and ``fjrobots --help`` with the
package's names loaded on first use (``fjrobots._lazy``, PEP 562) and loaded eagerly.

    python benchmarks/lazy_exports.py [--repeat 10] [--paper]

The eager form is this checkout copied into a temporary folder with ``lazy_exports`` made to
import every name and subpackage at once (what ``from fjrobots.control import ...`` lines in
each ``__init__`` would do). Each command runs in a fresh interpreter, the two forms
alternately, with the copy or this checkout first on ``PYTHONPATH``; it prints wall and CPU
(user + system) seconds, best and median, and the median of the pairwise ratios lazy / eager.
``--paper`` also times ``fjrobots paper --out X`` (fewer pairs: it takes seconds).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

EAGER = '''

def lazy_exports(package, namespace, exports, submodules=()):
    """(benchmark) Every name imported now."""
    for name, module in exports.items():
        namespace[name] = getattr(importlib.import_module(module), name)
    for name in submodules:
        namespace[name] = importlib.import_module(f"{package}.{name}")

    def __getattr__(name):
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__, lambda: sorted(namespace)
'''


def eager_copy(dest: Path) -> Path:
    shutil.copytree(ROOT / "fjrobots", dest / "fjrobots",
                    ignore=shutil.ignore_patterns("*.pyc"))  # numba's caches are kept
    lazy = dest / "fjrobots" / "_lazy.py"
    lazy.write_text(lazy.read_text() + EAGER)
    return dest


def timed(cmd: list[str], path: Path, cwd: Path) -> tuple[float, float]:
    env = dict(ENV, PYTHONPATH=str(path))
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True, env=env, cwd=cwd)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def compare(label: str, cmd: list[str], trees: dict[str, Path], cwd: Path, repeat: int) -> None:
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
    for tree in trees.values():
        timed(cmd, tree, cwd)  # warm (bytecode, numba's index)
    for i in range(repeat):
        for name in (list(trees) if i % 2 == 0 else list(trees)[::-1]):
            runs[name].append(timed(cmd, trees[name], cwd))
    print(f"\n`{label}`, {repeat} interleaved pairs\n")
    print("| names | wall best [s] | wall median [s] | CPU best [s] | CPU median [s] |")
    print("|---|---:|---:|---:|---:|")
    for name, rs in runs.items():
        w, c = [r[0] for r in rs], [r[1] for r in rs]
        print(f"| {name} | {min(w):.3f} | {statistics.median(w):.3f} | {min(c):.3f} | "
              f"{statistics.median(c):.3f} |")
    for k, what in ((0, "wall"), (1, "CPU")):
        ratios = [a[k] / b[k] for a, b in zip(runs["lazy"], runs["eager"])]
        print(f"\n{what}: lazy / eager, median of the pairs {statistics.median(ratios):.2f} "
              f"(range {min(ratios):.2f}-{max(ratios):.2f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--paper", action="store_true", help="also `fjrobots paper --out X`")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        trees = {"lazy": ROOT, "eager": eager_copy(Path(d) / "eager")}
        cwd = Path(d) / "cwd"
        cwd.mkdir()
        py = sys.executable
        compare("python -c 'import fjrobots'", [py, "-c", "import fjrobots"], trees, cwd,
                args.repeat)  # fmt: skip
        compare("fjrobots --help", [py, "-m", "fjrobots", "--help"], trees, cwd, args.repeat)
        if args.paper:
            out = str(Path(d) / "out")
            compare("fjrobots paper --out X", [py, "-m", "fjrobots", "paper", "--out", out, "-q"],
                    trees, cwd, max(3, args.repeat // 3))  # fmt: skip


if __name__ == "__main__":
    main()
