"""Compiled (numba) kernels of the Radau IIA integrator (:mod:`fjrobots.simulation.radau`).

Plain array arithmetic: the Newton update with its LU solves, the error estimate, the dense
output and the sampling of one step. The step logic stays in ``radau.py``. A Python call
into NumPy costs about 1 µs whatever the size of a 33-element array; one of these kernels
replaces ten to twenty such calls. ``cache=True`` keeps the machine code on disk after the
first run (compiled once per installation). Imported on first use only (numba is slow to
import).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["lu_solve", "radau_begin", "radau_dense", "radau_error", "radau_newton", "radau_sample"]


# --- Radau IIA algebra -----------------------------------------------------------------------
@njit(cache=True)
def lu_solve(lu, piv, b):  # pragma: no cover - compiled
    """Solve A x = b in place in b, from LAPACK getrf's (lu, 0-based piv) of A."""
    m = b.shape[0]
    for i in range(m):
        j = piv[i]
        if j != i:
            b[i], b[j] = b[j], b[i]
    for i in range(1, m):
        acc = b[i]
        for j in range(i):
            acc -= lu[i, j] * b[j]
        b[i] = acc
    for i in range(m - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, m):
            acc -= lu[i, j] * b[j]
        b[i] = acc / lu[i, i]


@njit(cache=True)
def radau_newton(F, W, mh, TI, T, lr, pr, lcs, pcs, inv_scale, y, dW, Y,  # pragma: no cover
                 znorm):
    """One simplified-Newton update of the s-stage collocation system in W = TI Z.

    R = TI F - mh W (s, m); dW[0] = Ar^-1 R[0]; per complex pair p,
    dW[1+2p] + i dW[2+2p] = Ap^-1 (R[1+2p] + i R[2+2p]), with the LU factors (lr, pr) of
    Ar = MU[0,0]/h I - J and (lcs[p], pcs[p]) of Ap = mu_p/h I - J; then W += dW and
    Y = y + T W (the next stage states). Returns the RMS of dW * inv_scale, or with
    ``znorm`` of (T dW) * inv_scale.
    """
    s, m = W.shape
    R = np.empty((s, m))
    for i in range(m):
        for a in range(s):
            acc = 0.0
            for b in range(s):
                acc += TI[a, b] * F[b, i] - mh[a, b] * W[b, i]
            R[a, i] = acc
    r0 = R[0].copy()
    lu_solve(lr, pr, r0)
    for i in range(m):
        dW[0, i] = r0[i]
    rc = np.empty(m, dtype=np.complex128)
    for p in range(lcs.shape[0]):
        for i in range(m):
            rc[i] = R[1 + 2 * p, i] + 1j * R[2 + 2 * p, i]
        lu_solve(lcs[p], pcs[p], rc)
        for i in range(m):
            dW[1 + 2 * p, i] = rc[i].real
            dW[2 + 2 * p, i] = rc[i].imag
    acc = 0.0
    for i in range(m):
        sc = inv_scale[i]
        for a in range(s):
            if znorm:  # the increment in Z = T W (the stage states' own units)
                d = 0.0
                for b in range(s):
                    d += T[a, b] * dW[b, i]
            else:
                d = dW[a, i]
            acc += (d * sc) ** 2
    for i in range(m):
        for a in range(s):
            W[a, i] += dW[a, i]
        for a in range(s):
            z = 0.0
            for b in range(s):
                z += T[a, b] * W[b, i]
            Y[a, i] = y[i] + z
    return np.sqrt(acc / (s * m))


@njit(cache=True)
def radau_begin(Q, y_old, y, t, h, t_old, h_last, atol, rtol, C, TI, mu,  # pragma: no cover
                ts, inv_scale, mh, W, Y):
    """Set up a step of size h from (t, y).

    ts = t + h C (the stage times); inv_scale = 1 / (atol + rtol |y|); mh = mu / h; and
    the Newton start from the last step's collocation polynomial Q (m, s) at the new nodes:
    Z0 = y_old + sum_k Q[:, k] x^(k+1) - y with x = (ts - t_old) / h_last, W = TI Z0,
    Y = y + Z0. With no last step (Q of size 0), Z0 = 0.
    """
    s, m = W.shape
    for a in range(s):
        ts[a] = t + h * C[a]
        for b in range(s):
            mh[a, b] = mu[a, b] / h
    first = Q.shape[0] == 0
    z = np.empty(s)
    for i in range(m):
        inv_scale[i] = 1.0 / (atol + rtol * abs(y[i]))
        for a in range(s):
            if first:
                z[a] = 0.0
            else:
                x = (ts[a] - t_old) / h_last
                acc = 0.0
                for k in range(s - 1, -1, -1):
                    acc = (acc + Q[i, k]) * x
                z[a] = y_old[i] - y[i] + acc
            Y[a, i] = y[i] + z[a]
        for a in range(s):
            acc = 0.0
            for b in range(s):
                acc += TI[a, b] * z[b]
            W[a, i] = acc


@njit(cache=True)
def radau_error(W, T, Ecoef, h, f, y, lr, pr, atol, rtol, y_new, ZE, err):  # pragma: no cover
    """Finish a step: Z = T W, y_new = y + Z[-1], ZE = E Z / h, err = Ar^-1 (f + ZE).

    Returns the RMS of err / (atol + rtol max(|y|, |y_new|)).
    """
    s, m = W.shape
    rhs = np.empty(m)
    for i in range(m):
        ze = 0.0
        zl = 0.0
        for a in range(s):
            z = 0.0
            for b in range(s):
                z += T[a, b] * W[b, i]
            ze += Ecoef[a] * z
            zl = z
        y_new[i] = y[i] + zl
        ZE[i] = ze / h
        rhs[i] = f[i] + ZE[i]
    lu_solve(lr, pr, rhs)
    acc = 0.0
    for i in range(m):
        a = rhs[i]
        err[i] = a
        sc = atol + rtol * max(abs(y[i]), abs(y_new[i]))
        acc += (a / sc) ** 2
    return np.sqrt(acc / m)


@njit(cache=True)
def radau_dense(W, T, P, Q):  # pragma: no cover - compiled
    """Q = Z^T P with Z = T W: the step's collocation polynomial, shape (m, s)."""
    s, m = W.shape
    z = np.empty(s)
    for i in range(m):
        for a in range(s):
            acc = 0.0
            for b in range(s):
                acc += T[a, b] * W[b, i]
            z[a] = acc
        for c in range(s):
            acc = 0.0
            for a in range(s):
                acc += z[a] * P[a, c]
            Q[i, c] = acc


@njit(cache=True)
def radau_sample(ys, k, t_out, t_old, h, y_old, Q, t, y):  # pragma: no cover - compiled
    """Fill ys[k:j] for the samples t_out[k:j] in (t_old, t] from the polynomial Q (m, s)
    (the sample at t itself exactly y). Returns j."""
    N, m = ys.shape
    s = Q.shape[1]
    j = k
    while j < N and t_out[j] <= t:
        if t_out[j] == t:
            for i in range(m):
                ys[j, i] = y[i]
        else:
            x = (t_out[j] - t_old) / h
            for i in range(m):
                acc = 0.0
                for c in range(s - 1, -1, -1):
                    acc = (acc + Q[i, c]) * x
                ys[j, i] = y_old[i] + acc
        j += 1
    return j
