"""Scenarios, the closed loop (plain and fused), integrators, the drivers, results and metrics."""

from fjrobots.simulation.closed_loop import ClosedLoop, StateLayout
from fjrobots.simulation.controllers import CONTROLLERS, build_controller
from fjrobots.simulation.defaults import default_scenario, equilibrium_initial_state
from fjrobots.simulation.metrics import compute_metrics, task_space_metrics
from fjrobots.simulation.result import SimulationResult
from fjrobots.simulation.sampled import (
    RealisticLoop,
    SampledResult,
    realistic_metrics,
    simulate_sampled,
)
from fjrobots.simulation.scenario import (
    InitialState,
    IntegratorOptions,
    Scenario,
    paper_robot,
    paper_scenario,
)
from fjrobots.simulation.scenario_file import ScenarioFile, load_scenario, load_scenario_file
from fjrobots.simulation.simulate import build_closed_loop, simulate

__all__ = [
    "CONTROLLERS",
    "build_controller",
    "ClosedLoop",
    "InitialState",
    "IntegratorOptions",
    "RealisticLoop",
    "SampledResult",
    "Scenario",
    "ScenarioFile",
    "SimulationResult",
    "StateLayout",
    "build_closed_loop",
    "compute_metrics",
    "default_scenario",
    "equilibrium_initial_state",
    "load_scenario",
    "load_scenario_file",
    "paper_robot",
    "paper_scenario",
    "realistic_metrics",
    "simulate",
    "simulate_sampled",
    "task_space_metrics",
]
