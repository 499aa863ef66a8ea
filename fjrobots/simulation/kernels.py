"""Compiled (numba) kernels for the hot loops: block-diagonal affine maps and Radau algebra.

Everything here is plain array arithmetic with no model knowledge: the fused closed loop
(:mod:`fjrobots.fused`) keeps the meaning of its maps, the Radau driver
(:mod:`fjrobots.radau`) keeps the step logic. A Python call into NumPy costs about 1 µs
whatever the size of a 33-element array; one of these kernels replaces ten to twenty such
calls. ``cache=True`` keeps the machine code on disk after the first run (about 5 s of
compilation, once per installation).

Block-diagonal maps: a matrix M made of (n, n) blocks that are all diagonal is stored as
C[i, j, k] = M[i n + k, j n + k], shape (row blocks, column blocks, n), and applied to a
batch of b vectors X (b, column blocks, n) as out[s, i, k] = sum_j C[i, j, k] X[s, j, k].
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["block_diagonal"]


def block_diagonal(M: np.ndarray, n: int) -> np.ndarray:
    """C[i, j, k] = M[i n + k, j n + k] for a matrix of diagonal (n, n) blocks.

    Raises:
        ValueError: a block has an off-diagonal entry (the map couples joints).
    """
    rb, cb = M.shape[0] // n, M.shape[1] // n
    if M.shape != (rb * n, cb * n):
        raise ValueError(f"matrix of shape {M.shape} is not made of ({n}, {n}) blocks")
    blocks = M.reshape(rb, n, cb, n)
    k = np.arange(n)
    C = np.ascontiguousarray(blocks[:, k, :, k].transpose(1, 2, 0))
    off = blocks.copy()
    off[:, k, :, k] = 0.0
    if off.any():
        raise ValueError("a block of the map is not diagonal")
    return C


# --- the fused closed loop -----------------------------------------------------------------
@njit(cache=True, inline="always")
def _row(C, X, s, i, k):  # pragma: no cover - compiled
    """(C X[s])[i, k] = sum_j C[i, j, k] X[s, j, k]."""
    acc = 0.0
    for j in range(C.shape[1]):
        acc += C[i, j, k] * X[s, j, k]
    return acc


@njit(cache=True)
def loop_inputs(X, Y, ts, omega2, phase2, sinusoid, CP, p):  # pragma: no cover - compiled
    """Fill X (b, blocks, n) with the states Y (b, 11n) and, for a sinusoid reference,
    [cos(omega2 t + phase2), 1] in blocks 11..13; then p[i, k, s] = (CP X[s])[i, k]:
    the Pinocchio inputs, shape (6, n, b)."""
    b, _, n = X.shape
    for s in range(b):
        for j in range(11):
            for k in range(n):
                X[s, j, k] = Y[s, j * n + k]
        if sinusoid:
            for j in range(2):
                for k in range(n):
                    X[s, 11 + j, k] = np.cos(omega2[j * n + k] * ts[s] + phase2[j * n + k])
            for k in range(n):
                X[s, 13, k] = 1.0
    for s in range(b):
        for i in range(CP.shape[0]):
            for k in range(n):
                p[i, k, s] = _row(CP, X, s, i, k)


@njit(cache=True)
def loop_outputs(X, wb, wp, wo, wc, CE, out):  # pragma: no cover - compiled
    """Put the rigid-body terms wp, wo, wc (n, b) in X's blocks wb, wb+1, wb+2; then
    out[s, i n + k] = (CE X[s])[i, k], shape (b, rows n)."""
    b, _, n = X.shape
    for s in range(b):
        for k in range(n):
            X[s, wb, k] = wp[k, s]
            X[s, wb + 1, k] = wo[k, s]
            X[s, wb + 2, k] = wc[k, s]
    for s in range(b):
        for i in range(CE.shape[0]):
            for k in range(n):
                out[s, i * n + k] = _row(CE, X, s, i, k)


@njit(cache=True)
def loop_output(X, wb, wp, wo, wc, CE, out):  # pragma: no cover - compiled
    """:func:`loop_outputs` for one state: X (1, blocks, n), wp, wo, wc (n,), out (rows n,)."""
    n = X.shape[2]
    for k in range(n):
        X[0, wb, k] = wp[k]
        X[0, wb + 1, k] = wo[k]
        X[0, wb + 2, k] = wc[k]
    for i in range(CE.shape[0]):
        for k in range(n):
            out[i * n + k] = _row(CE, X, 0, i, k)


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
def radau_newton(F, W, mh, TI, T, lr, pr, lcs, pcs, inv_scale, y, dW, Y, znorm):  # noqa: E501, RUF100  # pragma: no cover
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
def radau_begin(Q, y_old, y, t, h, t_old, h_last, atol, rtol, C, TI, mu, ts, inv_scale, mh, W, Y):  # noqa: E501, RUF100  # pragma: no cover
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


# --- the real-time controller's fast path (fjrobots.realtime) --------------------------------
@njit(cache=True)
def rt_rates(X, CP, CA, neg_k1, tau2, p):  # pragma: no cover - compiled
    """The law's first stages on X (17, n): p = [v̂; τ_o] = CP X[:11]; x̄2 = -k1 (q - q_d)
    + q̇_d and s2 = (x̄2 - x2f) / tau2 into block 11 (the plain law's very operations); the
    controller's acceleration a_c = CA X[:12] into p[2]."""
    n = X.shape[2]
    for i in range(2):
        for k in range(n):
            p[i, k] = _row(CP, X, 0, i, k)
    for k in range(n):
        x2_bar = neg_k1 * (X[0, 7, k] - X[0, 9, k]) + X[0, 10, k]
        X[0, 11, k] = (x2_bar - X[0, 4, k]) / tau2
    for k in range(n):
        p[2, k] = _row(CA, X, 0, 0, k)


@njit(cache=True)
def rt_filters(X, CS):  # pragma: no cover - compiled
    """[s3; s4] = CS X[:13] into blocks 13, 14 (w_c in block 12)."""
    n = X.shape[2]
    for i in range(2):
        for k in range(n):
            X[0, 13 + i, k] = _row(CS, X, 0, i, k)


@njit(cache=True)
def rt_torque(X, CU, limit, u_cmd):  # pragma: no cover - compiled
    """u_cmd = CU X[:15]; the applied u, clipped to +-limit (inf: none), into block 15."""
    n = X.shape[2]
    for k in range(n):
        c = _row(CU, X, 0, 0, k)
        u_cmd[k] = c
        lim = limit[k]
        X[0, 15, k] = min(max(c, -lim), lim)


@njit(cache=True)
def rt_euler(X, CE, h, dw):  # pragma: no cover - compiled
    """w += h ẇ with ẇ = CE X (w_o in block 16): the controller state in blocks 0..6."""
    n = X.shape[2]
    for i in range(7):
        for k in range(n):
            dw[i * n + k] = _row(CE, X, 0, i, k) * h
    for i in range(7):
        for k in range(n):
            X[0, i, k] = X[0, i, k] + dw[i * n + k]


@njit(cache=True)
def rt_sinusoid(X, t, omega, phase, offset, amp, neg_amp_omega):  # pragma: no cover
    """q_d = offset + amp cos(omega t + phase), q̇_d = (-amp omega) sin(...) into blocks 9,
    10 (SinusoidReference.sample's operations)."""
    n = X.shape[2]
    for k in range(n):
        arg = t * omega[k] + phase[k]
        X[0, 9, k] = offset[k] + amp[k] * np.cos(arg)
        X[0, 10, k] = neg_amp_omega[k] * np.sin(arg)
