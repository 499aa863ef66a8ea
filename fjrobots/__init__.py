"""fjrobots: output-feedback dynamic surface control of flexible-joint robots.

Generalises Yoo, Park and Choi, *Output Feedback Dynamic Surface Control of Flexible-Joint
Robots*, to any serial chain loaded from a URDF into Pinocchio.
"""

__version__ = "0.1.0"

from fjrobots import control, model, reference, simulation, studies, viz  # noqa: F401  (subpackages)
from fjrobots.control import (
    DynamicSurfaceController,
    Gains,
    RealTimeDSC,
    VelocityObserver,
    default_gains,
    estimate_bounds,
)
from fjrobots.exceptions import (
    FJRobotsError,
    InvalidParameterError,
    ModelLoadError,
    ResultFileError,
    ScenarioError,
    SimulationDivergedError,
    SimulationError,
)
from fjrobots.model import FlexibleJointRobot, example_robot_names, load_robot
from fjrobots.reference import (
    CartesianReference,
    QuinticReference,
    SinusoidReference,
    SplineReference,
)
from fjrobots.simulation import (
    InitialState,
    IntegratorOptions,
    RealisticLoop,
    Scenario,
    SimulationResult,
    compute_metrics,
    default_scenario,
    load_scenario,
    paper_robot,
    paper_scenario,
    simulate,
    simulate_sampled,
)
from fjrobots.studies import compare_runs
from fjrobots.viz import play, write_html

__all__ = [
    "__version__",
    "CartesianReference",
    "DynamicSurfaceController",
    "FJRobotsError",
    "FlexibleJointRobot",
    "Gains",
    "InitialState",
    "IntegratorOptions",
    "InvalidParameterError",
    "ModelLoadError",
    "QuinticReference",
    "RealTimeDSC",
    "RealisticLoop",
    "ResultFileError",
    "Scenario",
    "ScenarioError",
    "SimulationDivergedError",
    "SimulationError",
    "SimulationResult",
    "SinusoidReference",
    "SplineReference",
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
    "simulate",
    "simulate_sampled",
    "write_html",
]
