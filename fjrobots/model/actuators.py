"""The actuators of a rigid model: joint kinds and units, and default flexible-joint parameters.

A controlled joint is driven by a motor through an elastic transmission (the paper's model:
motor inertia J, motor damping B, joint stiffness Km; link friction F on the link side). When a
user gives no J, B, Km, :func:`default_flexible_joint_parameters` derives them from the rigid
model and its F, by rules stated below, so that a "bring your URDF" robot gets numbers a
roboticist can check against a datasheet.

Units: a revolute (or continuous) joint is an angle [rad] driven by a torque [N m]; a
prismatic joint is a length [m] driven by a force [N]. :func:`joint_units` says which, for
tables, figures and metrics.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fjrobots._validation import ArrayLike, positive_scalar
from fjrobots.exceptions import InvalidParameterError

__all__ = [
    "DEFAULT_JOINT_FREQUENCY",
    "DEFAULT_MOTOR_DAMPING_RATIO",
    "DEFAULT_MOTOR_INERTIA_RATIO",
    "JointUnits",
    "default_flexible_joint_parameters",
    "effective_inertias",
    "home_pose",
    "joint_kinds",
    "joint_limits",
    "joint_units",
    "units_of_kind",
]

#: Locked-rotor corner frequency ω_j of each default flexible joint [rad/s] (≈ 3.2 Hz).
DEFAULT_JOINT_FREQUENCY = 20.0
#: Default reflected motor inertia J_i as a fraction of the effective link inertia m_i.
DEFAULT_MOTOR_INERTIA_RATIO = 0.1
#: Default motor damping ratio ζ: B_i = 2 ζ sqrt(Km_i J_i).
DEFAULT_MOTOR_DAMPING_RATIO = 0.01


class JointUnits(NamedTuple):
    """Units of one joint: position, velocity, effort (torque or force), stiffness, damping."""

    position: str
    velocity: str
    effort: str
    stiffness: str
    damping: str


_REVOLUTE = JointUnits("rad", "rad/s", "N m", "N m/rad", "N m s/rad")
_PRISMATIC = JointUnits("m", "m/s", "N", "N/m", "N s/m")


def joint_kinds(rigid) -> tuple[str, ...]:
    """``"revolute"`` or ``"prismatic"`` for each controlled joint of ``rigid``, base to tip.

    Continuous joints (rebuilt as revolute by the loader) count as revolute. A model without
    a Pinocchio ``model`` (the paper's analytic arm) is all revolute.
    """
    model = getattr(rigid, "model", None)
    if model is None or not hasattr(model, "joints"):
        return ("revolute",) * rigid.nv
    kinds = []
    for j in list(model.joints)[1:]:
        if j.nv == 0:  # a mimic joint: its leader's coordinate
            continue
        short = j.shortname()
        kinds.append("prismatic" if short.startswith("JointModelP") else "revolute")
    return tuple(kinds)


def joint_units(rigid) -> tuple[JointUnits, ...]:
    """The :class:`JointUnits` of each controlled joint (rad and N m, or m and N)."""
    return tuple(units_of_kind(k) for k in joint_kinds(rigid))


def units_of_kind(kind: str) -> JointUnits:
    """The :class:`JointUnits` of a ``"prismatic"`` joint (m, N) or of any other (rad, N m)."""
    return _PRISMATIC if kind == "prismatic" else _REVOLUTE


#: Limits at or beyond this magnitude mean "no limit": the loader gives continuous joints
#: ±1000 π rad (:data:`fjrobots.model.loading.UNBOUNDED_LIMIT`); Pinocchio stores missing
#: limits as ±1.8e308.
UNLIMITED = 1e3 * np.pi * (1.0 - 1e-9)


def joint_limits(rigid) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) position limits [rad or m], (n,) each; ±inf where a joint has none (a
    continuous joint, a model without limits such as the paper's analytic arm)."""
    n = rigid.nv
    lo = getattr(rigid, "lower_limits", None)
    hi = getattr(rigid, "upper_limits", None)
    if lo is None or hi is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    lo[~(np.abs(lo) < UNLIMITED)] = -np.inf
    hi[~(np.abs(hi) < UNLIMITED)] = np.inf
    return lo, hi


def home_pose(rigid) -> np.ndarray:
    """Midpoint of each joint's limits [rad or m]; 0 where a joint is unbounded or its range
    exceeds 2π. Shape (n,)."""
    lo, hi = joint_limits(rigid)
    b = np.isfinite(lo) & np.isfinite(hi) & (hi - lo <= 2 * np.pi)
    return np.where(b, (np.where(b, lo, 0.0) + np.where(b, hi, 0.0)) / 2, 0.0)


def effective_inertias(rigid) -> np.ndarray:
    """m_i = 1 / (M(home)^-1)_ii [kg m^2 or kg], (n,): the inertia joint i accelerates when
    the other joints carry no torque (its articulated inertia; m_i <= M_ii)."""
    M = rigid.create_dynamics().mass_matrix(home_pose(rigid))
    try:
        Minv_diag = np.diag(np.linalg.inv(M))
    except np.linalg.LinAlgError as e:
        raise InvalidParameterError(
            f"M is singular at the home pose of {rigid.name!r}: some joint moves no inertia. "
            "Check the URDF's <inertial> of the links it carries."
        ) from e
    if not np.all(np.isfinite(Minv_diag) & (Minv_diag > 0.0)):
        i = int(np.argmin(np.where(np.isfinite(Minv_diag), Minv_diag, -np.inf)))
        raise InvalidParameterError(
            f"Joint {rigid.joint_names[i]!r} has no positive effective inertia at the home "
            "pose. Check the URDF's <inertial> of the links it carries."
        )
    return 1.0 / Minv_diag


def default_flexible_joint_parameters(
    rigid,
    *,
    F: ArrayLike = 0.0,
    joint_frequency: float = DEFAULT_JOINT_FREQUENCY,
    inertia_ratio: float = DEFAULT_MOTOR_INERTIA_RATIO,
    damping_ratio: float = DEFAULT_MOTOR_DAMPING_RATIO,
) -> dict[str, np.ndarray]:
    """J, B, Km for a robot whose user gave none, each (n,), from the rigid model and F.

    With m_i = 1 / (M^-1)_ii at :func:`home_pose` (:func:`effective_inertias`) and F_i the
    link friction the plant will use (``load_robot`` passes the URDF's ``<dynamics
    damping>``):

    - **Km_i = ω_j |k(jω_j)| = ω_j sqrt((ω_j m_i)^2 + F_i^2)**, with k(s) = m_i s + F_i:
      the spring is as stiff as the link's impedance at one stated frequency ω_j
      (``joint_frequency``, 20 rad/s ≈ 3.2 Hz), so that, motor locked, the link follows its
      spring up to ω_j whether it is inertia-dominated (F = 0: Km = ω_j^2 m_i, a resonance
      at ω_j) or friction-dominated (F_i ≫ ω_j m_i: Km ≈ ω_j F_i, a first-order corner
      Km/F = ω_j). Without the F term a URDF's damping can make the link lag its motor by
      F/Km seconds (36 s on the xArm7's last joint: 2 N m s/rad against 0.055 N m/rad),
      which no controller on the motor side overcomes with a bounded spring deflection.
      One ω_j for every joint gives every robot the same time scales, so one gain template
      fits all. 3.2 Hz is soft for an industrial harmonic-drive arm (first joint resonances
      of 10-30 Hz are usual); it is a visibly flexible joint, as in the paper (whose arm
      spans 2.7-15 rad/s). Give Km from a datasheet when you have one. The effective inertia
      m_i, not M_ii, is used so that the coupled locked-rotor modes stay within ~1.5 ω_j
      (with M_ii they spread to 61 rad/s on the UR5, 176 on the Panda).
    - **J_i = 0.1 m_i**: the motor's rotor inertia reflected through the gear (J_rotor N^2)
      as a fraction of the link inertia it drives. Geared robot joints have reflected rotor
      inertias from a few percent to a few times the link's (the paper's J/M_ii spans
      0.25-8); 0.1 is at the light end, which keeps the start-up torque (about proportional
      to J) small.
    - **B_i = 2 ζ sqrt(Km_i J_i)** with ζ = 0.01: a lightly damped motor (viscous friction of
      bearings and windings; the paper's B = 0.02 is ζ ≈ 0.004). B is known to the
      controller and cancelled.

    Args:
        rigid: The rigid-body model.
        F: Link viscous friction [N m s/rad or N s/m], scalar or (n,), >= 0.
        joint_frequency: ω_j [rad/s] > 0.
        inertia_ratio: J_i / m_i > 0.
        damping_ratio: ζ >= 0.
    """
    w = positive_scalar(joint_frequency, "joint_frequency")
    r = positive_scalar(inertia_ratio, "inertia_ratio")
    z = positive_scalar(damping_ratio, "damping_ratio", allow_zero=True)
    m = effective_inertias(rigid)
    F = np.broadcast_to(np.asarray(F, dtype=float), m.shape)
    if not np.all(np.isfinite(F) & (F >= 0.0)):
        raise InvalidParameterError(f"F must be finite and >= 0 [N m s/rad], got {F.tolist()}.")
    Km = w * np.hypot(w * m, F)
    J = r * m
    B = 2.0 * z * np.sqrt(Km * J)
    return {"J": J, "B": B, "Km": Km}
