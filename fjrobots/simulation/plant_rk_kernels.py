"""Compiled (numba) kernel of the lean Dormand–Prince 5(4) plant stepper
(:mod:`fjrobots.simulation.plant_rk`).

scipy's ``RK45`` spends more time in its own Python (``rk_step``, the error norm, the step
control: a dozen NumPy calls of ~1 µs each per stage) than in the plant. Here the whole
method (stages, FSAL, error norm, step-size control, the initial step) is one compiled state
machine, :func:`plant_rk_resume`, that stops each time it needs the plant's link
acceleration (or, on the generic path, the whole plant derivative) and is resumed with it:
one kernel call and one rigid-body call per right-hand-side evaluation.

The kernel knows no plant equation: it applies the plant's affine maps, derived from the one
description (:meth:`fjrobots.model.plant.FlexibleJointRobot.forms`), as block-diagonal
coefficients: out_i = sum_j c_ij x_j joint by joint, over the blocks x = [q, v, qm, vm, u, a]
(a the link acceleration), out_0 the link torque handed to the rigid-body call and out_1..4
d/dt [q, v, qm, vm]. Data, not compiled code: an edit of the description reaches the kernel
without a stale numba cache. The coefficients ride in the workspace (one more argument would
cost each call ~0.4 µs of numba's argument unboxing); every block is applied, zero or not
(skipping the zeros costs more than it saves; where a stage state is infinite a zero
coefficient makes a NaN of the plain form's inf: the step is rejected either way), but the
torque row never reads a (which still holds the last evaluation's).

The method, tableau and step control are scipy's (``scipy/integrate/_ivp/rk.py`` and
``common.py``: ``select_initial_step``, the RMS error norm, SAFETY, MIN_FACTOR, MAX_FACTOR), in
the same order of operations where it matters, so that it takes the same steps to round-off.
``cache=True`` keeps the machine code on disk after the first run. Imported on first use
only (numba is slow to import).

Workspace ``W`` (ROWS, 4n), one row each: the seven stages ``K`` (rows 0-6, ``K[0]`` = f(t, y)),
the state ``y``, the candidate ``y_new``, the state being evaluated ``xs``, the link torque
``tau`` handed to the rigid-body call, the link acceleration ``a`` it returned, the held
torque ``u`` (first n entries each), a scratch row, then the plant's coefficients, c_ij in
the first n entries of row ``R_C + C_COLS i + j``. Scalars in ``S`` (the ``S_*`` indices).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "C_COLS",
    "C_ROWS",
    "DONE",
    "EVALUATE",
    "FAILED",
    "NOT_FINITE",
    "MAX_FACTOR",
    "MIN_FACTOR",
    "MODE_ACCELERATION",
    "MODE_DERIVATIVE",
    "PHASE_RATES",
    "PHASE_START",
    "ROWS",
    "SAFETY",
    "SCALARS",
    "A",
    "B",
    "C",
    "E",
    "plant_rk_resume",
]

# --- scipy's RK45 (Dormand–Prince 5(4)) ------------------------------------------------------
#: Stage times (for the record: the plant under a held torque does not depend on t).
C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
#: Stage coefficients (strictly lower triangular).
A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [1 / 5, 0.0, 0.0, 0.0, 0.0],
    [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
    [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
])  # fmt: skip
#: Fifth-order weights (the step taken).
B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
#: Error weights over the six stages and f(t + h, y_new) (the fifth- minus the fourth-order
#: solution).
E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
SAFETY = 0.9  # on step sizes computed from the asymptotic error
MIN_FACTOR = 0.2  # the largest decrease of a step
MAX_FACTOR = 10.0  # the largest increase of a step
ERROR_EXPONENT = -1.0 / 5.0  # -1 / (error estimator order 4 + 1)

# --- workspace layout ------------------------------------------------------------------------
R_Y, R_YNEW, R_XS, R_TAU, R_A, R_U, R_SCRATCH, R_C = 7, 8, 9, 10, 11, 12, 13, 14
#: Row blocks of the plant's maps (the link torque, then d/dt [q, v, qm, vm]) and their column
#: blocks (q, v, qm, vm, u, a).
C_ROWS, C_COLS = 5, 6
ROWS = R_C + C_ROWS * C_COLS
#: Scalars: t, t_bound, |h| proposed, h of the attempt, t + h, rtol, atol, phase, stage,
#: step rejected, evaluations, last step taken, min step, h0 (initial step), mode.
(S_T, S_TB, S_HABS, S_H, S_TNEW, S_RTOL, S_ATOL, S_PHASE, S_STAGE, S_REJECTED, S_NFEV,
 S_LAST, S_MINSTEP, S_H0, S_MODE) = range(15)  # fmt: skip
SCALARS = 15

#: What :func:`plant_rk_resume` returns.
#: (NOT_FINITE: PHASE_START's y is not finite; scipy refuses such a start.)
EVALUATE, DONE, FAILED, NOT_FINITE = 0, 1, 2, 3
#: Phases (S[S_PHASE]): set PHASE_START (a period) or PHASE_RATES (one derivative) to begin.
PHASE_START, PHASE_F0, PHASE_H0, PHASE_STAGE, PHASE_FNEW, PHASE_RATES, PHASE_RATES_DONE = range(7)
#: Modes (S[S_MODE]): the caller returns the link acceleration aba(q, v, tau) (n,), or the
#: whole plant derivative at xs (4n,).
MODE_ACCELERATION, MODE_DERIVATIVE = 0, 1


@njit(cache=True, inline="always")
def _apply(W, first, last, row, reads_a):  # pragma: no cover - compiled
    """The plant's map rows first..last over [xs, u, a] (``W[R_XS]``, ``W[R_U]``, and
    ``W[R_A]`` if ``reads_a``) into ``W[row]``, row block i - first at column block i - first."""
    n = W.shape[1] // 4
    for i in range(first, last + 1):
        c0 = R_C + C_COLS * i
        out = (i - first) * n
        for k in range(n):
            acc = W[c0, k] * W[R_XS, k]
            acc += W[c0 + 1, k] * W[R_XS, n + k]
            acc += W[c0 + 2, k] * W[R_XS, 2 * n + k]
            acc += W[c0 + 3, k] * W[R_XS, 3 * n + k]
            acc += W[c0 + 4, k] * W[R_U, k]
            if reads_a:
                acc += W[c0 + 5, k] * W[R_A, k]
            W[row, out + k] = acc


@njit(cache=True)
def _request(W, S):  # pragma: no cover - compiled
    """Ask for the plant at ``xs``: in acceleration mode, first the link torque (map row 0,
    which reads no a: ``W[R_A]`` still holds the last one) into ``W[R_TAU]``."""
    if S[S_MODE] == MODE_ACCELERATION:
        _apply(W, 0, 0, R_TAU, False)
    return EVALUATE


@njit(cache=True)
def _store(W, S, res, row):  # pragma: no cover - compiled
    """Write d/dt [q, v, qm, vm] at ``xs`` into ``W[row]``: map rows 1-4 with the link
    acceleration a = ``res``, or ``res`` itself in derivative mode. Counts the evaluation."""
    S[S_NFEV] += 1
    if S[S_MODE] == MODE_DERIVATIVE:
        W[row, :] = res
        return
    n = W.shape[1] // 4
    for k in range(n):
        W[R_A, k] = res[k]
    _apply(W, 1, 4, row, True)


@njit(cache=True)
def _rms_scaled(W, row, scale_row, h):  # pragma: no cover - compiled
    """scipy's ``norm(x / scale)`` (RMS) of x = W[row] * h."""
    m = W.shape[1]
    acc = 0.0
    for i in range(m):
        e = W[row, i] * h / W[scale_row, i]
        acc += e * e
    return math.sqrt(acc) / math.sqrt(m)


