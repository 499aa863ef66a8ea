"""The observer (7)-(14) and the DSC law (20)-(32), with the anti-windup compensation's ξ terms,
written once, as affine forms: the single description every fast path is built from.

The plain code (:mod:`fjrobots.control.observer`, :mod:`fjrobots.control.controller`) is the
readable reference. For speed, the fused closed loop
(:class:`~fjrobots.simulation.fused.FusedClosedLoop`) and the real-time controllers' fast path
(:class:`~fjrobots.control.realtime.RealTimeDSC` and its anti-windup
:class:`~fjrobots.control.antiwindup.AntiWindupDSC`, ``fast=True``) use the fact that every
signal of the law is *affine* in the state, the measurement, the reference and a few
rigid-body terms, which the fast paths compute with Pinocchio::

    w_o = aba(q, v̂, τ_o)   (observer, eq 12)     w_c = rnea(q, v̂, a_c)   (law, eq 24)
    w_x = M(q)^-1 Km ξ3     (the compensation's ξ2', anti-windup only)

:func:`law_forms` writes each signal of the law (names in :data:`SIGNALS`) as a matrix over the
*columns* of a :class:`ColumnLayout`: named blocks of n entries each. The fast paths differ
only in their layouts (and in what they do with the forms):

- the fused loop's columns are the closed-loop state, [q_d, q̇_d] and the plant's and the
  law's rigid-body terms; every signal is expanded down to those columns and the whole loop
  becomes one map;
- the real-time path also has columns for some of the law's *own* signals (the filter rates,
  the torque): a layout that has a column named like a signal "cuts" the law there, i.e.
  later signals read that column instead of the signal's expression, and the fast path fills
  the column itself, in the layout's order (from ``num[name] / div[name]``, or, for the
  applied torque, from the loop).

The compensation (docs/antiwindup.md) is part of the law: a layout with the columns
:data:`COMPENSATION` (ξ = [ξ1, ξ2, ξ3, ξ4] and w_x) gets the compensated surfaces
S̄_i = S_i - ξ_i, the terms -c_i ξ_i and the rates of ξ; a layout without them has ξ ≡ 0, and
its forms are the paper's DSC exactly (the same numbers, not only the same values). With
ξ = 0 the compensated law is the DSC too: every ξ term is a product with ξ.

The law (the names are the keys of :attr:`LawForms.expr`), n joints, every product per joint::

    x1t = q - z1                     x3t = qm - z3                                    (7)-(10)
    v_hat = z2 + l1 x1t              vm_hat = z4 + l2 x3t
    s1 = q - q_d - xi1               x2_bar = -k1 s1 - c1 xi1 + q̇_d                     (20)
    x2f_dot = (x2_bar - x2f) / tau2                                                     (21)
    s2 = v_hat - x2f - xi2           a_c = -k2 s2 - c2 xi2 + x2f_dot                (22), (24)
    tau_o = -F v_hat - Km (q - qm) + D2 x1t                                             (12)
    x3_bar = q + Km^-1 (w_c + F (mu v_hat + (1 - mu) x2f) - D2 x1t)                 (24)
    x3f_dot = (x3_bar - x3f) / tau3                                                     (25)
    s3 = qm - x3f - xi3              x4_bar = -k3 s3 - c3 xi3 + x3f_dot             (26), (28)
    x4f_dot = (x4_bar - x4f) / tau4                                                     (29)
    s4 = vm_hat - x4f - xi4                                                             (30)
    u = B vm_hat + Km (qm - q) + J (-k4 s4 - c4 xi4 - D4 x3t + x4f_dot)                 (32)
    u_applied = u          (the torque the observer integrates; see RealTimeDSC.applied)
    z1_dot = v_hat + D1 x1t          z2_dot = w_o + l1 D1 x1t                     (11), (12)
    z3_dot = vm_hat + D3 x3t                                                            (13)
    z4_dot = J^-1 (u_applied - B vm_hat - Km (qm - q)) + (D4 + l2 D3) x3t               (14)
    km_xi3 = Km xi3                  xi1_dot = -c1 xi1 + xi2     xi2_dot = -c2 xi2 + w_x
    xi3_dot = -c3 xi3 + xi4          xi4_dot = -c4 xi4 + J^-1 (u_applied - u)

Every (n, n) block of every form is diagonal (gains and flexible-joint parameters act joint by
joint; the coupling is inside the rigid-body terms), so the fast paths apply them as
compiled block-diagonal kernels (:mod:`fjrobots.control.kernels`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.control.gains import Gains
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = [
    "COMPENSATION",
    "COMPENSATION_RATES",
    "DEFAULT_AW_RATIO",
    "FILTER_RATES",
    "INPUTS",
    "OBSERVER_RATES",
    "RIGID_BODY_TERMS",
    "SIGNALS",
    "ColumnLayout",
    "LawForms",
    "compensation_gains",
    "law_forms",
]

#: Columns every layout must have: the controller state, the measurement, the reference
#: sample and the two rigid-body terms.
INPUTS = ("z1", "z2", "z3", "z4", "x2f", "x3f", "x4f", "q", "qm", "q_d", "v_d", "w_o", "w_c")

#: The compensation's columns (all or none of them): ξ (4 blocks) and w_x = M(q)^-1 Km ξ3.
COMPENSATION = ("xi1", "xi2", "xi3", "xi4", "w_x")

#: The signals of the law, in the order they are defined (each reads only earlier ones).
SIGNALS = (
    "x1t", "x3t", "v_hat", "vm_hat", "s1", "x2_bar", "x2f_dot", "s2", "a_c", "tau_o",
    "x3_bar", "x3f_dot", "s3", "x4_bar", "x4f_dot", "s4", "u", "u_applied",
    "z1_dot", "z2_dot", "z3_dot", "z4_dot", "km_xi3", "xi1_dot", "xi2_dot", "xi3_dot", "xi4_dot",
)  # fmt: skip

#: The observer's, the filters' and the compensation's rates: dz/dt, dxf/dt, dξ/dt.
OBSERVER_RATES = ("z1_dot", "z2_dot", "z3_dot", "z4_dot")
FILTER_RATES = ("x2f_dot", "x3f_dot", "x4f_dot")
COMPENSATION_RATES = ("xi1_dot", "xi2_dot", "xi3_dot", "xi4_dot")

#: The rigid-body terms: column -> (algorithm, velocity signal, third argument). The first
#: argument is always the measured q; ``"minv"`` is M(q)^-1 times its argument (no velocity).
RIGID_BODY_TERMS = {"w_o": ("aba", "v_hat", "tau_o"), "w_c": ("rnea", "v_hat", "a_c"),
                    "w_x": ("minv", None, "km_xi3")}  # fmt: skip

#: Default ρ in c_i = max(ρ k_i, min_j k_j) (benchmarks/README.md, "Effort limits": smaller
#: recovers too slowly, larger loses the arm at low limits, 1 is the plain dsc).
DEFAULT_AW_RATIO = 0.25


def compensation_gains(gains: Gains, n: int, aw_ratio: float = DEFAULT_AW_RATIO) -> np.ndarray:
    """The compensation's c_i = max(ρ k_i, min_j k_j), at most k_i, per joint: (4, n).

    ρ = ``aw_ratio`` in (0, 1]: the law's gain on the part of S_i that ξ_i holds drops from k_i
    to c_i, but ξ never decays slower than the slowest surface (docs/antiwindup.md). ρ = 1
    makes ξ pure bookkeeping (c = k: the law is then the DSC's whatever ξ is).

    Raises:
        InvalidParameterError: ρ not in (0, 1].
    """
    from fjrobots.exceptions import InvalidParameterError

    r = float(aw_ratio)
    if not (math.isfinite(r) and 0.0 < r <= 1.0):
        raise InvalidParameterError(
            f"aw_ratio is {aw_ratio!r}; it must be in (0, 1] (c_i = max(aw_ratio k_i, min k))."
        )
    g = gains.for_joints(n)
    k = np.array([g.k1, g.k2, g.k3, g.k4])
    return np.minimum(k, np.maximum(r * k, k.min(axis=0)))


@dataclass(frozen=True)
class ColumnLayout:
    """Named column blocks of n entries each; an affine form over them is an (n, width) matrix.

    Attributes:
        n: Joints (entries per block).
        cols: Block names, in column order.
    """

    n: int
    cols: tuple[str, ...]

    def __post_init__(self) -> None:
        if len(set(self.cols)) != len(self.cols):
            raise ValueError(f"column names repeat: {self.cols}")

    @property
    def width(self) -> int:
        return len(self.cols) * self.n

    def index(self, name: str) -> int:
        """Block index of column ``name``."""
        return self.cols.index(name)

    def var(self, name: str) -> np.ndarray:
        """The form that picks block ``name``, shape (n, width)."""
        f = np.zeros((self.n, self.width))
        i = self.index(name) * self.n
        f[:, i : i + self.n] = np.eye(self.n)
        return f

    @staticmethod
    def diag(vec, form: np.ndarray) -> np.ndarray:
        """diag(vec) @ form: a per-joint factor (scalar or (n,)) times a form."""
        return np.asarray(vec, dtype=float).reshape(-1, 1) * form

    def reads_only(self, form: np.ndarray, before: str | int) -> np.ndarray:
        """``form`` restricted to the blocks before ``before`` (a name or a block count).

        Raises:
            ValueError: the form reads a later block (a stage would read what it has not
                yet filled).
        """
        m = (self.index(before) if isinstance(before, str) else before) * self.n
        if form[:, m:].any():
            late = sorted({self.cols[j // self.n] for j in np.flatnonzero(form[:, m:].any(0)) + m})
            raise ValueError(f"the form reads blocks {late}, not filled before it")
        return np.ascontiguousarray(form[:, :m])


@dataclass(frozen=True)
class LawForms:
    """The law's signals as affine forms over one layout.

    Attributes:
        layout: The columns the forms are over.
        expr: Each signal's defining expression (with earlier cut signals read from their
            columns), shape (n, width); a quotient has its divisor folded into the
            coefficients.
        value: What later signals read: the column where the layout cuts the law, else
            ``expr``.
        num: Each signal's expression before its divisor (``expr`` where there is none).
        div: Each signal's per-joint divisor (n,): ``expr = num / div``; ones where the signal
            is no quotient. A fast path that fills a cut column computes ``num`` then divides
            (the plain law's order of operations: a filter on its input has a zero rate
            exactly).
    """

    layout: ColumnLayout
    expr: dict[str, np.ndarray]
    value: dict[str, np.ndarray]
    num: dict[str, np.ndarray]
    div: dict[str, np.ndarray]

    def stack(self, names, *, values: bool = True) -> np.ndarray:
        """The forms of ``names`` stacked, (len(names) n, width); ``values=False``: ``expr``."""
        src = self.value if values else self.expr
        return np.vstack([src[k] for k in names])


def _columns(layout: ColumnLayout, compensated: bool) -> None:
    missing = [c for c in INPUTS if c not in layout.cols]
    if missing:
        raise ValueError(f"the layout lacks the law's input columns {missing}")
    has = [c in layout.cols for c in COMPENSATION]
    if any(has) and not all(has):
        raise ValueError(f"a layout has all of the compensation's columns {COMPENSATION} or none")
    if all(has) != compensated:
        raise ValueError("the compensation's columns and its gains go together: give both or "
                         "neither")  # fmt: skip


def _let(forms: LawForms, name: str, form: np.ndarray, over=None) -> np.ndarray:
    """Define signal ``name`` as ``form`` (divided by ``over``, per joint, if given); return
    what later signals read (its column where the layout cuts the law there)."""
    lay = forms.layout
    forms.num[name] = form
    forms.div[name] = np.broadcast_to(np.asarray(1.0 if over is None else over, float), lay.n)
    forms.expr[name] = form if over is None else form / forms.div[name].reshape(-1, 1)
    forms.value[name] = lay.var(name) if name in lay.cols else forms.expr[name]
    return forms.value[name]


def law_forms(layout: ColumnLayout, gains: Gains, robot: FlexibleJointRobot,
              compensation: np.ndarray | None = None) -> LawForms:  # fmt: skip
    """The observer + DSC law of ``gains`` on the nominal ``robot`` as forms over ``layout``.

    Args:
        layout: Must have the :data:`INPUTS` columns, and the :data:`COMPENSATION` columns
            if (and only if) ``compensation`` is given; a column named like a signal of
            :data:`SIGNALS` cuts the law there (module docstring).
        gains: Observer and controller gains.
        robot: The nominal model (its J, B, Km, F).
        compensation: The anti-windup gains c (4, n) (:func:`compensation_gains`); None: no
            compensation, ξ ≡ 0 (the paper's DSC).

    Raises:
        ValueError: an input column is missing, or the compensation's columns and gains do
            not go together.
    """
    _columns(layout, compensation is not None)
    g, r, d, V = gains.check_joints(robot.n, robot.joint_names), robot, layout.diag, layout.var
    zero = np.zeros((layout.n, layout.width))
    on = compensation is not None
    xi = [V(f"xi{i}") if on else zero for i in (1, 2, 3, 4)]
    c = np.asarray(compensation, dtype=float) if on else np.zeros((4, layout.n))
    forms = LawForms(layout=layout, expr={}, value={}, num={}, div={})
    let = functools.partial(_let, forms)
    q, qm = V("q"), V("qm")
    x1t = let("x1t", q - V("z1"))
    x3t = let("x3t", qm - V("z3"))
    v_hat = let("v_hat", V("z2") + d(g.l1, x1t))
    vm_hat = let("vm_hat", V("z4") + d(g.l2, x3t))
    s1 = let("s1", q - V("q_d") - xi[0])
    x2_bar = let("x2_bar", -d(g.k1, s1) - d(c[0], xi[0]) + V("v_d"))
    x2f_dot = let("x2f_dot", x2_bar - V("x2f"), over=g.tau2)
    s2 = let("s2", v_hat - V("x2f") - xi[1])
    let("a_c", -d(g.k2, s2) - d(c[1], xi[1]) + x2f_dot)
    let("tau_o", -d(r.F, v_hat) - d(r.Km, q - qm) + d(g.D2, x1t))
    friction = d(r.F, d(g.mu, v_hat) + d(1.0 - np.asarray(g.mu), V("x2f")))
    x3_bar = let("x3_bar", q + d(1.0 / r.Km, V("w_c") + friction - d(g.D2, x1t)))
    x3f_dot = let("x3f_dot", x3_bar - V("x3f"), over=g.tau3)
    s3 = let("s3", qm - V("x3f") - xi[2])
    x4_bar = let("x4_bar", -d(g.k3, s3) - d(c[2], xi[2]) + x3f_dot)
    x4f_dot = let("x4f_dot", x4_bar - V("x4f"), over=g.tau4)
    s4 = let("s4", vm_hat - V("x4f") - xi[3])
    u = let("u", d(r.B, vm_hat) + d(r.Km, qm - q)
            + d(r.J, -d(g.k4, s4) - d(c[3], xi[3]) - d(g.D4, x3t) + x4f_dot))  # fmt: skip
    u_applied = let("u_applied", u)
    let("z1_dot", v_hat + d(g.D1, x1t))
    let("z2_dot", V("w_o") + d(g.l1 * g.D1, x1t))
    let("z3_dot", vm_hat + d(g.D3, x3t))
    let("z4_dot", d(1.0 / r.J, u_applied - d(r.B, vm_hat) - d(r.Km, qm - q))
            + d(g.D4 + g.l2 * g.D3, x3t))  # fmt: skip
    let("km_xi3", d(r.Km, xi[2]))
    let("xi1_dot", -d(c[0], xi[0]) + xi[1])
    let("xi2_dot", -d(c[1], xi[1]) + (V("w_x") if on else zero))
    let("xi3_dot", -d(c[2], xi[2]) + xi[3])
    let("xi4_dot", -d(c[3], xi[3]) + d(1.0 / r.J, u_applied - u))
    assert tuple(forms.expr) == SIGNALS
    return forms
