r"""Method 5's dual semismooth Newton: the solver of the constrained points.

With multipliers :math:`m \in R^3` (powers) and :math:`n \in R^2` (the constraint
:math:`\sum_k I_{sum}^k = 0`) the primal is separable, :math:`i^k = \Pi_{|i| \le
\rho_k}(3(m_k a_k + n))`, :math:`u = \Pi_{[-\hat U, \hat U]}(c^T m)`, and :math:`(m, n)`
minimises a convex, C^1, piecewise-smooth function :math:`\Psi` (:func:`_dual_eval`).
:func:`_newton` minimises it with Armijo backtracking from the fast path's multipliers.
"""

from __future__ import annotations

import math

from numba import njit

from mmcsim.refcalc.method5.layout import (
    _AX,
    _AY,
    _B,
    _C,
    _CEN,
    _D,
    _F,
    _FT,
    _H,
    _RHO,
    _T,
    _W,
    STATUS_CAP,
    STATUS_CONSTRAINED,
)
from mmcsim.refcalc.method5.linalg import _chol5_factor, _chol5_solve

#: Newton iteration cap and backtracking cap (worst case ~MAX_NEWTON*(MAX_BACKTRACK+1) cheap
#: evaluations of the dual; typical constrained points need 3-10 iterations).
MAX_NEWTON = 40
MAX_BACKTRACK = 30
#: Halvings of a step recomputed with the Levenberg-Marquardt shift (its length is that of the
#: gradient, so a few must do).
MAX_BACKTRACK_SHIFTED = 6
#: Shifted steps per solve. The deliverable point where the shift was found necessary needs
#: one; where shifts keep being needed the multipliers are on the 1/eps scale (the demand
#: cannot be delivered) and the interior point is the better solver: without a cap the shifts
#: added 13 slow Newton iterations per interior-point point at demands 30x the typical ones
#: (mean iterations 10.8 -> 14.4 per point; 13.0 with this cap).
MAX_SHIFTED = 1
#: Convergence tolerance on the normalised dual gradient (powers / max|P_ref|).
TOL_NEWTON = 1e-12


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _disk(vx, vy, r):
    """Projection of (vx, vy) on the disk of radius r: (px, py, f, h).

    ``f`` = r/|v| when outside (0 if r = 0 or v = 0 there), -1 when inside;
    ``h`` = 1/2|v|^2 - 1/2 dist^2, the Moreau function whose gradient is the projection.
    """
    nv = math.sqrt(vx * vx + vy * vy)
    if nv < r:
        return vx, vy, -1.0, 0.5 * nv * nv
    if nv > 0.0:
        f = r / nv
    else:
        f = 0.0
    return f * vx, f * vy, f, r * nv - 0.5 * r * r


@njit(cache=True, error_model="numpy", _nrt=False)
def _dual_eval(wk, x0, Uh, eps, fo, want_h):
    """Dual function Psi at wk[x0:x0+5] = [m0, m1, m2, n0, n1].

    Writes the gradient to wk[fo:fo+5] and, if ``want_h``, the Hessian to wk[_H:_H+25]
    (row major). Problem data are read from the fixed offsets of ``wk``.
    """
    t = wk[_CEN + 6] + wk[x0] * wk[_C] + wk[x0 + 1] * wk[_C + 1] + wk[x0 + 2] * wk[_C + 2]
    if t > Uh:
        u = Uh
        hu = Uh * t - 0.5 * Uh * Uh
        chi = 0.0
    elif t < -Uh:
        u = -Uh
        hu = -Uh * t - 0.5 * Uh * Uh
        chi = 0.0
    else:
        u = t
        hu = 0.5 * t * t
        chi = 1.0
    n0 = wk[x0 + 3]
    n1 = wk[x0 + 4]
    psi = hu
    sx = 0.0
    sy = 0.0
    if want_h:
        for i in range(25):
            wk[_H + i] = 0.0
    for k in range(3):
        mk = wk[x0 + k]
        axk = wk[_AX + k]
        ayk = wk[_AY + k]
        psi += 0.5 * eps * mk * mk - wk[_B + k] * mk
        vx = wk[_CEN + 2 * k] + 3.0 * (mk * axk + n0)
        vy = wk[_CEN + 2 * k + 1] + 3.0 * (mk * ayk + n1)
        px, py, f, h = _disk(vx, vy, wk[_RHO + k])
        psi += h / 3.0
        sx += px
        sy += py
        wk[fo + k] = axk * px + ayk * py + wk[_C + k] * u + eps * mk - wk[_B + k]
        if want_h:
            if f < 0.0:
                j00 = 1.0
                j01 = 0.0
                j11 = 1.0
            elif f > 0.0:
                nv2 = vx * vx + vy * vy
                j00 = f * (1.0 - vx * vx / nv2)
                j01 = -f * (vx * vy / nv2)
                j11 = f * (1.0 - vy * vy / nv2)
            else:
                j00 = 0.0
                j01 = 0.0
                j11 = 0.0
            ja0 = j00 * axk + j01 * ayk
            ja1 = j01 * axk + j11 * ayk
            wk[_H + k * 5 + k] += 3.0 * (axk * ja0 + ayk * ja1) + eps
            wk[_H + k * 5 + 3] = 3.0 * ja0
            wk[_H + k * 5 + 4] = 3.0 * ja1
            wk[_H + 15 + k] = 3.0 * ja0
            wk[_H + 20 + k] = 3.0 * ja1
            wk[_H + 18] += 3.0 * j00
            wk[_H + 19] += 3.0 * j01
            wk[_H + 23] += 3.0 * j01
            wk[_H + 24] += 3.0 * j11
    wk[fo + 3] = sx
    wk[fo + 4] = sy
    if want_h and chi > 0.0:
        for k in range(3):
            for j in range(3):
                wk[_H + k * 5 + j] += wk[_C + k] * wk[_C + j]
    return psi


