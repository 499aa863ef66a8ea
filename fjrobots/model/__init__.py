"""Robot models: rigid-body backends (Pinocchio, the paper's Appendix II), URDF loading, the flexible-joint plant."""

from fjrobots.model.actuators import (
    default_flexible_joint_parameters,
    effective_inertias,
    joint_kinds,
    joint_units,
)
from fjrobots.model.analytic import ThreeLinkArmModel
from fjrobots.model.chains import serial_chain_urdf, write_serial_chain_urdf
from fjrobots.model.loading import example_robot_names, load_rigid_model, load_robot
from fjrobots.model.mismatch import ModelMismatch
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.model.rigid_body import PinocchioModel, RigidBodyDynamics, RigidBodyModel
from fjrobots.model.urdf import load_urdf, paper_urdf_path

__all__ = [
    "FlexibleJointRobot",
    "ModelMismatch",
    "PinocchioModel",
    "RigidBodyDynamics",
    "RigidBodyModel",
    "ThreeLinkArmModel",
    "default_flexible_joint_parameters",
    "effective_inertias",
    "example_robot_names",
    "joint_kinds",
    "joint_units",
    "load_rigid_model",
    "load_robot",
    "load_urdf",
    "paper_urdf_path",
    "serial_chain_urdf",
    "write_serial_chain_urdf",
]
