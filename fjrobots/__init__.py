"""fjrobots: output-feedback dynamic surface control of flexible-joint robots.

Generalises Yoo, Park and Choi, *Output Feedback Dynamic Surface Control of Flexible-Joint
Robots*, to any serial chain loaded from a URDF into Pinocchio.
"""

__version__ = "0.1.0"

from .analytic import ThreeLinkArmModel
from .closed_loop import ClosedLoop, StateLayout
from .compare import RunDifference, compare_runs
from .controller import DynamicSurfaceController
from .exceptions import (
    FJRobotsError,
    InvalidParameterError,
    ModelLoadError,
    OptionalDependencyError,
    PlaybackError,
    ResultFileError,
    ScenarioError,
    SimulationDivergedError,
    SimulationError,
)
from .gains import Gains
from .metrics import compute_metrics
from .observer import ObserverEstimate, VelocityObserver
from .playback import play, playback_html, write_html
from .reference import Reference, ReferenceSample, SinusoidReference
from .result import SimulationResult
from .rigid_body import PinocchioModel, RigidBodyDynamics, RigidBodyModel
from .robot import FlexibleJointRobot
from .scenario import InitialState, IntegratorOptions, Scenario, paper_robot, paper_scenario
from .simulate import build_closed_loop, simulate
from .urdf import load_urdf, paper_urdf_path

__all__ = [
    "ClosedLoop",
    "DynamicSurfaceController",
    "FJRobotsError",
    "FlexibleJointRobot",
    "Gains",
    "InitialState",
    "IntegratorOptions",
    "InvalidParameterError",
    "ModelLoadError",
    "ObserverEstimate",
    "OptionalDependencyError",
    "PinocchioModel",
    "PlaybackError",
    "Reference",
    "ReferenceSample",
    "ResultFileError",
    "RigidBodyDynamics",
    "RigidBodyModel",
    "RunDifference",
    "Scenario",
    "ScenarioError",
    "SimulationDivergedError",
    "SimulationError",
    "SimulationResult",
    "SinusoidReference",
    "StateLayout",
    "ThreeLinkArmModel",
    "VelocityObserver",
    "__version__",
    "build_closed_loop",
    "compare_runs",
    "compute_metrics",
    "load_urdf",
    "paper_robot",
    "paper_scenario",
    "paper_urdf_path",
    "play",
    "playback_html",
    "simulate",
    "write_html",
]
