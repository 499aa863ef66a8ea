"""Robots for the gains tests, through the toolkit's own loader and defaults."""

from __future__ import annotations

import tempfile
from pathlib import Path

import fjrobots as fj


def ur5() -> fj.model.PinocchioModel:
    return fj.model.load_rigid_model("ur5")


def panda_arm() -> fj.model.PinocchioModel:
    """Panda with both fingers locked at 0 (the second finger mimics the first)."""
    return fj.model.load_rigid_model("panda", lock={"panda_finger_joint1": 0.0})


def kinova() -> fj.model.PinocchioModel:
    return fj.model.load_rigid_model("kinova")


def chain(n: int = 12) -> fj.model.PinocchioModel:
    """The package's synthetic serial chain (fjrobots.chains)."""
    path = Path(tempfile.mkdtemp(prefix="fjrobots-chain-")) / f"chain{n}.urdf"
    return fj.model.load_rigid_model(fj.model.write_serial_chain_urdf(path, n))


def default_reference(rigid) -> fj.SinusoidReference:
    return fj.reference.default_reference(rigid)


def default_scenario(rigid, t_final: float, *, gains=None) -> fj.Scenario:
    """Default J/B/Km, default gains, default reference, at rest on q_d(0), springs loaded."""
    robot = fj.FlexibleJointRobot(rigid, **fj.control.default_flexible_joint_parameters(rigid))
    return fj.default_scenario(robot, gains=gains, t_final=t_final, warn_limits=False)