@njit(cache=True)
def _stage_state(W, S, s):  # pragma: no cover - compiled
    """xs = y + (sum_j A[s, j] K[j]) h, the state of stage s (scipy's ``rk_step``)."""
    h = S[S_H]
    for i in range(W.shape[1]):
        acc = 0.0
        for j in range(s):
            acc += W[j, i] * A[s, j]
        W[R_XS, i] = W[R_Y, i] + acc * h


@njit(cache=True)
def _new_step(W, S):  # pragma: no cover - compiled
    """Start a step from (t, y): clamp |h| from below to the smallest step at t (scipy's
    ``_step_impl``; no max_step) and make the first attempt."""
    t = S[S_T]
    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
    S[S_MINSTEP] = min_step
    S[S_HABS] = max(S[S_HABS], min_step)
    S[S_REJECTED] = 0.0
    return _attempt(W, S)


@njit(cache=True)
def _attempt(W, S):  # pragma: no cover - compiled
    """One attempt at the current |h|, cut to end on t_bound; FAILED below the smallest
    step."""
    h_abs = S[S_HABS]
    if h_abs < S[S_MINSTEP]:
        return FAILED
    t = S[S_T]
    t_new = t + h_abs
    if t_new - S[S_TB] > 0:
        t_new = S[S_TB]
    h = t_new - t
    S[S_H], S[S_HABS], S[S_TNEW] = h, abs(h), t_new
    S[S_STAGE], S[S_PHASE] = 1.0, PHASE_STAGE
    _stage_state(W, S, 1)
    return _request(W, S)


