"""References q_d(t) with their first and second derivatives."""

from fjrobots.reference.cartesian import (
    CartesianReference,
    circle,
    line,
    square,
    task_space_series,
)
from fjrobots.reference.joint import (
    QuinticReference,
    Reference,
    ReferenceLimitWarning,
    ReferenceSample,
    SinusoidReference,
    SoftStartReference,
    SplineReference,
    check_reference_limits,
    default_reference,
    home_pose,
)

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
