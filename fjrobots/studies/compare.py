"""Comparing two runs (e.g. the Pinocchio and the analytic backend): differences and figures.

Both runs are read from :class:`~fjrobots.simulation.result.SimulationResult` objects, never
recomputed. Run B is interpolated linearly onto run A's sample times where the two grids differ
(over the time span both cover).
"""

from __future__ import annotations

import numpy as np

from fjrobots.exceptions import ResultFileError
from fjrobots.simulation.result import SimulationResult

__all__ = ["COMPARED", "RunDifference", "compare_runs", "format_differences"]

#: The compared series: attribute, symbol, unit, what it is.
COMPARED = (
    ("q", "q", "rad", "link position"),
    ("u", "u", "N m", "torque"),
    ("v_hat", "x̂2", "rad/s", "observer estimate of the link velocity"),
    ("vm_hat", "x̂4", "rad/s", "observer estimate of the motor velocity"),
)


class RunDifference:
    """Two runs on a common time grid, and B - A per compared series.

    Attributes:
        t: Common sample times [s], (N,).
        a, b: Per series name, the values of run A and run B on ``t``, (N, n).
        diff: Per series name, B - A, (N, n).
        max_abs: Per series name, max |B - A| over the run per joint, (n,).
        labels: Names of the two runs.
    """

    def __init__(self, a: SimulationResult, b: SimulationResult, labels=("A", "B")) -> None:
        if a.n != b.n:
            raise ResultFileError(
                f"The runs have {a.n} and {b.n} joints; only runs of the same robot can be "
                "compared."
            )
        t_end = min(a.t[-1], b.t[-1])
        keep = a.t <= t_end + 1e-12
        t = a.t[keep]
        same_grid = a.t.shape == b.t.shape and np.allclose(a.t, b.t, rtol=0, atol=1e-12)
        self.t = t
        self.labels = tuple(labels)
        self.a, self.b, self.diff, self.max_abs = {}, {}, {}, {}
        for key, *_ in COMPARED:
            xa = getattr(a, key)[keep]
            xb = getattr(b, key)
            if same_grid:
                xb = xb[keep]
            else:
                xb = np.column_stack([np.interp(t, b.t, xb[:, j]) for j in range(b.n)])
            self.a[key], self.b[key] = xa, xb
            self.diff[key] = xb - xa
            self.max_abs[key] = np.max(np.abs(self.diff[key]), axis=0)
        self.joint_names = a.joint_names
        self.same_grid = same_grid


def compare_runs(a: SimulationResult, b: SimulationResult, labels=("A", "B")) -> RunDifference:
    """B - A for q, u and the observer estimates, on A's time grid."""
    return RunDifference(a, b, labels)


def format_differences(d: RunDifference) -> str:
    """A table: max |B - A| per series and joint."""
    names = d.joint_names
    cols = max(10, *(len(nm) for nm in names))
    rows = [(f"max|Δ{sym}| [{unit}]", d.max_abs[key]) for key, sym, unit, _ in COMPARED]
    w = max(len(r[0]) for r in rows)
    lines = [" " * w + "  " + "  ".join(f"{nm:>{cols}}" for nm in names)]
    lines += [f"{lab:<{w}}  " + "  ".join(f"{x:>{cols}.3e}" for x in val) for lab, val in rows]
    lines.append(f"Δ = {d.labels[1]} - {d.labels[0]} over 0-{d.t[-1]:g} s"
                 + ("" if d.same_grid else f" ({d.labels[1]} interpolated)"))  # fmt: skip
    return "\n".join(lines)
