"""The ideal continuous-time closed loop as one ``fun(t, y)`` (the ``solve_ivp`` contract).

State layout, n = number of joints, y of shape (11n,)::

    y = [ q, v, qm, vm  |  z1, z2, z3, z4  |  x2f, x3f, x4f ]
          plant (4n)       observer (4n)      DSC filters (3n)

The plant sees the torque; the observer and the controller see only q, qm (the measured
outputs), the reference and their own states: they are handed ``y[0:n]`` and ``y[2n:3n]``,
never ``v`` or ``vm``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fjrobots.control.controller import DynamicSurfaceController
from fjrobots.control.observer import ObserverEstimate, VelocityObserver
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.reference.joint import Reference

__all__ = ["ClosedLoop", "StateLayout"]


@dataclass(frozen=True)
class StateLayout:
    """Slices of the closed-loop state vector for n joints."""

    n: int

    def __getitem__(self, name: str) -> slice:
        n = self.n
        i = self.NAMES.index(name)
        return slice(i * n, (i + 1) * n)

    NAMES = ("q", "v", "qm", "vm", "z1", "z2", "z3", "z4", "x2f", "x3f", "x4f")

    @property
    def size(self) -> int:
        return len(self.NAMES) * self.n

    def plant(self) -> slice:
        return slice(0, 4 * self.n)

    def observer(self) -> slice:
        return slice(4 * self.n, 8 * self.n)

    def filters(self) -> slice:
        return slice(8 * self.n, 11 * self.n)

    def label(self, index: int) -> str:
        """Human name of component ``index``, e.g. ``'v[2]'``."""
        return f"{self.NAMES[index // self.n]}[{index % self.n}]"


class ClosedLoop:
    """Plant + observer + dynamic surface controller + reference, as ``fun(t, y)``.

    Args:
        plant: The true robot, integrated.
        observer: The velocity observer (built on the nominal model).
        controller: The DSC law (built on the nominal model).
        reference: q_d(t) with its derivatives; ``reference.n`` must equal ``plant.n``.
    """

    def __init__(
        self,
        plant: FlexibleJointRobot,
        observer: VelocityObserver,
        controller: DynamicSurfaceController,
        reference: Reference,
    ) -> None:
        self.plant = plant
        self.observer = observer
        self.controller = controller
        self.reference = reference
        self.layout = StateLayout(plant.n)
        self.nfev = 0
        self._dyn = plant.create_dynamics()

    def initial_state(
        self, *, q: np.ndarray, v: np.ndarray, qm: np.ndarray, vm: np.ndarray, z: np.ndarray
    ) -> np.ndarray:
        """y(0) with the filters started as (21), (25), (29) prescribe."""
        est = self.observer.estimate(z, q, qm)
        xf = self.controller.initial_state(q, qm, est, self.reference.sample(0.0))
        return np.concatenate((q, v, qm, vm, z, xf))

    def control(self, t: float, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, ObserverEstimate]:
        """Torque u (n,), filter derivative (3n,) and observer estimate at (t, y)."""
        n = self.layout.n
        q, qm = y[:n], y[2 * n : 3 * n]
        z = y[4 * n : 8 * n]
        est = self.observer.estimate(z, q, qm)
        u, xf_dot = self.controller.control(q, qm, est, y[8 * n :], self.reference.sample(t))
        return u, xf_dot, est

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        self.nfev += 1
        n = self.layout.n
        q, v, qm, vm = y[:n], y[n : 2 * n], y[2 * n : 3 * n], y[3 * n : 4 * n]
        u, xf_dot, est = self.control(t, y)
        z_dot = self.observer.derivative(y[4 * n : 8 * n], q, qm, u, est)
        x_dot = self.plant.plant_derivative(self._dyn, q, v, qm, vm, u)
        return np.concatenate((x_dot, z_dot, xf_dot))
