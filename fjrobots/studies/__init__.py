"""Studies over many runs: run comparison, controller comparison, parameter sweeps."""

from fjrobots.studies.compare import RunDifference, compare_runs
from fjrobots.studies.compare_controllers import compare_controllers
from fjrobots.studies.sweep import SweepSpec, run_sweep

__all__ = [
    "RunDifference",
    "SweepSpec",
    "compare_controllers",
    "compare_runs",
    "run_sweep",
]
