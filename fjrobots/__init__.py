"""fjrobots: output-feedback dynamic surface control of flexible-joint robots.

Generalises Yoo, Park and Choi, *Output Feedback Dynamic Surface Control of Flexible-Joint
Robots*, to any serial chain loaded from a URDF into Pinocchio.
"""

from fjrobots._lazy import lazy_exports

__version__ = "0.1.0"

#: Public name -> the module defining it; imported on first access (PEP 562).
_EXPORTS = {
    "DynamicSurfaceController": "fjrobots.control",
    "Gains": "fjrobots.control",
    "RealTimeDSC": "fjrobots.control",
    "VelocityObserver": "fjrobots.control",
    "default_gains": "fjrobots.control",
    "estimate_bounds": "fjrobots.control",
    "CheckFailedError": "fjrobots.exceptions",
    "FJRobotsError": "fjrobots.exceptions",
    "RunWarning": "fjrobots.exceptions",
    "InvalidParameterError": "fjrobots.exceptions",
    "ModelLoadError": "fjrobots.exceptions",
    "ResultFileError": "fjrobots.exceptions",
    "ScenarioError": "fjrobots.exceptions",
    "SimulationDivergedError": "fjrobots.exceptions",
    "SimulationError": "fjrobots.exceptions",
    "FlexibleJointRobot": "fjrobots.model",
    "example_robot_names": "fjrobots.model",
    "load_robot": "fjrobots.model",
    "CartesianReference": "fjrobots.reference",
    "QuinticReference": "fjrobots.reference",
    "SinusoidReference": "fjrobots.reference",
    "SplineReference": "fjrobots.reference",
    "GainRule": "fjrobots.simulation",
    "InitialState": "fjrobots.simulation",
    "IntegratorOptions": "fjrobots.simulation",
    "RealisticLoop": "fjrobots.simulation",
    "StartOptions": "fjrobots.simulation",
    "Scenario": "fjrobots.simulation",
    "SimulationResult": "fjrobots.simulation",
    "compute_metrics": "fjrobots.simulation",
    "default_scenario": "fjrobots.simulation",
    "load_scenario": "fjrobots.simulation",
    "paper_robot": "fjrobots.simulation",
    "paper_scenario": "fjrobots.simulation",
    "run": "fjrobots.simulation",
    "simulate": "fjrobots.simulation",
    "simulate_sampled": "fjrobots.simulation",
    "compare_runs": "fjrobots.studies",
    "play": "fjrobots.viz",
    "write_html": "fjrobots.viz",
}

__getattr__, __dir__ = lazy_exports(
    __name__, globals(), _EXPORTS, ("control", "model", "reference", "simulation", "studies", "viz")
)

__all__ = [
    "__version__",
    "CartesianReference",
    "CheckFailedError",
    "DynamicSurfaceController",
    "FJRobotsError",
    "FlexibleJointRobot",
    "GainRule",
    "Gains",
    "InitialState",
    "IntegratorOptions",
    "InvalidParameterError",
    "ModelLoadError",
    "QuinticReference",
    "RealTimeDSC",
    "RealisticLoop",
    "ResultFileError",
    "RunWarning",
    "Scenario",
    "ScenarioError",
    "SimulationDivergedError",
    "SimulationError",
    "SimulationResult",
    "SinusoidReference",
    "SplineReference",
    "StartOptions",
    "VelocityObserver",
    "compare_runs",
    "compute_metrics",
    "default_gains",
    "default_scenario",
    "estimate_bounds",
    "example_robot_names",
    "load_robot",
    "load_scenario",
    "paper_robot",
    "paper_scenario",
    "play",
    "run",
    "simulate",
    "simulate_sampled",
    "write_html",
]
