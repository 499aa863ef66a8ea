"""The check before the run: the closed loop linearised at points along the reference.

At each of a few times t_i of the reference the loop (plant + observer + DSC, state y of
:class:`~fjrobots.simulation.closed_loop.StateLayout`) is linearised about the state it would
have if it tracked exactly (:func:`tracking_state`): q = q_d, v = q̇_d, the springs carrying
the model's torque, the observer on the true state, the filters on their inputs.

- Ideal (continuous) loop: A = ∂ẏ/∂y, the exact Jacobian of
  :class:`~fjrobots.simulation.fused.FusedClosedLoop`; eigenvalues λ of A.
- Sampled loop at ``rate`` (:class:`~fjrobots.control.realtime.RealTimeDSC`, zero-order
  hold, no delay, its default "semi-implicit" discretisation or "euler"): the one-period map
  (x, w) -> (x+, w+) of plant state x and controller state w, linearised exactly:
  u_k = U_x x_k + U_w w_k, x_{k+1} = Φ x_k + Γ u_k (Φ, Γ by ``expm`` from the plant's
  Jacobians with u held, :func:`plant_jacobian`: the plant's one description,
  :mod:`fjrobots.model.plant`, by the chain rule), w_{k+1} = w_k + h S(q_k) ẇ_k with ẇ_k the
  controller's rates at the sample (the ideal loop's rows of A: u_k is computed from the same
  sample) to first order, S = I for forward Euler and, semi-implicit, I except (M(q) + h F)^-1 M(q)
  on the z2 rows; S's own dependence on the held q adds h ∂(S ẇ)/∂q (central differences)
  to the q columns. Its eigenvalues μ are reported as λ = ln(μ) / h, so both loops read the
  same way (Re λ < 0 decays).

Reported: the slowest eigenvalue's real part max Re λ [1/s] and the least damping ratio
ζ = -Re λ / |λ| over all times, each attributed to the joint whose states carry most of the
mode (participation factors |ψ_k φ_k| of left and right eigenvectors, summed over the 11
states of each joint). A design passes if every Floquet exponent (periodic reference), else
every frozen-time eigenvalue, has Re λ <= -``min_decay`` (frozen: and ζ >= ``min_damping``).

Also reported: each joint's predicted steady tracking error (:func:`forced_error`), the
loop's forced response to the residual of exact tracking (the filters' lag, the held torque),
RMS over the times. A stable loop can track badly (the issue's light-tip arm with F = 2 on its
last joint: margin 5 1/s, 1e-2 rad); ``max_error`` makes the prediction part of passing.
:func:`require_passing` (what ``fjrobots simulate`` runs) refuses on stability only unless
given ``max_error`` (``--max-error``).

Frozen-time eigenvalues are **not a proof**: the loop is time-varying (M(q(t)), C(q, q̇)),
and a loop whose every frozen linearisation is stable can still diverge. Where the reference
is periodic (period P, :func:`~fjrobots.reference.joint.periodicity_of`) the verdict is the
time-varying loop's own: the monodromy Φ over one period (:func:`monodromy`), whose
eigenvalues μ (Floquet multipliers) are reported as exponents ln(μ)/P and must decay at
``min_decay``; the frozen modes stay the screen where the reference is not periodic (and
give the damping, the attribution and the predicted error). Neither says anything about the
start-up transient far from the reference. Both are measured against simulation in
``benchmarks/check_vs_simulation.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.linalg import eig, expm

from fjrobots._validation import positive_scalar
from fjrobots.control.realtime import implicit_friction
from fjrobots.exceptions import CheckFailedError, InvalidParameterError
from fjrobots.model.plant import FlexibleJointRobot
from fjrobots.simulation.fused import FusedClosedLoop, supports_fused
from fjrobots.simulation.plant_rk import plant_maps
from fjrobots.simulation.scenario import Scenario

__all__ = ["DEFAULT_SEGMENTS", "LoopCheck", "ModeReport", "RateSearch", "check_design",
           "forced_error", "lowest_rate", "monodromy", "plant_jacobian", "reference_torque",
           "require_passing", "sampled_map", "tracking_state"]

#: Default decay every mode must have [1/s]: slower than this is a loop that does not settle
#: within a 10 s run (e^-0.5 s^-1 * 10 s = 0.7 % of the start).
DEFAULT_MIN_DECAY = 0.5
#: Default least damping ratio of any mode.
DEFAULT_MIN_DAMPING = 0.02
_BLOCKS = ("q", "v", "qm", "vm", "z1", "z2", "z3", "z4", "x2f", "x3f", "x4f")


@dataclass(frozen=True)
class ModeReport:
    """One eigenvalue of a frozen-time linearisation.

    Attributes:
        t: Time on the reference [s].
        eigenvalue: λ [1/s] (for the sampled loop ln(μ)/h).
        damping: ζ = -Re λ / |λ| (1 for a real negative λ).
        joint: Index of the joint that carries most of the mode.
        joint_name: Its name.
        share: The fraction of the mode's participation on that joint, in (0, 1].
        block: The state block (``"x3f"``, ``"v"``...) with the largest participation.
    """

    t: float
    eigenvalue: complex
    damping: float
    joint: int
    joint_name: str
    share: float
    block: str

    def as_dict(self) -> dict:
        return {"t": self.t, "real": self.eigenvalue.real, "imag": self.eigenvalue.imag,
                "damping": self.damping, "joint": self.joint, "joint_name": self.joint_name,
                "share": self.share, "block": self.block}  # fmt: skip


@dataclass(frozen=True)
class LoopCheck:
    """Result of :func:`check_design`.

    Attributes:
        slowest: The mode with the largest Re λ over all times.
        least_damped: The mode with the smallest ζ over all times.
        min_decay: The decay required [1/s].
        min_damping: The damping ratio required.
        rate: Control rate [Hz] of the sampled loop checked, or ``None`` (ideal loop).
        times: The reference times linearised at [s].
        per_joint_decay: For each joint, the largest Re λ of the modes attributed to it [1/s]
            (-inf for a joint no mode is attributed to).
        friction_rate: Each joint's link friction rate F/m [1/s] (m its effective inertia).
        discretisation: How the sampled controller was taken to advance its state
            (``"semi-implicit"`` or ``"euler"``), or ``None`` (ideal loop).
        predicted_error: Each joint's predicted steady tracking error, RMS over the times
            [rad or m]: the loop's forced response to the residual of exact tracking
            (:func:`forced_error`); empty if not computed.
        max_error: The predicted RMS error a design may have [rad or m], or ``None`` (not
            part of :attr:`passed`).
        names: The joint names (for the reason).
        floquet: The slowest Floquet exponent (t: the period's start) where the reference
            is periodic, else ``None``.
        period: The reference's period [s], or ``None``.
        notes: Physically implausible parameters of the robot, one sentence each with the
            option that overrides them (:func:`~fjrobots.control.design.implausible_values`),
            added to a failing design's reason.
    """

    slowest: ModeReport
    least_damped: ModeReport
    min_decay: float
    min_damping: float
    rate: float | None
    times: tuple[float, ...]
    per_joint_decay: tuple[float, ...]
    friction_rate: tuple[float, ...] = ()
    discretisation: str | None = None
    predicted_error: tuple[float, ...] = ()
    max_error: float | None = None
    names: tuple[str, ...] = ()
    floquet: ModeReport | None = None
    period: float | None = None
    notes: tuple[str, ...] = ()

    @property
    def margin(self) -> float:
        """How fast the slowest mode decays [1/s] (< 0: it grows): -max Re of the Floquet
        exponents where the reference is periodic (:attr:`floquet`), else of the frozen-time
        eigenvalues."""
        return -(self.floquet or self.slowest).eigenvalue.real

    @property
    def frozen_margin(self) -> float:
        """-max Re λ of the frozen-time eigenvalues [1/s] (the screen)."""
        return -self.slowest.eigenvalue.real

    @property
    def predicted_rms(self) -> float:
        """The largest joint's predicted steady RMS error [rad or m] (nan if not computed)."""
        return max(self.predicted_error) if self.predicted_error else float("nan")

    @property
    def accurate(self) -> bool:
        """No joint's predicted RMS error above :attr:`max_error` (True if no bound)."""
        return self.max_error is None or not self.predicted_rms > self.max_error

    @property
    def passed(self) -> bool:
        """Every mode decays at ``min_decay`` (the Floquet exponents where the reference is
        periodic, which judge the time-varying loop itself; else every frozen mode, also
        damped at ``min_damping``), and the predicted error is within ``max_error``."""
        damped = self.floquet is not None or self.least_damped.damping >= self.min_damping
        return bool(self.margin >= self.min_decay and damped and self.accurate)

    def reason(self) -> str:
        """One sentence: why the design fails (or ``""``), naming the joint and the fix, and
        the robot's implausible values (:attr:`notes`)."""
        why = self._reason()
        return f"{why}; {'; '.join(self.notes)}" if why and self.notes else why

    def _reason(self) -> str:
        if self.margin < self.min_decay:
            m = self.floquet or self.slowest
            grow = "grows" if m.eigenvalue.real > 0 else "decays too slowly"
            at = (f"a Floquet exponent over one period ({self.period:.3g} s) of the reference"
                  if self.floquet else f"t = {m.t:.3g} s")
            return (f"the linearised loop{self._where()} has a mode that {grow} "
                    f"(Re λ = {m.eigenvalue.real:.3g} 1/s, {at}, need <= "
                    f"{-self.min_decay:.3g}), carried by joint {m.joint_name!r} "
                    f"({100 * m.share:.0f} %, mostly its {m.block}); "
                    f"{self._advice(m)}")  # fmt: skip
        if self.floquet is None and self.least_damped.damping < self.min_damping:
            m = self.least_damped
            return (f"the linearised loop{self._where()} has a mode with damping ratio "
                    f"{m.damping:.3g} < {self.min_damping:.3g} (λ = {m.eigenvalue:.3g} at "
                    f"t = {m.t:.3g} s) on joint {m.joint_name!r} (mostly its {m.block}); "
                    f"{self._advice(m)}")  # fmt: skip
        if not self.accurate:
            j = int(np.argmax(self.predicted_error))
            return (f"the loop{self._where()} is stable but its predicted steady tracking "
                    f"error is {self.predicted_rms:.3g} RMS on joint "
                    f"{self.names[j] if self.names else j!r} (allowed {self.max_error:.3g}): "
                    "the filters' lag against this joint's spring and friction; shorten its "
                    "τ3/τ4, raise its k2 or the rate (fjrobots tune searches this)")
        return ""

    def _advice(self, m: ModeReport) -> str:
        phi = self.friction_rate[m.joint] if self.friction_rate else 0.0
        if self.discretisation == "euler" and phi > self.rate:
            return (f"its link friction F/m = {phi:.3g} 1/s is too fast for the forward-Euler "
                    f"observer and filters at {self.rate:g} Hz (they need F/m well below "
                    f"2 x rate): raise the rate to >= {phi:.3g} Hz, or check the URDF's "
                    "<dynamics damping> / give a smaller --F (or use the default "
                    "'semi-implicit' discretisation)")
        if phi > 0 and m.block in ("x3f", "x4f", "vm", "qm") and phi > 100.0:
            return (f"its link friction F/m = {phi:.3g} 1/s needs a faster motor loop than "
                    "this design has: shorten τ4, raise k2 (fjrobots tune), or check F")
        return _advice(m.block)

    def _where(self) -> str:
        return "" if self.rate is None else (f" sampled at {self.rate:g} Hz "
                                             f"({self.discretisation})")

    def as_dict(self) -> dict:
        return {"passed": self.passed, "margin": self.margin, "min_decay": self.min_decay,
                "min_damping": self.min_damping, "rate": self.rate, "times": list(self.times),
                "slowest": self.slowest.as_dict(), "least_damped": self.least_damped.as_dict(),
                "per_joint_decay": list(self.per_joint_decay),
                "friction_rate": list(self.friction_rate), "reason": self.reason(),
                "discretisation": self.discretisation,
                "predicted_error": list(self.predicted_error),
                "predicted_rms": self.predicted_rms, "max_error": self.max_error,
                "frozen_margin": self.frozen_margin, "period": self.period,
                "notes": list(self.notes),
                "floquet": None if self.floquet is None else self.floquet.as_dict()}  # fmt: skip


def _advice(block: str) -> str:
    if block in ("x2f", "x3f", "x4f"):
        return (f"shorten the filter τ{block[1]} (or raise --rate), or lower the gains it feeds "
                "(fjrobots tune searches this)")
    if block in ("z1", "z2", "z3", "z4"):
        return "change the observer gains (l1, l2, D1..D4)"
    if block in ("qm", "vm"):
        return "the motor loop is too slow for this joint: raise k3/k4, or give a stiffer Km"
    return "the link loop is too slow or too fast for this joint's spring: lower k1/k2 or raise Km"


def tracking_state(scenario: Scenario, t: float, *, dt: float = 1e-4) -> np.ndarray:
    """The closed-loop state y (11n,) of exact tracking at time t.

    q = q_d, v = q̇_d; the springs carry the nominal torque, Km (qm - q) = M q̈_d + C q̇_d +
    G + F q̇_d (the plant's :meth:`~fjrobots.model.plant.FlexibleJointRobot.motor_position`;
    q̈_d and vm = q̇m by central differences over ``dt``); the observer on the
    true state; the filters on what they filter at exact tracking (x2f = q̇_d, x3f = qm,
    x4f = vm).
    """
    robot = scenario.robot
    dyn = robot.create_dynamics()

    def qm_at(s: float):
        r = scenario.reference.sample(s)
        r2 = scenario.reference.sample(s + dt)
        r0 = scenario.reference.sample(s - dt)
        qdd = (np.asarray(r2.v) - np.asarray(r0.v)) / (2 * dt)
        q, v = np.asarray(r.q, float), np.asarray(r.v, float)
        return q, v, robot.motor_position(dyn, q, v, qdd)

    q, v, qm = qm_at(t)
    vm = (qm_at(t + dt)[2] - qm_at(t - dt)[2]) / (2 * dt)
    return np.concatenate([q, v, qm, vm, q, v, qm, vm, v, qm, vm])


def reference_torque(scenario: Scenario, times, *, dt: float = 1e-4) -> np.ndarray:
    """The motor torque exact tracking needs at ``times`` (k, n): u = J q̈m + B q̇m +
    Km (qm - q) along :func:`tracking_state` (q̈m by central differences over ``dt``), what
    any controller must command to follow the reference on the nominal plant."""
    r = scenario.robot
    out = []
    for t in np.atleast_1d(np.asarray(times, float)):
        y = tracking_state(scenario, t)
        n = r.n
        q, qm, vm = y[:n], y[2 * n : 3 * n], y[3 * n : 4 * n]
        am = (tracking_state(scenario, t + dt)[3 * n : 4 * n]
              - tracking_state(scenario, t - dt)[3 * n : 4 * n]) / (2 * dt)  # fmt: skip
        out.append(r.J * am + r.B * vm + r.Km * (qm - q))
    return np.array(out)


def _participation(A: np.ndarray, n: int):
    """Eigenvalues w and participation P (11n, k) normalised per mode."""
    w, vl, vr = eig(A, left=True, right=True)
    P = np.abs(vl.conj() * vr)
    P /= np.maximum(P.sum(axis=0, keepdims=True), 1e-300)
    return w, P


#: The discretisations of RealTimeDSC the sampled check linearises.
#: The discretisations the check linearises.
LINEARISED = ("semi-implicit", "euler")


def plant_jacobian(plant: FlexibleJointRobot, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The plant's Jacobians at x = [q, v, qm, vm] with its torque held: ∂ẋ/∂x (4n, 4n) and
    ∂ẋ/∂u (4n, n) (neither depends on u: the plant is affine in it).

    From the one description's affine maps (:func:`~fjrobots.simulation.plant_rk.plant_maps`:
    the link torque τ and the rates over [x, u, a]) and Pinocchio's analytic derivatives of the
    link acceleration a = aba(q, v, τ), by the chain rule: da = ∂a/∂q dq + ∂a/∂v dv + M^-1 dτ.
    Needs a Pinocchio model.
    """
    layout, tau, rates = plant_maps(plant)
    n = plant.n
    x = np.asarray(x, dtype=float)
    model = plant.rigid.model
    data = model.createData()  # alive while its derivatives are read
    da_dq, da_dv, m_inv = pin.computeABADerivatives(model, data, x[:n], x[n : 2 * n],
                                                    tau[:, : 4 * n] @ x)  # fmt: skip
    m_inv = np.triu(m_inv) + np.triu(m_inv, 1).T  # Pinocchio fills its upper triangle only
    da = da_dq @ layout.var("q") + da_dv @ layout.var("v") + m_inv @ tau  # ∂a over the columns
    a = layout.index("a") * n
    jac = rates + rates[:, a : a + n] @ da
    return jac[:, : 4 * n], jac[:, 4 * n : 5 * n]


def _held_torque_step(plant: FlexibleJointRobot, x: np.ndarray, h: float):
    """Φ, Γ of the plant's linearisation at x over h with the torque held: x+ = Φ x + Γ u."""
    A, B = plant_jacobian(plant, x)
    m, n = B.shape
    aug = np.zeros((m + n, m + n))
    aug[:m, :m], aug[:m, m:] = A, B
    E = expm(aug * h)
    return E[:m, :m], E[:m, m:]


def _sampled_matrix(fused: FusedClosedLoop, t: float, y: np.ndarray, h: float, plant, nominal,
                    discretisation: str = "semi-implicit"):
    """The linearised one-period map of the sampled loop, the controller advanced by
    ``discretisation`` ("semi-implicit" or "euler"; see the module doc)."""
    n = fused.n
    x, w = slice(0, 4 * n), slice(4 * n, 11 * n)
    Phi, Gam = _held_torque_step(plant, y[x], h)
    Uy = _torque_jacobian(fused, t, y)
    Ux, Uw = Uy[:, x], Uy[:, w]
    top = np.hstack([Phi + Gam @ Ux, Gam @ Uw])
    rates = fused.jac(t, y)[w]  # ∂ẇ/∂(x, w), u_k computed from the same sample
    step = np.eye(7 * n)  # w+ - w = h S(q) ẇ: S = I (euler) or I but (M + hF)^-1 M on z2
    friction = implicit_friction(nominal, discretisation)  # None: forward Euler
    if friction is not None:
        q = y[:n]
        step[n : 2 * n, n : 2 * n] = friction.step(q, h, np.eye(n))
        z2_rate = fused(t, y)[5 * n : 6 * n]
        dq = np.empty((n, n))  # ∂(S z2_rate)/∂q, S's own dependence on the held q
        for i in range(n):
            s = 1e-6 * max(1.0, abs(q[i]))
            qp, qm = q.copy(), q.copy()
            qp[i] += s
            qm[i] -= s
            dq[:, i] = (friction.step(qp, h, z2_rate) - friction.step(qm, h, z2_rate)) / (2 * s)
        rates = step @ rates
        rates[n : 2 * n, :n] += dq
    bottom = np.eye(7 * n, 11 * n, 4 * n) + h * rates
    return np.vstack([top, bottom])


def _residual(fused: FusedClosedLoop, scenario: Scenario, t: float, h: float | None,
              plant_jac: np.ndarray | None, friction) -> np.ndarray:
    """How far the loop is from exact tracking at t, as a rate [state units/s] (11n,).

    Ideal loop: r = f(t, y*) - ẏ*(t). Sampled loop: (F_h(y*(t)) - y*(t + h)) / h, F_h the
    one-period map: the controller's step w + h S ẇ (S as in :func:`_sampled_matrix`) and the
    plant with the torque held, by the exponential-Euler step x + h φ1(h A_xx) ẋ (A_xx the
    held-torque plant Jacobian ``plant_jac``: exact for the plant's local linear model)."""
    n = fused.n
    y = tracking_state(scenario, t)
    ydot = fused(t, y)
    if h is None:
        dt = 1e-4
        return ydot - (tracking_state(scenario, t + dt)
                       - tracking_state(scenario, t - dt)) / (2 * dt)
    nx = 4 * n
    aug = np.zeros((nx + 1, nx + 1))
    aug[:nx, :nx] = plant_jac * h
    aug[:nx, nx] = ydot[:nx] * h
    x_next = y[:nx] + expm(aug)[:nx, nx]
    dw = h * ydot[nx:]
    if friction is not None:
        dw[n : 2 * n] = friction.step(y[:n], h, dw[n : 2 * n])
    step = np.concatenate([x_next, y[nx:] + dw])
    return (step - tracking_state(scenario, t + h)) / h


def forced_error(scenario: Scenario, t: float, *, rate: float | None = None,
                 discretisation: str = "semi-implicit") -> np.ndarray:
    """The loop's predicted deviation from exact tracking at t [state units] (11n,).

    The loop is linearised about exact tracking y*(t) (:func:`tracking_state`), which it
    does not follow exactly: the filters lag (x2f, x3f, x4f on their inputs is not their
    solution), and a sampled controller holds its torque and steps its state. That residual
    r(t) drives δy, δẏ = A δy + r (ideal; δy_{k+1} = A_d δy_k + h r sampled). With the loop
    faster than the reference (every |λ| above the reference's frequency), δy follows r
    quasi-statically: δy = G^-1 r - G^-2 ṙ to first order in d/dt, G = -A (ideal) or
    (I - A_d)/h (sampled), ṙ by central differences over 1 ms. Its first n entries are the
    tracking errors q - q_d. How well it predicts the simulation: ``benchmarks/README.md``,
    ``check_vs_simulation.py``.
    """
    h = None if rate is None else 1.0 / positive_scalar(rate, "rate")
    fused = _fused(scenario, discretisation)
    y = tracking_state(scenario, float(t))
    G, plant_jac, friction = _forced_operator(fused, scenario, float(t), y, h, discretisation)
    return _forced(fused, scenario, float(t), G, h, plant_jac, friction)


def _forced_operator(fused, scenario, t, y, h, discretisation, A_d=None):
    if h is None:
        return -fused.jac(t, y), None, None
    plant_jac = plant_jacobian(scenario.robot, y[: 4 * fused.n])[0]
    if A_d is None:
        A_d = _sampled_matrix(fused, t, y, h, scenario.robot, scenario.nominal, discretisation)
    friction = implicit_friction(scenario.nominal, discretisation)
    return (np.eye(11 * fused.n) - A_d) / h, plant_jac, friction


def _forced(fused, scenario, t, G, h, plant_jac, friction, dd: float = 1e-3) -> np.ndarray:
    r = _residual(fused, scenario, t, h, plant_jac, friction)
    rdot = (_residual(fused, scenario, t + dd, h, plant_jac, friction)
            - _residual(fused, scenario, t - dd, h, plant_jac, friction)) / (2 * dd)
    x0 = np.linalg.solve(G, r)
    return x0 - np.linalg.solve(G, np.linalg.solve(G, rdot))


def _torque_jacobian(fused: FusedClosedLoop, t: float, y: np.ndarray) -> np.ndarray:
    """∂u/∂y (n, 11n) by central differences (u is smooth; a check needs ~1e-6 relative)."""
    n = fused.n
    out = np.empty((n, y.size))
    for i in range(y.size):
        s = 1e-6 * max(1.0, abs(y[i]))
        yp, ym = y.copy(), y.copy()
        yp[i] += s
        ym[i] -= s
        out[:, i] = (fused.torque(t, yp) - fused.torque(t, ym)) / (2 * s)
    return out


def check_design(
    scenario: Scenario,
    *,
    rate: float | None = None,
    points: int = 8,
    min_decay: float = DEFAULT_MIN_DECAY,
    min_damping: float = DEFAULT_MIN_DAMPING,
    period: float | None = None,
    discretisation: str = "semi-implicit",
    max_error: float | None = None,
    predict: bool = True,
    periodic: bool = True,
) -> LoopCheck:
    """Linearise the scenario's closed loop at ``points`` times along its reference.

    Args:
        scenario: Plant, nominal model, gains and reference (Pinocchio models).
        rate: Control rate [Hz] for the sampled loop; ``None``: the ideal continuous loop.
        points: Number of times, spread evenly over one period of the reference (or over
            [0, t_final] if it has none).
        min_decay: Required decay of the slowest mode [1/s], >= 0.
        min_damping: Required least damping ratio, in [0, 1).
        period: Time span sampled [s]; default 2π/min ω of a sinusoid, else t_final.
        discretisation: How the sampled controller advances its state (``rate`` only):
            ``"semi-implicit"`` (the default of :class:`~fjrobots.control.realtime.RealTimeDSC`)
            or ``"euler"``.
        max_error: A bound on the predicted steady RMS tracking error of every joint [rad
            or m] (:func:`forced_error`, RMS over the times) for the design to pass;
            ``None`` (default): reported, not required.
        predict: Compute the predicted error (False: skip it, and ``max_error`` with it).
        periodic: Where the reference is periodic, judge stability by the Floquet exponents
            of the loop linearised along it over one period (:func:`monodromy`); False, or a
            reference that is not periodic: by the frozen-time eigenvalues.

    Raises:
        InvalidParameterError: the models are not Pinocchio models, or a bad option.
    """
    _check_bounds(min_decay, min_damping, points)
    h = None if rate is None else 1.0 / positive_scalar(rate, "rate")
    fused = _fused(scenario, discretisation)
    span = _span(scenario) if period is None else positive_scalar(period, "period")
    times = tuple(float(x) for x in np.linspace(0.0, span, int(points), endpoint=False))
    if max_error is not None:
        max_error = positive_scalar(max_error, "max_error")
    names, modes, errors = tuple(scenario.robot.joint_names), [], []
    with _one_blas_thread():
        for t in times:
            y = tracking_state(scenario, t)
            A, lam, P = _linearised(fused, scenario, t, y, h, discretisation)
            modes.extend(_modes(t, lam, P, fused.n, names))
            if predict and np.all(lam.real < 0):  # a growing mode has no steady error
                errors.append(_steady_error(fused, scenario, t, y, h, discretisation, A))
        floquet = (_floquet(fused, scenario, h, discretisation,
                            max(m.eigenvalue.real for m in modes)) if periodic else (None, None))
    predicted = () if not predict else (
        tuple(float(x) for x in np.sqrt(np.mean(np.square(errors), axis=0)))
        if len(errors) == len(times) else (float("inf"),) * fused.n)  # fmt: skip
    return _loop_check(scenario, modes, times, predicted, min_decay=min_decay,
                       min_damping=min_damping, rate=rate, discretisation=discretisation,
                       max_error=max_error if predict else None, floquet=floquet)  # fmt: skip


def _one_blas_thread():
    """A context in which BLAS runs on one thread: the check's dense algebra (eigenvalues,
    products of (11n, 11n) matrices) on a BLAS that starts a thread per core slows down many
    times over when other work holds the cores (a sweep's workers, a second run), as its threads
    wait on each other (benchmarks/README.md, "The check on one BLAS thread")."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _check_bounds(min_decay: float, min_damping: float, points: int) -> None:
    positive_scalar(min_decay, "min_decay", allow_zero=True)
    if not 0.0 <= min_damping < 1.0:
        raise InvalidParameterError(f"min_damping is {min_damping}; it must be in [0, 1).")
    if int(points) != points or points < 1:
        raise InvalidParameterError(f"points is {points!r}; give an integer >= 1.")


def _linearised(fused: FusedClosedLoop, scenario: Scenario, t: float, y: np.ndarray,
                h: float | None, discretisation: str):
    """The loop's linearisation at (t, y): (A, λ, participation); A = ∂ẏ/∂y for the ideal
    loop (h None), else the one-period map, its eigenvalues μ read as λ = ln(μ) / h."""
    if h is None:
        A = fused.jac(t, y)
        lam, P = _participation(A, fused.n)
        return A, lam, P
    A = _sampled_matrix(fused, t, y, h, scenario.robot, scenario.nominal, discretisation)
    mu, P = _participation(A, fused.n)
    return A, np.log(np.where(mu == 0, 1e-300, mu).astype(complex)) / h, P


def _steady_error(fused: FusedClosedLoop, scenario: Scenario, t: float, y: np.ndarray,
                  h: float | None, discretisation: str, A: np.ndarray) -> np.ndarray:
    """The predicted tracking error at t (n,) (:func:`forced_error`), the linearisation A
    given."""
    G, pj, fr = ((-A, None, None) if h is None else
                 _forced_operator(fused, scenario, t, y, h, discretisation, A_d=A))  # fmt: skip
    return _forced(fused, scenario, t, G, h, pj, fr)[: fused.n]


def _loop_check(scenario: Scenario, modes: list[ModeReport], times: tuple[float, ...],
                predicted: tuple[float, ...], *, min_decay: float, min_damping: float,
                rate: float | None, discretisation: str, max_error: float | None,
                floquet=(None, None)) -> LoopCheck:  # fmt: skip
    """The modes of every time summed up: the slowest, the least damped, each joint's; with
    the slowest Floquet exponent and the period, ``floquet`` (:func:`_floquet`)."""
    names = tuple(scenario.robot.joint_names)
    slowest = max(modes, key=lambda m: m.eigenvalue.real)
    least = min(modes, key=lambda m: m.damping)
    per_joint = [max((m.eigenvalue.real for m in modes if m.joint == j), default=-np.inf)
                 for j in range(len(names))]  # fmt: skip
    from fjrobots.control.design import implausible_values

    m = _effective_inertias(scenario)
    r = scenario.robot
    phi = tuple(float(x) for x in np.asarray(r.F, float) / m)
    notes = tuple(implausible_values(names, m, np.asarray(r.J, float), np.asarray(r.F, float)))
    return LoopCheck(slowest, least, float(min_decay), float(min_damping),
                     None if rate is None else float(rate), times, tuple(per_joint), phi,
                     None if rate is None else discretisation, predicted, max_error,
                     names, *floquet, notes)  # fmt: skip


#: Segments of one period over which :func:`monodromy` freezes the linearisation.
DEFAULT_SEGMENTS = 32


def monodromy(scenario: Scenario, *, rate: float | None = None,
              segments: int = DEFAULT_SEGMENTS,
              discretisation: str = "semi-implicit") -> tuple[np.ndarray, float, float]:
    """The loop linearised along the reference over one period P: (Φ (11n, 11n), P, t0).

    Φ maps a deviation δy from exact tracking (:func:`tracking_state`) at t0 to the one it
    becomes at t0 + P: the monodromy matrix of the time-varying linearisation, whose
    eigenvalues μ (the Floquet multipliers) say whether the loop along the periodic reference
    is stable (|μ| < 1), unlike frozen-time eigenvalues. The linearisation is frozen over
    each of ``segments`` equal parts of the period at its midpoint: ideal loop, Φ = Π
    expm(A(t_k) P / segments) (A the fused loop's exact Jacobian, second order in the
    segment); sampled loop at ``rate``, Φ = Π A_d(t_k)^m_k, A_d the one-period map
    (:func:`sampled_map`) and the m_k periods of each segment summing to round(P · rate).

    Raises:
        InvalidParameterError: the reference is not periodic, or a bad option.
    """
    from fjrobots.reference.joint import periodicity_of

    per = periodicity_of(scenario.reference)
    if per is None:
        raise InvalidParameterError("the reference does not repeat itself: the monodromy "
                                    "needs a periodic one (the check screens others at "
                                    "frozen times).")  # fmt: skip
    if int(segments) != segments or segments < 1:
        raise InvalidParameterError(f"segments is {segments!r}; give an integer >= 1.")
    h = None if rate is None else 1.0 / positive_scalar(rate, "rate")
    fused = _fused(scenario, discretisation)
    with _one_blas_thread():
        Phi, scale = _monodromy(fused, scenario, per, h, int(segments), discretisation)
    with np.errstate(over="ignore"):
        return Phi * np.exp(scale), per[0], per[1]


def _monodromy(fused, scenario, per, h, segments: int, discretisation: str):
    """(Φ / e^s, s): the monodromy with its growth factored out as it is multiplied (a
    growing loop's would overflow); non-finite where a segment's own map overflows."""
    P, t0 = per
    if h is None:
        counts = np.full(segments, P / segments)
    else:
        counts = np.diff(np.round(np.linspace(0.0, round(P / h), segments + 1))).astype(int)
    Phi, scale = np.eye(11 * fused.n), 0.0
    t = t0
    for c in counts:
        span = c if h is None else c * h
        tm = t + span / 2
        y = tracking_state(scenario, tm)
        if h is None:
            step = _expm(fused.jac(tm, y) * span)
        else:
            step = _power(_sampled_matrix(fused, tm, y, h, scenario.robot, scenario.nominal,
                                          discretisation), int(c))  # fmt: skip
        Phi = _flushed(step @ Phi)
        norm = np.linalg.norm(Phi)
        if not (np.isfinite(norm) and norm > 0):
            return Phi, scale
        Phi, scale = Phi / norm, scale + float(np.log(norm))
        t += span
    return Phi, scale


def _flushed(E: np.ndarray) -> np.ndarray:
    """E with entries below 1e-200 of its largest set to 0: the fast modes' decay would
    otherwise fill the products with subnormal numbers, whose arithmetic is ~100 times slower,
    for entries that weigh nothing (in place)."""
    E[np.abs(E) < 1e-200 * np.abs(E).max()] = 0.0
    return E


def _expm(A: np.ndarray) -> np.ndarray:
    """e^A by scaling and squaring: scipy's expm of A / 2^k, ||A / 2^k||_1 <= 4 (inside its
    Padé 13's range, so it does not scale again), squared k times. Entries below 1e-40 of the
    largest are dropped before, each product :func:`_flushed` after: on the loop's stiff
    Jacobians (||A||_1 up to 1e12) they would fill the powers with subnormal numbers, whose
    arithmetic is ~100 times slower (scipy's expm of A itself: 7 ms for 33 states)."""
    k = max(0, int(np.ceil(np.log2(max(np.linalg.norm(A, 1), 1e-300) / 4.0))))
    B = A / 2.0**k
    B[np.abs(B) < 1e-40 * np.abs(B).max()] = 0.0
    return _power(expm(B), 2**k)


def _power(E: np.ndarray, m: int) -> np.ndarray:
    """E^m by repeated squaring, each product :func:`_flushed`."""
    out = np.eye(len(E))
    while m:
        if m & 1:
            out = _flushed(out @ E)
        m >>= 1
        if m:
            E = _flushed(E @ E)
    return out


def _floquet(fused, scenario, h, discretisation, frozen_growth: float):
    """The slowest Floquet exponent ln(μ)/P as a mode (t: the period's start) and P, or
    (None, None) where the reference is not periodic, or a frozen mode grows by more than
    e within a segment (``frozen_growth`` [1/s], the largest frozen Re λ: the segments do not
    resolve it, and the frozen screen, which refuses it, judges that loop)."""
    from fjrobots.reference.joint import periodicity_of

    per = periodicity_of(scenario.reference)
    if per is None or frozen_growth * per[0] / DEFAULT_SEGMENTS > 1.0:
        return None, None
    Phi, scale = _monodromy(fused, scenario, per, h, DEFAULT_SEGMENTS, discretisation)
    if not np.all(np.isfinite(Phi)):
        return None, None
    mu, P = _participation(Phi, fused.n)
    lam = (np.log(np.where(mu == 0, 1e-300, mu).astype(complex)) + scale) / per[0]
    modes = _modes(per[1], lam, P, fused.n, tuple(scenario.robot.joint_names))
    return max(modes, key=lambda m: m.eigenvalue.real), per[0]


def _fused(scenario: Scenario, discretisation: str) -> FusedClosedLoop:
    from fjrobots.simulation.ideal import build_closed_loop

    if discretisation not in LINEARISED:
        raise InvalidParameterError(f"the check linearises the 'semi-implicit' and 'euler' "
                                    f"discretisations, not {discretisation!r}.")  # fmt: skip
    loop = build_closed_loop(scenario)
    if not supports_fused(loop):
        raise InvalidParameterError("The linearised check needs Pinocchio models (backend "
                                    "'pinocchio') without mimic joints, whose derivatives "
                                    "Pinocchio does not compute.")  # fmt: skip
    return FusedClosedLoop(loop)


def sampled_map(scenario: Scenario, t: float, y: np.ndarray, *, rate: float,
                discretisation: str = "semi-implicit") -> np.ndarray:
    """The linearised one-period map of the sampled loop at (t, y) (module doc), (11n, 11n).

    Args:
        scenario: Plant, nominal model, gains and reference (Pinocchio models).
        t: Sample time [s].
        y: Closed-loop state [q, v, qm, vm, z1..z4, x2f, x3f, x4f] (11n,), e.g.
            :func:`tracking_state`.
        rate: Control rate [Hz].
        discretisation: ``"semi-implicit"`` or ``"euler"`` (as :func:`check_design`).

    Returns:
        ∂(x_{k+1}, w_{k+1}) / ∂(x_k, w_k): the plant state x = [q, v, qm, vm] and the
        controller state w = [z, xf] one period on, as RealTimeDSC and a zero-order hold
        advance them.
    """
    fused = _fused(scenario, discretisation)
    y = np.asarray(y, dtype=float)
    if y.shape != (11 * fused.n,):
        raise InvalidParameterError(f"y has shape {y.shape}; it must be (11n,) = "
                                    f"({11 * fused.n},).")  # fmt: skip
    h = 1.0 / positive_scalar(rate, "rate")
    return _sampled_matrix(fused, float(t), y, h, scenario.robot, scenario.nominal,
                           discretisation)  # fmt: skip


def _effective_inertias(scenario: Scenario) -> np.ndarray:
    dyn = scenario.robot.create_dynamics()
    q = np.asarray(scenario.reference.sample(0.0).q, float)
    return 1.0 / np.diag(np.linalg.inv(dyn.mass_matrix(q)))


def _span(scenario: Scenario) -> float:
    omega = getattr(scenario.reference, "omega", None)
    if omega is not None:
        om = np.asarray(omega, float)
        om = om[om > 0]
        if om.size:
            return float(2 * np.pi / om.min())
    return float(scenario.t_final)


def _modes(t, lam, P, n, names) -> list[ModeReport]:
    out = []
    nb = len(_BLOCKS)
    for k in range(lam.size):
        lk = complex(lam[k])
        by_joint = P[:, k].reshape(nb, n)
        shares = by_joint.sum(axis=0)
        j = int(np.argmax(shares))
        block = _BLOCKS[int(np.argmax(by_joint[:, j]))]
        mag = abs(lk)
        zeta = 1.0 if mag == 0 else float(np.clip(-lk.real / mag, -1.0, 1.0))
        out.append(ModeReport(t, lk, zeta, j, names[j], float(shares[j]), block))
    return out


def require_passing(scenario: Scenario, *, rate: float | None = None,
                    discretisation: str = "semi-implicit",
                    max_error: float | None = None,
                    predict: bool | None = None) -> LoopCheck | None:
    """Run :func:`check_design` (``rate``, ``discretisation``) and raise if the design fails.

    ``max_error`` [rad or m]: also refuse a predicted steady RMS error above it on some joint
    (default ``None``: stability only). ``predict``: compute the predicted error (default:
    only where ``max_error`` needs it), e.g. to report it without refusing on it.

    Returns the check, or ``None`` where it cannot run (models that are not Pinocchio's).

    Raises:
        InvalidParameterError: one sentence naming the joint, the mode (or the predicted
            error) and what to change.
    """
    from fjrobots.simulation.ideal import build_closed_loop

    if not supports_fused(build_closed_loop(scenario)):
        return None
    check = check_design(scenario, rate=rate, discretisation=discretisation,
                         max_error=max_error,
                         predict=max_error is not None if predict is None else predict)  # fmt: skip
    if not check.passed:
        raise CheckFailedError(f"the gains fail the pre-run check: {check.reason()}. "
                                    "Run anyway with --force.")  # fmt: skip
    return check


@dataclass(frozen=True)
class RateSearch:
    """Result of :func:`lowest_rate`.

    Attributes:
        rate: The lowest control rate found [Hz] at which the design for it passes its check
            with the accuracy asked for (two significant figures, rounded up), or ``None``
            (none up to ``highest``).
        accuracy: The predicted steady RMS error asked for [rad or m].
        tried: (rate, passed, predicted RMS or nan where refused before predicting) per check.
        reason: Why the design fails at the highest rate tried ("" when a rate was found).
    """

    rate: float | None
    accuracy: float
    tried: tuple[tuple[float, bool, float], ...]
    reason: str = ""


def lowest_rate(scenario: Scenario, *, accuracy: float = 1e-3, lowest: float = 20.0,
                highest: float = 64000.0, relative: float = 0.05) -> RateSearch:
    """The lowest control rate at which the design rule for that rate passes the pre-run
    check with a predicted steady RMS error below ``accuracy``: a bisection in log(rate),
    taking the check's verdict as monotonic in the rate.

    The scenario's gains are designed again at each rate (its :class:`GainRule`, or the
    default one); from 1 kHz it doubles up to ``highest`` until a rate passes, then halves
    down to ``lowest`` until one fails, and bisects between the two to within ``relative``;
    the rate returned is the lowest passing one rounded up to two significant figures (a rate
    that divides the usual horizons).

    Raises:
        InvalidParameterError: a bad bound, or a rate at which the rule cannot design at all
            is taken as failing (its message kept as the reason).
    """
    from fjrobots.simulation.scenario import GainRule

    accuracy = positive_scalar(accuracy, "accuracy")
    rule = scenario.rule or GainRule()
    tried: list[tuple[float, bool, float]] = []
    why = {}

    def ok(rate: float) -> bool:
        try:
            sc = scenario.replace(gains=rule.design(scenario.nominal, scenario.reference, rate))
            c = check_design(sc, rate=rate, max_error=accuracy)
        except InvalidParameterError as e:
            tried.append((rate, False, float("nan")))
            why[rate] = str(e)
            return False
        tried.append((rate, c.passed, c.predicted_rms))
        why[rate] = c.reason()
        return c.passed

    hi = 1000.0
    while not ok(hi):
        if hi >= highest:
            return RateSearch(None, accuracy, tuple(tried), why[hi])
        hi = min(2.0 * hi, highest)
    lo = hi / 2.0
    while lo >= lowest and ok(lo):
        hi, lo = lo, lo / 2.0
    while hi / lo > 1.0 + relative and lo >= lowest:
        mid = float(np.sqrt(hi * lo))
        hi, lo = (mid, lo) if ok(mid) else (hi, mid)
    up = 10.0 ** (np.floor(np.log10(hi)) - 1)  # two significant figures, rounded up
    return RateSearch(float(np.ceil(hi / up) * up), accuracy, tuple(tried))
