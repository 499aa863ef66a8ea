"""One exception hierarchy for fjrobots.

Every error that a user can cause or fix derives from :class:`FJRobotsError`. Errors about
wrong input also derive from :class:`ValueError`, so ``except ValueError`` keeps working for
callers that do not know this package. Messages name the bad value and say how to fix it.
"""

from __future__ import annotations

__all__ = [
    "CheckFailedError",
    "RunWarning",
    "FJRobotsError",
    "InvalidParameterError",
    "ModelLoadError",
    "OptionalDependencyError",
    "PlaybackError",
    "ResultFileError",
    "ScenarioError",
    "SimulationDivergedError",
    "SimulationError",
    "first_line",
]


class FJRobotsError(Exception):
    """Base class of every error raised on purpose by fjrobots."""


class InvalidParameterError(FJRobotsError, ValueError):
    """A parameter has the wrong shape, sign or type (wrong length, non-positive stiffness...)."""


class CheckFailedError(InvalidParameterError):
    """The design fails the pre-run linearised check (``force`` runs it anyway)."""


class ModelLoadError(FJRobotsError, ValueError):
    """A robot description (URDF file, robot name) is missing, malformed or unusable."""


class ScenarioError(FJRobotsError, ValueError):
    """A scenario (initial state, reference, horizon, scenario file) is inconsistent."""


class ResultFileError(FJRobotsError, ValueError):
    """A saved result file is missing, corrupt, or does not match what was asked for."""


class SimulationError(FJRobotsError, RuntimeError):
    """The integrator failed (step size underflow, too many steps...)."""


class SimulationDivergedError(SimulationError):
    """The closed loop blew up: a state left its sanity bound or became NaN/inf.

    Attributes:
        t: Time of the last accepted state, in [s].
        variable: Name of the offending state component, e.g. ``"v[2]"``.
        value: Its value at ``t``.
        joint: Name of the joint at fault, or None (e.g. an observer state).
        reason: ``"state bound"``, ``"error bound"`` or ``"growing error"``
            (see :mod:`fjrobots.simulation.divergence`).
        bound: The bound that was exceeded, or None.
    """

    def __init__(self, message: str, *, t: float, variable: str, value: float,
                 joint: str | None = None, reason: str = "state bound",
                 bound: float | None = None) -> None:  # fmt: skip
        super().__init__(message)
        self.t = t
        self.variable = variable
        self.value = value
        self.joint = joint
        self.reason = reason
        self.bound = bound


class OptionalDependencyError(FJRobotsError, ImportError):
    """An optional extra (e.g. meshcat for ``fjrobots[viz]``) is needed but not installed."""


class PlaybackError(FJRobotsError, RuntimeError):
    """The meshcat viewer could not be started or stopped answering."""


class RunWarning(UserWarning):
    """A run's one-line warning (effort limits, the check's prediction, what it cannot see);
    every one is also kept in ``result.warnings``."""


def first_line(e: BaseException, limit: int = 300) -> str:
    """What an exception's message says went wrong, on one line of at most ``limit``
    characters: its first non-empty line, or the lines of a C++ message (Pinocchio, assimp)
    that give the reason, or for a Boost.Python argument error the call that did not match
    (not the dump of C++ signatures)."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    at = [k for k, ln in enumerate(lines) if ln.lower().startswith(("message:", "reason:"))]
    if at:  # a C++ "From file: ... in function: ... message: what [the loader's why]"
        why = [lines[at[0]].split(":", 1)[1].strip(), *lines[at[0] + 1 :]]
        lines = [": ".join(w.rstrip(".") for w in why if not w.startswith("Hint:")) + "."]
    elif lines[:1] == ["Python argument types in"] and len(lines) > 1:
        lines = [f"wrong argument types for {lines[1]}"]
    text = lines[0] if lines else repr(e)
    return text if len(text) <= limit else text[: limit - 3] + "..."
