"""Compiled (numba) kernels that apply the law's affine maps (:mod:`fjrobots.control.law`).

Plain array arithmetic with no model knowledge: the fused closed loop
(:mod:`fjrobots.simulation.fused`) and the real-time fast path
(:mod:`fjrobots.control.realtime`) keep the meaning of their maps (built from the one
description of the law, :mod:`fjrobots.control.law`). A Python call into NumPy
costs about 1 µs whatever the size of a 33-element array; one of these kernels replaces ten to
twenty such calls. ``cache=True`` keeps the machine code on disk after the first run (a few
seconds of compilation, once per installation). Import this module on first use only (numba
takes ~0.2 s to import): ``import fjrobots`` must not import numba.

Block-diagonal maps: a matrix M made of (n, n) blocks that are all diagonal is stored as
C[i, j, k] = M[i n + k, j n + k], shape (row blocks, column blocks, n), and applied to a
batch of b vectors X (b, column blocks, n) as out[s, i, k] = sum_j C[i, j, k] X[s, j, k].
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "block_diagonal",
    "loop_inputs",
    "loop_jacobian",
    "loop_output",
    "loop_outputs",
    "rt_euler",
    "rt_minv",
    "rt_semi_implicit",
    "rt_sinusoid",
    "rt_stage",
]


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


@njit(cache=True, inline="always")
def _sym(A, i, j):  # pragma: no cover - compiled
    """A[i, j] of a symmetric matrix of which only the upper triangle is filled."""
    return A[i, j] if i <= j else A[j, i]


@njit(cache=True)
def loop_jacobian(E_y, E_w, P_y, dq_p, dv_p, dtau_p, dq_o, dv_o, dtau_o, dq_c, dv_c, da_c,
                  out):  # pragma: no cover - compiled
    """The fused loop's exact Jacobian by the chain rule, into out (m, m):

    out = E_y + E_w[:, :n] dW_p + E_w[:, n:2n] dW_o + E_w[:, 2n:] dW_c, where, with P_y's
    row blocks R_0..R_5 (the inputs q, v, τ_p, v̂, τ_o, a_c over y),
    dW_p = dq_p R_0 + dv_p R_1 + sym(dtau_p) R_2, dW_o = dq_o R_0 + dv_o R_3 + sym(dtau_o) R_4,
    dW_c = dq_c R_0 + dv_c R_3 + sym(da_c) R_5; sym() reads only the upper triangle (as
    Pinocchio fills M and M^-1 in its derivative routines). All derivatives are (n, n).
    """
    n = dq_p.shape[0]
    m = E_y.shape[0]
    dW = np.empty((3, n, m))
    for i in range(n):
        for c in range(m):
            ap = 0.0
            ao = 0.0
            ac = 0.0
            for j in range(n):
                r0 = P_y[j, c]
                ap += dq_p[i, j] * r0 + dv_p[i, j] * P_y[n + j, c]
                ap += _sym(dtau_p, i, j) * P_y[2 * n + j, c]
                ao += dq_o[i, j] * r0 + dv_o[i, j] * P_y[3 * n + j, c]
                ao += _sym(dtau_o, i, j) * P_y[4 * n + j, c]
                ac += dq_c[i, j] * r0 + dv_c[i, j] * P_y[3 * n + j, c]
                ac += _sym(da_c, i, j) * P_y[5 * n + j, c]
            dW[0, i, c] = ap
            dW[1, i, c] = ao
            dW[2, i, c] = ac
    for r in range(m):
        for c in range(m):
            acc = E_y[r, c]
            for w in range(3):
                for j in range(n):
                    e = E_w[r, w * n + j]
                    if e != 0.0:
                        acc += e * dW[w, j, c]
            out[r, c] = acc


# --- the real-time controllers' fast path (fjrobots.control.realtime) ------------------------
@njit(cache=True)
def rt_stage(X, C, first, div, CP, p):  # pragma: no cover - compiled
    """One stage of the law on X (1, blocks, n): row block i of C X, divided by div[i] (n,),
    into X's block first + i, row after row (a row may read the blocks the rows before it
    filled); then p[i] = (CP X)[i]: the rigid-body inputs that read the stage."""
    n = X.shape[2]
    for i in range(C.shape[0]):
        for k in range(n):
            X[0, first + i, k] = _row(C, X, 0, i, k) / div[i, k]
    for i in range(CP.shape[0]):
        for k in range(n):
            p[i, k] = _row(CP, X, 0, i, k)


@njit(cache=True)
def rt_euler(X, CE, h, dw):  # pragma: no cover - compiled
    """w += h ẇ with ẇ = CE X: the controller state in blocks 0..rows-1."""
    n = X.shape[2]
    rows = CE.shape[0]
    for i in range(rows):
        for k in range(n):
            dw[i * n + k] = _row(CE, X, 0, i, k) * h
    for i in range(rows):
        for k in range(n):
            X[0, i, k] = X[0, i, k] + dw[i * n + k]


@njit(cache=True, inline="always")
def _spd_solve(M, hF, b, S):  # pragma: no cover - compiled
    """b <- (M + diag(hF))^-1 b by Cholesky, only M's upper triangle read (M + diag(hF)
    symmetric positive definite); S (n, n): workspace."""
    n = b.shape[0]
    for i in range(n):  # S = M + h F (full, from the upper triangle)
        for j in range(n):
            S[i, j] = M[i, j] if i <= j else M[j, i]
        S[i, i] += hF[i]
    for j in range(n):  # Cholesky S = L L^T, L in the lower triangle of S
        d = S[j, j]
        for k in range(j):
            d -= S[j, k] * S[j, k]
        d = np.sqrt(d)
        S[j, j] = d
        for i in range(j + 1, n):
            acc = S[i, j]
            for k in range(j):
                acc -= S[i, k] * S[j, k]
            S[i, j] = acc / d
    for i in range(n):  # L y = b
        acc = b[i]
        for k in range(i):
            acc -= S[i, k] * b[k]
        b[i] = acc / S[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        acc = b[i]
        for k in range(i + 1, n):
            acc -= S[k, i] * b[k]
        b[i] = acc / S[i, i]


@njit(cache=True)
def rt_minv(M, rhs, S, out):  # pragma: no cover - compiled
    """out = M^-1 rhs (M (n, n) the mass matrix, only its upper triangle read; S workspace)."""
    n = rhs.shape[0]
    zero = np.zeros(n)
    for i in range(n):
        out[i] = rhs[i]
    _spd_solve(M, zero, out, S)


@njit(cache=True)
def rt_semi_implicit(X, CE, h, dw, M, F, S, b):  # pragma: no cover - compiled
    """:func:`rt_euler` with the observer's link friction implicit: the increment of block 1
    (z2), d = h ż2, becomes (M + h diag(F))^-1 M d. M (n, n): the mass matrix, only its upper
    triangle read; S (n, n), b (n,): workspaces. Solved by Cholesky (M + h F is symmetric
    positive definite)."""
    n = X.shape[2]
    rows = CE.shape[0]
    for i in range(rows):
        for k in range(n):
            dw[i * n + k] = _row(CE, X, 0, i, k) * h
    for i in range(n):  # b = M d
        acc = 0.0
        for j in range(n):
            acc += (M[i, j] if i <= j else M[j, i]) * dw[n + j]
        b[i] = acc
    _spd_solve(M, h * F, b, S)
    for k in range(n):
        dw[n + k] = b[k]
    for i in range(rows):
        for k in range(n):
            X[0, i, k] = X[0, i, k] + dw[i * n + k]


@njit(cache=True)
def rt_sinusoid(X, t, omega, phase, offset, amp, neg_amp_omega, iqd, ivd):  # pragma: no cover
    """q_d = offset + amp cos(omega t + phase), q̇_d = (-amp omega) sin(...) into blocks
    iqd, ivd (SinusoidReference.sample's operations)."""
    n = X.shape[2]
    for k in range(n):
        arg = t * omega[k] + phase[k]
        X[0, iqd, k] = offset[k] + amp[k] * np.cos(arg)
        X[0, ivd, k] = neg_amp_omega[k] * np.sin(arg)
