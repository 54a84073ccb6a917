"""Method 5's interior-point fallback: primal-dual, Nesterov-Todd scaling, Mehrotra steps.

It runs where the dual Newton fails. The problem in z-coordinates
x = [Re I+, Im I+, Re I-, Im I-, u] (normalised scaled units):

    min 1/2 x'Qx + q'x,  Q = A'A + eps I, q = -A'b,
    G x + s = h, s in K = Q3 x Q3 x Q3 x R+^2 (SOC k: s_k = (rho_k, L_k z); box: U -+ u),

with the iterates strictly within the limits throughout; the best iterate is returned and
polished onto its active limits afterwards (:mod:`mmcsim.refcalc.method5.polish`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mmcsim.refcalc.method5.layout import (
    _AX,
    _AY,
    _B,
    _BW,
    _C,
    _CEN,
    _DS,
    _DSA,
    _DX,
    _DZ,
    _DZA,
    _K,
    _LAM,
    _Q,
    _QV,
    _RHO,
    _RX,
    _S,
    _TMP11,
    _WIM,
    _WM,
    _X,
    _XB,
    _XI,
    _Z,
    STATUS_CAP,
    STATUS_CONSTRAINED,
)
from mmcsim.refcalc.method5.linalg import _chol5_factor, _chol5_solve
from mmcsim.refcalc.power_identity import _EA

#: Interior-point fallback: iteration cap and tolerance (residual and complementarity gap).
MAX_IPM = 40
TOL_IPM = 1e-12
#: Interior-point result accepted as converged below this merit (else status 2).
TOL_IPM_ACCEPT = 1e-8


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _lrow(k, r, j):
    """Entry (r, j) of the 2x4 map L_k from [Re I+, Im I+, Re I-, Im I-] to phase k's phasor."""
    er = _EA[k].real
    ei = _EA[k].imag
    if r == 0:
        if j == 0:
            return er
        if j == 1:
            return -ei
        if j == 2:
            return er
        return ei
    if j == 0:
        return ei
    if j == 1:
        return er
    if j == 2:
        return -ei
    return er


@njit(cache=True, error_model="numpy", _nrt=False)
def _gx(wk, xo, so):
    """wk[so:so+11] = G x for x at wk[xo:xo+5]."""
    for k in range(3):
        wk[so + 3 * k] = 0.0
        for r in range(2):
            acc = 0.0
            for j in range(4):
                acc += _lrow(k, r, j) * wk[xo + j]
            wk[so + 3 * k + 1 + r] = -acc
    wk[so + 9] = wk[xo + 4]
    wk[so + 10] = -wk[xo + 4]


@njit(cache=True, error_model="numpy", _nrt=False)
def _gtz(wk, zo, oo):
    """wk[oo:oo+5] = G' z for z at wk[zo:zo+11]."""
    for j in range(4):
        acc = 0.0
        for k in range(3):
            for r in range(2):
                acc -= _lrow(k, r, j) * wk[zo + 3 * k + 1 + r]
        wk[oo + j] = acc
    wk[oo + 4] = wk[zo + 9] - wk[zo + 10]


@njit(cache=True, error_model="numpy", _nrt=False)
def _soc_max_step(wk, vo, do):
    """Largest alpha in (0, inf] with v + alpha d in the 3-D second-order cone."""
    v0 = wk[vo]
    d0 = wk[do]
    c = v0 * v0 - wk[vo + 1] ** 2 - wk[vo + 2] ** 2
    b = v0 * d0 - wk[vo + 1] * wk[do + 1] - wk[vo + 2] * wk[do + 2]
    a = d0 * d0 - wk[do + 1] ** 2 - wk[do + 2] ** 2
    amax = np.inf
    if d0 < 0.0:
        amax = -v0 / d0
    if c <= 0.0:
        return 0.0
    # roots of a t^2 + 2 b t + c = 0 (c > 0)
    if a == 0.0:
        if b < 0.0:
            amax = min(amax, -c / (2.0 * b))
    else:
        disc = b * b - a * c
        if disc >= 0.0:
            sq = math.sqrt(disc)
            q = -(b + sq) if b >= 0.0 else -(b - sq)
            r1 = q / a
            r2 = c / q if q != 0.0 else np.inf
            if r1 > 0.0:
                amax = min(amax, r1)
            if r2 > 0.0:
                amax = min(amax, r2)
    return amax


