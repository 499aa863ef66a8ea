"""Reference trajectories q_d(t) with their first and second derivatives.

A reference is any object with ``n`` and ``sample(t)``; ``t`` is a float [s] or an array of
shape (N,); the sample holds q_d, q̇_d, q̈_d of shape (n,) or (N, n) (time first).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from ._validation import ArrayLike, per_joint

__all__ = ["Reference", "ReferenceSample", "SinusoidReference"]


class ReferenceSample(NamedTuple):
    """q_d [rad], q̇_d [rad/s], q̈_d [rad/s^2]; each (n,) or (N, n)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


@runtime_checkable
class Reference(Protocol):
    @property
    def n(self) -> int: ...

    def sample(self, t: float | np.ndarray) -> ReferenceSample: ...


@dataclass(frozen=True, init=False)
class SinusoidReference:
    """q_d,i(t) = offset_i + amplitude_i cos(omega_i t + phase_i), per joint.

    Args:
        offset: Centre of the motion [rad], (n,).
        amplitude: Amplitude [rad], (n,) or scalar.
        omega: Angular frequency [rad/s], (n,) or scalar.
        phase: Phase [rad], (n,) or scalar.
    """

    offset: np.ndarray
    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray

    def __init__(
        self,
        *,
        offset: ArrayLike,
        amplitude: ArrayLike,
        omega: ArrayLike,
        phase: ArrayLike = 0.0,
    ) -> None:
        n = np.size(offset)
        object.__setattr__(self, "offset", per_joint(offset, n, "offset"))
        object.__setattr__(
            self, "amplitude", per_joint(amplitude, n, "amplitude", nonnegative=True)
        )
        object.__setattr__(self, "omega", per_joint(omega, n, "omega", nonnegative=True))
        object.__setattr__(self, "phase", per_joint(phase, n, "phase"))

    @classmethod
    def paper(cls) -> SinusoidReference:
        """Section 4: q_d1 = 1 + 0.5 cos(1.5t + π/3), q_d2 = 0.7 sin(1.5t + 2π/3),
        q_d3 = 1 + 0.3 cos(1.5t). (sin(x + 2π/3) = cos(x + π/6).)"""
        return cls(
            offset=[1.0, 0.0, 1.0],
            amplitude=[0.5, 0.7, 0.3],
            omega=1.5,
            phase=[np.pi / 3, np.pi / 6, 0.0],
        )

    @property
    def n(self) -> int:
        return self.offset.shape[0]

    def sample(self, t: float | np.ndarray) -> ReferenceSample:
        t = np.asarray(t, dtype=float)
        arg = np.multiply.outer(t, self.omega) + self.phase
        c, s = np.cos(arg), np.sin(arg)
        return ReferenceSample(
            q=self.offset + self.amplitude * c,
            v=-self.amplitude * self.omega * s,
            a=-self.amplitude * self.omega**2 * c,
        )
