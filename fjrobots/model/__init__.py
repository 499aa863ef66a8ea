"""Robot models: rigid-body backends (Pinocchio, the paper's Appendix II), URDF loading, the
flexible-joint plant."""

from fjrobots._lazy import lazy_exports

#: Public name -> the module defining it; imported on first access (PEP 562).
_EXPORTS = {
    "default_flexible_joint_parameters": "fjrobots.model.actuators",
    "effective_inertias": "fjrobots.model.actuators",
    "joint_kinds": "fjrobots.model.actuators",
    "joint_units": "fjrobots.model.actuators",
    "ThreeLinkArmModel": "fjrobots.model.analytic",
    "serial_chain_urdf": "fjrobots.model.chains",
    "write_serial_chain_urdf": "fjrobots.model.chains",
    "example_robot_names": "fjrobots.model.loading",
    "load_rigid_model": "fjrobots.model.loading",
    "load_robot": "fjrobots.model.loading",
    "ModelMismatch": "fjrobots.model.mismatch",
    "FlexibleJointRobot": "fjrobots.model.plant",
    "PinocchioModel": "fjrobots.model.rigid_body",
    "RigidBodyDynamics": "fjrobots.model.rigid_body",
    "RigidBodyModel": "fjrobots.model.rigid_body",
    "paper_urdf_path": "fjrobots.model.urdf",
}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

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
    "paper_urdf_path",
    "serial_chain_urdf",
    "write_serial_chain_urdf",
]
