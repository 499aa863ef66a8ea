"""Gains derived from the robot: a few scale parameters and the robot's own time scales.

The rule (written out with its reasons in ``docs/gain_design.md``): with λ = ``bandwidth``,
ρ = ``ratio``, c = ``filter`` the only free numbers, h = 1/rate (0 in the ideal loop),
τ_min = max(``min_filter``, h), and per joint j:

    ω̄_j² = max(ω_j², Km_j / m_j)                                      (the stiffest spring)
    k1 = λ (2 λ in a sampled loop),  k4 = 12 λ                         (the cascade)
    k2_j = max(ρ λ, sqrt(σ_F φ_j / 2.2), min(ρ ω̄_j² τ_min / θ3, k2_cap))  (friction, spring)
    k2_j = max(k2_j, min(κ_F φ_j, k2_cap_F))                    (κ_F = 0 by default: off)
    τ2_j = max(c / k2_j, h)                                            (k2 τ2 = c < 4)
    b_j  = θ3 λ (k2_j / (ρ λ)) / ω̄_j²                                  (the spring's budget)

and for the motor chain, one number for every joint (the most demanding joint's):

    k3 = 2 λ (max(2 λ, 1/(2h)) in a sampled loop)                      (the rate)
    τ3 = max(min_j min(b_j,  0.2 / k2_j,  τ2_j), τ_min)                 (spring, filter chain)
    τ4 = max(min_j min(c / k2_j,  c_F k2_j / (λ φ_j),  20 b_j), τ_min) (friction, spring)
    τ4 = h in a sampled loop                                             (the rate)
    l1 = 25, l2 = 20, D1 = D3 = 5, D4 = 1,  D2 = min(1, l1 min_j m_j)  (observer)

and the share of each joint's link friction the law cancels on its velocity estimate,
μ_j = 1, or 0 in a sampled loop where h φ_j > ψ_μ = 0.1 (friction faster than the rate is
used as damping; the law cancels it on the commanded velocity x2f instead).

with k2_cap = 0.2 / τ_min (so that τ3 <= 0.2 / k2 holds at the floor; and <= c / h in a
sampled loop) and k2_cap_F = k2_cap in the ideal loop, c / h in a sampled one, where, per joint j
and along the reference q_d(t): m_j = min_t 1 / (M(q_d)^-1)_jj is the inertia joint j moves (its
articulated inertia, <= M_jj), ω_j the locked-rotor modal frequency carried most by joint j (max
over the reference), φ_j = F_j / m_j the rate at which the link's own friction stops it. k2 and τ2
act before the mass matrix (the law's acceleration demand a_c, multiplied by M), so each joint's may
follow its own scales; the motor chain delivers the torque M a_c through the springs, joint by
joint, and a different lag per joint would turn into M^-1 diag(H_j) M a_c, coupled through M (docs).
The term (and, for the motor chain, the joint) that set k2, k3, τ3 and τ4 is reported. J and B do
not appear: the law (31)-(32) cancels them exactly (u = J(...)
+ B v̂m + Km (qm - q)), so the motor loop's rates k3, k4 are the same on any motor; J sets the
torque (the start-up spike grows like J k1 / τ^2), not the stability.

Two robots cannot be designed for and get one clear error instead:
- a joint whose spring is far too soft to hold the robot up: Km_j < (1/20) (-∂G_j/∂q_j), the
  stiffness with which gravity pulls the link over, somewhere on the reference
  (:func:`check_holds_itself`);
- a control rate too slow for the filters of any link loop that can follow the reference.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fjrobots._validation import positive_scalar
from fjrobots.control.gains import Gains
from fjrobots.exceptions import InvalidParameterError
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.reference.joint import Reference, default_reference

__all__ = [
    "DesignParameters",
    "GainDesign",
    "JointScales",
    "check_holds_itself",
    "design_gains",
    "joint_scales",
    "friction_share",
    "implausible_values",
    "spring_frequency_squared",
]

#: Observer gains of the rule (the paper's, Section 4).
_OBSERVER = {"l1": 25.0, "l2": 20.0, "D1": 5.0, "D3": 5.0, "D4": 1.0}


@dataclass(frozen=True, kw_only=True)
class DesignParameters:
    """The few numbers of the rule (see the module docstring and ``docs/gain_design.md``).

    Attributes:
        bandwidth: λ = k1, the link position loop's rate [1/s], > 0.
        ratio: ρ = k2 / k1, how much faster the link velocity loop is, > 1.
        filter: c = k2 τ2, the x2f filter's lag against the velocity loop, in (0, 4).
        spring: θ3 in τ3 = θ3 k1 / ω_max^2 (the x3f filter against the spring), > 0.
        friction: c_F in τ4 <= c_F k2 / (k1 φ_max), > 0 (measured boundary: 1.3).
        friction_decay: σ_F [1/s] in k2 >= sqrt(σ_F φ_max / 2.2): a joint whose friction
            dominates its inertia has a slow mode of about 2.2 k2^2 / φ (measured), which k2
            must make decay at least this fast, > 0.
        min_filter: Floor on every τ [s], > 0 (50 µs): faster filters
            make the loop too stiff to integrate (a 25-link chain with Km = 2000 N m/rad
            asked for τ3 ~ 1e-8 s), for an accuracy gain that only friction-dominated joints
            see.
        friction_gain: κ_F >= 0 in k2_j >= κ_F φ_j (at most c / h in a sampled loop);
            0 (default): off. In a sampled loop a joint whose friction rate φ_j is above its
            k2_j has a link loop that lags its friction; raising its k2 helps some arms
            and destabilises others (measured with the check: benchmarks/README.md), so
            the rule leaves it off and ``fjrobots tune`` searches it, the check deciding.
    """

    bandwidth: float = 10.0
    ratio: float = 20.0
    filter: float = 2.0
    spring: float = 0.09
    friction: float = 0.5
    friction_decay: float = 2.0
    min_filter: float = 5e-5
    friction_gain: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, positive_scalar(
                getattr(self, f.name), f.name, allow_zero=f.name == "friction_gain"))
        if not self.ratio > 1.0:
            raise InvalidParameterError(
                f"ratio (k2/k1) is {self.ratio:g}; it must be > 1 (the velocity loop must be "
                "faster than the position loop).")  # fmt: skip
        if not self.filter < 4.0:
            raise InvalidParameterError(
                f"filter (k2 τ2) is {self.filter:g}; it must be < 4 (the loop was seen to "
                "diverge from k2 τ2 ≈ 4).")  # fmt: skip

    def replace(self, **changes: float) -> DesignParameters:
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class JointScales:
    """The robot's own time scales, per joint, along a reference (all arrays (n,)).

    Attributes:
        joint_names: Joint names.
        inertia: m_j = min over the reference of 1 / (M^-1)_jj [kg m^2].
        mass_diagonal: (min, max) over the reference of M_jj [kg m^2], each (n,).
        spring_frequency: ω_j [rad/s]: the largest locked-rotor modal frequency (eigenvalues
            of M^-1 Km) whose mode joint j carries most, max over the reference (0 if none).
        friction_rate: φ_j = F_j / m_j [1/s].
        J, B, Km, F: The robot's flexible-joint parameters.
    """

    joint_names: tuple[str, ...]
    inertia: np.ndarray
    mass_diagonal: tuple[np.ndarray, np.ndarray]
    spring_frequency: np.ndarray
    friction_rate: np.ndarray
    J: np.ndarray
    B: np.ndarray
    Km: np.ndarray
    F: np.ndarray

    def as_dict(self) -> dict:
        return {"joint_names": list(self.joint_names), "inertia": self.inertia.tolist(),
                "mass_diagonal_min": self.mass_diagonal[0].tolist(),
                "mass_diagonal_max": self.mass_diagonal[1].tolist(),
                "spring_frequency": self.spring_frequency.tolist(),
                "friction_rate": self.friction_rate.tolist(), "J": self.J.tolist(),
                "B": self.B.tolist(), "Km": self.Km.tolist(), "F": self.F.tolist()}  # fmt: skip


@dataclass(frozen=True)
class GainDesign:
    """The gains of the rule and where each robot-dependent one came from.

    Attributes:
        gains: The gain set.
        parameters: The scale parameters used.
        scales: The robot's time scales (:func:`joint_scales`).
        rate: The control rate designed for [Hz], or ``None`` (ideal loop).
        limits: For k2, k3, τ3 and τ4: per joint (a tuple of n names), which term of the rule
            set it (``"ratio"``, ``"spring"``, ``"friction"``,
            ``"k2"``, ``"tau2"``, ``"floor"``, ``"rate"``); for the motor chain (k3, τ3, τ4,
            one number) the same entry on every joint, with the joint it came from
            (``"spring (joint7)"``).
    """

    gains: Gains
    parameters: DesignParameters
    scales: JointScales
    rate: float | None
    limits: dict

    def as_dict(self) -> dict:
        return {"gains": self.gains.as_dict(), "parameters": self.parameters.as_dict(),
                "rate": self.rate, "limits": {k: list(v) for k, v in self.limits.items()},
                "scales": self.scales.as_dict()}  # fmt: skip


def _reference_poses(robot: FlexibleJointRobot, reference: Reference | None, points: int):
    ref = default_reference(robot.rigid) if reference is None else reference
    omega = np.asarray(getattr(ref, "omega", [1.0]), float)
    omega = omega[omega > 0]
    span = 2 * np.pi / omega.min() if omega.size else getattr(ref, "t1", 1.0)
    ts = np.linspace(0.0, float(span), points, endpoint=False)
    return [np.asarray(ref.sample(float(t)).q, float) for t in ts]


def joint_scales(
    robot: FlexibleJointRobot, reference: Reference | None = None, *, points: int = 16
) -> JointScales:
    """m_j, M_jj, ω_j, φ_j of every joint at ``points`` poses along ``reference`` (default:
    the robot's default reference), over one period of a sinusoid."""
    from scipy.linalg import eigh

    dyn = robot.create_dynamics()
    n = robot.n
    Km = np.asarray(robot.Km, float)
    m = np.full(n, np.inf)
    dmin, dmax, w = np.full(n, np.inf), np.zeros(n), np.zeros(n)
    for q in _reference_poses(robot, reference, points):
        M = dyn.mass_matrix(q)
        Minv = np.linalg.inv(M)
        m = np.minimum(m, 1.0 / np.diag(Minv))
        dmin, dmax = np.minimum(dmin, np.diag(M)), np.maximum(dmax, np.diag(M))
        lam, vec = eigh(np.diag(Km), M)  # Km φ = λ M φ, modes φ
        energy = vec * (M @ vec)  # each mode's kinetic share per joint (columns sum to 1)
        owner = np.argmax(np.abs(energy), axis=0)
        for k, j in enumerate(owner):
            w[j] = max(w[j], float(np.sqrt(max(lam[k], 0.0))))
    if not np.all(np.isfinite(m) & (m > 0)):
        j = int(np.argmin(np.where(np.isfinite(m), m, -1.0)))
        raise InvalidParameterError(
            f"Joint {robot.joint_names[j]!r} moves no inertia along the reference; check the "
            "URDF's <inertial> of the links it carries.")  # fmt: skip
    F = np.asarray(robot.F, float)
    return JointScales(tuple(robot.joint_names), m, (dmin, dmax), w, F / m,
                       np.asarray(robot.J, float), np.asarray(robot.B, float), Km, F)  # fmt: skip


#: Smallest ratio Km_j / (-∂G_j/∂q_j) accepted: the spring must give at least this fraction of
#: the stiffness gravity takes away. The default flexible joints go down to 0.16 (a 12-link
#: chain, which tracks); a Km 1000 times too small on the UR5 gives 5e-5.
MIN_STIFFNESS_RATIO = 0.05


def check_holds_itself(robot: FlexibleJointRobot, reference: Reference | None = None,
                       *, points: int = 16,
                       min_ratio: float = MIN_STIFFNESS_RATIO) -> None:  # fmt: skip
    """Refuse springs far too soft to hold the robot up against gravity.

    Gravity pulls a link over with the stiffness -∂G_j/∂q_j [N m/rad]; a spring Km_j below
    it cannot hold the link with its motor held, and the loop must then hold it by winding
    the motor ahead (a static deflection |G_j| / Km_j). Some default robots sit below 1 and
    track; a spring ``min_ratio`` (1/20) times weaker than gravity's pull anywhere on the
    reference is refused (the linear spring model would run it, with motors turns ahead
    of their links).

    Raises:
        InvalidParameterError: naming the joint, its Km, gravity's stiffness, the deflection
            and a Km that would do.
    """
    dyn = robot.create_dynamics()
    Km = np.asarray(robot.Km, float)
    n = robot.n
    for q in _reference_poses(robot, reference, points):
        pull = np.empty(n)
        for i in range(n):  # -∂G_i/∂q_i by central differences (G is smooth)
            e = np.zeros(n)
            e[i] = 1e-6
            pull[i] = -(dyn.gravity(q + e)[i] - dyn.gravity(q - e)[i]) / 2e-6
        bad = Km < min_ratio * pull
        if not bad.any():
            continue
        j = int(np.argmax(np.where(bad, pull / Km, -np.inf)))
        defl = abs(dyn.gravity(q)[j]) / Km[j]
        raise InvalidParameterError(
            f"Joint {robot.joint_names[j]!r}: its spring Km = {Km[j]:.3g} N m/rad is too soft "
            f"for the robot to hold itself up: gravity pulls the link over with "
            f"{pull[j]:.3g} N m/rad at q = {np.array2string(q, precision=2)}, "
            f"{pull[j] / Km[j]:.3g} times the spring, and carrying its weight would wind the "
            f"spring {defl:.3g} rad. Give a stiffer Km, at least {pull[j]:.3g} N m/rad for "
            "this joint (--Km, or [robot] Km).")  # fmt: skip


def design_gains(
    robot: FlexibleJointRobot,
    *,
    reference: Reference | None = None,
    rate: float | None = None,
    parameters: DesignParameters | None = None,
) -> GainDesign:
    """The gains of the rule for ``robot`` along ``reference`` (default: its default one).

    k2 and τ2 are per joint (arrays (n,), from each joint's own ω_j, φ_j, m_j; one number
    where they come out equal); the motor chain k3, τ3, τ4 is the most demanding joint's, and
    k1, k4 and the observer gains (D2 included) are one number for every joint.

    Args:
        robot: The robot (its M(q), J, B, Km, F).
        reference: The reference the design is for; default
            :func:`~fjrobots.reference.joint.default_reference`.
        rate: Control rate [Hz] of a sampled loop (every τ >= 1/rate); ``None``: ideal loop.
        parameters: The scale parameters (default :class:`DesignParameters`).

    Raises:
        InvalidParameterError: the robot cannot hold itself up (:func:`check_holds_itself`),
            or the rate is too slow for any design.
    """
    p = DesignParameters() if parameters is None else parameters
    check_holds_itself(robot, reference)
    s = joint_scales(robot, reference)
    h = 0.0 if rate is None else 1.0 / positive_scalar(rate, "rate")
    if h > 0:
        _check_rate(p, h, reference, robot)
    k1 = p.bandwidth * (1.0 if h == 0 else _SAMPLED_BANDWIDTH)
    floor = max(p.min_filter, h)
    w2 = spring_frequency_squared(s)
    phi = s.friction_rate
    k2, why2 = _velocity_gains(p, phi, w2, floor, h)
    k3, why3k = _motor_gains(p, phi, h)
    lam = p.bandwidth
    budget = p.spring * lam * (k2 / (p.ratio * lam)) / np.where(w2 > 0, w2, np.nan)
    budget = np.where(w2 > 0, budget, np.inf)  # θ3 λ (k2_j / (ρ λ)) / ω_j^2
    tau2 = np.maximum(p.filter / k2, h)
    tau3, why3 = _pick([(budget, "spring"), (_K2_TAU3 / k2, "k2"), (tau2, "tau2")], floor, h, p)
    fric = np.where(phi > 0, p.friction * k2 / (k1 * np.where(phi > 0, phi, 1.0)), np.inf)
    tau4, why4 = _pick([(p.filter / k2, "k2"), (fric, "friction"),
                        (_TAU4_SPRING * budget, "spring")], floor, h, p)  # fmt: skip
    if h > 0:  # the motor chain at the rate: x4f dead-beat, k3 τ4 = k3 h = 1/2
        tau4, why4 = np.full_like(phi, h), ("rate",) * len(phi)
    # The motor chain (k3, τ3, τ4) is one number for every joint, the most demanding joint's:
    # it delivers the torque demand M a_c through the springs with a transfer function H_j
    # per joint, and the links then accelerate by M^-1 diag(H_j) M a_c, which is a_c
    # filtered joint by joint only if every H_j is the same (docs/gain_design.md).
    k3, why3k = _uniform(k3, why3k, s.joint_names, np.argmax)
    tau3, why3 = _uniform(tau3, why3, s.joint_names, np.argmin)
    tau4, why4 = _uniform(tau4, why4, s.joint_names, np.argmin)
    if np.ptp(k2) == 0:  # one number where every joint's is the same
        k2, tau2 = float(k2[0]), float(tau2[0])
    D2 = min(1.0, _OBSERVER["l1"] * float(s.inertia.min()))  # one number: see below
    gains = Gains(**_OBSERVER, D2=D2, k1=k1, k2=k2, k3=k3, k4=12.0 * p.bandwidth,
                  tau2=tau2, tau3=tau3, tau4=tau4, mu=friction_share(phi, h))  # fmt: skip
    limits = {"k2": why2, "k3": why3k, "tau3": why3, "tau4": why4}
    return GainDesign(gains, p, s, None if rate is None else float(rate), limits)


def friction_share(phi, h: float):
    """μ_j, the share of joint j's link friction the law cancels on the estimated velocity:
    1 where the friction is slow against the rate (h φ_j <= ψ_μ, and in the ideal loop, h = 0),
    0 where it is not (the law then cancels F on the commanded velocity x2f only, and the
    rest, F (v - x2f), damps the velocity error); one number where every joint's is 1."""
    mu = np.where(h * np.asarray(phi, float) > _FRICTION_AS_DAMPING, 0.0, 1.0)
    return 1.0 if np.all(mu == 1.0) else mu


def _uniform(values, why, names, pick):
    """One number for every joint: the entry ``pick`` (argmax/argmin) chooses, and, for each
    joint, the term that set it with the joint it came from (``"spring (joint7)"``)."""
    j = int(pick(values))
    term = why[j] if why[j] == "ratio" else f"{why[j]} ({names[j]})"
    return float(values[j]), (term,) * len(names)


def spring_frequency_squared(s: JointScales) -> np.ndarray:
    """ω̄_j^2 = max(ω_j^2, Km_j / m_j) [1/s^2]: the stiffest spring joint j feels, as its own
    mode's frequency or as its spring against the inertia it moves (every joint has the
    second, a joint that owns no mode has no first)."""
    return np.maximum(s.spring_frequency**2, s.Km / s.inertia)


def _velocity_gains(p: DesignParameters, phi, w2, floor: float, h: float):
    """k2_j (n,) and the term that set it: the cascade's ρ λ, the friction-dominated slow mode
    (k2 >= sqrt(σ_F φ_j / 2.2)), or a spring too stiff for τ3 at its floor (k2 raised by the
    factor the floor takes from τ3's accuracy term, at most to 0.2 / floor and c / h); then,
    with ``friction_gain`` κ_F > 0, k2_j >= κ_F φ_j (at most 0.2 / floor in the ideal loop,
    c / h in a sampled one)."""
    k2_0 = p.ratio * p.bandwidth
    friction = np.sqrt(p.friction_decay * phi / _SLOW_FRICTION_MODE)
    cap = max(_K2_TAU3 / floor if h == 0 else min(_K2_TAU3 / floor, p.filter / h), k2_0)
    spring = np.minimum(k2_0 * w2 * floor / (p.spring * p.bandwidth), cap)
    k2 = np.maximum.reduce([np.full_like(phi, k2_0), friction, spring])
    why = ["friction" if f >= k and f > k2_0 else "spring" if k > k2_0 else "ratio"
           for f, k in zip(friction, k2)]  # fmt: skip
    # at most c / h in a sampled loop (τ2 >= h), above the spring's 0.2 / τ_min: k2 τ3 > 0.2
    # then, which the check refuses on some arms and passes on others (hence off by default)
    cap_f = cap if h == 0 else max(p.filter / h, k2_0)
    raised = np.minimum(p.friction_gain * phi, cap_f)
    why = tuple("friction gain" if r > k else w for r, k, w in zip(raised, k2, why))
    return np.maximum(k2, raised), why


def _motor_gains(p: DesignParameters, phi, h: float):
    """k3_j (n,) and the term that set it: the cascade's 2 λ, or, in a sampled loop, the
    motor position loop at the rate, 1/(2h) (forward Euler's range: k3 h <= 1/2)."""
    k3_0 = 2.0 * p.bandwidth
    if h == 0 or 0.5 / h <= k3_0:
        return np.full_like(phi, k3_0), ("ratio",) * len(phi)
    return np.full_like(phi, 0.5 / h), ("rate",) * len(phi)


#: τ3 <= this / k2_j: a slower x3f inside the k2 loop loses stability (k2 = 400 and τ3 = 4 ms
#: fail the check at any ω); it also caps the spring term's raise of k2 at 0.2 / τ_min.
_K2_TAU3 = 0.2

#: τ4 <= this times the spring budget b_j (x4f, one loop further from the link than x3f,
#: gets 20 times x3f's budget). Predicted by the check, ideal loop (steady RMS): z1 2.6e-4
#: rad with the term, 7.9e-4 without; xArm7 2.7e-4 against 3.0e-4.
_TAU4_SPRING = 20.0

#: ψ_μ: a joint whose link friction stops it within this fraction of a period (h φ_j > ψ_μ)
#: has its friction used as damping, not cancelled on the estimated velocity (μ_j = 0).
#: Measured with the sampled check at 1 kHz (docs/gain_design.md): the friction-dominated
#: joints of Z1, xArm7, hextilt, TIAGo and iCub have h φ from 0.17 to 15.
_FRICTION_AS_DAMPING = 0.1

#: k1 = this times λ in a sampled loop: the held torque and the one-period filters leave an
#: error that 1/k1 divides, and k2 = ρ λ is at the rate's cap 0.2 / h at 1 kHz already.
_SAMPLED_BANDWIDTH = 2.0


def _pick(candidates, floor: float, h: float, p: DesignParameters):
    """Per joint the smallest candidate (n,) and its term, raised to the floor (``"floor"``:
    ``min_filter``; ``"rate"``: 1/rate)."""
    values = np.vstack([np.broadcast_to(c, candidates[0][0].shape) for c, _ in candidates])
    k = np.argmin(values, axis=0)
    tau = values[k, np.arange(values.shape[1])]
    why = [candidates[i][1] for i in k]
    low = "rate" if h >= p.min_filter else "floor"
    why = tuple(low if t < floor else w for t, w in zip(tau, why))
    return np.maximum(tau, floor), why


#: A joint with friction rate φ = F/m >> k2 has a slow mode of about -2.2 k2^2 / φ [1/s]
#: (measured with the check: a 2-joint chain at φ = 1e5, 1e6 and the 7-joint chain of issue
#: 10 at φ = 2.25e5, k2 = 200-800; prediction within 10 %).
_SLOW_FRICTION_MODE = 2.2

#: The link loop must be at least this many times faster than the reference it follows.
_MIN_BANDWIDTH_OVER_REFERENCE = 2.0


def _check_rate(p: DesignParameters, h: float, reference, robot) -> None:
    """Refuse a rate at which even the slowest usable link loop's τ2 = c / (ρ k1) < h."""
    ref = default_reference(robot.rigid) if reference is None else reference
    om = np.asarray(getattr(ref, "omega", [1.0]), float)
    w_ref = float(om.max()) if om.size else 1.0
    k1_min = _MIN_BANDWIDTH_OVER_REFERENCE * max(w_ref, 1e-9)
    k1_max = p.filter / (p.ratio * h)
    if k1_max < k1_min:
        need = p.ratio * k1_min / p.filter
        raise InvalidParameterError(
            f"A control rate of {1 / h:g} Hz is too slow for any design: its filters need "
            f"τ >= 1/rate = {h:.3g} s, so k2 <= {p.filter:g}/τ2 and k1 <= {k1_max:.3g} 1/s, "
            f"below the {k1_min:.3g} 1/s a link loop needs to follow the reference "
            f"({w_ref:g} rad/s). Use a rate of at least {need:.3g} Hz.")  # fmt: skip


#: A link friction rate F/m [1/s] above this is taken as a URDF value no joint has: far above
#: any drive's torque bandwidth (a few kHz), the link would stop within 0.2 ms of any push.
IMPLAUSIBLE_FRICTION_RATE = 5e3

#: A link whose inertia is below this fraction of its motor's reflected inertia J is taken as
#: a URDF value no joint has (a gearbox reflects J times N²; the link it drives is heavier).
IMPLAUSIBLE_INERTIA_RATIO = 1e-2


def implausible_values(names, inertia, J, F) -> list[str]:
    """One sentence per joint whose parameters no real joint has, naming the value and the
    option that overrides it: link friction F/m above :data:`IMPLAUSIBLE_FRICTION_RATE`, a
    link inertia m below :data:`IMPLAUSIBLE_INERTIA_RATIO` times J (arrays (n,))."""
    out = []
    for name, m, j, f in zip(names, inertia, J, F):
        if f / m > IMPLAUSIBLE_FRICTION_RATE:
            out.append(f"joint {name!r}: its link friction F = {f:.3g} N m s/rad on a link of "
                       f"{m:.3g} kg m^2 is F/m = {f / m:.3g} 1/s, far above any drive's "
                       f"bandwidth ({IMPLAUSIBLE_FRICTION_RATE:g} 1/s): physically "
                       "implausible (a URDF <dynamics damping>?); give a smaller --F")
        if m < IMPLAUSIBLE_INERTIA_RATIO * j:
            out.append(f"joint {name!r}: its link ({m:.3g} kg m^2) is {j / m:.3g} times "
                       f"lighter than its motor's reflected inertia J = {j:.3g} kg m^2: "
                       "physically implausible (the URDF's <inertial>?); give a smaller --J")
    return out
