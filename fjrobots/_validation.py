"""Small helpers that validate user input once, at the boundary."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fjrobots.exceptions import InvalidParameterError

ArrayLike = float | int | Sequence[float] | np.ndarray

#: Most memory a run may ask for its recorded samples [bytes] (each sample holds the time and
#: 16 values per joint: q, v, qm, vm, their estimates, q_d, v_d, u, z, the filters).
MAX_RECORDED_BYTES = 2**31

#: Largest magnitude of a reference waypoint (time [s], position [rad or m]).
MAX_WAYPOINT = 1e6


def check_recorded_size(samples: float, n: int, what: str) -> None:
    """Refuse, before anything is allocated, a run whose recorded arrays would exceed
    :data:`MAX_RECORDED_BYTES`; ``what`` says how the count came about and how to lower it."""
    size = float(samples) * (1 + 16 * n) * 8
    if not size <= MAX_RECORDED_BYTES:
        raise InvalidParameterError(
            f"{what} gives {float(samples):.3g} recorded samples of {n} joints, "
            f"{size / 2**30:.3g} GiB; at most {MAX_RECORDED_BYTES / 2**30:g} GiB are allowed. "
            "Shorten t_final or record more coarsely."
        )


def per_joint(
    value: ArrayLike,
    n: int,
    name: str,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    joint_names: Sequence[str] | None = None,
) -> np.ndarray:
    """Return ``value`` as a read-only float array of shape (n,).

    A scalar is broadcast to every joint. Raises :class:`InvalidParameterError` naming the
    parameter, the expected length and the joint at fault.
    """
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(
            f"{name} must be a number or a list of {n} numbers, got {value!r}."
        ) from e
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.ndim != 1 or arr.shape[0] != n:
        joints = f" ({', '.join(joint_names)})" if joint_names else ""
        raise InvalidParameterError(
            f"{name} has shape {arr.shape}, but the robot has {n} controlled joints{joints}: "
            f"give one number (used for every joint) or a list of {n} numbers."
        )
    _check_entries(arr, name, positive=positive, nonnegative=nonnegative, joint_names=joint_names)
    arr.setflags(write=False)
    return arr


def _check_entries(arr, name, *, positive, nonnegative, joint_names):
    for i, x in enumerate(arr):
        label = f"{name}[{i}]" + (f" (joint {joint_names[i]!r})" if joint_names else "")
        if not math.isfinite(x):
            raise InvalidParameterError(f"{label} is {x}; it must be a finite number.")
        if positive and x <= 0.0:
            raise InvalidParameterError(f"{label} is {x:g}; it must be > 0.")
        if nonnegative and x < 0.0:
            raise InvalidParameterError(f"{label} is {x:g}; it must be >= 0.")


def positive_scalar(value: float, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float, raising if it is not finite and > 0 (>= 0 if allowed)."""
    try:
        x = float(value)
    except (TypeError, ValueError) as e:
        raise InvalidParameterError(f"{name} must be a number, got {value!r}.") from e
    if not math.isfinite(x) or x < 0.0 or (x == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InvalidParameterError(f"{name} is {value!r}; it must be a finite number {bound}.")
    return x


def vector(value: ArrayLike, n: int, name: str) -> np.ndarray:
    """A finite read-only vector of shape (n,); a scalar is broadcast."""
    return per_joint(value, n, name)
