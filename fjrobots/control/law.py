"""The observer (7)-(14) and the DSC law (20)-(32) written once, as affine forms: the single
description both fast paths are built from.

The plain code (:mod:`fjrobots.control.observer`, :mod:`fjrobots.control.controller`) is the
readable reference. For speed, the fused closed loop
(:class:`~fjrobots.simulation.fused.FusedClosedLoop`) and the real-time controller's fast path
(:class:`~fjrobots.control.realtime.RealTimeDSC`, ``fast=True``) use the fact that every signal
of the law is *affine* in the state, the measurement, the reference and two rigid-body terms,
which the fast paths compute with Pinocchio::

    w_o = aba(q, v̂, τ_o)      (observer, eq 12)        w_c = rnea(q, v̂, a_c)   (law, eq 24)

:func:`law_forms` writes each signal of the law (names in :data:`SIGNALS`) as a matrix over the
*columns* of a :class:`ColumnLayout`: named blocks of n entries each. The two fast paths differ
only in their layouts (and in what they do with the forms):

- the fused loop's columns are the closed-loop state, [q_d, q̇_d] and the plant's and the
  law's rigid-body terms; every signal is expanded down to those columns and the whole loop
  becomes one map;
- the real-time path also has columns for some of the law's *own* signals (the filter rates,
  the applied torque): a layout that has a column named like a signal "cuts" the law there,
  i.e. later signals read that column instead of the signal's expression, and the fast path
  fills the column itself (from ``expr[name]``, or, for the applied torque, from the loop).

The law (the names are the keys of :attr:`LawForms.expr`), n joints, every product per joint::

    x1t = q - z1                     x3t = qm - z3                                    (7)-(10)
    v_hat = z2 + l1 x1t              vm_hat = z4 + l2 x3t
    x2_bar = -k1 (q - q_d) + q̇_d     x2f_dot = (x2_bar - x2f) / tau2              (20), (21)
    a_c = -k2 (v_hat - x2f) + x2f_dot                                              (22), (24)
    tau_o = -F v_hat - Km (q - qm) + D2 x1t                                             (12)
    x3_bar = q + Km^-1 (w_c + F v_hat - D2 x1t)    x3f_dot = (x3_bar - x3f) / tau3  (24), (25)
    x4_bar = -k3 (qm - x3f) + x3f_dot              x4f_dot = (x4_bar - x4f) / tau4  (28), (29)
    u = B vm_hat + Km (qm - q) + J (-k4 (vm_hat - x4f) - D4 x3t + x4f_dot)               (32)
    u_applied = u          (the torque the observer integrates; see RealTimeDSC.applied)
    z1_dot = v_hat + D1 x1t          z2_dot = w_o + l1 D1 x1t                     (11), (12)
    z3_dot = vm_hat + D3 x3t                                                            (13)
    z4_dot = J^-1 (u_applied - B vm_hat - Km (qm - q)) + (D4 + l2 D3) x3t               (14)

Every (n, n) block of every form is diagonal (gains and flexible-joint parameters act joint by
joint; the coupling is inside the rigid-body terms), so the fast paths apply them as
compiled block-diagonal kernels (:mod:`fjrobots.control.kernels`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only; the plant pulls in Pinocchio
    from fjrobots.control.gains import Gains
    from fjrobots.model.plant import FlexibleJointRobot

__all__ = [
    "FILTER_RATES",
    "INPUTS",
    "OBSERVER_RATES",
    "RIGID_BODY_TERMS",
    "SIGNALS",
    "ColumnLayout",
    "LawForms",
    "law_forms",
]

#: Columns every layout must have: the controller state, the measurement, the reference
#: sample and the two rigid-body terms.
INPUTS = ("z1", "z2", "z3", "z4", "x2f", "x3f", "x4f", "q", "qm", "q_d", "v_d", "w_o", "w_c")

#: The signals of the law, in the order they are defined (each reads only earlier ones).
SIGNALS = (
    "x1t", "x3t", "v_hat", "vm_hat", "x2_bar", "x2f_dot", "a_c", "tau_o", "x3_bar",
    "x3f_dot", "x4_bar", "x4f_dot", "u", "u_applied", "z1_dot", "z2_dot", "z3_dot", "z4_dot",
)  # fmt: skip

#: The observer's and the filters' rates: dz/dt and dxf/dt.
OBSERVER_RATES = ("z1_dot", "z2_dot", "z3_dot", "z4_dot")
FILTER_RATES = ("x2f_dot", "x3f_dot", "x4f_dot")

#: The rigid-body terms: column -> (Pinocchio algorithm, velocity signal, third argument).
#: The first argument is always the measured q.
RIGID_BODY_TERMS = {"w_o": ("aba", "v_hat", "tau_o"), "w_c": ("rnea", "v_hat", "a_c")}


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
            columns), shape (n, width).
        value: What later signals read: the column where the layout cuts the law, else
            ``expr``.
    """

    layout: ColumnLayout
    expr: dict[str, np.ndarray]
    value: dict[str, np.ndarray]

    def stack(self, names, *, values: bool = True) -> np.ndarray:
        """The forms of ``names`` stacked, (len(names) n, width); ``values=False``: ``expr``."""
        src = self.value if values else self.expr
        return np.vstack([src[k] for k in names])


