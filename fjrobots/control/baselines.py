"""Baseline controllers, as real-time steppers, to judge the paper's controller against.

All follow :class:`fjrobots.control.realtime.RealTimeController` and are built on the *nominal*
model:

``dsc``
    the paper's output-feedback DSC (:class:`~fjrobots.control.realtime.RealTimeDSC`).
``dsc-full-state``
    :class:`FullStateDSC`: the same law with the true velocities, x̂2 = v, x̂4 = vm,
    x̃1 = x̃3 = 0 (the authors' earlier, state-feedback design). **It is the only controller
    that is handed the true velocities** (``uses_true_velocity = True``); it isolates what the
    observer costs. Its positions are the measured ones (noise, quantisation, delay apply).
``motor-pd``
    :class:`MotorPD`: the classic flexible-joint regulator, a PD on the motor position with
    gravity compensation at the reference, u = Kp (qm_d - qm) - Kd vm_f + G(q_d),
    qm_d = q_d + Km^-1 G(q_d) (the motor position that holds q_d at rest); default gains
    scaled to the robot by :func:`motor_pd_gains`. vm_f is the motor
    velocity from the motor encoder by filtered differentiation (below). It uses no link
    sensor and no feedforward of the motion.
``rigid-ct``
    :class:`RigidComputedTorque`: computed torque for the rigid robot that ignores the
    flexibility: it treats the motor position as the link position (qm as q) and the rotor
    inertia and damping as part of the link, u = (M(qm) + J)(q̈_d + Kd (q̇_d - vm_f) +
    Kp (q_d - qm)) + C(qm, vm_f) vm_f + G(qm) + (B + F) vm_f.

Filtered differentiation (``motor-pd``, ``rigid-ct``): per call with period h,
vm_f <- a vm_f + (1 - a) (qm_k - qm_{k-1}) / h, a = exp(-h / tau_v): the exact discretisation
of a first-order low-pass (time constant ``tau_v``) of the backward difference.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from fjrobots._validation import ArrayLike, per_joint, positive_scalar, vector
from fjrobots.control.realtime import RealTimeDSC
from fjrobots.control.registry import register_controller
from fjrobots.control.stepper import SampledController
from fjrobots.reference.joint import Reference

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = [
    "FullStateDSC",
    "MotorPD",
    "RigidComputedTorque",
    "motor_pd_gains",
]


@register_controller("dsc-full-state",
                     summary="the same DSC with the true velocities (full-state feedback)")
class FullStateDSC(RealTimeDSC):
    """The DSC law (20)-(32) with the true velocities instead of the observer's estimates.

    Same arguments as :class:`RealTimeDSC`; ``step(t, q_meas, qm_meas, *, v, vm)`` needs the
    true link and motor velocities [rad/s]. It is the DSC's stepper with an exact observer:
    z = [q, v, qm, vm] at every sample, held over the period (so x̂2 = v, x̂4 = vm and
    x̃1 = x̃3 = 0 exactly); the filters are advanced as in :class:`RealTimeDSC`, with q, qm,
    v, vm held (forward Euler: no observer friction to take implicitly).
    """

    uses_true_velocity = True
    exact_observer = True

    def _start(self, t, q, qm, *, v: ArrayLike = 0.0, vm: ArrayLike = 0.0, z=None) -> None:
        """``reset(q_meas, qm_meas, t, *, v=0, vm=0)``: ``v``, ``vm`` the true velocities at
        t (``z`` is ignored: the observer is exact)."""
        n = self.n
        truth = (q, vector(v, n, "v"), qm, vector(vm, n, "vm"))
        super()._start(t, q, qm, z=np.concatenate(truth))

    def _evaluate(self, t, q, qm, *, v=None, vm=None) -> np.ndarray:  # type: ignore[override]
        if v is not None:  # the exact observer's state at the new sample
            w = self._fp.w if self.fast else self._w
            w[: 4 * self.n] = np.concatenate((q, v, qm, vm))
        return super()._evaluate(t, q, qm)

    def step(self, t: float, q_meas, qm_meas, *, v, vm) -> np.ndarray:  # type: ignore[override]
        """As :meth:`RealTimeDSC.step`, with the true velocities ``v``, ``vm`` [rad/s] (n,)."""
        return super().step(t, q_meas, qm_meas, v=v, vm=vm)


class _MotorVelocityFilter:
    """Filtered backward difference of the motor encoder (module docstring)."""

    def __init__(self, n: int, tau_v: float) -> None:
        self.n, self.tau_v = n, positive_scalar(tau_v, "tau_v")

    def reset(self, qm: np.ndarray, t: float) -> None:
        self.qm, self.t, self.vm = qm.copy(), t, np.zeros(self.n)

    def update(self, t: float, qm: np.ndarray) -> np.ndarray:
        h = t - self.t
        if h > 0:
            a = math.exp(-h / self.tau_v)
            self.vm = a * self.vm + (1.0 - a) * (qm - self.qm) / h
            self.qm, self.t = qm.copy(), t
        return self.vm


class _MotorSideBase(SampledController):
    """A motor-side law u = law(t, qm, vm_f) with the filtered motor velocity: no state to
    advance between calls but the filter's, nothing that listens to the applied torque."""

    def __init__(self, robot: FlexibleJointRobot, reference: Reference, *, tau_v: float) -> None:
        super().__init__(robot, reference, observe_applied=False)
        self._dyn = robot.create_dynamics()
        self._filt = _MotorVelocityFilter(self.n, tau_v)

    @classmethod
    def from_loop(cls, model, gains, reference, loop, **options):
        """Built on the nominal model and the reference only (its own gains; any rate)."""
        return cls(model, reference, **options)

    def _start(self, t, q, qm, **_ignored) -> None:
        self._filt.reset(qm, t)
        self._u = self._law(t, qm, self._filt.vm)

    def _advance(self, t0: float, t1: float) -> None:
        """Nothing to step between calls: the filter takes the new sample in _evaluate."""

    def _evaluate(self, t, q, qm) -> np.ndarray:
        self._u = self._law(t, qm, self._filt.update(t, qm))
        return self._u.copy()

    def estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """Both are the filtered motor velocity (these controllers have no link estimate)."""
        return self._filt.vm.copy(), self._filt.vm.copy()


