"""The observer (7)-(14), the dynamic surface controller (20)-(32), real-time steppers, baselines
and gain design."""

from fjrobots._lazy import lazy_exports

#: Public name -> the module defining it; imported on first access (PEP 562).
_EXPORTS = {
    "AdaptationGains": "fjrobots.control.adaptive",
    "AdaptiveDSC": "fjrobots.control.adaptive",
    "AntiWindupDSC": "fjrobots.control.antiwindup",
    "AntiWindupLaw": "fjrobots.control.antiwindup",
    "FullStateDSC": "fjrobots.control.baselines",
    "MotorPD": "fjrobots.control.baselines",
    "RigidComputedTorque": "fjrobots.control.baselines",
    "motor_pd_gains": "fjrobots.control.baselines",
    "BoundEstimate": "fjrobots.control.bounds",
    "ModelBounds": "fjrobots.control.bounds",
    "estimate_bounds": "fjrobots.control.bounds",
    "DynamicSurfaceController": "fjrobots.control.controller",
    "Gains": "fjrobots.control.gains",
    "InertialProjection": "fjrobots.control.inertial",
    "dynamic_parameters": "fjrobots.control.inertial",
    "is_physically_consistent": "fjrobots.control.inertial",
    "pseudo_inertia": "fjrobots.control.inertial",
    "ObserverEstimate": "fjrobots.control.observer",
    "VelocityObserver": "fjrobots.control.observer",
    "RealTimeController": "fjrobots.control.realtime",
    "RealTimeDSC": "fjrobots.control.realtime",
    "check_proof_conditions": "fjrobots.control.tuning",
    "default_flexible_joint_parameters": "fjrobots.control.tuning",
    "default_gains": "fjrobots.control.tuning",
    "proof_gains": "fjrobots.control.tuning",
    "DesignParameters": "fjrobots.control.design",
    "GainDesign": "fjrobots.control.design",
    "design_gains": "fjrobots.control.design",
}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

__all__ = [
    "AdaptationGains",
    "AdaptiveDSC",
    "AntiWindupDSC",
    "AntiWindupLaw",
    "BoundEstimate",
    "DesignParameters",
    "DynamicSurfaceController",
    "FullStateDSC",
    "GainDesign",
    "Gains",
    "InertialProjection",
    "ModelBounds",
    "MotorPD",
    "ObserverEstimate",
    "RealTimeController",
    "RealTimeDSC",
    "RigidComputedTorque",
    "VelocityObserver",
    "check_proof_conditions",
    "default_flexible_joint_parameters",
    "default_gains",
    "design_gains",
    "dynamic_parameters",
    "estimate_bounds",
    "is_physically_consistent",
    "motor_pd_gains",
    "proof_gains",
    "pseudo_inertia",
]
