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
    "id_admm",
    "id_cholesky",
    "id_filter",
    "id_information",
    "id_link_inputs",
    "id_motor",
    "id_motor_inputs",
    "id_project",
    "id_rows",
    "id_velocity",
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
    """b <- (M + diag(hF))^-1 b by Cholesky (:func:`id_cholesky`, in place in S), only M's
    upper triangle read (M + diag(hF) symmetric positive definite); S (n, n): workspace."""
    n = b.shape[0]
    for i in range(n):  # S's upper triangle = M + h F
        for j in range(i, n):
            S[i, j] = M[i, j]
        S[i, i] += hF[i]
    if not id_cholesky(S, S):
        b[:] = np.nan
        return
    _cho_solve(S, b)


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


# --- the adaptive controller's identifier (fjrobots.control.adaptive) -----------------------
@njit(cache=True)
def id_filter(x1, x2, prev, new, c):  # pragma: no cover - compiled
    """One sample of the second-order filter λ²/(s + λ)², entry by entry: the states (x1, x2)
    = (H u, s H u) advance as x <- Φ x + b_prev u_prev + b_new u_new, with
    c = [Φ11, Φ12, Φ21, Φ22, b_prev1, b_prev2, b_new1, b_new2]; prev <- new."""
    for i in range(x1.shape[0]):
        a, b = x1[i], x2[i]
        x1[i] = c[0] * a + c[1] * b + c[4] * prev[i] + c[6] * new[i]
        x2[i] = c[2] * a + c[3] * b + c[5] * prev[i] + c[7] * new[i]
        prev[i] = new[i]


@njit(cache=True)
def id_link_inputs(new, am, ap, y0, v, h1, h2):  # pragma: no cover - compiled
    """The link regression's filter inputs at the middle of three samples h1, h2 apart
    (adaptive.Regression): new = [M(q) v, C v + g - Ṁ v, v], M(q) v interpolated between
    the regressors at the outer samples ``am``, ``ap`` (each (n, 10 nb)) and Ṁ v their
    difference quotient."""
    n, m = am.shape
    k = n * m
    for i in range(n):
        for j in range(m):
            new[i * m + j] = (h2 * am[i, j] + h1 * ap[i, j]) / (h1 + h2)
            new[k + i * m + j] = y0[i, j] - (ap[i, j] - am[i, j]) / (h1 + h2)
        new[2 * k + i] = v[i]


@njit(cache=True)
def id_motor_inputs(new, q, qm, u0, u1, h1, h2):  # pragma: no cover - compiled
    """The motor regression's filter inputs at the middle of the samples q, qm (3, n), h1, h2
    apart: new = [qm - q, δqm, δ²qm, ū], δqm, δ²qm the derivatives of the parabola through qm
    and ū = (h1 u0 + h2 u1) / (h1 + h2) the torques held over the two steps with the second
    difference's (hat) weights."""
    n = q.shape[1]
    c0, c2 = -h2 / (h1 * (h1 + h2)), h1 / (h2 * (h1 + h2))
    d0, d1, d2 = 2.0 / (h1 * (h1 + h2)), -2.0 / (h1 * h2), 2.0 / (h2 * (h1 + h2))
    for i in range(n):
        new[i] = qm[1, i] - q[1, i]
        new[n + i] = c0 * qm[0, i] - (c0 + c2) * qm[1, i] + c2 * qm[2, i]
        new[2 * n + i] = d0 * qm[0, i] + d1 * qm[1, i] + d2 * qm[2, i]
        new[3 * n + i] = (h1 * u0[i] + h2 * u1[i]) / (h1 + h2)


@njit(cache=True)
def id_rows(x1, x2, y1, J, B, W, a, b):  # pragma: no cover - compiled
    """The filtered rows from the filters' states (adaptive.Regression.rows), the link bank
    (x1, x2) = (H, sH) of [M v, C v + g - Ṁ v, v] and the motor bank y1 = H of
    [qm - q, δqm, δ²qm, ū]: W (n, 10 nb + n) = [sH[M v] + H[C v + g - Ṁ v], diag H[v]] (none
    if W has only n columns), a = H[qm - q], b = H[ū] - J H[δ²qm] - B H[δqm]."""
    n, p = W.shape
    m = p - n
    k = n * m
    for i in range(n):
        for j in range(m):
            W[i, j] = x2[i * m + j] + x1[k + i * m + j]
        if m:
            W[i, m + i] = x1[2 * k + i]
    for i in range(n):
        a[i] = y1[i]
        b[i] = y1[3 * n + i] - J[i] * y1[2 * n + i] - B[i] * y1[n + i]


