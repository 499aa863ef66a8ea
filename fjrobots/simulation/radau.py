"""Lean Radau IIA integrators (3 stages, order 5; 5 stages, order 9) for small dense
systems with an exact Jacobian.

With 3 stages this is ``scipy.integrate.Radau``'s method, step by step: the same Butcher
tableau and eigen-decomposition, the same simplified Newton iteration and its convergence
test, the same embedded error estimate, step-size controller (Gustafsson's predictive rule)
and Jacobian reuse policy, and the same collocation polynomial as dense output. One change:
the LU factors are renewed whenever the step differs from the one they were made for (scipy
keeps them when it cuts a step to reach ``t_bound`` or ``max_step``). With 5 stages
(``s=5``, the ``Radau9`` method) the same algorithm runs on the order-9 tableau, its Newton
increments measured in the stage states' units (see :class:`RadauTableau`). What differs
from scipy otherwise is the bookkeeping, which for the paper's 33-state loop costs scipy
several times the right-hand side per step (benchmarks/README.md):

- the s stages of a Newton iteration are evaluated in *one* batched call,
  ``stages(ts (s,), Y (s, m)) -> F (s, m)`` (the fused closed loop does it with Pinocchio's
  ``abaInParallel``/``rneaInParallel``), instead of s;
- the per-step algebra (Newton update with the LU solves, error estimate, dense output and
  sampling) runs in compiled kernels (:mod:`fjrobots.simulation.radau_kernels`, numba), the LU
  factorisations in LAPACK (``getrf``), without ``scipy.linalg``'s input checks;
- scalars stay Python floats, buffers are reused.

The tests check it against closed-form solutions, ``scipy.integrate.Radau`` (its constants,
its steps, its solution) and tighter runs of the paper's loop (:mod:`tests.test_radau`).

Reference: E. Hairer, G. Wanner, *Solving Ordinary Differential Equations II*, Sec. IV.8.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lapack

__all__ = ["RadauResult", "RadauTableau", "load_kernels", "radau_integrate", "radau_tableau"]


@dataclass(frozen=True)
class RadauTableau:
    """The s-stage Radau IIA method (order 2s - 1) in the form the integrator uses.

    Attributes:
        s: Stages (3: order 5, scipy's method; 5: order 9).
        C: Collocation nodes, (s,), C[-1] = 1.
        T, TI: A^-1 = T MU TI with TI = T^-1, (s, s).
        MU: Real block-diagonal: A^-1's real eigenvalue, then per complex pair a 2x2 block
            [[a, b], [-b, a]] for the eigenvalue a + ib, (s, s).
        mu_pairs: a - ib per pair (the complex systems' shifts), (npairs,).
        E: Error estimate: err = (MU[0,0]/h I - J)^-1 (f0 + E Z / h), (s,).
        P: Dense output: y(t_old + x h) = y_old + sum_k (Z^T P)[:, k] x^(k+1), (s, s).
        newton_maxiter: Simplified-Newton iterations allowed per step.
        newton_norm_in_z: Measure the Newton increments in Z = T W (s = 5: TI's entries reach
            33, and increments in W would ask for 30x more than the tolerance) or, as scipy
            for s = 3, in W.
    """

    s: int
    C: np.ndarray
    T: np.ndarray
    TI: np.ndarray
    MU: np.ndarray
    mu_pairs: np.ndarray
    E: np.ndarray
    P: np.ndarray
    newton_maxiter: int
    newton_norm_in_z: bool


def radau_tableau(s: int) -> RadauTableau:
    """The coefficients of the s-stage Radau IIA method, computed (s odd: 3 or 5).

    Nodes: the zeros of d^(s-1)/dx^(s-1) [x^(s-1) (x-1)^s]; A by integrating the Lagrange
    basis; the embedded error estimate (Hairer & Wanner IV.8) from the order-s quadrature on
    the nodes (0, C) with weight gamma0 = 1 / (A^-1's real eigenvalue) at 0. For s = 3 this is
    scipy's tableau (its E and P are reproduced to rounding: tests/test_radau.py).
    """
    from numpy.polynomial import polynomial as npp

    if s not in (3, 5):
        raise ValueError(f"Radau IIA with {s} stages is not provided; use 3 or 5.")
    d = npp.polyder(npp.polymul(npp.polypow([0.0, 1.0], s - 1), npp.polypow([-1.0, 1.0], s)),
                    s - 1)  # fmt: skip
    c = np.sort(np.real(npp.polyroots(d)))
    c[-1] = 1.0
    A = np.empty((s, s))
    for j in range(s):
        lj = np.array([1.0])
        for k in range(s):
            if k != j:
                lj = npp.polymul(lj, np.array([-c[k], 1.0]) / (c[j] - c[k]))
        A[:, j] = npp.polyval(c, npp.polyint(lj))
    Ainv = np.linalg.inv(A)
    ev, V = np.linalg.eig(Ainv)
    r = int(np.argmin(np.abs(ev.imag)))
    pairs = [i for i in range(s) if ev[i].imag > 1e-12]
    pairs.sort(key=lambda i: ev[i].real)
    # Eigenvectors scaled so that their last entry is 1 (T[-1] = [1, 1, 0, 1, 0, ...], as
    # scipy's): W = TI Z is then in the units of Z, which the Newton test relies on.
    cols = [(V[:, r] / V[-1, r]).real]
    for i in pairs:
        v = V[:, i] / V[-1, i]
        cols += [v.real, v.imag]
    T = np.column_stack(cols)
    TI = np.linalg.inv(T)
    MU = TI @ Ainv @ T
    MU[np.abs(MU) < 1e-12 * np.abs(MU).max()] = 0.0
    mu_pairs = np.array([MU[1 + 2 * p, 1 + 2 * p] - 1j * MU[1 + 2 * p, 2 + 2 * p]
                         for p in range(len(pairs))])  # fmt: skip
    mu_real = MU[0, 0]
    g0 = 1.0 / mu_real
    M = np.array([c ** (k - 1) for k in range(1, s + 1)])
    b_hat = np.linalg.solve(M, [1.0 / k - (g0 if k == 1 else 0.0) for k in range(1, s + 1)])
    e = b_hat @ Ainv
    e[-1] -= 1.0
    Vand = np.array([[ci ** (k + 1) for k in range(s)] for ci in c])
    return RadauTableau(s=s, C=c, T=T, TI=TI, MU=MU, mu_pairs=mu_pairs, E=e * mu_real,
                        P=np.linalg.inv(Vand).T, newton_maxiter=6 if s == 3 else 7,
                        newton_norm_in_z=s != 3)  # fmt: skip


_TABLEAUX: dict[int, RadauTableau] = {}


def tableau(s: int) -> RadauTableau:
    """:func:`radau_tableau`, computed once per s."""
    if s not in _TABLEAUX:
        _TABLEAUX[s] = radau_tableau(s)
    return _TABLEAUX[s]


EPS = float(np.finfo(float).eps)
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0

Stages = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass
class RadauResult:
    """What :func:`radau_integrate` returns.

    Attributes:
        y: The solution at the requested times reached, shape (k, m), k <= len(t_out).
        success: True if t_out[-1] was reached.
        message: Why the run stopped, if it did not succeed.
        stats: nfev (right-hand sides, a batch of s stages counting s), njev, nlu, nsteps
            (accepted), nrejected.
        error: The exception ``on_step`` raised, if that ended the run.
    """

    y: np.ndarray
    success: bool
    message: str = ""
    stats: dict = field(default_factory=dict)
    error: Exception | None = None


def load_kernels(s: int = 3) -> None:
    """Load (or, once per installation, compile) the compiled kernels the s-stage integrator
    uses, by calling each on a two-state system with the argument types of a run (one
    signature each), once per process."""
    from fjrobots.simulation import radau_kernels as K

    tab = tableau(s)
    m = 2  # (a 1x1 array is C- and F-contiguous: numba would type getrf's factor as C)
    y = np.ones(m)
    W, Y, dW = np.zeros((s, m)), np.zeros((s, m)), np.zeros((s, m))
    lr, pr = np.eye(m, order="F"), np.zeros(m, dtype=np.int32)  # as getrf gives them
    lcs, pcs = (np.ones((len(tab.mu_pairs), m, m), dtype=complex),
                np.zeros((len(tab.mu_pairs), m), dtype=np.int32))
    K.radau_begin(np.empty((0, s)), y, y, 0.0, 1.0, 0.0, 1.0, 1e-6, 1e-6, tab.C, tab.TI, tab.MU,
                  np.empty(s), np.empty(m), np.empty((s, s)), W, Y)  # fmt: skip
    K.radau_newton(np.zeros((s, m)), W, tab.MU, tab.TI, tab.T, lr, pr, lcs, pcs, y, y, dW, Y,
                   tab.newton_norm_in_z)  # fmt: skip
    K.radau_error(W, tab.T, tab.E, 1.0, y, y, lr, pr, 1e-6, 1e-6, np.empty(m), np.empty(m),
                  np.empty(m))  # fmt: skip
    Q = np.zeros((m, s))
    K.radau_dense(W, tab.T, tab.P, Q)
    K.radau_sample(np.zeros((2, m)), 1, np.array([0.0, 1.0]), 0.0, 1.0, y, Q, 1.0, y)
    err = np.zeros(m)
    K.lu_solve(lr, pr, err)


def _rms(x: np.ndarray) -> float:
    x = x.reshape(-1)
    return math.sqrt(float(np.dot(x, x)) / x.size)


def radau_integrate(
    fun: Callable[[float, np.ndarray], np.ndarray],
    jac: Callable[[float, np.ndarray], np.ndarray],
    y0: np.ndarray,
    t_out: np.ndarray,
    *,
    rtol: float,
    atol: float,
    max_step: float = math.inf,
    stages: Stages | None = None,
    on_step: Callable[[float, np.ndarray], None] | None = None,
    s: int = 3,
) -> RadauResult:
    """Integrate y' = fun(t, y) from t_out[0] to t_out[-1], sampling y at ``t_out``.

    Args:
        fun: Right-hand side, ``fun(t, y) -> (m,)``.
        jac: Its Jacobian, ``jac(t, y) -> (m, m)``.
        y0: State at t_out[0], shape (m,).
        t_out: Increasing sample times [s], shape (N,).
        rtol, atol: Tolerances (scalars), as in ``scipy.integrate.solve_ivp``.
        max_step: Largest step [s].
        stages: Batched right-hand side ``stages(ts (s,), Y (s, m)) -> (s, m)``; by default
            s calls of ``fun``.
        on_step: Called as ``on_step(t, y)`` after every accepted step; an exception it
            raises (e.g. a divergence check) ends the run and is returned as ``error``.
        s: Stages: 3 (order 5, scipy's method, the default) or 5 (order 9: far fewer steps
            at a given tolerance on smooth solutions; see benchmarks/README.md).

    Returns:
        A :class:`RadauResult`; on failure ``y`` holds the samples reached.
    """
    if stages is None:

        def stages(ts: np.ndarray, Y: np.ndarray) -> np.ndarray:
            return np.stack([fun(float(ts[i]), Y[i]) for i in range(Y.shape[0])])

    run = _RadauRun(fun, jac, stages, y0, t_out, rtol=rtol, atol=atol, max_step=max_step,
                    on_step=on_step, s=s)  # fmt: skip
    return run.run()


class _RadauRun:
    """One :func:`radau_integrate` call: its constants, buffers and step state.

    The steps of the algorithm are the methods: :meth:`_first_step` (the initial step size),
    :meth:`_factor` (the LU factors for h), :meth:`_newton` (the simplified Newton iteration
    on the collocation system), :meth:`_solve` (Newton with a Jacobian refresh on failure),
    :meth:`_step` (one accepted step: shrink on Newton failure, reject on the error estimate),
    :meth:`_accept` (advance, next step size, dense output, sampling).
    """

    def __init__(self, fun, jac, stages, y0, t_out, *, rtol, atol, max_step, on_step, s):
        from fjrobots.simulation import radau_kernels  # numba: imported on first use

        self.K = radau_kernels
        self.fun, self.jac, self.stages, self.on_step = fun, jac, stages, on_step
        self.rtol, self.atol, self.max_step = rtol, atol, max_step
        self.y = np.array(y0, dtype=float)
        self.t_out = np.ascontiguousarray(t_out, dtype=float)
        m = self.m = self.y.size
        self.s = s
        self.tab = tab = tableau(s)
        self.mu_real = float(tab.MU[0, 0])
        self.expo = 1.0 / (s + 1)  # the error estimate is O(h^(s+1))
        self.newton_tol = max(10 * EPS / rtol, min(0.03, rtol**0.5))
        self.nfev = self.njev = self.nlu = self.nsteps = self.nrej = 0
        self.t = float(self.t_out[0])
        self.t_bound = float(self.t_out[-1])
        self.ys = np.empty((self.t_out.size, m))
        self.ys[0] = self.y
        self.k = 1  # next sample to fill
        self.eye = np.eye(m)
        self.h_abs_old: float | None = None
        self.err_old: float | None = None
        self.LU: tuple | None = None  # LU factors of MU_REAL/h I - J and of mu_p/h I - J
        self.h_lu = 0.0  # the h they were made for
        self.current_jac = True
        self.Q = np.empty((0, s))  # the last step's collocation polynomial (m, s); none yet
        self.Qn = np.empty((m, s))
        self.t_old = self.h_last = 1.0
        self.y_old = self.y
        self.W, self.Y, self.dW = np.empty((s, m)), np.empty((s, m)), np.empty((s, m))
        self.ts, self.inv_scale, self.mh = np.empty(s), np.empty(m), np.empty((s, s))
        npairs = len(tab.mu_pairs)
        self.lcs = np.empty((npairs, m, m), dtype=complex)
        self.pcs = np.empty((npairs, m), dtype=np.int32)
        self.y_new, self.ZE, self.error = np.empty(m), np.empty(m), np.empty(m)
        self.message, self.success, self.stop_error = "", True, None
        # What the per-step methods read, unpacked in one go (the loop runs ~10^4 times):
        self._newton_fixed = (radau_kernels.radau_begin, radau_kernels.radau_newton, stages,
                              tab.C, tab.TI, tab.MU, tab.T, tab.newton_maxiter,
                              self.newton_tol, tab.newton_norm_in_z, s, self.W, self.Y,
                              self.dW, self.ts, self.mh, self.lcs, self.pcs, self.inv_scale,
                              atol, rtol)  # fmt: skip
        self._step_fixed = (radau_kernels.radau_error, tab.T, tab.E, self.y_new, self.ZE, atol,
                            rtol, tab.newton_maxiter)  # fmt: skip
        self._accept_fixed = (radau_kernels.radau_dense, radau_kernels.radau_sample, tab.T,
                              tab.P, self.W, self.ys, self.t_out, fun, jac)  # fmt: skip

    def _stats(self) -> dict:
        return {"nfev": self.nfev, "njev": self.njev, "nlu": self.nlu, "nsteps": self.nsteps,
                "nrejected": self.nrej}  # fmt: skip

    def run(self) -> RadauResult:
        self.f = self.fun(self.t, self.y)
        self.nfev += 1
        self.J = self.jac(self.t, self.y)
        self.njev += 1
        if self.t_bound - self.t <= 0.0:
            return RadauResult(self.ys[:1], True, "", self._stats())
        self.h_abs = self._first_step()
        step, accept, t_bound = self._step, self._accept, self.t_bound
        while self.t < t_bound and step() and accept():
            pass
        k = self.k
        return RadauResult(self.ys[:k], self.success and k == self.t_out.size, self.message,
                           self._stats(), self.stop_error)  # fmt: skip

    def _first_step(self) -> float:
        """Initial step (Hairer, Norsett & Wanner I, II.4; as scipy's select_initial_step)."""
        t, y, f, rtol, atol = self.t, self.y, self.f, self.rtol, self.atol
        interval = self.t_bound - t
        scale = atol + np.abs(y) * rtol
        d0, d1 = _rms(y / scale), _rms(f / scale)
        h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        h0 = min(h0, interval)
        f1 = self.fun(t + h0, y + h0 * f)
        self.nfev += 1
        d2 = _rms((f1 - f) / scale) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** self.expo
        return min(100 * h0, h1, interval, self.max_step)

    def _predict(self, h_abs: float, err: float) -> float:
        """Gustafsson's predictive step-size factor."""
        expo, h_abs_old, err_old = self.expo, self.h_abs_old, self.err_old
        if err_old is None or h_abs_old is None or err == 0:
            mult = 1.0
        else:
            mult = h_abs / h_abs_old * (err_old / err) ** expo
        return min(1.0, mult) * (err**-expo if err > 0 else math.inf)

    def _factor(self, h: float) -> tuple:
        """New LU factors for step h (:meth:`_solve` renews them whenever h differs from
        their own, also when t_bound or max_step cut the step)."""
        self.h_lu = h
        eye, J, tab = self.eye, self.J, self.tab
        lr, pr, _ = lapack.dgetrf(eye * (self.mu_real / h) - J, overwrite_a=True)
        for p_ in range(len(tab.mu_pairs)):
            self.lcs[p_], self.pcs[p_], _ = lapack.zgetrf(eye * (tab.mu_pairs[p_] / h) - J,
                                                          overwrite_a=True)  # fmt: skip
        self.LU = (lr, pr)
        self.nlu += 1 + len(tab.mu_pairs)
        return self.LU

    def _newton(self, h: float, lr, pr) -> tuple[bool, int, float | None]:
        """Simplified Newton on the collocation system, in W = TI Z: (converged, iterations,
        convergence rate)."""
        (begin, newton, stages, C, TI, MU, T, maxiter, newton_tol, znorm, s, W, Y, dW, ts, mh,
         lcs, pcs, inv_scale, atol, rtol) = self._newton_fixed  # fmt: skip
        y = self.y
        begin(self.Q, self.y_old, y, self.t, h, self.t_old, self.h_last, atol, rtol, C, TI, MU,
              ts, inv_scale, mh, W, Y)  # fmt: skip
        dW_norm_old = 0.0
        rate = None
        n_iter = 0
        converged = False
        for it in range(maxiter):
            n_iter = it + 1
            Fz = stages(ts, Y)
            dW_norm = newton(Fz, W, mh, TI, T, lr, pr, lcs, pcs, inv_scale, y, dW, Y, znorm)
            if not math.isfinite(dW_norm):  # a non-finite stage: not converged
                break
            if it > 0:
                rate = dW_norm / dW_norm_old
                if rate >= 1 or rate ** (maxiter - it) / (1 - rate) * dW_norm > newton_tol:
                    break
            if dW_norm == 0 or (rate is not None and rate / (1 - rate) * dW_norm < newton_tol):
                converged = True
                break
            dW_norm_old = dW_norm
        self.nfev += s * n_iter
        return converged, n_iter, rate

    def _solve(self, h: float) -> bool:
        """Newton for step h; on failure with an old Jacobian, a new Jacobian and again."""
        while True:
            LU = self.LU
            lr, pr = LU if LU is not None and h == self.h_lu else self._factor(h)
            converged, self.n_iter, self.rate = self._newton(h, lr, pr)
            self.lr, self.pr = lr, pr
            if converged:
                return True
            if self.current_jac:
                return False
            self.J = self.jac(self.t, self.y)
            self.njev += 1
            self.current_jac = True
            self.LU = None

    def _step(self) -> bool:
        """Find an accepted step from (t, y): sets h, t_new, err, safety. False (with the
        message) if the step size fell below the spacing of the floats."""
        error_kernel, T, E, y_new, ZE, atol, rtol, maxiter = self._step_fixed
        t, y = self.t, self.y
        min_step = 10 * abs(math.nextafter(t, math.inf) - t)
        self.h_entry = h_abs = self.h_abs
        if h_abs > self.max_step:
            h_abs, self.h_abs_old, self.err_old = self.max_step, None, None
        elif h_abs < min_step:
            h_abs, self.h_abs_old, self.err_old = min_step, None, None
        rejected = False
        while True:  # until a step is accepted
            if h_abs < min_step:
                self.success = False
                self.message = "Required step size is less than spacing between numbers."
                return False
            t_new = min(t + h_abs, self.t_bound)
            h = t_new - t
            h_abs = abs(h)
            if not self._solve(h):
                h_abs *= 0.5
                self.LU = None
                continue
            err = error_kernel(self.W, T, E, h, self.f, y, self.lr, self.pr, atol, rtol, y_new,
                               ZE, self.error)  # fmt: skip
            safety = 0.9 * (2 * maxiter + 1) / (2 * maxiter + self.n_iter)
            if rejected and err > 1:
                error = self.fun(t, y + self.error) + ZE
                self.K.lu_solve(self.lr, self.pr, error)
                self.error = error
                self.nfev += 1
                err = _rms(error / (atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol))
            if err > 1:
                h_abs *= max(MIN_FACTOR, safety * self._predict(h_abs, err))
                self.LU = None
                rejected = True
                self.nrej += 1
                continue
            self.h_abs, self.h, self.t_new, self.err, self.safety = h_abs, h, t_new, err, safety
            return True

    def _accept(self) -> bool:
        """Advance to the accepted step's end; the next step size; sample. False if
        ``on_step`` stopped the run."""
        dense, sample, T, P, W, ys, t_out, fun, jac = self._accept_fixed
        rate, err, h_abs = self.rate, self.err, self.h_abs
        recompute_jac = self.n_iter > 2 and rate is not None and rate > 1e-3
        factor = min(MAX_FACTOR, self.safety * self._predict(h_abs, err))
        if not recompute_jac and factor < 1.2:
            factor = 1.0
        else:
            self.LU = None
        t_old, y_old = self.t, self.y
        t = self.t_new
        y = self.y_new.copy()
        self.f = fun(t, y)
        self.nfev += 1
        if recompute_jac:
            self.J = jac(t, y)
            self.njev += 1
        self.current_jac = recompute_jac
        h = self.h
        self.h_abs_old, self.err_old, self.h_abs = self.h_entry, err, h_abs * factor
        self.t_old, self.h_last, self.y_old, self.t, self.y = t_old, h, y_old, t, y
        Q, Qn = self.Qn, self.Q
        dense(W, T, P, Q)
        self.Q, self.Qn = Q, (Qn if Qn.shape[0] == self.m else np.empty((self.m, self.s)))
        self.nsteps += 1
        self.k = sample(ys, self.k, t_out, t_old, h, y_old, Q, t, y)
        if self.on_step is not None:
            try:
                self.on_step(t, y)
            except Exception as e:  # the caller's stop: keep what was reached
                self.stop_error, self.success, self.message = e, False, str(e)
                return False
        return True
