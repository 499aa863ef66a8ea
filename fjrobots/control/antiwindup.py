"""An anti-windup output-feedback DSC (``dsc-aw``): the paper's law with compensated surfaces.

The paper's controller (20)-(32) assumes the motor applies whatever torque it asks. Under a
torque limit it does not, and the surfaces S_i it drives to zero keep the error the actuator
could not remove. Following the compensated tracking errors of command-filtered backstepping
(Farrell, Polycarpou, Sharma, Dong, IEEE TAC 54(6), 2009), an auxiliary state
ξ = [ξ1, ξ2, ξ3, ξ4] (4n) takes up the part of each surface that the saturation caused, and the
law acts on the compensated surfaces S̄_i = S_i - ξ_i (derivation: docs/antiwindup.md)::

    x̄2 = -k1 S̄1 - c1 ξ1 + q̇_d                                   S̄1 = q - q_d - ξ1
    x̄3 = q + Km^-1 [rnea(q, v̂, -k2 S̄2 - c2 ξ2 + x2f') + F v̂ - D2 x̃1]   S̄2 = v̂ - x2f - ξ2
    x̄4 = -k3 S̄3 - c3 ξ3 + x3f'                                  S̄3 = qm - x3f - ξ3
    u_c = B v̂m + Km (qm - q) + J (-k4 S̄4 - c4 ξ4 - D4 x̃3 + x4f')   S̄4 = v̂m - x4f - ξ4
    u   = sat_L(sat_R(u_c))          magnitude limit L [N m], optional rate limit R [N m/s]

    ξ1' = -c1 ξ1 + ξ2                ξ2' = -c2 ξ2 + M(q)^-1 Km ξ3
    ξ3' = -c3 ξ3 + ξ4                ξ4' = -c4 ξ4 + J^-1 (u - u_c)

with c_i = max(ρ k_i, min_j k_j) (never above k_i), ρ = ``aw_ratio`` = 0.25 by default
(:func:`~fjrobots.control.law.compensation_gains`): the
gain on the windup part drops to a quarter, but ξ never recovers slower than the paper's
slowest surface (k3 = 5 1/s on the paper's arm). The filters (21), (25), (29) and the observer
(7)-(14) are the paper's; the observer integrates the applied torque u. Then, whatever Δu =
u - u_c is, the S̄_i obey the paper's unsaturated error dynamics, and ξ is a stable linear
system driven by Δu alone: with ξ(0) = 0 and no saturation, ξ stays 0 and the torque is the
paper's ``dsc`` torque, sample by sample. Since -k_i S̄_i - c_i ξ_i = -k_i S_i + (k_i - c_i) ξ_i,
the law's gain on the part of S_i that ξ_i holds is c_i instead of k_i.

:class:`AntiWindupDSC` is the real-time stepper: :class:`~fjrobots.control.realtime.RealTimeDSC`
with the compensation on. The law above is not written here: the ξ terms are part of the law's
one description (:func:`fjrobots.control.law.law_forms`, ξ = 0 the paper's DSC exactly; the
readable reference :class:`~fjrobots.control.controller.DynamicSurfaceController` has them
too), ξ joins the state w = [z, xf, ξ], and the stepper runs the DSC's compiled fast path (or,
``fast=False``, its plain code) with that state; this module adds only the limits. It is
advanced per period as the DSC is: ``"semi-implicit"`` (default; the observer's link friction
taken at the end of the step, :class:`~fjrobots.control.stepper.SampledStep`) or ``"euler"``;
the two differ only where the link friction F is not zero. Without saturation it is then the
paper's ``dsc`` of the same discretisation, sample by sample.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from fjrobots._validation import ArrayLike, per_joint
from fjrobots.control.gains import Gains
from fjrobots.control.law import DEFAULT_AW_RATIO, compensation_gains
from fjrobots.control.realtime import RealTimeDSC
from fjrobots.control.registry import register_controller, resolve_torque_limit
from fjrobots.exceptions import InvalidParameterError
from fjrobots.reference.joint import Reference

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = ["DEFAULT_AW_RATIO", "AntiWindupDSC"]


def _limits(value, n: int, name: str, unit: str) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InvalidParameterError(
            f"{name} is {np.asarray(value).tolist()!r}; every limit must be a finite number "
            f"> 0 [{unit}] (leave it out for no limit)."
        )
    return np.array(per_joint(value, n, name, positive=True))


@register_controller(
    "dsc-aw", checked=True,  # unsaturated it is the DSC
    summary="the DSC with anti-windup: knows the torque (and rate) limits, compensated surfaces")
class AntiWindupDSC(RealTimeDSC):
    """The anti-windup DSC as a real-time stepper: ``reset`` once, then ``step`` each period.

    Its state is w = [z (4n), xf (3n), ξ (4n)], advanced by one step of the continuous laws per
    period (forward Euler, the observer's friction implicit unless ``discretisation="euler"``)
    with the previous measurement and the previous *applied* torque held, then the law is
    evaluated at the new measurement. ``step`` returns the command u_c (the
    :class:`~fjrobots.control.stepper.RealTimeController` protocol); the torque it
    integrates is the one the loop reports through :meth:`applied`, by default its own
    saturated u = sat_L(sat_R(u_c)) (never above the limits, :attr:`limited`).

    Args:
        robot: The nominal model.
        gains: The paper's gains.
        reference: q_d(t) with q̇_d(t).
        rate: Nominal call rate [Hz] (a longer gap is covered with more Euler substeps).
        torque_limit: |u_i| <= L_i [N m], scalar or (n,); None: no magnitude limit.
        rate_limit: |du_i/dt| <= R_i [N m/s], scalar or (n,); None: no rate limit. The first
            torque after ``reset`` has no previous one and is limited in magnitude only.
        aw_ratio: ρ of c_i = max(ρ k_i, min_j k_j)
            (:func:`~fjrobots.control.law.compensation_gains`).
        discretisation: ``"semi-implicit"`` (default) or ``"euler"``, as for
            :class:`~fjrobots.control.realtime.RealTimeDSC`.
        substeps: Steps per nominal period, >= 1.
        fast: The compiled fast path (default) or the plain code (its reference).
        observe_applied: Whether the state integrates the torque :meth:`applied` reports
            (default; else always its own limited torque).
    """

    discretisations = ("semi-implicit", "euler")

    def __init__(self, robot: FlexibleJointRobot, gains: Gains, reference: Reference, *,
                 rate: float = 1000.0, torque_limit: ArrayLike | None = None,
                 rate_limit: ArrayLike | None = None, aw_ratio: float = DEFAULT_AW_RATIO,
                 discretisation: str = "semi-implicit", substeps: int = 1,
                 fast: bool = True, observe_applied: bool = True) -> None:  # fmt: skip
        self.aw_ratio = aw_ratio
        self.torque_limit = _limits(torque_limit, robot.n, "torque_limit", "N m")
        self.rate_limit = _limits(rate_limit, robot.n, "rate_limit", "N m/s")
        super().__init__(robot, gains, reference, rate=rate, discretisation=discretisation,
                         substeps=substeps, observe_applied=observe_applied,
                         fast=fast)  # fmt: skip

    @classmethod
    def from_loop(cls, model, gains, reference, loop, **options) -> AntiWindupDSC:
        """Knows the loop's torque limit and torque rate limit (that is its design)."""
        return cls(model, gains, reference, rate=loop.rate,
                   torque_limit=resolve_torque_limit(loop, model),
                   rate_limit=loop.torque_rate_limit, discretisation=loop.discretisation,
                   substeps=loop.substeps, **options)  # fmt: skip

    def _compensation(self) -> np.ndarray:
        return compensation_gains(self.gains, self.n, self.aw_ratio)

    def _start(self, t, q, qm, **start) -> None:
        """``reset(q_meas, qm_meas, t, *, z=None, xf=None)`` as
        :class:`~fjrobots.control.realtime.RealTimeDSC`, with ξ(0) = 0."""
        self._u_prev = None  # no torque held before the first: no rate window
        super()._start(t, q, qm, **start)

    def _advance(self, t0: float, t1: float) -> None:
        super()._advance(t0, t1)
        self._u_prev = self._applied_torque()  # what was held over [t0, t1)

    def _limit(self, t: float, u_c: np.ndarray) -> np.ndarray:
        """u = sat_L(sat_R(u_c)): the rate window around the torque held so far, then the
        magnitude limit."""
        u = u_c
        if self.rate_limit is not None and self._u_prev is not None:
            du_max = self.rate_limit * (t - self._t_prev)
            u = np.clip(u, self._u_prev - du_max, self._u_prev + du_max)
        if self.torque_limit is not None:
            u = np.clip(u, -self.torque_limit, self.torque_limit)
        self._limited, self._t_prev = np.array(u, dtype=float), t
        return self._limited

    @property
    def limited(self) -> np.ndarray:
        """sat_L(sat_R(u_c)) at the last call [N m] (n,): the torque to send to drives that
        do not limit it themselves (what the controller integrates unless told otherwise)."""
        return self._limited.copy()

    @property
    def last_command(self) -> np.ndarray:
        """u_c at the last call, before the limits [N m] (n,) (what ``step`` returned)."""
        return (self._fp.u if self.fast else self._terms.u).copy()

    def aux_state(self) -> np.ndarray:
        """ξ (4n,) at the last call."""
        w = self._fp.w if self.fast else self._w
        return w[7 * self.n :].copy()