@njit(cache=True, error_model="numpy", _nrt=False)
def _max_step(wk, so, do):
    """Largest step keeping wk[so:] + alpha wk[do:] in K (capped at 1e300)."""
    a = 1e300
    for k in range(3):
        a = min(a, _soc_max_step(wk, so + 3 * k, do + 3 * k))
    for j in range(9, 11):
        if wk[do + j] < 0.0:
            a = min(a, -wk[so + j] / wk[do + j])
    return a


@njit(cache=True, error_model="numpy", _nrt=False)
def _nt_scaling(wk):
    """NT scaling W, W^-1 of each cone at (s, z) and lambda = W z."""
    for k in range(3):
        so = _S + 3 * k
        zo = _Z + 3 * k
        sn = math.sqrt(max(wk[so] ** 2 - wk[so + 1] ** 2 - wk[so + 2] ** 2, 1e-300))
        zn = math.sqrt(max(wk[zo] ** 2 - wk[zo + 1] ** 2 - wk[zo + 2] ** 2, 1e-300))
        sb0 = wk[so] / sn
        sb1 = wk[so + 1] / sn
        sb2 = wk[so + 2] / sn
        zb0 = wk[zo] / zn
        zb1 = wk[zo + 1] / zn
        zb2 = wk[zo + 2] / zn
        gam = math.sqrt(max(0.5 * (1.0 + sb0 * zb0 + sb1 * zb1 + sb2 * zb2), 1e-300))
        # NT point of the normalised pair, then its Jordan square root v: W = eta P(v)
        w0 = (sb0 + zb0) / (2.0 * gam)
        w1 = (sb1 - zb1) / (2.0 * gam)
        w2 = (sb2 - zb2) / (2.0 * gam)
        cv = math.sqrt(2.0 * (w0 + 1.0))
        w0 = (w0 + 1.0) / cv
        w1 = w1 / cv
        w2 = w2 / cv
        eta = math.sqrt(sn / zn)
        wv = (w0, w1, w2)
        jw = (w0, -w1, -w2)
        for r in range(3):
            for c in range(3):
                jrc = (1.0 if r == 0 else -1.0) if r == c else 0.0
                wk[_WM + 9 * k + 3 * r + c] = eta * (2.0 * wv[r] * wv[c] - jrc)
                wk[_WIM + 9 * k + 3 * r + c] = (2.0 * jw[r] * jw[c] - jrc) / eta
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += wk[_WM + 9 * k + 3 * r + c] * wk[zo + c]
            wk[_LAM + 3 * k + r] = acc
    for j in range(9, 11):
        sj = max(wk[_S + j], 1e-300)
        zj = max(wk[_Z + j], 1e-300)
        wk[_BW + j - 9] = math.sqrt(sj / zj)
        wk[_LAM + j] = math.sqrt(sj * zj)


@njit(cache=True, error_model="numpy", _nrt=False)
def _apply_w(wk, inverse, vo, oo):
    """wk[oo:oo+11] = W v (or W^-1 v) for v at wk[vo:vo+11]."""
    base = _WIM if inverse else _WM
    for k in range(3):
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += wk[base + 9 * k + 3 * r + c] * wk[vo + 3 * k + c]
            wk[oo + 3 * k + r] = acc
    for j in range(9, 11):
        w = wk[_BW + j - 9]
        wk[oo + j] = wk[vo + j] / w if inverse else wk[vo + j] * w


@njit(cache=True, error_model="numpy", _nrt=False)
def _lam_solve(wk, ro, oo):
    """wk[oo:] = the inverse Jordan product of lambda applied to r (r at wk[ro:])."""
    for k in range(3):
        lo = _LAM + 3 * k
        l0 = wk[lo]
        l1 = wk[lo + 1]
        l2 = wk[lo + 2]
        r0 = wk[ro + 3 * k]
        r1 = wk[ro + 3 * k + 1]
        r2 = wk[ro + 3 * k + 2]
        den = l0 * l0 - l1 * l1 - l2 * l2
        x0 = (l0 * r0 - l1 * r1 - l2 * r2) / den
        wk[oo + 3 * k] = x0
        wk[oo + 3 * k + 1] = (r1 - x0 * l1) / l0
        wk[oo + 3 * k + 2] = (r2 - x0 * l2) / l0
    for j in range(9, 11):
        wk[oo + j] = wk[ro + j] / wk[_LAM + j]


