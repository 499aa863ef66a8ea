"""References q_d(t) with their first and second derivatives."""

from fjrobots.reference.joint import (
    QuinticReference,
    Reference,
    ReferenceLimitWarning,
    ReferenceSample,
    SinusoidReference,
    SplineReference,
    check_reference_limits,
    default_reference,
    home_pose,
)

__all__ = [
    "QuinticReference",
    "Reference",
    "ReferenceLimitWarning",
    "ReferenceSample",
    "SinusoidReference",
    "SplineReference",
    "check_reference_limits",
    "default_reference",
    "home_pose",
]
