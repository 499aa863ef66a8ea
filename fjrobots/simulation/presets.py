"""A scenario by name, as the command line and the studies accept it."""

from __future__ import annotations

from fjrobots.model.loading import load_robot
from fjrobots.simulation.defaults import default_scenario
from fjrobots.simulation.scenario import Scenario, paper_scenario
from fjrobots.simulation.scenario_file import load_scenario

__all__ = ["scenario_by_name"]


def scenario_by_name(name: str, *, t_final: float, observer: str = "zero", lock=None,
                     root: str | None = None, tip: str | None = None,
                     repair_inertia: bool = False, package_dirs=None) -> Scenario:  # fmt: skip
    """A scenario from a name: ``paper``, ``paper-analytic``, a scenario TOML file, or a robot
    (URDF path or example-robot-data name) with the toolkit's defaults. ``t_final`` replaces
    the scenario's horizon; ``observer`` applies to the paper scenarios; ``lock``, ``root``,
    ``tip``, ``repair_inertia`` and ``package_dirs`` load a robot (as in
    :func:`fjrobots.load_robot`)."""
    if name == "paper":
        return paper_scenario(t_final=t_final, observer=observer)
    if name == "paper-analytic":
        return paper_scenario(backend="analytic", t_final=t_final, observer=observer)
    if name.endswith(".toml"):
        return load_scenario(name).replace(t_final=t_final)
    robot = load_robot(name, lock=lock, root=root, tip=tip, repair_inertia=repair_inertia,
                       package_dirs=package_dirs)
    return default_scenario(robot, t_final=t_final)
