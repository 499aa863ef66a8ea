"""Observer and dynamic-surface-controller gains, as one frozen, validated object."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from fjrobots._validation import positive_scalar

__all__ = ["Gains"]


@dataclass(frozen=True, kw_only=True)
class Gains:
    """Gains of the observer (7)-(14) and of the dynamic surface controller (20)-(32).

    The matrix gains are multiples of the identity, as in the paper (``D1 = D1 * I``...).
    D2 and D4 are the paper's *new* observer gains: the observer uses
    D̄2 = D2 + l1 M(q) D1 and D̄4 = D4 + l2 D3 (see ``docs/paper_notes.md``).

    Attributes:
        l1: Link-velocity observer gain, > 0 [1/s].
        l2: Motor-velocity observer gain, > 0 [1/s].
        D1: Link-position observer gain, > 0 [1/s].
        D2: New link observer gain, > 0 [N m/rad] (it acts through M^-1).
        D3: Motor-position observer gain, > 0 [1/s].
        D4: New motor observer gain, > 0 [1/s^2].
        k1: Surface gain of S1 = q - q_d, > 0 [1/s].
        k2: Surface gain of S2 = v_hat - x2f, > 0 [1/s].
        k3: Surface gain of S3 = qm - x3f, > 0 [1/s].
        k4: Surface gain of S4 = vm_hat - x4f, > 0 [1/s].
        tau2: Time constant of the x2f filter, > 0 [s].
        tau3: Time constant of the x3f filter, > 0 [s].
        tau4: Time constant of the x4f filter, > 0 [s].
    """

    l1: float
    l2: float
    D1: float
    D2: float
    D3: float
    D4: float
    k1: float
    k2: float
    k3: float
    k4: float
    tau2: float
    tau3: float
    tau4: float

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, positive_scalar(getattr(self, f.name), f.name))

    @classmethod
    def paper(cls) -> Gains:
        """The values of Section 4 of the paper."""
        return cls(
            l1=25.0, l2=20.0, D1=5.0, D2=1.0, D3=5.0, D4=1.0,
            k1=130.0, k2=15.0, k3=5.0, k4=120.0,
            tau2=1e-3, tau3=1e-3, tau4=1e-3,
        )  # fmt: skip

    def replace(self, **changes: float) -> Gains:
        """A copy with some gains changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)
