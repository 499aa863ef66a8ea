"""The observer (7)-(14), the dynamic surface controller (20)-(32), real-time steppers, baselines and gain design."""

from fjrobots.control.antiwindup import AntiWindupDSC, AntiWindupLaw
from fjrobots.control.baselines import (
    FullStateDSC,
    MotorPD,
    RigidComputedTorque,
    motor_pd_gains,
)
from fjrobots.control.bounds import BoundEstimate, ModelBounds, estimate_bounds
from fjrobots.control.controller import DynamicSurfaceController
from fjrobots.control.gains import Gains
from fjrobots.control.observer import ObserverEstimate, VelocityObserver
from fjrobots.control.realtime import RealTimeController, RealTimeDSC
from fjrobots.control.tuning import (
    check_proof_conditions,
    default_flexible_joint_parameters,
    default_gains,
    proof_gains,
)

__all__ = [
    "AntiWindupDSC",
    "AntiWindupLaw",
    "BoundEstimate",
    "DynamicSurfaceController",
    "FullStateDSC",
    "Gains",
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
    "estimate_bounds",
    "motor_pd_gains",
    "proof_gains",
]