@njit(cache=True, error_model="numpy", _nrt=False)
def _newton(wk, Uh, eps):
    """Semismooth Newton on the dual from wk[_W:_W+5]; returns (status, iterations)."""
    rmax = max(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2])
    tol = TOL_NEWTON * (1.0 + rmax)
    psi = _dual_eval(wk, _W, Uh, eps, _F, True)
    nshift = 0
    for it in range(MAX_NEWTON + 1):
        fn = 0.0
        fn2 = 0.0
        for i in range(5):
            fn = max(fn, abs(wk[_F + i]))
            fn2 += wk[_F + i] * wk[_F + i]
        if fn <= tol:
            return STATUS_CONSTRAINED, it
        if it == MAX_NEWTON:
            break
        dmax = 0.0
        for i in range(5):
            dmax = max(dmax, abs(wk[_H + i * 5 + i]))
        ok = False
        for attempt in range(3 if nshift < MAX_SHIFTED else 1):
            if attempt == 0:
                reg = 1e-13 * dmax + 1e-300
            else:
                # the step was useless: a direction with curvature only at the kinks of Psi
                # (a phase saturated radially, so that its multiplier moves nothing until the
                # current leaves the limit) made the Newton step ~1e9 times too long for any
                # of the halvings; a Levenberg-Marquardt shift of the gradient's size (then
                # 1e3 times that) shortens it (found at a deliverable point of the 10^4 check)
                reg = max(reg, fn) * (1.0 if attempt == 1 else 1e3)
                _dual_eval(wk, _W, Uh, eps, _F, True)
                if attempt == 1:
                    nshift += 1
            # (H + reg I) d = -F: H overwritten by its factor
            for i in range(5):
                wk[_H + i * 5 + i] += reg
            _chol5_factor(wk, _H, 0.0, reg if reg > 0.0 else 1e-300)
            for i in range(5):
                wk[_D + i] = -wk[_F + i]
            _chol5_solve(wk, _H, _D)
            gd = 0.0
            for i in range(5):
                gd += wk[_F + i] * wk[_D + i]
            step = 1.0
            # the shifted steps are of the gradient's length: a few halvings must do
            nbt = MAX_BACKTRACK if attempt == 0 else MAX_BACKTRACK_SHIFTED
            for _ in range(nbt + 1):
                for i in range(5):
                    wk[_T + i] = wk[_W + i] + step * wk[_D + i]
                pt = _dual_eval(wk, _T, Uh, eps, _FT, False)
                ft2 = 0.0
                for i in range(5):
                    ft2 += wk[_FT + i] * wk[_FT + i]
                if pt <= psi + 1e-4 * step * gd or ft2 < (1.0 - 1e-4 * step) * fn2:
                    ok = True
                    break
                step *= 0.5
            if ok:
                break
        if not ok:
            return STATUS_CAP, it
        for i in range(5):
            wk[_W + i] = wk[_T + i]
        # re-evaluated for its Hessian: Hessians at the trials give the same bits but cost more
        psi = _dual_eval(wk, _W, Uh, eps, _F, True)
    return STATUS_CAP, MAX_NEWTON