@njit(cache=True, error_model="numpy", _nrt=False)
def _ipm_solve_dir(wk):
    """Direction (dx, ds, dz) of the interior-point step.

    Uses xi (lambda^-1 applied to r_c) at wk[_XI:], residual r_x at wk[_RX:] and the factor
    of K at wk[_K:].
    r_s = 0 (the iterates stay primal feasible).
    """
    # t = W xi (11) -> use _DS as temporary
    _apply_w(wk, False, _XI, _DS)
    # u = W^-2 t = W^-1 (W^-1 t)
    _apply_w(wk, True, _DS, _DZ)
    _apply_w(wk, True, _DZ, _DS)
    # rhs = -r_x - G' W^-2 (W xi)
    _gtz(wk, _DS, _DX)
    for i in range(5):
        wk[_DX + i] = -wk[_RX + i] - wk[_DX + i]
    # solve K dx = rhs with the Cholesky factor (lower, row major) in _K
    _chol5_solve(wk, _K, _DX)
    # ds = -G dx ; dz = W^-2 (G dx + W xi) = W^-2 (W xi - ds)
    _gx(wk, _DX, _DS)
    for i in range(11):
        wk[_DS + i] = -wk[_DS + i]
    _apply_w(wk, False, _XI, _DZ)
    for i in range(11):
        wk[_DZ + i] -= wk[_DS + i]
    _apply_w(wk, True, _DZ, _TMP11)
    _apply_w(wk, True, _TMP11, _DZ)


