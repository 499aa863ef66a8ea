"""fjrobots: output-feedback dynamic surface control of flexible-joint robots.

Generalises Yoo, Park and Choi, *Output Feedback Dynamic Surface Control of Flexible-Joint
Robots*, to any serial chain loaded from a URDF into Pinocchio.
"""

__version__ = "0.1.0"

from .analytic import ThreeLinkArmModel
from .bounds import BoundEstimate, ModelBounds, estimate_bounds
from .closed_loop import ClosedLoop, StateLayout
from .controller import DynamicSurfaceController
from .exceptions import (
    FJRobotsError,
    InvalidParameterError,
    ModelLoadError,
    ResultFileError,
    ScenarioError,
    SimulationDivergedError,
    SimulationError,
)
from .gains import Gains
from .metrics import compute_metrics
from .observer import ObserverEstimate, VelocityObserver
from .reference import Reference, ReferenceSample, SinusoidReference
from .result import SimulationResult
from .rigid_body import PinocchioModel, RigidBodyDynamics, RigidBodyModel
from .robot import FlexibleJointRobot
from .scenario import InitialState, IntegratorOptions, Scenario, paper_robot, paper_scenario
from .simulate import build_closed_loop, simulate
from .tuning import (
    check_proof_conditions,
    default_flexible_joint_parameters,
    default_gains,
    proof_gains,
)
from .urdf import load_urdf, paper_urdf_path

__all__ = [
    "BoundEstimate",
    "ModelBounds",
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
    "PinocchioModel",
    "Reference",
    "ReferenceSample",
    "ResultFileError",
    "RigidBodyDynamics",
    "RigidBodyModel",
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
    "check_proof_conditions",
    "compute_metrics",
    "default_flexible_joint_parameters",
    "default_gains",
    "estimate_bounds",
    "load_urdf",
    "paper_robot",
    "paper_scenario",
    "paper_urdf_path",
    "proof_gains",
    "simulate",
]
