"""Gains for a robot that is not the paper's: the proof's gain set and a practical default.

Two ways to turn a robot into a :class:`~fjrobots.control.gains.Gains`:

1. :func:`proof_gains` - the choices of Appendix I, which make the Lyapunov derivative (57)
   negative outside a ball, from the model bounds of :func:`fjrobots.control.bounds.estimate_bounds`
   and chosen margins k_l* > 0, d_l > 0, γ_j > 0. :func:`check_proof_conditions` runs the
   proof backwards: which margins a given gain set implies, and which are not positive.
2. :func:`default_gains` - a tuned default that tracks the default reference on a new robot
   with plausible torques (see its docstring and ``benchmarks/default_gains_study.py``), on
   the flexible joints of :func:`fjrobots.model.actuators.default_flexible_joint_parameters`
   (re-exported here).

The proof's Young-inequality split
----------------------------------
Appendix I bounds every cross term with ``ab <= a^2 + b^2/4``. For the term
``l1 |S2| |x̃2|`` this gives ``l1 (|S2|^2 + |x̃2|^2 / 4)``, and requiring the x̃2 coefficient of
V' to be -d2 gives ``l1 (M_m - 1/4) = d2 + f_m + C_M (ω1 + ω2) + 5/4``: solvable only when
M_m > 1/4 kg m^2. The 1/4 is not physical: V adds |S_l|^2 of different units, so the split is
unit-dependent. Real arms have λ_min(M) of a few 1e-2 kg m^2 (the paper's arm 0.0127), so the
paper's split fails for them. The same proof goes through with a weighted split
``l1 |S2| |x̃2| <= l1 (ε |S2|^2 + |x̃2|^2 / (4 ε))`` for any ε > 0, giving

    l1 = [d2 + f_m + C_M (ω1 + ω2) + 5/4] / [M_m - 1/(4 ε)],   k2 = k2* + 2 H_M + ε l1 + 1/4,

which needs ε > 1/(4 M_m); ε = 1/(2 M_m) minimises ε l1 (the price paid in k2). ε = 1 is the
paper's proof. (The paper writes β1 = l1 M_m - f_m - C_M (ω1 + ω2); friction only helps, so
``+ f_m`` would do, but the paper's conservative sign is kept.)

What the proof's set is worth (``benchmarks/proof_gains_paper.py``)
---------------------------------------------------------------------
The inequalities make V' <= -2ϖV + C, but C bounds the filter terms Ω_j, which grow with the
gains; the proof never closes that loop. On the paper's arm (ω1 = 2 rad/s given, ε = 1/(2 M_m))
the set for k* = d = γ = 1 has k2 ≈ 3.1e4 with τ2 = 0.44 s and diverges within 0.07 s; γ = 1000
(τ ≈ 1 ms) diverges too; only γ = 3e4 (τ ≈ 33 µs) stays bounded, converging slowly
(k1 = 4: RMS error 1.5-2.9e-3 rad over [1.5, 3] s against 0.7-2.1e-4 for the paper's gains)
with a start-up torque of 7.5e7 N m (the paper's: 1.6e6). The paper's own gains violate the proof's
k2, k3 and d2 (l1) inequalities by orders of magnitude, and track far better: the proof's conditions
are sufficient on paper, neither necessary nor, as printed, sufficient in simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fjrobots._validation import ArrayLike, positive_scalar
from fjrobots.control.bounds import ModelBounds
from fjrobots.control.gains import Gains
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.actuators import (
    DEFAULT_JOINT_FREQUENCY,
    DEFAULT_MOTOR_DAMPING_RATIO,
    DEFAULT_MOTOR_INERTIA_RATIO,
    default_flexible_joint_parameters,
    effective_inertias,
)
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.reference.joint import home_pose

__all__ = [
    "DEFAULT_JOINT_FREQUENCY",
    "DEFAULT_MOTOR_DAMPING_RATIO",
    "DEFAULT_MOTOR_INERTIA_RATIO",
    "ProofCheck",
    "ProofCondition",
    "check_proof_conditions",
    "default_flexible_joint_parameters",
    "default_gains",
    "effective_inertias",
    "home_pose",
    "modal_frequencies",
    "optimal_young_weight",
    "proof_gains",
]


# --------------------------------------------------------------------------- proof gains


def _tuple(value, k: int, name: str) -> tuple[float, ...]:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.shape == (1,):
        arr = np.full(k, arr[0])
    if arr.shape != (k,):
        raise InvalidParameterError(
            f"{name} has {arr.size} values; give one number or {k} numbers."
        )
    return tuple(positive_scalar(x, f"{name}[{i}]") for i, x in enumerate(arr))


def optimal_young_weight(bounds: ModelBounds) -> float:
    """ε = 1/(2 M_m): the weight of the split that needs the smallest k2 (see module doc)."""
    return 1.0 / (2.0 * bounds.M_m)


def _l1_denominator(bounds: ModelBounds, eps: float) -> float:
    """M_m - 1/(4 ε), the denominator of the proof's l1, refused unless > 0 (proof_gains)."""
    denom = bounds.M_m - 1.0 / (4.0 * eps)
    if not denom > 0.0:
        eps_min = 1.0 / (4.0 * bounds.M_m)
        raise InvalidParameterError(
            f"The proof's l1 = [d2 + f_m + C_M(ω1+ω2) + 5/4] / [M_m - 1/(4ε)] has "
            f"M_m = {bounds.M_m:.4g} kg m^2 <= 1/(4ε) = {1 / (4 * eps):.4g} (ε = {eps:g}): l1 "
            "would be negative or infinite, so no observer gain satisfies the proof's "
            "inequality for x̃2. With the paper's split (ε = 1) the proof assumes M_m > 1/4 in "
            f"SI units, which this robot does not meet. Use a weighted split, young_weight > "
            f"{eps_min:.4g} (e.g. {optimal_young_weight(bounds):.4g} = 1/(2 M_m), which needs "
            "the smallest k2)."
        )
    return denom


