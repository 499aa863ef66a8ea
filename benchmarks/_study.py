"""Shared helpers of the studies: run a sweep into benchmarks/results/, read it back, plot."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from fjrobots.studies.sweep import SweepSpec, parse_parameter, run_sweep

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
FIGURES = HERE / "figures"


def sweep(
    name: str,
    params: list[str],
    *,
    fixed: dict | None = None,
    t_final: float = 6.0,
    settle: float = 3.0,
    workers: int = 2,
    scenario="paper",
) -> list[dict]:
    """Run (or resume) a sweep into results/NAME.csv and return its rows."""
    out = RESULTS / f"{name}.csv"
    spec = SweepSpec(
        scenario=scenario,
        t_final=t_final,
        settle=settle,
        axes=tuple(parse_parameter(p) for p in params),
        fixed=fixed or {},
    )
    run_sweep(spec, out, workers=workers, progress=True)
    return read(out)


def read(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def column(rows: list[dict], x: str, y: str = "rms_tracking_error", where: dict | None = None):
    """(x values, y values, success flags), sorted by x, rows filtered by ``where``."""
    sel = [r for r in rows if all(r[k] == str(v) for k, v in (where or {}).items())]
    sel.sort(key=lambda r: float(r[x]))
    xs = np.array([float(r[x]) for r in sel])
    ok = np.array([r["success"] == "True" for r in sel])
    ys = np.array([float(r[y]) if r[y] not in ("", "nan") else np.nan for r in sel])
    return xs, ys, ok


def plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as p

    return p
