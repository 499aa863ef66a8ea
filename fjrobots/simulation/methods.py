"""The integration methods a run may use, and the default method and tolerances.

Apart from :mod:`fjrobots.simulation.scenario` (whose :class:`IntegratorOptions` they are the
defaults of) so that the command line's help can show them without importing NumPy.
"""

from __future__ import annotations

__all__ = ["DEFAULT_ATOL", "DEFAULT_METHOD", "DEFAULT_RTOL", "METHODS"]

#: The methods: fjrobots' Radau IIA (Radau9: 5 stages; Radau: 3) and ``scipy.integrate``'s.
METHODS = ("Radau", "Radau9", "BDF", "LSODA", "RK45", "DOP853", "RK23")

#: The default method and tolerances (benchmarks/README.md, "The default integrator").
DEFAULT_METHOD = "Radau9"
DEFAULT_RTOL = 2e-7
DEFAULT_ATOL = 1e-8

#: Steady RMS tracking error [rad or m] above which a run is "inaccurate" by default
#: (:mod:`fjrobots.simulation.verdict`).
DEFAULT_ACCURACY = 1e-2