def proof_gains(
    bounds: ModelBounds,
    *,
    k_star: float | ArrayLike = 1.0,
    d: float | ArrayLike = 1.0,
    gamma: float | ArrayLike = 1.0,
    omega2: float = 1.0,
    young_weight: float = 1.0,
) -> Gains:
    """The gain set of Appendix I for margins k_l*, d_l, γ_j.

    k1 = k1* + 3, k2 = k2* + 2 H_M + ε l1 + 1/4, k3 = k3* + H_M/4 + 3, k4 = k4* + 1/4 + l2,
    1/τ2 = γ2 + 5/4, 1/τ3 = γ3 + H_M/4 + 1, 1/τ4 = γ4 + 5/4,
    l1 = [d2 + f_m + C_M (ω1 + ω2) + 5/4] / [M_m - 1/(4 ε)], l2 = (4/3) d4 + 5/3,
    D1 = d1, D3 = d3, D2 = D4 = 1 (the proof's choice, which cancels the x̃1-x̃2 and x̃3-x̃4
    cross terms of V_o').

    Args:
        bounds: Model bounds (M_m, C_M, H_M, f_m, ω1).
        k_star: k1*..k4* > 0, one number or four [1/s].
        d: d1..d4 > 0, one number or four.
        gamma: γ2..γ4 > 0, one number or three [1/s].
        omega2: ω2 > 0, the bound on the link-velocity observation error |x̃2| [rad/s].
        young_weight: ε > 0 of the split of l1 |S2| |x̃2| (1 = the paper's proof).

    Raises:
        InvalidParameterError: a margin is not positive, or M_m <= 1/(4 ε), where no l1 > 0
            satisfies the proof's x̃2 inequality (the message gives the ε that works).
    """
    ks = _tuple(k_star, 4, "k_star")
    ds = _tuple(d, 4, "d")
    gs = _tuple(gamma, 3, "gamma")
    w2 = positive_scalar(omega2, "omega2")
    eps = positive_scalar(young_weight, "young_weight")
    denom = _l1_denominator(bounds, eps)
    A = ds[1] + bounds.f_m + bounds.C_M * (bounds.omega1 + w2) + 1.25
    l1 = A / denom
    l2 = (4.0 / 3.0) * ds[3] + 5.0 / 3.0
    H = bounds.H_M
    return Gains(
        l1=l1,
        l2=l2,
        D1=ds[0],
        D2=1.0,
        D3=ds[2],
        D4=1.0,
        k1=ks[0] + 3.0,
        k2=ks[1] + 2.0 * H + eps * l1 + 0.25,
        k3=ks[2] + H / 4.0 + 3.0,
        k4=ks[3] + 0.25 + l2,
        tau2=1.0 / (gs[0] + 1.25),
        tau3=1.0 / (gs[1] + H / 4.0 + 1.0),
        tau4=1.0 / (gs[2] + 1.25),
    )