@njit(cache=True)
def _initial_step_probe(W, S):  # pragma: no cover - compiled
    """First half of scipy's ``select_initial_step``: h0 from |y| and |f|, then ask for
    f(t + h0, y + h0 f)."""
    m = W.shape[1]
    rtol, atol = S[S_RTOL], S[S_ATOL]
    for i in range(m):
        W[R_SCRATCH, i] = atol + abs(W[R_Y, i]) * rtol
    d0 = _rms_scaled(W, R_Y, R_SCRATCH, 1.0)
    d1 = _rms_scaled(W, 0, R_SCRATCH, 1.0)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, abs(S[S_TB] - S[S_T]))
    S[S_H0] = h0
    for i in range(m):
        W[R_XS, i] = W[R_Y, i] + h0 * W[0, i]
    S[S_PHASE] = PHASE_H0
    return _request(W, S)


@njit(cache=True)
def _initial_step_choose(W, S, res):  # pragma: no cover - compiled
    """Second half of ``select_initial_step``: |h| from the change of f over h0."""
    m = W.shape[1]
    _store(W, S, res, R_YNEW)  # f1, kept in the y_new row until the first stage
    rtol, atol = S[S_RTOL], S[S_ATOL]
    h0 = S[S_H0]
    for i in range(m):
        W[R_SCRATCH, i] = atol + abs(W[R_Y, i]) * rtol
    d1 = _rms_scaled(W, 0, R_SCRATCH, 1.0)
    acc = 0.0
    for i in range(m):
        e = (W[R_YNEW, i] - W[0, i]) / W[R_SCRATCH, i]
        acc += e * e
    d2 = math.sqrt(acc) / math.sqrt(m) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 5.0)
    S[S_HABS] = min(100 * h0, h1, abs(S[S_TB] - S[S_T]))
    return _new_step(W, S)


@njit(cache=True)
def _finish_stages(W, S, res):  # pragma: no cover - compiled
    """Store stage s; then the next stage, or y_new = y + h sum_j B[j] K[j] and a request
    for f(t + h, y_new) (the FSAL stage)."""
    s = int(S[S_STAGE])
    _store(W, S, res, s)
    if s < 5:
        S[S_STAGE] = s + 1.0
        _stage_state(W, S, s + 1)
        return _request(W, S)
    h = S[S_H]
    for i in range(W.shape[1]):
        acc = 0.0
        for j in range(6):
            acc += W[j, i] * B[j]
        W[R_YNEW, i] = W[R_Y, i] + h * acc
        W[R_XS, i] = W[R_YNEW, i]
    S[S_PHASE] = PHASE_FNEW
    return _request(W, S)


