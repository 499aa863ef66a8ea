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
about 200 µs per step against ~30 µs of right-hand side:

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
    uses, by calling each on a one-state system: ~0.2 s on the first call in a process."""
    from fjrobots.simulation import radau_kernels as K

    tab = tableau(s)
    m = 1
    y = np.ones(m)
    W, Y, dW = np.zeros((s, m)), np.zeros((s, m)), np.zeros((s, m))
    lr, pr = np.ones((m, m)), np.zeros(m, dtype=np.int32)
    lcs, pcs = np.ones((len(tab.mu_pairs), m, m), dtype=complex), np.zeros((len(tab.mu_pairs), m), dtype=np.int32)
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
    from fjrobots.simulation import radau_kernels as K  # numba: imported on first use

    y = np.array(y0, dtype=float)
    t_out = np.ascontiguousarray(t_out, dtype=float)
    m = y.size
    if stages is None:

        def stages(ts: np.ndarray, Y: np.ndarray) -> np.ndarray:
            return np.stack([fun(float(ts[i]), Y[i]) for i in range(Y.shape[0])])

    tab = tableau(s)
    C, T, TI, MU, E, P = tab.C, tab.T, tab.TI, tab.MU, tab.E, tab.P
    MU_REAL, mu_pairs, NEWTON_MAXITER = float(MU[0, 0]), tab.mu_pairs, tab.newton_maxiter
    expo = 1.0 / (s + 1)  # the error estimate is O(h^(s+1))
    znorm = tab.newton_norm_in_z

    nfev = njev = nlu = nsteps = nrej = 0
    t = float(t_out[0])
    t_bound = float(t_out[-1])
    ys = np.empty((t_out.size, m))
    ys[0] = y
    k = 1  # next sample to fill
    eye = np.eye(m)
    dgetrf, zgetrf = lapack.dgetrf, lapack.zgetrf

    f = fun(t, y)
    nfev += 1
    J = jac(t, y)
    njev += 1
    newton_tol = max(10 * EPS / rtol, min(0.03, rtol**0.5))

    interval = t_bound - t
    if interval <= 0.0:
        return RadauResult(ys[:1], True, "", {"nfev": 1, "njev": 1, "nlu": 0, "nsteps": 0})
    # Initial step (Hairer, Norsett & Wanner I, II.4; as scipy's select_initial_step, order 3).
    scale = atol + np.abs(y) * rtol
    d0, d1 = _rms(y / scale), _rms(f / scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1 = fun(t + h0, y + h0 * f)
    nfev += 1
    d2 = _rms((f1 - f) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** expo
    h_abs = min(100 * h0, h1, interval, max_step)

    h_abs_old: float | None = None
    err_old: float | None = None
    LU: tuple | None = None  # LU factors of MU_REAL/h I - J and of mu_p/h I - J per pair
    h_lu = 0.0  # the h they were made for
    current_jac = True
    Q = np.empty((0, s))  # the last step's collocation polynomial (m, s); none yet
    Qn = np.empty((m, s))
    t_old = h_last = 1.0
    y_old = y
    W, Y, dW = np.empty((s, m)), np.empty((s, m)), np.empty((s, m))
    ts, inv_scale, mh = np.empty(s), np.empty(m), np.empty((s, s))
    npairs = len(mu_pairs)
    lcs = np.empty((npairs, m, m), dtype=complex)
    pcs = np.empty((npairs, m), dtype=np.int32)
    y_new, ZE, error = np.empty(m), np.empty(m), np.empty(m)

    def predict(h_abs, h_abs_old, err, err_old) -> float:
        if err_old is None or h_abs_old is None or err == 0:
            mult = 1.0
        else:
            mult = h_abs / h_abs_old * (err_old / err) ** expo
        return min(1.0, mult) * (err**-expo if err > 0 else math.inf)

    message = ""
    success = True
    stop_error: Exception | None = None
    while t < t_bound:
        min_step = 10 * abs(math.nextafter(t, math.inf) - t)
        h_entry = h_abs
        if h_abs > max_step:
            h_abs, h_abs_old, err_old = max_step, None, None
        elif h_abs < min_step:
            h_abs, h_abs_old, err_old = min_step, None, None
        rejected = False
        while True:  # until a step is accepted
            if h_abs < min_step:
                success = False
                message = "Required step size is less than spacing between numbers."
                break
            t_new = t + h_abs
            if t_new > t_bound:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)

            converged = False
            while not converged:
                if LU is None or h != h_lu:  # (also when t_bound or max_step cut the step)
                    h_lu = h
                    lr, pr, _ = dgetrf(eye * (MU_REAL / h) - J, overwrite_a=True)
                    for p_ in range(npairs):
                        lcs[p_], pcs[p_], _ = zgetrf(eye * (mu_pairs[p_] / h) - J,
                                                     overwrite_a=True)  # fmt: skip
                    LU = (lr, pr)
                    nlu += 1 + npairs
                lr, pr = LU
                # --- simplified Newton on the collocation system, in W = TI Z ---
                K.radau_begin(Q, y_old, y, t, h, t_old, h_last, atol, rtol, C, TI, MU,
                              ts, inv_scale, mh, W, Y)  # fmt: skip
                dW_norm_old = 0.0
                rate = None
                n_iter = 0
                for it in range(NEWTON_MAXITER):
                    n_iter = it + 1
                    Fz = stages(ts, Y)
                    nfev += s
                    dW_norm = K.radau_newton(
                        Fz, W, mh, TI, T, lr, pr, lcs, pcs, inv_scale, y, dW, Y, znorm
                    )
                    if not math.isfinite(dW_norm):  # a non-finite stage: not converged
                        break
                    if it > 0:
                        rate = dW_norm / dW_norm_old
                        if rate >= 1 or (
                            rate ** (NEWTON_MAXITER - it) / (1 - rate) * dW_norm > newton_tol
                        ):
                            break
                    if dW_norm == 0 or (
                        rate is not None and rate / (1 - rate) * dW_norm < newton_tol
                    ):
                        converged = True
                        break
                    dW_norm_old = dW_norm
                if not converged:
                    if current_jac:
                        break
                    J = jac(t, y)
                    njev += 1
                    current_jac = True
                    LU = None

            if not converged:
                h_abs *= 0.5
                LU = None
                continue

            err = K.radau_error(W, T, E, h, f, y, lr, pr, atol, rtol, y_new, ZE, error)
            safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
            if rejected and err > 1:
                error = fun(t, y + error) + ZE
                K.lu_solve(lr, pr, error)
                nfev += 1
                err = _rms(error / (atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol))
            if err > 1:
                factor = predict(h_abs, h_abs_old, err, err_old)
                h_abs *= max(MIN_FACTOR, safety * factor)
                LU = None
                rejected = True
                nrej += 1
                continue
            break
        if not success:
            break

        recompute_jac = n_iter > 2 and rate is not None and rate > 1e-3
        factor = min(MAX_FACTOR, safety * predict(h_abs, h_abs_old, err, err_old))
        if not recompute_jac and factor < 1.2:
            factor = 1.0
        else:
            LU = None
        y_step = y_new.copy()
        f = fun(t_new, y_step)
        nfev += 1
        if recompute_jac:
            J = jac(t_new, y_step)
            njev += 1
            current_jac = True
        else:
            current_jac = False
        h_abs_old, err_old = h_entry, err
        h_abs = h_abs * factor
        t_old, h_last, y_old = t, h, y
        t, y = t_new, y_step
        K.radau_dense(W, T, P, Qn)
        Q, Qn = Qn, (Q if Q.shape[0] == m else np.empty((m, s)))
        nsteps += 1
        k = K.radau_sample(ys, k, t_out, t_old, h_last, y_old, Q, t, y)
        if on_step is not None:
            try:
                on_step(t, y)
            except Exception as e:  # the caller's stop: keep what was reached
                stop_error, success, message = e, False, str(e)
                break

    stats = {"nfev": nfev, "njev": njev, "nlu": nlu, "nsteps": nsteps, "nrejected": nrej}
    return RadauResult(ys[:k], success and k == t_out.size, message, stats, stop_error)