@dataclass(frozen=True)
class ProofCondition:
    """One of the proof's requirements, as the margin a gain set implies.

    Attributes:
        name: The margin (``"k2*"``, ``"d2"``, ``"γ3"``, ``"D2"``...).
        requirement: The requirement in words, e.g. ``"k2* = k2 - 2 H_M - ε l1 - 1/4 > 0"``.
        value: The implied margin (for D2/D4: the gain itself).
        satisfied: Whether the requirement holds.
    """

    name: str
    requirement: str
    value: float
    satisfied: bool


@dataclass(frozen=True)
class ProofCheck:
    """The proof run backwards on one gain set (see :func:`check_proof_conditions`).

    Attributes:
        conditions: Every requirement, in the order of Appendix I.
        young_weight: The ε used for the l1 split.
        any_young_weight_works: Whether some ε > 0 makes both d2 > 0 and k2* > 0.
    """

    conditions: tuple[ProofCondition, ...]
    young_weight: float
    any_young_weight_works: bool

    @property
    def satisfied(self) -> bool:
        return all(c.satisfied for c in self.conditions)

    @property
    def violated(self) -> tuple[ProofCondition, ...]:
        return tuple(c for c in self.conditions if not c.satisfied)

    def as_dict(self) -> dict:
        return {
            "young_weight": self.young_weight,
            "satisfied": self.satisfied,
            "any_young_weight_works": self.any_young_weight_works,
            "conditions": [
                {"name": c.name, "requirement": c.requirement, "value": c.value,
                 "satisfied": c.satisfied}
                for c in self.conditions
            ],
        }  # fmt: skip


def check_proof_conditions(
    bounds: ModelBounds, gains: Gains, *, omega2: float = 1.0, young_weight: float = 1.0
) -> ProofCheck:
    """Which of Appendix I's inequalities ``gains`` satisfies on a robot with ``bounds``.

    Inverts :func:`proof_gains`: the margins k_l*, d_l, γ_j that the gains imply must all be
    > 0, and the proof needs D2 = D4 = 1 exactly (D1 = d1 and D3 = d3 are free).
    """
    g, b = gains, bounds
    eps = positive_scalar(young_weight, "young_weight")
    w2 = positive_scalar(omega2, "omega2")
    H = b.H_M
    A0 = b.f_m + b.C_M * (b.omega1 + w2) + 1.25
    d2 = g.l1 * (b.M_m - 1.0 / (4.0 * eps)) - A0
    d4 = 0.75 * (g.l2 - 5.0 / 3.0)
    rows = [
        ("k1*", "k1 - 3 > 0", g.k1 - 3.0),
        ("k2*", "k2 - 2 H_M - ε l1 - 1/4 > 0", g.k2 - 2.0 * H - eps * g.l1 - 0.25),
        ("k3*", "k3 - H_M/4 - 3 > 0", g.k3 - H / 4.0 - 3.0),
        ("k4*", "k4 - 1/4 - l2 > 0", g.k4 - 0.25 - g.l2),
        ("γ2", "1/τ2 - 5/4 > 0", 1.0 / g.tau2 - 1.25),
        ("γ3", "1/τ3 - H_M/4 - 1 > 0", 1.0 / g.tau3 - H / 4.0 - 1.0),
        ("γ4", "1/τ4 - 5/4 > 0", 1.0 / g.tau4 - 1.25),
        ("d1", "D1 > 0", g.D1),
        ("d2", "l1 (M_m - 1/(4ε)) - f_m - C_M (ω1 + ω2) - 5/4 > 0", d2),
        ("d3", "D3 > 0", g.D3),
        ("d4", "(3/4)(l2 - 5/3) > 0", d4),
    ]
    # per-joint gains: each margin on its worst joint (the proof needs it on every joint)
    conds = [ProofCondition(n, r, float(np.min(v)), bool(np.min(v) > 0.0)) for n, r, v in rows]
    for name, val in (("D2", g.D2), ("D4", g.D4)):
        far = float(np.asarray(val).flat[np.argmax(np.abs(np.asarray(val, float) - 1.0))])
        conds.append(ProofCondition(name, f"{name} = 1 (cancels a cross term of V_o')",
                                    far, bool(np.all(np.isclose(val, 1.0)))))  # fmt: skip
    # Some ε works iff l1 M_m - A0 > l1/(4ε) and ε l1 < k2 - 2 H_M - 1/4 for one ε > 0:
    # i.e. the interval (l1 / (4 (l1 M_m - A0)), (k2 - 2 H_M - 1/4) / l1) is non-empty.
    slack = g.l1 * b.M_m - A0
    top = (g.k2 - 2.0 * H - 0.25) / g.l1
    any_eps = bool(np.all((slack > 0.0) & (top > 0.0) & (g.l1 / (4.0 * slack) < top)))
    return ProofCheck(tuple(conds), eps, any_eps)


