"""Studies over many runs: run comparison, controller comparison, parameter sweeps."""

from fjrobots._lazy import lazy_exports

#: Public name -> the module defining it; imported on first access (PEP 562).
_EXPORTS = {
    "RunDifference": "fjrobots.studies.compare",
    "compare_runs": "fjrobots.studies.compare",
    "compare_controllers": "fjrobots.studies.compare_controllers",
    "SweepSpec": "fjrobots.studies.sweep",
    "run_sweep": "fjrobots.studies.sweep",
    "TuneResult": "fjrobots.studies.tune",
    "tune": "fjrobots.studies.tune",
}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

__all__ = [
    "RunDifference",
    "SweepSpec",
    "TuneResult",
    "compare_controllers",
    "compare_runs",
    "run_sweep",
    "tune",
]
