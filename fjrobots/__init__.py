"""fjrobots: output-feedback dynamic surface control of flexible-joint robots.

Generalises Yoo, Park and Choi, *Output Feedback Dynamic Surface Control of Flexible-Joint
Robots*, to any serial chain loaded from a URDF into Pinocchio.
"""

__version__ = "0.1.0"

from .analytic import ThreeLinkArmModel
from .baselines import CONTROLLERS, FullStateDSC, MotorPD, RigidComputedTorque, build_controller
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
from .mismatch import ModelMismatch
from .observer import ObserverEstimate, VelocityObserver
from .realtime import RealTimeController, RealTimeDSC
from .reference import Reference, ReferenceSample, SinusoidReference
from .result import SimulationResult
from .rigid_body import PinocchioModel, RigidBodyDynamics, RigidBodyModel
from .robot import FlexibleJointRobot
from .sampled import RealisticLoop, SampledResult, realistic_metrics, simulate_sampled
from .scenario import InitialState, IntegratorOptions, Scenario, paper_robot, paper_scenario
from .simulate import build_closed_loop, simulate
from .urdf import load_urdf, paper_urdf_path

__all__ = [
    "CONTROLLERS",
    "ClosedLoop",
    "DynamicSurfaceController",
    "FJRobotsError",
    "FlexibleJointRobot",
    "FullStateDSC",
    "Gains",
    "InitialState",
    "IntegratorOptions",
    "InvalidParameterError",
    "ModelLoadError",
    "ModelMismatch",
    "MotorPD",
    "ObserverEstimate",
    "PinocchioModel",
    "RealTimeController",
    "RealTimeDSC",
    "RealisticLoop",
    "Reference",
    "ReferenceSample",
    "ResultFileError",
    "RigidBodyDynamics",
    "RigidBodyModel",
    "RigidComputedTorque",
    "SampledResult",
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
    "build_controller",
    "compute_metrics",
    "load_urdf",
    "paper_robot",
    "paper_scenario",
    "paper_urdf_path",
    "realistic_metrics",
    "simulate",
    "simulate_sampled",
]