def law_forms(layout: ColumnLayout, gains: Gains, robot: FlexibleJointRobot) -> LawForms:
    """The observer + DSC law of ``gains`` on the nominal ``robot`` as forms over ``layout``.

    Args:
        layout: Must have the :data:`INPUTS` columns; a column named like a signal of
            :data:`SIGNALS` cuts the law there (module docstring).
        gains: Observer and controller gains.
        robot: The nominal model (its J, B, Km, F).

    Raises:
        ValueError: an input column is missing.
    """
    missing = [c for c in INPUTS if c not in layout.cols]
    if missing:
        raise ValueError(f"the layout lacks the law's input columns {missing}")
    g, r, d, V = gains.check_joints(robot.n, robot.joint_names), robot, layout.diag, layout.var
    def over(form: np.ndarray, tau) -> np.ndarray:  # form / tau, per joint
        return form / np.asarray(tau, dtype=float).reshape(-1, 1)

    expr: dict[str, np.ndarray] = {}
    value: dict[str, np.ndarray] = {}

    def let(name: str, form: np.ndarray) -> np.ndarray:
        expr[name] = form
        value[name] = V(name) if name in layout.cols else form
        return value[name]

    q, qm = V("q"), V("qm")
    x1t = let("x1t", q - V("z1"))
    x3t = let("x3t", qm - V("z3"))
    v_hat = let("v_hat", V("z2") + d(g.l1, x1t))
    vm_hat = let("vm_hat", V("z4") + d(g.l2, x3t))
    x2_bar = let("x2_bar", -d(g.k1, q - V("q_d")) + V("v_d"))
    x2f_dot = let("x2f_dot", over(x2_bar - V("x2f"), g.tau2))
    let("a_c", -d(g.k2, v_hat - V("x2f")) + x2f_dot)
    let("tau_o", -d(r.F, v_hat) - d(r.Km, q - qm) + d(g.D2, x1t))
    x3_bar = let("x3_bar", q + d(1.0 / r.Km, V("w_c") + d(r.F, v_hat) - d(g.D2, x1t)))
    x3f_dot = let("x3f_dot", over(x3_bar - V("x3f"), g.tau3))
    x4_bar = let("x4_bar", -d(g.k3, qm - V("x3f")) + x3f_dot)
    x4f_dot = let("x4f_dot", over(x4_bar - V("x4f"), g.tau4))
    u = let("u", d(r.B, vm_hat) + d(r.Km, qm - q)
            + d(r.J, -d(g.k4, vm_hat - V("x4f")) - d(g.D4, x3t) + x4f_dot))  # fmt: skip
    u_applied = let("u_applied", u)
    let("z1_dot", v_hat + d(g.D1, x1t))
    let("z2_dot", V("w_o") + d(g.l1 * g.D1, x1t))
    let("z3_dot", vm_hat + d(g.D3, x3t))
    let("z4_dot", d(1.0 / r.J, u_applied - d(r.B, vm_hat) - d(r.Km, qm - q))
            + d(g.D4 + g.l2 * g.D3, x3t))  # fmt: skip
    assert tuple(expr) == SIGNALS
    return LawForms(layout=layout, expr=expr, value=value)