#: Default motor-PD stiffness ratio Kp_i / Km_i (the paper arm's tuned Kp = 120 at Km = 15).
MOTOR_PD_STIFFNESS_RATIO = 8.0
#: Default damping ratio of the motor mode J s^2 + Kd s + (Kp + Km) (the paper arm's tuned
#: Kd = 5 N m s/rad at Kp = 120, Km = 15, J = 0.5: 5 / (2 sqrt(135 * 0.5)) = 0.304).
MOTOR_PD_DAMPING_RATIO = 5.0 / (2.0 * math.sqrt(135.0 * 0.5))


def motor_pd_gains(robot: FlexibleJointRobot, *, Kp: ArrayLike | None = None,
                   stiffness_ratio: float = MOTOR_PD_STIFFNESS_RATIO,
                   damping_ratio: float = MOTOR_PD_DAMPING_RATIO
                   ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Default (Kp, Kd) of :class:`MotorPD` for ``robot``, per joint, each (n,).

    Kp_i = stiffness_ratio · Km_i [N m/rad] and Kd_i = 2 ζ sqrt((Kp_i + Km_i) J_i) [N m s/rad]:
    the motor, with its link held, is an oscillator J s^2 + Kd s + (Kp + Km) of damping
    ratio ζ = ``damping_ratio``. The two ratios are the best of a 5 x 5 grid on the paper's
    arm (Kp = 120, Kd = 5 there, reproduced exactly), expressed in the robot's own units so
    that they transfer: on the Panda with its default joints a grid of Kp / Km from 0.5 to
    128 and ζ from 0.3 to 1 has its best at Kp / Km = 32 (RMS error 8.4e-2 rad against 0.113
    at 8) and diverges from 64 on; 8 keeps a factor 8 of margin (benchmarks/README.md).
    ``Kp`` given: only Kd is computed from it.
    """
    k = positive_scalar(stiffness_ratio, "stiffness_ratio")
    z = positive_scalar(damping_ratio, "damping_ratio")
    Km, J = np.asarray(robot.Km, dtype=float), np.asarray(robot.J, dtype=float)
    Kp = k * Km if Kp is None else np.asarray(per_joint(Kp, robot.n, "Kp", positive=True))
    return Kp, 2.0 * z * np.sqrt((Kp + Km) * J)


@register_controller(
    "motor-pd", summary="motor-side PD + gravity compensation, filtered motor-encoder velocity")
class MotorPD(_MotorSideBase):
    """Motor-side PD with gravity compensation at the reference (module docstring).

    Args:
        robot: Nominal model (G, Km and J are used).
        reference: q_d(t).
        Kp: Motor position gain [N m/rad], > 0, scalar or (n,); default
            :func:`motor_pd_gains`.
        Kd: Motor velocity gain [N m s/rad], > 0, scalar or (n,); default
            :func:`motor_pd_gains`.
        tau_v: Time constant of the velocity filter [s].
    """

    def __init__(self, robot, reference, *, Kp: ArrayLike | None = None,
                 Kd: ArrayLike | None = None, tau_v: float = 2e-3) -> None:  # fmt: skip
        super().__init__(robot, reference, tau_v=tau_v)
        if Kp is None or Kd is None:
            Kp0, Kd0 = motor_pd_gains(robot, Kp=Kp)
            Kp = Kp0 if Kp is None else Kp
            Kd = Kd0 if Kd is None else Kd
        self.Kp = per_joint(Kp, self.n, "Kp", positive=True)
        self.Kd = per_joint(Kd, self.n, "Kd", positive=True)

    def _law(self, t, qm, vm):
        qd = self.reference.sample(t).q
        g = self._dyn.gravity(qd)
        qm_d = qd + g / self.robot.Km
        return self.Kp * (qm_d - qm) - self.Kd * vm + g


@register_controller(
    "rigid-ct", summary="rigid-joint computed torque on the motor position (ignores flexibility)")
class RigidComputedTorque(_MotorSideBase):
    """Rigid-joint computed torque on the motor position (module docstring).

    Args:
        robot: Nominal model (M, C, G from its rigid part, J, B, F).
        reference: q_d(t) with q̇_d and q̈_d.
        omega: Bandwidth of the error dynamics e'' + 2 zeta omega e' + omega^2 e = 0 [rad/s].
        zeta: Its damping ratio.
        tau_v: Time constant of the velocity filter [s].

    The default omega = 5 rad/s, zeta = 1 is the best of a grid (omega 1-12, zeta 0.7-2) on
    the paper's arm; it stays below the arm's joint resonances (sqrt(Km / M), ~10-20 rad/s),
    which a faster rigid design excites. It needs motors that dominate the inertia: above
    the joint resonance only J responds to the law's M(qm) + J, a loop gain J^-1 (M + J) of
    up to 4.6 on the paper arm but 768 on the Panda with its default joints (J = 0.1 x the
    articulated inertia), where it diverges for every omega from 0.05 to 5 rad/s
    (benchmarks/README.md).
    """

    def __init__(self, robot, reference, *, omega: float = 5.0, zeta: float = 1.0,
                 tau_v: float = 2e-3) -> None:  # fmt: skip
        super().__init__(robot, reference, tau_v=tau_v)
        w = positive_scalar(omega, "omega")
        z = positive_scalar(zeta, "zeta")
        self.Kp, self.Kd = w * w, 2.0 * z * w

    def _law(self, t, qm, vm):
        r = self.robot
        ref = self.reference.sample(t)
        a = ref.a + self.Kd * (ref.v - vm) + self.Kp * (ref.q - qm)
        return self._dyn.inverse_dynamics(qm, vm, a) + r.J * a + (r.B + r.F) * vm
