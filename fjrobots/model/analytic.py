"""The paper's hand-written three-link arm (Appendix II), as a second backend and test oracle.

A planar arm in a vertical plane with relative joint angles; q = 0 has every link horizontal;
the centre of mass of link i is at a_i / 2 and I_oi is its inertia about that centre.
The printed M(q) and G(q) were garbled in the text; the multiplied-out forms here follow
``docs/paper_notes.md`` and are checked against Pinocchio in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fjrobots._validation import per_joint, positive_scalar

__all__ = ["ThreeLinkArmDynamics", "ThreeLinkArmModel"]

#: Table 1 of the paper.
PAPER_MASSES = (1.0, 0.7, 1.4)  # [kg]
PAPER_LENGTHS = (0.5, 0.4, 0.3)  # [m]
PAPER_INERTIAS = (43.33e-3, 25.08e-3, 32.67e-3)  # [kg m^2], about the centre of mass


@dataclass(frozen=True)
class ThreeLinkArmModel:
    """Appendix II's analytic model.

    Attributes:
        masses: Link masses m_i [kg], shape (3,).
        lengths: Link lengths a_i [m], shape (3,).
        inertias: Link inertias I_oi about the centre of mass [kg m^2], shape (3,).
        g: Gravity acceleration [m/s^2].
    """

    masses: np.ndarray = field(default=PAPER_MASSES)
    lengths: np.ndarray = field(default=PAPER_LENGTHS)
    inertias: np.ndarray = field(default=PAPER_INERTIAS)
    g: float = 9.81

    def __post_init__(self) -> None:
        object.__setattr__(self, "masses", per_joint(self.masses, 3, "masses", positive=True))
        object.__setattr__(self, "lengths", per_joint(self.lengths, 3, "lengths", positive=True))
        object.__setattr__(
            self, "inertias", per_joint(self.inertias, 3, "inertias", positive=True)
        )
        object.__setattr__(self, "g", positive_scalar(self.g, "g", allow_zero=True))

    name = "three_link_arm (analytic)"
    nv = 3
    joint_names = ("joint1", "joint2", "joint3")
    backend = "analytic"

    @property
    def d(self) -> tuple[float, float, float, float, float, float]:
        """The constants d1..d6 of Appendix II."""
        m1, m2, m3 = self.masses
        a1, a2, a3 = self.lengths
        I1, I2, I3 = self.inertias
        return (
            0.5 * ((0.25 * m1 + m2 + m3) * a1**2 + I1),
            0.5 * ((0.25 * m2 + m3) * a2**2 + I2),
            0.5 * (0.25 * m3 * a3**2 + I3),
            (0.5 * m2 + m3) * a1 * a2,
            0.5 * m3 * a1 * a3,
            0.5 * m3 * a2 * a3,
        )

    def create_dynamics(self) -> ThreeLinkArmDynamics:
        return ThreeLinkArmDynamics(self)


class ThreeLinkArmDynamics:
    """Closed-form M, C, G of Appendix II (stateless; the workspace API of the backends)."""

    __slots__ = ("_d", "_m", "_a", "_g")

    def __init__(self, model: ThreeLinkArmModel) -> None:
        self._d = model.d
        self._m = tuple(float(x) for x in model.masses)
        self._a = tuple(float(x) for x in model.lengths)
        self._g = model.g

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        d1, d2, d3, d4, d5, d6 = self._d
        c2, c3, c23 = np.cos(q[1]), np.cos(q[2]), np.cos(q[1] + q[2])
        m11 = 2 * (d1 + d2 + d3) + 2 * d4 * c2 + 2 * d5 * c23 + 2 * d6 * c3
        m12 = 2 * (d2 + d3) + d4 * c2 + d5 * c23 + 2 * d6 * c3
        m13 = 2 * d3 + d5 * c23 + d6 * c3
        m22 = 2 * (d2 + d3) + 2 * d6 * c3
        m23 = 2 * d3 + d6 * c3
        m33 = 2 * d3
        return np.array([[m11, m12, m13], [m12, m22, m23], [m13, m23, m33]])

    def coriolis_matrix(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        _, _, _, d4, d5, d6 = self._d
        s2, s3, s23 = np.sin(q[1]), np.sin(q[2]), np.sin(q[1] + q[2])
        v1, v2, v3 = v
        return np.array(
            [
                [
                    -v2 * d4 * s2 - v2 * d5 * s23 - v3 * d5 * s23 - v3 * d6 * s3,
                    -v2 * d4 * s2 - v2 * d5 * s23 - v3 * d6 * s3 - v3 * d5 * s23
                    - v1 * d4 * s2 - v1 * d5 * s23,
                    -v2 * d5 * s23 - v3 * d5 * s23 - v3 * d6 * s3 - v1 * d5 * s23
                    - v1 * d6 * s3 - v2 * d6 * s3,
                ],
                [
                    -v3 * d6 * s3 + v1 * d4 * s2 + v1 * d5 * s23,
                    -v3 * d6 * s3,
                    -d6 * s3 * (v1 + v2 + v3),
                ],
                [
                    v1 * d5 * s23 + v1 * d6 * s3 + v2 * d6 * s3,
                    d6 * s3 * (v1 + v2),
                    0.0,
                ],
            ]
        )

    def gravity(self, q: np.ndarray) -> np.ndarray:
        m1, m2, m3 = self._m
        a1, a2, a3 = self._a
        g = self._g
        c1 = np.cos(q[0])
        c12 = np.cos(q[0] + q[1])
        c123 = np.cos(q[0] + q[1] + q[2])
        g3 = g * 0.5 * m3 * a3 * c123
        g2 = g * (0.5 * m2 + m3) * a2 * c12 + g3
        g1 = g * (0.5 * m1 + m2 + m3) * a1 * c1 + g2
        return np.array([g1, g2, g3])

    def nonlinear_effects(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.coriolis_matrix(q, v) @ v + self.gravity(q)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        return self.mass_matrix(q) @ a + self.nonlinear_effects(q, v)

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return np.linalg.solve(self.mass_matrix(q), tau - self.nonlinear_effects(q, v))
