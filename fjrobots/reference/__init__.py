"""References q_d(t) with their first and second derivatives."""

from fjrobots._lazy import lazy_exports

#: Public name -> the module defining it; imported on first access (PEP 562).
_EXPORTS = {
    "CartesianReference": "fjrobots.reference.cartesian",
    "circle": "fjrobots.reference.cartesian",
    "line": "fjrobots.reference.cartesian",
    "square": "fjrobots.reference.cartesian",
    "task_space_series": "fjrobots.reference.cartesian",
    "QuinticReference": "fjrobots.reference.joint",
    "Reference": "fjrobots.reference.joint",
    "ReferenceLimitWarning": "fjrobots.reference.joint",
    "ReferenceSample": "fjrobots.reference.joint",
    "SinusoidReference": "fjrobots.reference.joint",
    "SoftStartReference": "fjrobots.reference.joint",
    "SplineReference": "fjrobots.reference.joint",
    "check_reference_limits": "fjrobots.reference.joint",
    "default_reference": "fjrobots.reference.joint",
    "home_pose": "fjrobots.reference.joint",
}

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)

__all__ = [
    "CartesianReference",
    "QuinticReference",
    "Reference",
    "ReferenceLimitWarning",
    "ReferenceSample",
    "SinusoidReference",
    "SoftStartReference",
    "SplineReference",
    "check_reference_limits",
    "circle",
    "default_reference",
    "home_pose",
    "line",
    "square",
    "task_space_series",
]
