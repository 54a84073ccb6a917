"""Active-set polish of the interior point's answer (Method 5).

The interior point stops at a complementarity gap of ~1e-12 with its iterate strictly inside
every limit; a limit that is active is then missed by gap/multiplier, which with a small
multiplier is ~1e-8 of the limit and was measured to put 1e-6-1e-5 relative error on the
undelivered power (8 points of the 10^4-point check). The polish takes the limits the answer
is within :data:`POLISH_ACTIVE` of as active, solves the equality-constrained problem (the KKT
equations of ``min F`` s.t. ``|i^k|^2 = rho_k^2`` for the active phases, ``u = +-U`` if the
bound is active) by Newton from the interior point's answer and multipliers, and keeps the
result only if it is within every limit, its multipliers are non-negative and F does not
increase.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mmcsim.refcalc.method5.interior import _lrow
from mmcsim.refcalc.method5.layout import (
    _AX,
    _AY,
    _B,
    _C,
    _CEN,
    _PA,
    _PL,
    _PT,
    _PX,
    _Q,
    _QV,
    _RHO,
    _X,
    _Z,
)
from mmcsim.refcalc.method5.linalg import _gauss_solve

#: Newton steps on the KKT equations of the active set.
POLISH_ITER = 4
#: A limit counts as active for the polish where the answer is within this fraction of it.
POLISH_ACTIVE = 1e-4


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _phase_current(wk, xo, k):
    """Phase k's additive current (Re, Im) = L_k x for x at wk[xo:xo+5]."""
    ix = 0.0
    iy = 0.0
    for j in range(4):
        ix += _lrow(k, 0, j) * wk[xo + j]
        iy += _lrow(k, 1, j) * wk[xo + j]
    return ix, iy


@njit(cache=True, error_model="numpy", _nrt=False)
def _primal_obj(wk, xo, mu):
    """F(x) = 1/2 ||A x - b||^2 + mu/2 ||x - c||^2 (normalised) for x at wk[xo:xo+5]."""
    f = 0.0
    for k in range(3):
        ix, iy = _phase_current(wk, xo, k)
        r = wk[_B + k] - (wk[_AX + k] * ix + wk[_AY + k] * iy + wk[_C + k] * wk[xo + 4])
        f += 0.5 * r * r
    for j in range(5):
        d = wk[xo + j] - wk[_CEN + 7 + j]
        f += 0.5 * mu * d * d
    return f


@njit(cache=True, error_model="numpy", _nrt=False)
def _ipm_polish(wk, Uh, mu):
    """Polish the interior point's answer at wk[_X:_X+5] in place (the module docstring).

    Needs Q and q of the interior point (wk[_Q:], wk[_QV:]) and its last multipliers wk[_Z:].
    Returns 0 if the interior point's answer is kept, 1 if the polished one is (its last
    Newton step below 1e-10 of the answer's size: converged), 2 if it is kept but not converged.
    """
    for j in range(5):
        wk[_PX + j] = wk[_X + j]
    na = 0
    for k in range(3):
        ix, iy = _phase_current(wk, _X, k)
        rk = wk[_RHO + k]
        wk[_PA + k] = 0.0
        wk[_PL + k] = 0.0
        if rk > 0.0 and math.hypot(ix, iy) >= rk * (1.0 - POLISH_ACTIVE):
            wk[_PA + k] = 1.0
            wk[_PL + k] = max(wk[_Z + 3 * k], 0.0) / rk
            na += 1
    nv = 5
    if Uh > 0.0 and abs(wk[_X + 4]) >= Uh * (1.0 - POLISH_ACTIVE):
        wk[_PX + 4] = Uh if wk[_X + 4] > 0.0 else -Uh
        nv = 4
    if na == 0 and nv == 5:
        return 0  # nothing active: the interior point's answer is an unconstrained one
    n = nv + na
    w = n + 1
    dlast = np.inf
    for _ in range(POLISH_ITER):
        for i in range(n * w):
            wk[_PT + i] = 0.0
        # stationarity rows: (Q + sum_k lam_k D_k) x + q, Jacobian Q + sum lam D, columns D_k x
        for i in range(nv):
            acc = wk[_QV + i]
            for j in range(5):
                acc += wk[_Q + 5 * i + j] * wk[_PX + j]
            for j in range(nv):
                wk[_PT + i * w + j] = wk[_Q + 5 * i + j]
            wk[_PT + i * w + n] = -acc
        col = nv
        for k in range(3):
            if wk[_PA + k] == 0.0:
                continue
            lam = wk[_PL + k]
            ix, iy = _phase_current(wk, _PX, k)
            for i in range(min(nv, 4)):
                dxi = _lrow(k, 0, i) * ix + _lrow(k, 1, i) * iy  # (D_k x)_i = L_k^T (L_k x)
                wk[_PT + i * w + n] -= lam * dxi
                wk[_PT + i * w + col] = dxi
                wk[_PT + col * w + i] = dxi
                for j in range(min(nv, 4)):
                    wk[_PT + i * w + j] += lam * (_lrow(k, 0, i) * _lrow(k, 0, j)
                                                  + _lrow(k, 1, i) * _lrow(k, 1, j))
            wk[_PT + col * w + n] = -0.5 * (ix * ix + iy * iy - wk[_RHO + k] ** 2)
            col += 1
        if not _gauss_solve(wk, _PT, n):
            return 0
        dlast = 0.0
        xs = 0.0
        for j in range(nv):
            wk[_PX + j] += wk[_PT + j * w + n]
            dlast = max(dlast, abs(wk[_PT + j * w + n]))
            xs = max(xs, abs(wk[_PX + j]))
        dlast /= xs + 1e-300
        col = nv
        for k in range(3):
            if wk[_PA + k] != 0.0:
                wk[_PL + k] += wk[_PT + col * w + n]
                col += 1
    # keep it only if it is a KKT point of the original problem and no worse
    for k in range(3):
        if wk[_PA + k] != 0.0 and not wk[_PL + k] >= 0.0:
            return 0
        ix, iy = _phase_current(wk, _PX, k)
        if not math.hypot(ix, iy) <= wk[_RHO + k] * (1.0 + 1e-12):
            return 0
    if not abs(wk[_PX + 4]) <= Uh:
        return 0
    if nv == 4:
        # the bound's multiplier: dF/du must push u outward (d/du of F at the bound)
        g = wk[_QV + 4]
        for j in range(5):
            g += wk[_Q + 20 + j] * wk[_PX + j]
        if not g * wk[_PX + 4] <= 0.0:
            return 0
    if not _primal_obj(wk, _PX, mu) <= _primal_obj(wk, _X, mu):
        return 0
    for j in range(5):
        wk[_X + j] = wk[_PX + j]
    return 1 if dlast <= 1e-10 else 2