@njit(cache=True)
def _accept_or_reject(W, S, res):  # pragma: no cover - compiled
    """Store f(t + h, y_new); the error norm with scale atol + max(|y|, |y_new|) rtol; accept
    (FSAL: K[0] = f_new) and grow |h|, or reject and shrink it (scipy's factors)."""
    m = W.shape[1]
    _store(W, S, res, 6)
    rtol, atol, h = S[S_RTOL], S[S_ATOL], S[S_H]
    acc = 0.0
    for i in range(m):
        e = 0.0
        for j in range(7):
            e += W[j, i] * E[j]
        e = e * h / (atol + max(abs(W[R_Y, i]), abs(W[R_YNEW, i])) * rtol)
        acc += e * e
    error_norm = math.sqrt(acc) / math.sqrt(m)
    if error_norm < 1:
        if error_norm == 0:
            factor = MAX_FACTOR
        else:
            f = SAFETY * error_norm**ERROR_EXPONENT
            factor = min(MAX_FACTOR, f)
        if S[S_REJECTED] != 0.0 and factor > 1.0:
            factor = 1.0
        S[S_HABS] = S[S_HABS] * factor
        S[S_LAST] = abs(S[S_TNEW] - S[S_T])
        S[S_T] = S[S_TNEW]
        W[R_Y, :] = W[R_YNEW, :]
        W[0, :] = W[6, :]
        if S[S_T] - S[S_TB] >= 0:
            return DONE
        return _new_step(W, S)
    f = SAFETY * error_norm**ERROR_EXPONENT
    # Python's max(MIN_FACTOR, f), spelled out: a NaN error (an overflowing plant) must
    # shrink the step by MIN_FACTOR, as in scipy, whatever numba's max does with NaN
    S[S_HABS] = S[S_HABS] * (f if f > MIN_FACTOR else MIN_FACTOR)  # noqa: FURB136
    S[S_REJECTED] = 1.0
    return _attempt(W, S)


@njit(cache=True)
def plant_rk_resume(W, S, res):  # pragma: no cover - compiled
    """Advance the stepper to its next plant evaluation, given ``res``: the plant at the
    ``xs`` it last asked for (ignored in PHASE_START and PHASE_RATES, which begin).

    Returns EVALUATE (call the plant at ``W[R_XS]``, with ``W[R_TAU]`` in acceleration mode,
    and resume with the result), DONE (y = W[R_Y] at t = t_bound; PHASE_RATES: the one
    derivative in W[R_SCRATCH]), FAILED (the step fell below the spacing of floats at t) or
    NOT_FINITE (PHASE_START: y is not finite).
    """
    phase = S[S_PHASE]
    if phase == PHASE_STAGE:
        return _finish_stages(W, S, res)
    if phase == PHASE_FNEW:
        return _accept_or_reject(W, S, res)
    if phase == PHASE_START:
        for i in range(W.shape[1]):  # scipy's check of y0 (here, not ~1 µs of NumPy a period)
            if not math.isfinite(W[R_Y, i]):
                return NOT_FINITE
        W[R_XS, :] = W[R_Y, :]
        S[S_PHASE] = PHASE_F0
        return _request(W, S)
    if phase == PHASE_F0:
        _store(W, S, res, 0)
        if S[S_HABS] > 0:  # the first step is given
            return _new_step(W, S)
        return _initial_step_probe(W, S)
    if phase == PHASE_H0:
        return _initial_step_choose(W, S, res)
    if phase == PHASE_RATES:
        S[S_PHASE] = PHASE_RATES_DONE
        return _request(W, S)
    _store(W, S, res, R_SCRATCH)  # PHASE_RATES_DONE
    return DONE
