"""The closed loop as *one affine map plus three rigid-body calls*: the fast path.

Everything in the plant (3)-(6), the observer (11)-(14) and the DSC law (20)-(32) is affine in
the state y, the reference sample r = [q_d, q̇_d] and three rigid-body terms:

    w_p = aba_plant(q, v, Km (qm - q) - F v)                        (link acceleration)
    w_o = aba_nominal(q, v̂, -F v̂ - Km (q - qm) + D2 x̃1)           (observer, eq 12)
    w_c = rnea_nominal(q, v̂, -k2 S2 + ẋ2f)                         (controller, eq 24)

whose inputs are themselves affine in [y, r]. So with X = [y, r, w_p, w_o, w_c]::

    pinocchio inputs = P @ [y, r]          ẏ = E @ X          u = U @ X

P, E, U are built once (:func:`loop_maps`): the observer and law rows from the one description
of the law, :func:`fjrobots.control.law.law_forms` (shared with the real-time fast path), the
plant rows from the one description of the plant, :mod:`fjrobots.model.plant` (shared with the
sampled loop's compiled RK45 and the linearised check). Every (n, n) block of them is
diagonal (gains and parameters act joint by joint, the coupling is inside Pinocchio), so they
are applied as compiled block-diagonal kernels (:mod:`fjrobots.control.kernels`), O(blocks n).
One evaluation is two such kernels and three Pinocchio calls; a batch of states (the Radau
stages, the recorded samples) goes to Pinocchio's ``abaInParallel``/``rneaInParallel`` in one
call each. The exact Jacobian follows from Pinocchio's analytic derivatives
(``computeABADerivatives``, ``computeRNEADerivatives``) by the chain rule.

:class:`FusedClosedLoop` is checked against the plain, one-concept-per-module
:class:`~fjrobots.simulation.closed_loop.ClosedLoop` in the tests (same ẏ, same u, Jacobian against
finite differences). It needs Pinocchio models (both backends' models are Pinocchio); the analytic
backend uses the plain loop.
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin

from fjrobots.control import law
from fjrobots.model.rigid_body import PinocchioModel
from fjrobots.reference.joint import SinusoidReference
from fjrobots.simulation.closed_loop import ClosedLoop, StateLayout

__all__ = ["FusedClosedLoop", "loop_maps", "supports_fused"]

K = None  # fjrobots.control.kernels, imported on first use (numba is slow to import)


def _kernels():
    global K
    if K is None:
        from fjrobots.control import kernels

        K = kernels
    return K


_HAS_PARALLEL = hasattr(pin, "abaInParallel") and hasattr(pin, "rneaInParallel")
#: Batches from this size on (the recorded samples) use both cores in Pinocchio's
#: parallel calls (the recorded samples of a run).
_THREADED_BATCH = 512
_THREADS = max(1, min(2, os.cpu_count() or 1))

#: X's blocks: the closed-loop state, the reference sample, the three rigid-body terms.
_COLS = (*StateLayout.NAMES, "q_d", "v_d", "w_p", "w_o", "w_c")


def supports_fused(loop: ClosedLoop) -> bool:
    """True if plant and nominal models are Pinocchio models that Pinocchio's ABA takes (no
    mimic joint: :attr:`~fjrobots.model.rigid_body.PinocchioModel.has_mimic`)."""
    return all(isinstance(r, PinocchioModel) and not r.has_mimic
               for r in (loop.plant.rigid, loop.observer.robot.rigid))  # fmt: skip


def loop_maps(loop: ClosedLoop) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closed loop's maps (P, E, U) over X = [y, q_d, q̇_d, w_p, w_o, w_c] (16n).

    The observer and the law come from :func:`fjrobots.control.law.law_forms` (no signal cut:
    everything expanded down to X); the plant (3)-(6) from its one description,
    :meth:`~fjrobots.model.plant.FlexibleJointRobot.forms`: w_p = aba_plant(q, v, τ_p) with
    τ_p its link torque, under the law's torque.

    Returns:
        P (6n, 16n): the Pinocchio inputs [q, v, τ_p, v̂, τ_o, a_c]; E (11n, 16n): ẏ;
        U (n, 16n): the torque u.
    """
    layout = law.ColumnLayout(loop.layout.n, _COLS)
    forms = law.law_forms(layout, loop.observer.gains, loop.observer.robot)
    V = layout.var
    u = forms.value["u_applied"]  # = u: the ideal loop applies the law's torque
    tau_p, plant_rates = loop.plant.forms(V("q"), V("v"), V("qm"), V("vm"), u, V("w_p"))
    E = np.vstack([plant_rates, forms.stack(law.OBSERVER_RATES), forms.stack(law.FILTER_RATES)])
    P = np.vstack([V("q"), V("v"), tau_p, forms.value["v_hat"], forms.value["tau_o"],
                   forms.value["a_c"]])  # fmt: skip
    return P, E, forms.value["u"]


