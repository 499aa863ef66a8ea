"""Scenarios and their loops, the one entry point :func:`run`, the drivers, results, metrics."""

from fjrobots._lazy import lazy_exports

#: Public name -> the module defining it; imported on first access (PEP 562). The function
#: ``simulate`` is ``fjrobots.simulate``: here the name is the module (fjrobots._lazy).
_EXPORTS = {
    "ClosedLoop": "fjrobots.simulation.closed_loop",
    "StateLayout": "fjrobots.simulation.closed_loop",
    "CONTROLLERS": "fjrobots.simulation.controllers",
    "build_controller": "fjrobots.simulation.controllers",
    "default_scenario": "fjrobots.simulation.defaults",
    "equilibrium_initial_state": "fjrobots.simulation.defaults",
    "compute_metrics": "fjrobots.simulation.metrics",
    "task_space_metrics": "fjrobots.simulation.metrics",
    "SimulationResult": "fjrobots.simulation.result",
    "RealisticLoop": "fjrobots.simulation.loop",
    "StartOptions": "fjrobots.simulation.loop",
    "SampledResult": "fjrobots.simulation.result",
    "run": "fjrobots.simulation.runner",
    "GainRule": "fjrobots.simulation.scenario",
    "summary_metrics": "fjrobots.simulation.metrics",
    "simulate_sampled": "fjrobots.simulation.runner",
    "InitialState": "fjrobots.simulation.scenario",
    "IntegratorOptions": "fjrobots.simulation.scenario",
    "Scenario": "fjrobots.simulation.scenario",
    "paper_robot": "fjrobots.simulation.scenario",
    "paper_scenario": "fjrobots.simulation.scenario",
    "ScenarioFile": "fjrobots.simulation.scenario_file",
    "load_scenario": "fjrobots.simulation.scenario_file",
    "load_scenario_file": "fjrobots.simulation.scenario_file",
    "build_closed_loop": "fjrobots.simulation.ideal",
    "simulate": "fjrobots.simulation.runner",
    "LoopCheck": "fjrobots.simulation.linear_check",
    "check_design": "fjrobots.simulation.linear_check",
}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS, ("simulate",))

__all__ = [
    "CONTROLLERS",
    "build_controller",
    "ClosedLoop",
    "GainRule",
    "InitialState",
    "IntegratorOptions",
    "LoopCheck",
    "RealisticLoop",
    "SampledResult",
    "Scenario",
    "ScenarioFile",
    "SimulationResult",
    "StartOptions",
    "StateLayout",
    "build_closed_loop",
    "check_design",
    "compute_metrics",
    "default_scenario",
    "equilibrium_initial_state",
    "load_scenario",
    "load_scenario_file",
    "paper_robot",
    "paper_scenario",
    "run",
    "summary_metrics",
    "simulate_sampled",
    "task_space_metrics",
]
