"""playback.html size for every chain of the all-robots table (issue 14: any example-robot-data
arm <= 10 MB, the UR5 <= 3 MB, the Panda <= 5 MB).

Each row: a 10 s run of the default scenario (ideal loop, the default design) written as the
standalone page with the default mesh simplification (at most 4000 triangles per mesh), and,
with ``--exact``, with the meshes as they are. Rows are the chains of
``benchmarks/all_robots.py`` (every fixed-base serial chain of example-robot-data, plus the
generated chains). Slow (minutes)::

    nice python benchmarks/page_sizes.py [--only ur5,panda] [--exact] [--t-final 10]

Writes benchmarks/results/page_sizes.md; rows done are kept in page_sizes.jsonl beside it and
not run again (delete it to start over).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from all_robots import discover, extra_robots  # noqa: E402

GOAL_MB = {"ur5": 3.0, "panda": 5.0}
ANY_ARM_MB = 10.0


def page_size(row: dict, t_final: float, exact: bool) -> dict:
    """Size [MB] of the page of one row (simplified meshes, and exact ones if asked)."""
    import fjrobots as fj
    from fjrobots.viz.playback import playback_html

    warnings.simplefilter("ignore")
    out = {"robot": row["robot"], "tip": row.get("tip")}
    t0 = time.perf_counter()
    try:
        robot = fj.load_robot(row.get("source", row["robot"]), tip=row.get("tip"),
                              F=row.get("F"))  # fmt: skip
        res = fj.simulate(fj.default_scenario(robot, t_final=t_final, warn_limits=False),
                          throw=False)  # fmt: skip
    except fj.FJRobotsError as e:
        out["refused"] = str(e)[:120]
        return out
    except Exception as e:  # noqa: BLE001 - a crash is a row of the table, not the end of it
        out["refused"] = f"crashed: {type(e).__name__}: {e}"[:120]
        return out
    out["n"] = robot.n
    src = row.get("source", row["robot"])  # a generated chain's URDF lies in a temporary folder
    trusted = [Path(src).parent] if Path(str(src)).suffix == ".urdf" else []
    out["simplified_mb"] = len(playback_html(res, trusted_dirs=trusted).encode()) / 1e6
    if exact:
        out["exact_mb"] = len(playback_html(res, max_faces=None,
                                            trusted_dirs=trusted).encode()) / 1e6  # fmt: skip
    out["wall_s"] = time.perf_counter() - t0
    return out


def table(rows: list[dict]) -> str:
    lines = ["| robot | tip | joints | page, simplified [MB] | page, exact meshes [MB] | goal |",
             "|---|---|---|---:|---:|---|"]  # fmt: skip
    for r in rows:
        if "refused" in r:
            lines.append(f"| {r['robot']} | {r['tip'] or ''} | | | | not loaded: {r['refused']} |")
            continue
        goal = GOAL_MB.get(r["robot"], ANY_ARM_MB)
        ok = "met" if r["simplified_mb"] <= goal else "NOT met"
        exact = f"{r['exact_mb']:.2f}" if "exact_mb" in r else ""
        lines.append(f"| {r['robot']} | {r['tip'] or ''} | {r['n']} | {r['simplified_mb']:.2f} | "
                     f"{exact} | <= {goal:g} MB: {ok} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=10.0)
    ap.add_argument("--only", default=None, help="comma-separated robot names")
    ap.add_argument("--exact", action="store_true", help="also the page with exact meshes")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        rows = [r for r in discover() + extra_robots(Path(tmp)) if not r.get("skip")]
        if args.only:
            keep = set(args.only.split(","))
            rows = [r for r in rows if r["robot"] in keep]
        cache = HERE / "results" / "page_sizes.jsonl"
        done = {} if args.only or not cache.exists() else {
            (r["robot"], r["tip"]): r for r in map(json.loads, cache.read_text().splitlines())}
        out = []
        for i, row in enumerate(rows, 1):
            r = done.get((row["robot"], row.get("tip")))
            if r is None:
                r = page_size(row, args.t_final, args.exact)
                if not args.only:
                    with cache.open("a") as f:
                        f.write(json.dumps(r) + "\n")
            print(f"[{i}/{len(rows)}] {r['robot']} {r.get('tip') or ''}: "
                  f"{r.get('simplified_mb', float('nan')):.2f} MB", file=sys.stderr, flush=True)
            out.append(r)
    text = table(out)
    if not args.only:
        (HERE / "results" / "page_sizes.md").write_text(text)
    print(text)
    worst = max((r["simplified_mb"] for r in out if "simplified_mb" in r), default=0.0)
    return 0 if worst <= ANY_ARM_MB else 1


if __name__ == "__main__":
    raise SystemExit(main())