@njit(cache=True)
def id_velocity(q, h1, h2, v):  # pragma: no cover - compiled
    """v <- the derivative at the middle sample of the parabola through q (3, n), h1, h2
    apart."""
    c0, c2 = -h2 / (h1 * (h1 + h2)), h1 / (h2 * (h1 + h2))
    for i in range(q.shape[1]):
        v[i] = c0 * q[0, i] - (c0 + c2) * q[1, i] + c2 * q[2, i]


@njit(cache=True)
def id_motor(Rk, rk, a, b, mu):  # pragma: no cover - compiled
    """The motor rows' scalar least squares: Rk <- mu Rk + a², rk <- mu rk + a b."""
    for i in range(a.shape[0]):
        Rk[i] = mu * Rk[i] + a[i] * a[i]
        rk[i] = mu * rk[i] + a[i] * b[i]


@njit(cache=True)
def id_information(R, r, W, b, mu, first):  # pragma: no cover - compiled
    """R <- mu R + Wᵀ W, r <- mu r + Wᵀ b (the upper triangle of R only). W (n, p) is the
    links' regression: row i is zero before column first[i] (the bodies before joint i do
    not move its torque) but for its own friction column m + i (m = p - n)."""
    n, p = W.shape
    m = p - n
    for i in range(p):
        for j in range(i, p):
            R[i, j] *= mu
        r[i] *= mu
    for k in range(n):
        f = first[k]
        for ci in range(f, m):
            wi = W[k, ci]
            if wi == 0.0:
                continue
            r[ci] += wi * b[k]
            for cj in range(ci, m):
                R[ci, cj] += wi * W[k, cj]
            R[ci, m + k] += wi * W[k, m + k]
        wf = W[k, m + k]
        r[m + k] += wf * b[k]
        R[m + k, m + k] += wf * wf


@njit(cache=True)
def id_cholesky(A, L):  # pragma: no cover - compiled
    """L (lower) with L Lᵀ = A, only A's upper triangle read; False if A is not positive
    definite."""
    p = A.shape[0]
    for j in range(p):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if d <= 0.0:
            return False
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, p):
            acc = A[j, i]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / d
    return True


@njit(cache=True, inline="always")
def _cho_solve(L, b):  # pragma: no cover - compiled
    """b <- (L Lᵀ)^-1 b."""
    p = b.shape[0]
    for i in range(p):
        acc = b[i]
        for k in range(i):
            acc -= L[i, k] * b[k]
        b[i] = acc / L[i, i]
    for i in range(p - 1, -1, -1):
        acc = b[i]
        for k in range(i + 1, p):
            acc -= L[k, i] * b[k]
        b[i] = acc / L[i, i]


@njit(cache=True)
def _pseudo_inertia(th, s, J):  # pragma: no cover - compiled
    """J <- S J(theta) S, S = diag(s) (fjrobots.control.inertial.pseudo_inertia)."""
    tr = 0.5 * (th[4] + th[6] + th[9])
    J[0, 0], J[1, 1], J[2, 2] = tr - th[4], tr - th[6], tr - th[9]
    J[0, 1] = J[1, 0] = -th[5]
    J[0, 2] = J[2, 0] = -th[7]
    J[1, 2] = J[2, 1] = -th[8]
    for i in range(3):
        J[i, 3] = J[3, i] = th[1 + i]
    J[3, 3] = th[0]
    for i in range(4):
        for j in range(4):
            J[i, j] *= s[i] * s[j]


@njit(cache=True)
def _above(J, eps):  # pragma: no cover - compiled
    """Whether J - eps I (4, 4) is positive definite (a Cholesky factorisation succeeds)."""
    L = np.zeros((4, 4))
    for j in range(4):
        d = J[j, j] - eps
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if d <= 0.0:
            return False
        d = np.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, 4):
            acc = J[i, j]
            for k in range(j):
                acc -= L[i, k] * L[j, k]
            L[i, j] = acc / d
    return True


