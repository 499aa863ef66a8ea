"""fjrobots: output-feedback dynamic surface control of flexible-joint robots.

Generalises Yoo, Park and Choi, *Output Feedback Dynamic Surface Control of Flexible-Joint
Robots*, to any serial chain loaded from a URDF into Pinocchio.
"""

__version__ = "0.1.0"

from fjrobots.model.analytic import ThreeLinkArmModel
from fjrobots.control.baselines import (
    CONTROLLERS,
    FullStateDSC,
    MotorPD,
    RigidComputedTorque,
    build_controller,
    motor_pd_gains,
)
from fjrobots.control.bounds import BoundEstimate, ModelBounds, estimate_bounds
from fjrobots.model.chains import serial_chain_urdf, write_serial_chain_urdf
from fjrobots.simulation.closed_loop import ClosedLoop, StateLayout
from fjrobots.studies.compare import RunDifference, compare_runs
from fjrobots.control.controller import DynamicSurfaceController
from fjrobots.simulation.defaults import default_scenario, equilibrium_initial_state
from fjrobots.exceptions import (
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
from fjrobots.control.gains import Gains
from fjrobots.model.loading import example_robot_names, load_rigid_model, load_robot
from fjrobots.simulation.metrics import compute_metrics
from fjrobots.model.mismatch import ModelMismatch
from fjrobots.control.observer import ObserverEstimate, VelocityObserver
from fjrobots.viz.playback import play, playback_html, write_html
from fjrobots.control.realtime import RealTimeController, RealTimeDSC
from fjrobots.reference.joint import (
    QuinticReference,
    Reference,
    ReferenceLimitWarning,
    ReferenceSample,
    SinusoidReference,
    SplineReference,
    check_reference_limits,
    default_reference,
)
from fjrobots.simulation.result import SimulationResult
from fjrobots.model.rigid_body import PinocchioModel, RigidBodyDynamics, RigidBodyModel
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.simulation.sampled import RealisticLoop, SampledResult, realistic_metrics, simulate_sampled
from fjrobots.simulation.scenario import InitialState, IntegratorOptions, Scenario, paper_robot, paper_scenario
from fjrobots.simulation.scenario_file import ScenarioFile, load_scenario, load_scenario_file
from fjrobots.simulation.simulate import build_closed_loop, simulate
from fjrobots.control.tuning import (
    check_proof_conditions,
    default_flexible_joint_parameters,
    default_gains,
    proof_gains,
)
from fjrobots.model.urdf import load_urdf, paper_urdf_path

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
