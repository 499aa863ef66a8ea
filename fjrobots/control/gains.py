"""Observer and dynamic-surface-controller gains, as one frozen, validated object."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from fjrobots._validation import per_joint, positive_scalar
from fjrobots.exceptions import InvalidParameterError

__all__ = ["Gains"]

#: A gain: one number for every joint, or one per joint (a read-only array (n,)).
Gain = float | np.ndarray


#: The range of any gain: far beyond a working design (the paper's lie in 1e-3..130), and
#: where the law's products (k1 k2 ..., 1/τ) stay well inside floating point.
GAIN_RANGE = (1e-9, 1e9)


def _gain(value, name: str, share: bool = False) -> Gain:
    """A scalar gain as a float; a list or array as a read-only positive (n,) array, each
    within :data:`GAIN_RANGE`. A ``share`` is in [0, 1] instead."""
    if np.ndim(value) == 0:
        out = positive_scalar(value, name, allow_zero=share)
    else:
        arr = np.asarray(value, dtype=float)
        if arr.ndim != 1 or arr.size == 0:
            raise InvalidParameterError(
                f"{name} has shape {arr.shape}; give one number or a list of one number per "
                "joint.")  # fmt: skip
        out = per_joint(arr, arr.size, name, positive=not share, nonnegative=share)
    if share:
        if np.any(np.asarray(out) > 1.0):
            raise InvalidParameterError(f"{name} is {value!r}; it must be in [0, 1].")
        return out
    lo, hi = GAIN_RANGE
    if not np.all((lo <= np.asarray(out)) & (np.asarray(out) <= hi)):
        raise InvalidParameterError(f"{name} is {out}; a gain lies between {lo:g} and {hi:g}.")
    return out


@dataclass(frozen=True, kw_only=True)
class Gains:
    """Gains of the observer (7)-(14) and of the dynamic surface controller (20)-(32).

    The matrix gains are diagonal: each field is one number (a multiple of the identity, as
    in the paper: ``D1 = D1 * I``...) or one number per joint (a read-only array (n,), given
    as a list or array); both act elementwise in the law. An array's length is checked against
    the robot where the gains are used (:meth:`for_joints`).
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
        mu: The share of the link friction the law cancels on the estimated velocity, in
            [0, 1]: x̄3 carries F (μ v̂ + (1 - μ) x2f), the rest of F v̂ acting as damping on
            the velocity error v - x2f. 1 (default): the paper's law, F v̂. A sampled loop
            cannot cancel a friction faster than its rate (docs/gain_design.md).
    """

    l1: Gain
    l2: Gain
    D1: Gain
    D2: Gain
    D3: Gain
    D4: Gain
    k1: Gain
    k2: Gain
    k3: Gain
    k4: Gain
    tau2: Gain
    tau3: Gain
    tau4: Gain
    mu: Gain = 1.0

    def __post_init__(self) -> None:
        sizes: dict[int, list[str]] = {}
        for f in dataclasses.fields(self):
            value = _gain(getattr(self, f.name), f.name, share=f.name == "mu")
            object.__setattr__(self, f.name, value)
            if isinstance(value, np.ndarray):
                sizes.setdefault(value.size, []).append(f.name)
        if len(sizes) > 1:
            which = ", ".join(f"{'/'.join(v)}: {k}" for k, v in sorted(sizes.items()))
            raise InvalidParameterError(
                f"the per-joint gains have different lengths ({which}); give each one "
                "number or a list of one number per joint.")  # fmt: skip

    @property
    def is_per_joint(self) -> bool:
        """Whether some gain has one value per joint."""
        return any(isinstance(getattr(self, f.name), np.ndarray) for f in dataclasses.fields(self))

    def check_joints(self, n: int, joint_names=None) -> Gains:
        """``self``, after checking that every per-joint gain has ``n`` entries.

        Raises:
            InvalidParameterError: naming the gain, its length and the robot's joints.
        """
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                per_joint(value, n, f"gains.{f.name}", joint_names=joint_names)
        return self

    def for_joints(self, n: int, joint_names=None) -> Gains:
        """The same gains with every field an array (n,) (checked, see :meth:`check_joints`)."""
        self.check_joints(n, joint_names)
        return dataclasses.replace(self, **{
            f.name: np.full(n, getattr(self, f.name), dtype=float)
            for f in dataclasses.fields(self)})  # fmt: skip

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

    def as_dict(self) -> dict[str, float | list[float]]:
        """Every gain as a number, or a list for a per-joint one (JSON- and TOML-ready)."""
        return {f.name: (v.tolist() if isinstance(v := getattr(self, f.name), np.ndarray)
                         else v) for f in dataclasses.fields(self)}  # fmt: skip

    def __eq__(self, other) -> bool:
        if not isinstance(other, Gains):
            return NotImplemented
        return all(np.array_equal(getattr(self, f.name), getattr(other, f.name))
                   for f in dataclasses.fields(self))  # fmt: skip

    __hash__ = None  # type: ignore[assignment]  # arrays are not hashable