class FusedClosedLoop:
    """Drop-in ``fun(t, y)`` equal to :class:`ClosedLoop`, with an exact ``jac(t, y)``.

    Args:
        loop: The plain closed loop to fuse (its plant, observer, controller, reference).
    """

    def __init__(self, loop: ClosedLoop) -> None:
        if not supports_fused(loop):
            raise TypeError("FusedClosedLoop needs Pinocchio models for plant and nominal model")
        self.plain = loop
        self.layout = loop.layout
        self.reference = loop.reference
        self.n = loop.layout.n
        self._pm, self._nm = loop.plant.rigid.model, loop.observer.robot.rigid.model
        self._pd, self._nd = self._pm.createData(), self._nm.createData()
        self.nfev = 0
        self.njev = 0
        _kernels()
        P, E, U = loop_maps(loop)
        self._jacobian_maps(P, E)
        self._compile(P, E, U)
        self._workspaces()
        # Load the compiled kernels now (on the first loop of a process), not mid-run.
        self(0.0, np.zeros(11 * self.n))
        self.stages(np.zeros(3), np.zeros((3, 11 * self.n)))
        self.jac(0.0, np.zeros(11 * self.n))
        self.nfev = self.njev = 0

    def _jacobian_maps(self, P: np.ndarray, E: np.ndarray) -> None:
        """The maps' parts the exact Jacobian uses: P on y, E on [y, r] and on w."""
        n = self.n
        m = 13 * n  # P only reads [y, r]
        assert not P[:, m:].any()
        self._P_y = np.ascontiguousarray(P[:, : 11 * n])
        self._E_y = np.ascontiguousarray(E[:, : 11 * n])
        self._E_w = np.ascontiguousarray(E[:, m:])

    def _compile(self, P: np.ndarray, E: np.ndarray, U: np.ndarray) -> None:
        """The maps as block-diagonal coefficients over X's blocks (y 11, r 2 or 3, w 3).

        For a SinusoidReference, r = [cos(ω t + φ), sin(ω t + φ), 1] (3n) and the maps
        absorb q_d = offset + A cos, q̇_d = -A ω sin: sampling is then one multiply-add and one
        cos over 2n angles (sin x = cos(x - π/2)), written straight into X.
        """
        n, ref = self.n, self.reference
        self._sinusoid = type(ref) is SinusoidReference
        m = 13 * n
        self._omega2 = self._phase2 = np.zeros(2 * n)
        if self._sinusoid:

            def fold(M):
                qd, vd = M[:, 11 * n : 12 * n], M[:, 12 * n : 13 * n]
                return np.hstack([M[:, : 11 * n], qd * ref.amplitude,
                                  vd * (-ref.amplitude * ref.omega), qd * ref.offset,
                                  M[:, 13 * n :]])  # fmt: skip

            P, E, U = fold(P), fold(E), fold(U)
            m = 14 * n
            self._omega2 = np.concatenate((ref.omega, ref.omega))
            self._phase2 = np.concatenate((ref.phase, ref.phase - np.pi / 2))
        assert not P[:, m:].any()
        self._nblocks = m // n + 3
        self._wb = m // n
        self._CP = K.block_diagonal(P[:, :m], n)
        self._CE = K.block_diagonal(E, n)
        self._CU = K.block_diagonal(U, n)
        # Which of w_p, w_o, w_c each output map reads: u (the law) reads w_c only (a
        # controller never sees the plant's acceleration), so recording u skips two of the
        # three rigid-body calls per sample.
        self._E_reads = tuple(bool(E[:, m + i * n : m + (i + 1) * n].any()) for i in range(3))
        self._U_reads = tuple(bool(U[:, m + i * n : m + (i + 1) * n].any()) for i in range(3))

    def _workspaces(self) -> None:
        n = self.n
        self._pools: dict = {}  # threads -> Pinocchio ModelPools (plant, nominal)
        self._t1 = np.empty(1)
        X1, p1 = np.empty((1, self._nblocks, n)), np.empty((6, n, 1))
        self._ws1 = (X1, p1, tuple(p1[i, :, 0] for i in range(6)))
        self._ws: dict = {}  # batch size -> (X, p, views of p): workspaces of _batch

    # --- fun(t, y) -----------------------------------------------------------------------
    def _inputs(self, t: float, y: np.ndarray) -> tuple:
        """[y, r(t)] into the one-state workspace; returns the Pinocchio inputs (q, v, τ_p,
        v̂, τ_o, a_c), views of (n,) each."""
        ts = self._t1
        ts[0] = t
        X, p, views = self._ws1
        if not self._sinusoid:
            ref = self.reference.sample(t)
            X[0, 11], X[0, 12] = ref.q, ref.v
        K.loop_inputs(X, y.reshape(1, -1), ts, self._omega2, self._phase2, self._sinusoid,
                      self._CP, p)  # fmt: skip
        return views

    def _one(self, t: float, y: np.ndarray, C_out: np.ndarray) -> np.ndarray:
        q, v, tau_p, vh, tau_o, a_c = self._inputs(t, y)
        out = np.empty(C_out.shape[0] * self.n)  # new: solvers keep the rates they are given
        K.loop_output(self._ws1[0], self._wb, pin.aba(self._pm, self._pd, q, v, tau_p),
                      pin.aba(self._nm, self._nd, q, vh, tau_o),
                      pin.rnea(self._nm, self._nd, q, vh, a_c), C_out, out)  # fmt: skip
        return out

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        self.nfev += 1
        return self._one(t, y, self._CE)

    def torque(self, t: float, y: np.ndarray) -> np.ndarray:
        """u at (t, y), shape (n,) (same value as the plain controller's)."""
        return self._one(t, y, self._CU)

    # --- batches: the three Radau stages, and the recorded samples ---------------------
    def _batch(self, ts: np.ndarray, Y: np.ndarray, C_out: np.ndarray,
               reads: tuple[bool, bool, bool]) -> np.ndarray:  # fmt: skip
        """C_out applied to X = [y_i, r(t_i), w_i] for b states at once, shape (b, rows n).

        The affine maps run as compiled block-diagonal kernels (:mod:`fjrobots.control.kernels`),
        the three rigid-body terms as Pinocchio's ``abaInParallel``/``rneaInParallel`` (or
        ``aba``/``rnea`` for a single state).

        Args:
            ts: Times [s], shape (b,).
            Y: States, shape (b, 11n).
            C_out: Block-diagonal coefficients of the output map (E or U).
            reads: Whether C_out reads w_p, w_o, w_c; a term it does not read is not
                computed (zeros in its place).
        """
        n = self.n
        b = ts.shape[0]
        ws = self._ws.get(b)
        if ws is None:  # a workspace per batch size used in a loop (Radau's 3 or 5 stages)
            X, p = np.empty((b, self._nblocks, n)), np.empty((6, n, b))
            views = tuple(p[i, :, 0] for i in range(6)) if b == 1 else tuple(p)
            ws = (X, p, views)
            if b <= 5:
                self._ws[b] = ws
        X, p, (q, v, tau_p, vh, tau_o, a_c) = ws
        if not self._sinusoid:
            ref = self.reference.sample(ts)
            X[:, 11] = np.asarray(ref.q).reshape(b, n)
            X[:, 12] = np.asarray(ref.v).reshape(b, n)
        K.loop_inputs(X, Y, ts, self._omega2, self._phase2, self._sinusoid, self._CP, p)
        read_p, read_o, read_c = reads
        if b == 1:
            wp = pin.aba(self._pm, self._pd, q, v, tau_p)[:, None] if read_p else None
            wo = pin.aba(self._nm, self._nd, q, vh, tau_o)[:, None] if read_o else None
            wc = pin.rnea(self._nm, self._nd, q, vh, a_c)[:, None] if read_c else None
        elif not _HAS_PARALLEL:  # a Pinocchio built without its parallel module
            cols = [(p[:, :, s].copy()) for s in range(b)]
            wp = np.column_stack([pin.aba(self._pm, self._pd, c[0], c[1], c[2])
                                  for c in cols]) if read_p else None  # fmt: skip
            wo = np.column_stack([pin.aba(self._nm, self._nd, c[0], c[3], c[4])
                                  for c in cols]) if read_o else None  # fmt: skip
            wc = np.column_stack([pin.rnea(self._nm, self._nd, c[0], c[3], c[5])
                                  for c in cols]) if read_c else None  # fmt: skip
        else:
            threads = _THREADS if b >= _THREADED_BATCH else 1
            pools = self._pools.get(threads)
            if pools is None:
                pools = self._pools[threads] = (
                    pin.ModelPool(self._pm, threads), pin.ModelPool(self._nm, threads))
            pp, pn = pools
            # (n, b); Pinocchio returns a 1-joint robot's batch as a vector
            wp = pin.abaInParallel(threads, pp, q, v, tau_p).reshape(n, b) if read_p else None
            wo = pin.abaInParallel(threads, pn, q, vh, tau_o).reshape(n, b) if read_o else None
            wc = pin.rneaInParallel(threads, pn, q, vh, a_c).reshape(n, b) if read_c else None
        if wp is None or wo is None or wc is None:  # terms the map does not read: zeros
            zeros = np.zeros((n, b))
            wp, wo, wc = (zeros if w is None else w for w in (wp, wo, wc))
        out = np.empty((b, C_out.shape[0] * n))
        K.loop_outputs(X, self._wb, wp, wo, wc, C_out, out)
        return out

    def stages(self, ts: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """ẏ at b states in one batch.

        Args:
            ts: Times [s], shape (b,).
            Y: States, shape (b, 11n).

        Returns:
            ẏ, shape (b, 11n).
        """
        self.nfev += ts.shape[0]
        return self._batch(ts, Y, self._CE, self._E_reads)

    def torques(self, ts: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """u at b states, shape (b, n) (row i equals ``torque(ts[i], Y[i])``)."""
        ts = np.ascontiguousarray(ts, dtype=float)
        return self._batch(ts, np.ascontiguousarray(Y, dtype=float), self._CU, self._U_reads)

    # --- jac(t, y) -----------------------------------------------------------------------
    def jac(self, t: float, y: np.ndarray) -> np.ndarray:
        """Exact ∂ẏ/∂y (11n, 11n) from Pinocchio's analytic derivatives (the chain rule in
        one compiled kernel, :func:`fjrobots.control.kernels.loop_jacobian`)."""
        self.njev += 1
        q, v, tau_p, vh, tau_o, a_c = self._inputs(t, y)
        dq_p, dv_p, dtau_p = pin.computeABADerivatives(self._pm, self._pd, q, v, tau_p)
        dq_o, dv_o, dtau_o = pin.computeABADerivatives(self._nm, self._nd, q, vh, tau_o)
        dq_c, dv_c, da_c = pin.computeRNEADerivatives(self._nm, self._nd, q, vh, a_c)
        out = np.empty((11 * self.n, 11 * self.n))  # new: solvers keep the Jacobian given
        K.loop_jacobian(self._E_y, self._E_w, self._P_y, dq_p, dv_p, dtau_p, dq_o, dv_o,
                        dtau_o, dq_c, dv_c, da_c, out)  # fmt: skip
        return out

    def jac_reference(self, t: float, y: np.ndarray) -> np.ndarray:
        """:meth:`jac` written out in NumPy (the chain rule term by term; the tests hold the
        compiled kernel to it)."""
        n = self.n
        q, v, tau_p, vh, tau_o, a_c = self._inputs(t, y)
        Py = self._P_y
        rows_q, rows_v, rows_tp = Py[:n], Py[n : 2 * n], Py[2 * n : 3 * n]
        rows_vh, rows_to, rows_a = Py[3 * n : 4 * n], Py[4 * n : 5 * n], Py[5 * n :]
        dq_p, dv_p, dtau_p = pin.computeABADerivatives(self._pm, self._pd, q, v, tau_p)
        dWp = dq_p @ rows_q + dv_p @ rows_v + _sym_upper(dtau_p) @ rows_tp
        dq_o, dv_o, dtau_o = pin.computeABADerivatives(self._nm, self._nd, q, vh, tau_o)
        dWo = dq_o @ rows_q + dv_o @ rows_vh + _sym_upper(dtau_o) @ rows_to
        dq_c, dv_c, da_c = pin.computeRNEADerivatives(self._nm, self._nd, q, vh, a_c)
        dWc = dq_c @ rows_q + dv_c @ rows_vh + _sym_upper(da_c) @ rows_a
        Ew = self._E_w
        return (self._E_y + Ew[:, :n] @ dWp + Ew[:, n : 2 * n] @ dWo
                + Ew[:, 2 * n :] @ dWc)  # fmt: skip


def _sym_upper(A: np.ndarray) -> np.ndarray:
    """Pinocchio fills only the upper triangle of M and M^-1 in its derivative routines."""
    return np.triu(A) + np.triu(A, 1).T