@njit(cache=True)
def _eigh4(A):  # pragma: no cover - compiled
    """(eigenvalues, eigenvectors as columns) of a symmetric 4 x 4 matrix by cyclic Jacobi
    rotations (to rounding: the off-diagonal part below 1e-15 of the norm)."""
    A = A.copy()
    V = np.eye(4)
    scale = 0.0
    for i in range(4):
        for j in range(4):
            scale += A[i, j] * A[i, j]
    for _ in range(50):
        off = 0.0
        for i in range(4):
            for j in range(i + 1, 4):
                off += A[i, j] * A[i, j]
        if off <= 1e-30 * scale:
            break
        for p in range(3):
            for q in range(p + 1, 4):
                if A[p, q] == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * A[p, q])
                t = (1.0 if theta >= 0.0 else -1.0) / (abs(theta) + np.sqrt(theta * theta + 1.0))
                c = 1.0 / np.sqrt(t * t + 1.0)
                sn = t * c
                for k in range(4):  # A <- Jᵀ A J, V <- V J
                    akp, akq = A[k, p], A[k, q]
                    A[k, p], A[k, q] = c * akp - sn * akq, sn * akp + c * akq
                for k in range(4):
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k], A[q, k] = c * apk - sn * aqk, sn * apk + c * aqk
                for k in range(4):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p], V[k, q] = c * vkp - sn * vkq, sn * vkp + c * vkq
    lam = np.empty(4)
    for i in range(4):
        lam[i] = A[i, i]
    return lam, V


@njit(cache=True, inline="always")
def _clipped_sum(lam, t, eps):  # pragma: no cover - compiled
    """Σ_i max(lam_i - t, eps)."""
    acc = 0.0
    for i in range(lam.shape[0]):
        acc += max(lam[i] - t, eps)
    return acc


@njit(cache=True)
def _project_body(th, s, eps, total):  # pragma: no cover - compiled
    """th (10,) <- its nearest point of {J_s ⪰ eps I, tr J_s <= total} in the Frobenius norm of
    J_s (fjrobots.control.inertial.InertialProjection.project)."""
    J = np.empty((4, 4))
    _pseudo_inertia(th, s, J)
    if J[0, 0] + J[1, 1] + J[2, 2] + J[3, 3] <= total and _above(J, eps):
        return
    lam, V = _eigh4(J)
    shift = 0.0
    if _clipped_sum(lam, 0.0, eps) > total:  # x_i = max(lam_i - t, eps), t meeting the trace
        lo, hi = 0.0, lam.max() - eps
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            if _clipped_sum(lam, mid, eps) > total:
                lo = mid
            else:
                hi = mid
        shift = hi
    x = np.empty(4)
    for i in range(4):
        x[i] = max(lam[i] - shift, eps)
    Js = (V * x) @ V.T
    for i in range(4):
        for j in range(4):
            Js[i, j] /= s[i] * s[j]
    tr = Js[0, 0] + Js[1, 1] + Js[2, 2]  # Ī = tr(Σ) I - Σ
    th[0] = Js[3, 3]
    th[1], th[2], th[3] = Js[0, 3], Js[1, 3], Js[2, 3]
    th[4], th[5], th[6] = tr - Js[0, 0], -Js[0, 1], tr - Js[1, 1]
    th[7], th[8], th[9] = -Js[0, 2], -Js[1, 2], tr - Js[2, 2]


@njit(cache=True)
def id_project(v, scale, eps, total, lo, hi):  # pragma: no cover - compiled
    """v (10 nb + m,) <- the consistent set: each body's 10 parameters by
    :func:`_project_body` (scale (nb, 4), eps, total (nb,); a body with total <= 0 is held),
    the last m entries clipped into [lo, hi]."""
    nb = scale.shape[0]
    for j in range(nb):
        if total[j] > 0.0:
            _project_body(v[10 * j : 10 * j + 10], scale[j], eps[j], total[j])
    for i in range(lo.shape[0]):
        k = 10 * nb + i
        v[k] = min(max(v[k], lo[i]), hi[i])


@njit(cache=True)
def id_admm(L, c, G, rho, z, w, scale, eps, total, lo, hi, iterations):  # pragma: no cover
    """``iterations`` ADMM steps towards argmin ½ φᵀ A φ - cᵀ φ + (ρ/2)‖·‖_G terms over the
    consistent set (L Lᵀ = A + ρ G, G block-diagonal in 10 x 10 body blocks then a diagonal):
    x = (A + ρG)^-1 (c + ρ G (z - w)), z = Proj(x + w), w <- w + x - z; z, w in place."""
    p = z.shape[0]
    nb = scale.shape[0]
    x = np.empty(p)
    for _ in range(iterations):
        for i in range(p):
            x[i] = 0.0
        for j in range(nb):
            for a in range(10):
                acc = 0.0
                for b in range(10):
                    acc += G[10 * j + a, 10 * j + b] * (z[10 * j + b] - w[10 * j + b])
                x[10 * j + a] = acc
        for i in range(10 * nb, p):
            x[i] = G[i, i] * (z[i] - w[i])
        for i in range(p):
            x[i] = c[i] + rho * x[i]
        _cho_solve(L, x)
        for i in range(p):
            z[i] = x[i] + w[i]
        id_project(z, scale, eps, total, lo, hi)
        for i in range(p):
            w[i] += x[i] - z[i]
