"""Studies over many runs: run comparison, controller comparison, parameter sweeps."""

from fjrobots._lazy import lazy_exports

#: Public name -> the module defining it; imported on first access (PEP 562).
#: ``compare_controllers`` and ``tune`` are the modules, whose functions of the same names
#: are ``fjrobots.studies.compare_controllers.compare_controllers`` and
#: ``fjrobots.studies.tune.tune`` (see fjrobots._lazy).
_EXPORTS = {
    "RunDifference": "fjrobots.studies.compare",
    "compare_runs": "fjrobots.studies.compare",
    "SweepSpec": "fjrobots.studies.sweep",
    "run_sweep": "fjrobots.studies.sweep",
    "TuneResult": "fjrobots.studies.tune",
}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS, ("compare_controllers", "tune"))

__all__ = [
    "RunDifference",
    "SweepSpec",
    "TuneResult",
    "compare_runs",
    "run_sweep",
]