# --------------------------------------------------------------------- practical default

#: Highest locked-rotor modal frequency at which the template was tuned [rad/s].
_TEMPLATE_MODAL_FREQUENCY = 30.0

#: The default gain template (see default_gains).
_TEMPLATE = {
    "l1": 25.0, "l2": 20.0, "D1": 5.0, "D2": 1.0, "D3": 5.0, "D4": 1.0,
    "k1": 10.0, "k2": 200.0, "k3": 20.0, "k4": 120.0,
    "tau2": 1e-2, "tau3": 1e-3, "tau4": 1e-2,
}  # fmt: skip


def modal_frequencies(robot: FlexibleJointRobot) -> np.ndarray:
    """Locked-rotor modal frequencies at the home pose [rad/s], ascending, (n,): the square
    roots of the eigenvalues of M(home)^-1 Km (links on their springs, motors held)."""
    from scipy.linalg import eigh

    M = robot.create_dynamics().mass_matrix(home_pose(robot.rigid))
    lam = eigh(np.diag(np.asarray(robot.Km)), M, eigvals_only=True)
    return np.sqrt(np.maximum(lam, 0.0))


def default_gains(
    robot: FlexibleJointRobot, *, reference=None, rate: float | None = None
) -> Gains:
    """Practical gains for a new robot: the robot-derived rule of
    :func:`fjrobots.control.design.design_gains` with its default scale parameters
    (k1 = 10, k2 = 200, k3 = 20, k4 = 120 1/s, τ2 = 10 ms; τ3 from the stiffest spring,
    τ4 from the link friction, every τ >= 1/rate; ``docs/gain_design.md``).

    A fixed template whose τ3 follows the stiffest locked-rotor mode but ignores the link
    friction F and the control rate diverges on arms whose URDF damping dominates a light
    link (``benchmarks/default_gains_study.py``).

    Why not the paper's gains: on a robot started at rest on a moving reference, their
    k1 = 130 and 1 ms filters demand a start-up torque hundreds of times the UR5's effort
    limits (the spike grows like J k1 / τ^2). The rule trades k1 for k2, which the error
    needs but the spike barely feels.

    Args:
        robot: The robot.
        reference: The reference the gains are for (default: the robot's default one).
        rate: Control rate of a sampled loop [Hz], or ``None`` for the ideal loop.
    """
    from fjrobots.control.design import design_gains

    return design_gains(robot, reference=reference, rate=rate).gains