@njit(cache=True, error_model="numpy", _nrt=False)
def _ipm(wk, Uh, eps):
    """Interior-point solve of the normalised problem; solution to wk[_X:_X+5].

    Returns (status, iterations). The iterates are strictly within the limits throughout; the
    best one (merit: max of the scaled dual residual and complementarity gap) is returned.
    """
    # Q = A'A + eps I and q = -A'b, with row k of A = [a_k' L_k, c_k]
    for i in range(25):
        wk[_Q + i] = 0.0
    for i in range(5):
        wk[_QV + i] = 0.0
    for k in range(3):
        for j in range(5):
            if j < 4:
                akj = wk[_AX + k] * _lrow(k, 0, j) + wk[_AY + k] * _lrow(k, 1, j)
            else:
                akj = wk[_C + k]
            wk[_TMP11 + j] = akj
        for i in range(5):
            wk[_QV + i] -= wk[_TMP11 + i] * wk[_B + k]
            for j in range(5):
                wk[_Q + 5 * i + j] += wk[_TMP11 + i] * wk[_TMP11 + j]
    for i in range(5):
        wk[_Q + 6 * i] += eps
        wk[_QV + i] -= eps * wk[_CEN + 7 + i]
    rmax = max(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2], Uh)
    # a zero limit has an empty cone interior: the interior point keeps 1e-10 of the largest
    # limit of its kind (the guard in the kernel allows 1e-9 of the largest current limit)
    floor = 1e-10 * max(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2])
    # a zero (or tiny) U_diff^0DC bound: an interior of 1e-10 of the largest limit left the
    # Newton systems singular to working precision (a case with U0max = 0 ended at the
    # iteration cap far from the optimum); 1e-8 of the largest limit keeps them regular, and
    # the kernel clamps U_diff^0DC to its true bound afterwards
    floor_u = max(1e-10 * Uh, 1e-8 * rmax)
    for i in range(5):
        wk[_X + i] = 0.0
    for k in range(3):
        wk[_S + 3 * k] = max(wk[_RHO + k], floor, 1e-300)
        wk[_S + 3 * k + 1] = 0.0
        wk[_S + 3 * k + 2] = 0.0
        wk[_Z + 3 * k] = 1.0
        wk[_Z + 3 * k + 1] = 0.0
        wk[_Z + 3 * k + 2] = 0.0
    wk[_S + 9] = max(Uh, floor_u, 1e-300)
    wk[_S + 10] = max(Uh, floor_u, 1e-300)
    wk[_Z + 9] = 1.0
    wk[_Z + 10] = 1.0
    qn = 0.0
    for i in range(5):
        qn = max(qn, abs(wk[_QV + i]))
    best = np.inf
    nit = 0
    for it in range(MAX_IPM):
        nit = it
        # residual r_x = Q x + q + G' z
        _gtz(wk, _Z, _RX)
        for i in range(5):
            acc = wk[_QV + i] + wk[_RX + i]
            for j in range(5):
                acc += wk[_Q + 5 * i + j] * wk[_X + j]
            wk[_RX + i] = acc
        gap = 0.0
        for i in range(11):
            gap += wk[_S + i] * wk[_Z + i]
        rx = 0.0
        for i in range(5):
            rx = max(rx, abs(wk[_RX + i]))
        merit = max(rx / (1.0 + qn), gap / ((1.0 + qn) * (1.0 + rmax)))
        if not merit < np.inf:
            break
        if merit < best:
            best = merit
            for i in range(5):
                wk[_XB + i] = wk[_X + i]
        if merit <= TOL_IPM or gap <= 1e-3 * TOL_IPM * (1.0 + qn) * (1.0 + rmax):
            break
        mu = gap / 5.0
        _nt_scaling(wk)
        # K = Q + G' W^-2 G: SOC blocks L_k' (W^-2)[1:,1:] L_k, box (z/s) on u
        for i in range(25):
            wk[_K + i] = wk[_Q + i]
        for k in range(3):
            b = _WIM + 9 * k
            m11 = 0.0
            m12 = 0.0
            m22 = 0.0
            for c in range(3):
                m11 += wk[b + 3 + c] * wk[b + 3 * c + 1]
                m12 += wk[b + 3 + c] * wk[b + 3 * c + 2]
                m22 += wk[b + 6 + c] * wk[b + 3 * c + 2]
            for i in range(4):
                li0 = _lrow(k, 0, i)
                li1 = _lrow(k, 1, i)
                for j in range(4):
                    lj0 = _lrow(k, 0, j)
                    lj1 = _lrow(k, 1, j)
                    wk[_K + 5 * i + j] += (li0 * (m11 * lj0 + m12 * lj1)
                                           + li1 * (m12 * lj0 + m22 * lj1))
        wk[_K + 24] += wk[_Z + 9] / wk[_S + 9] + wk[_Z + 10] / wk[_S + 10]
        # Cholesky of K in place (lower)
        kmax = 0.0
        for i in range(5):
            kmax = max(kmax, wk[_K + 6 * i])
        _chol5_factor(wk, _K, 1e-15 * kmax, 1e-15 * kmax + 1e-300)
        # predictor: r_c = -lambda o lambda -> xi = -lambda
        for i in range(11):
            wk[_XI + i] = -wk[_LAM + i]
        _ipm_solve_dir(wk)
        a_aff = min(1.0, _max_step(wk, _S, _DS), _max_step(wk, _Z, _DZ))
        gap_a = 0.0
        for i in range(11):
            gap_a += (wk[_S + i] + a_aff * wk[_DS + i]) * (wk[_Z + i] + a_aff * wk[_DZ + i])
        sig = (max(gap_a, 0.0) / gap) ** 3 if gap > 0.0 else 0.0
        if sig > 1.0:
            sig = 1.0
        # corrector: r_c = -lambda o lambda - (W^-1 ds_a) o (W dz_a) + sigma mu e
        _apply_w(wk, True, _DS, _DSA)
        _apply_w(wk, False, _DZ, _DZA)
        for k in range(3):
            o = 3 * k
            l0 = wk[_LAM + o]
            l1 = wk[_LAM + o + 1]
            l2 = wk[_LAM + o + 2]
            p0 = wk[_DSA + o]
            p1 = wk[_DSA + o + 1]
            p2 = wk[_DSA + o + 2]
            q0 = wk[_DZA + o]
            q1 = wk[_DZA + o + 1]
            q2 = wk[_DZA + o + 2]
            r0 = -(l0 * l0 + l1 * l1 + l2 * l2) - (p0 * q0 + p1 * q1 + p2 * q2) + sig * mu
            r1 = -2.0 * l0 * l1 - (p0 * q1 + q0 * p1)
            r2 = -2.0 * l0 * l2 - (p0 * q2 + q0 * p2)
            wk[_DSA + o] = r0
            wk[_DSA + o + 1] = r1
            wk[_DSA + o + 2] = r2
        for j in range(9, 11):
            wk[_DSA + j] = (-wk[_LAM + j] ** 2 - wk[_DSA + j] * wk[_DZA + j] + sig * mu)
        _lam_solve(wk, _DSA, _XI)
        _ipm_solve_dir(wk)
        a = min(1.0, 0.99 * min(_max_step(wk, _S, _DS), _max_step(wk, _Z, _DZ)))
        bad = not (a > 0.0)
        for i in range(5):
            if not abs(wk[_DX + i]) < np.inf:
                bad = True
        for i in range(11):
            if not (abs(wk[_DS + i]) < np.inf and abs(wk[_DZ + i]) < np.inf):
                bad = True
        if bad:
            break
        for i in range(5):
            wk[_X + i] += a * wk[_DX + i]
        for i in range(11):
            wk[_S + i] += a * wk[_DS + i]
            wk[_Z + i] += a * wk[_DZ + i]
    # the best iterate (rounding makes the residual grow again once the gap is ~1e-16)
    for i in range(5):
        wk[_X + i] = wk[_XB + i] if best < np.inf else 0.0
    return (STATUS_CONSTRAINED if best <= TOL_IPM_ACCEPT else STATUS_CAP), nit

