"""The sampled-data ("realistic") loop's options: rate, sensors, actuators, mismatch and the
controller. A scenario whose ``loop`` is a :class:`RealisticLoop` runs sampled; ``None`` runs the
ideal continuous loop of the paper.

Every option is declared once (:func:`fjrobots.options.option`): the validation, the command
line's flags, the scenario file's ``[loop]`` keys, the sweep's ``loop.<name>`` parameters and the
metadata saved with a result all come from these declarations. Adding an option is one line
here (and the code that uses it).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from fjrobots.exceptions import InvalidParameterError, ScenarioError
from fjrobots.model.mismatch import ModelMismatch
from fjrobots.options import nested, option, validate

__all__ = ["DISCRETISATIONS", "PLANT_METHODS", "RealisticLoop", "StartOptions"]

#: How the DSC's observer and filters are advanced over a period
#: (:mod:`fjrobots.control.realtime`).
DISCRETISATIONS = ("semi-implicit", "euler", "rk4", "zoh")
#: Solvers for the plant between samples: RK45, scipy's method run by the compiled stepper of
#: :mod:`~fjrobots.simulation.plant_rk` (the same steps to round-off); scipy-RK45, scipy's own
#: (what the tests hold the compiled one to); DOP853, LSODA, Radau: scipy's.
PLANT_METHODS = ("RK45", "scipy-RK45", "DOP853", "LSODA", "Radau")

#: Relative slack allowed when checking that the rate divides the horizon.
_DIVIDE_TOL = 1e-9


def _controller_names() -> tuple[str, ...]:
    from fjrobots.simulation.controllers import CONTROLLERS

    return tuple(CONTROLLERS)


@dataclass(frozen=True, kw_only=True)
class RealisticLoop:
    """The sampled loop: at each t_k = k / rate the positions are measured (noise, encoder
    quantisation, a delay of whole samples), the controller's ``step`` returns a torque, the
    actuators limit it (rate, then magnitude) and hold it while the plant is integrated to
    t_k+1. The defaults are the paper's assumptions at 1 kHz: every effect off.

    ``limit_known``: whether the DSC's observer integrates the applied (clipped) torque the
    loop reports, rather than its own command; ``dsc-aw`` always knows the limits (its design).
    ``adaptation``: :class:`~fjrobots.control.adaptive.AdaptationGains` of ``dsc-adaptive``
    (None: its defaults).
    """

    controller: str = option("dsc", "controller", kind="str", choices=_controller_names)
    rate: float = option(1000.0, "control rate", unit="Hz", low=0.0, strict=True)
    noise_q: float = option(0.0, "link encoder noise std", unit="rad", low=0.0)
    noise_qm: float = option(0.0, "motor encoder noise std", unit="rad", low=0.0)
    counts_per_rev: int | None = option(None, "encoder counts per revolution", kind="int",
                                        low=1, nullable=True)  # fmt: skip
    delay: int = option(0, "measurement delay", kind="int", unit="samples", low=0)
    torque_limit: float | Sequence[float] | Literal["urdf"] | None = option(
        None, "torque limit, one value, one per joint or 'urdf'", kind="per_joint",
        unit="N m", low=0.0, strict=True, words=("urdf",), nullable=True)  # fmt: skip
    limit_known: bool = option(False, "the DSC's observer integrates the applied torque",
                               kind="bool")  # fmt: skip
    torque_rate_limit: float | Sequence[float] | None = option(
        None, "torque rate limit, one value or one per joint", kind="per_joint",
        unit="N m/s", low=0.0, strict=True, nullable=True)  # fmt: skip
    seed: int = option(0, "noise seed", kind="int", low=0)
    discretisation: str = option("semi-implicit", "how the DSC's observer and filters advance "
                                 "over a period", kind="str", choices=DISCRETISATIONS)  # fmt: skip
    substeps: int = option(1, "integration steps per period of the DSC's state", kind="int",
                           low=1)  # fmt: skip
    plant_method: str = option("RK45", "solver of the plant between samples", kind="str",
                               choices=PLANT_METHODS)  # fmt: skip
    plant_rtol: float = option(1e-8, "plant solver's relative tolerance", low=0.0, strict=True)
    plant_atol: float = option(1e-10, "plant solver's absolute tolerance", low=0.0, strict=True)
    divergence_bound: float = option(1e8, "a plant state beyond this ends the run as diverged",
                                     low=0.0, strict=True)  # fmt: skip
    mismatch: ModelMismatch = nested(ModelMismatch, "how the plant differs from the model")
    adaptation: Any = None

    def __post_init__(self) -> None:
        validate(self)
        a = self.adaptation
        if a is not None:
            from fjrobots.control.adaptive import AdaptationGains

            if not isinstance(a, AdaptationGains):
                raise InvalidParameterError("adaptation must be a fjrobots AdaptationGains.")
            if self.controller != "dsc-adaptive":
                raise InvalidParameterError(
                    f"adaptation gains apply to dsc-adaptive only, not to "
                    f"{self.controller!r}; choose dsc-adaptive or drop them."
                )

    @classmethod
    def paper(cls, *, rate: float = 1000.0) -> RealisticLoop:
        """The paper's assumptions at a sampled rate: no noise, limit, delay or mismatch."""
        return cls(rate=rate)

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.rate

    @property
    def quantum(self) -> float | None:
        """Encoder step [rad], or None."""
        return None if self.counts_per_rev is None else 2.0 * math.pi / self.counts_per_rev

    def replace(self, **changes) -> RealisticLoop:
        return dataclasses.replace(self, **changes)

    def periods(self, t_final: float) -> int:
        """Number of control periods in ``t_final``; raises if it is not a whole number."""
        x = t_final * self.rate
        k = round(x)
        if k < 1 or abs(x - k) > _DIVIDE_TOL * max(1.0, x):
            lo, hi = math.floor(x), math.ceil(x)
            raise ScenarioError(
                f"t_final = {t_final:g} s is {x:.6g} control periods at {self.rate:g} Hz, not a "
                f"whole number: choose t_final = {max(lo, 1) / self.rate:g} or "
                f"{max(hi, 1) / self.rate:g} s, or a rate that divides the horizon."
            )
        return k


@dataclass(frozen=True, kw_only=True)
class StartOptions:
    """How a run starts, in either loop (``Scenario.start``; giving one of these does not run
    the sampled loop).

    ``soft_start`` > 0 builds the controller on a reference that leaves the first measurement
    at rest and blends into q_d over that time
    (:class:`~fjrobots.reference.joint.SoftStartReference`), its observer started from that
    measurement; ``None`` (default): the default of
    :func:`~fjrobots.simulation.runner.soft_start_for` (1 s for designed gains on a robot with
    URDF effort limits, none for given gains such as the paper's or a ready controller).
    """

    soft_start: float | None = option(
        None, "blend from the first measurement into q_d over this time, in either loop (0: "
        "the scenario's start; none: 1 s for designed gains on a robot with URDF effort "
        "limits, else 0)", unit="s", low=0.0, nullable=True)  # fmt: skip

    def __post_init__(self) -> None:
        validate(self)

    def replace(self, **changes) -> StartOptions:
        return dataclasses.replace(self, **changes)
