"""fjrobots: output-feedback dynamic surface control of flexible-joint robots.

Generalises Yoo, Park and Choi, *Output Feedback Dynamic Surface Control of Flexible-Joint
Robots*, to any serial chain loaded from a URDF into Pinocchio.
"""

__version__ = "0.1.0"

from .analytic import ThreeLinkArmModel
from .baselines import (
    CONTROLLERS,
    FullStateDSC,
    MotorPD,
    RigidComputedTorque,
    build_controller,
    motor_pd_gains,
)
from .bounds import BoundEstimate, ModelBounds, estimate_bounds
from .chains import serial_chain_urdf, write_serial_chain_urdf
from .closed_loop import ClosedLoop, StateLayout
from .compare import RunDifference, compare_runs
from .controller import DynamicSurfaceController
from .defaults import default_scenario, equilibrium_initial_state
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
from .loading import example_robot_names, load_rigid_model, load_robot
from .metrics import compute_metrics
from .mismatch import ModelMismatch
from .observer import ObserverEstimate, VelocityObserver
from .playback import play, playback_html, write_html
from .realtime import RealTimeController, RealTimeDSC
from .reference import (
    QuinticReference,
    Reference,
    ReferenceLimitWarning,
    ReferenceSample,
    SinusoidReference,
    SplineReference,
    check_reference_limits,
    default_reference,
)
from .result import SimulationResult
from .rigid_body import PinocchioModel, RigidBodyDynamics, RigidBodyModel
from .robot import FlexibleJointRobot
from .sampled import RealisticLoop, SampledResult, realistic_metrics, simulate_sampled
from .scenario import InitialState, IntegratorOptions, Scenario, paper_robot, paper_scenario
from .scenario_file import ScenarioFile, load_scenario, load_scenario_file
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
    "ModelBounds",
    "ModelLoadError",
    "ModelMismatch",
    "MotorPD",
    "ObserverEstimate",
    "OptionalDependencyError",
    "PinocchioModel",
    "PlaybackError",
    "QuinticReference",
    "RealTimeController",
    "RealTimeDSC",
    "RealisticLoop",
    "Reference",
    "ReferenceLimitWarning",
    "ReferenceSample",
    "ResultFileError",
    "RigidBodyDynamics",
    "RigidBodyModel",
    "RigidComputedTorque",
    "RunDifference",
    "SampledResult",
    "Scenario",
    "ScenarioError",
    "ScenarioFile",
    "SimulationDivergedError",
    "SimulationError",
    "SimulationResult",
    "SinusoidReference",
    "SplineReference",
    "StateLayout",
    "ThreeLinkArmModel",
    "VelocityObserver",
    "__version__",
    "build_closed_loop",
    "build_controller",
    "check_proof_conditions",
    "check_reference_limits",
    "compare_runs",
    "compute_metrics",
    "default_flexible_joint_parameters",
    "default_gains",
    "default_reference",
    "default_scenario",
    "equilibrium_initial_state",
    "estimate_bounds",
    "example_robot_names",
    "load_rigid_model",
    "load_robot",
    "load_scenario",
    "load_scenario_file",
    "load_urdf",
    "motor_pd_gains",
    "paper_robot",
    "paper_scenario",
    "paper_urdf_path",
    "play",
    "playback_html",
    "proof_gains",
    "realistic_metrics",
    "serial_chain_urdf",
    "simulate",
    "simulate_sampled",
    "write_html",
    "write_serial_chain_urdf",
]
