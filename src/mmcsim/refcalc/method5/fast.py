r"""Method 5's fast path: sigma_min and the unconstrained minimiser (3x3 Cholesky, refined).

The unconstrained minimiser of the regularised problem is
:math:`x = c + A^T (A A^T + \mu I)^{-1} (b - A c)` (:math:`c` the proximal centre, zero
without one). With the normalised 3x5 matrix the Gram matrix :math:`A A^T + \mu I` is a
symmetric 3x3 matrix built from the phases' rows in closed form; its Cholesky factor gives
:math:`\sigma_{min}` and the multipliers, refined by one step. Where the minimiser is within
the limits it is the answer (most points); the other solvers start from its multipliers.
"""

from __future__ import annotations

import math

from numba import njit

from mmcsim.refcalc.linalg3 import _smallest_eig_gram
from mmcsim.refcalc.method5.layout import (
    _AX,
    _AY,
    _B,
    _C,
    _CEN,
    _RHO,
    _W,
    O5_SIGMA_MIN,
    O5_SINGULAR,
)
from mmcsim.refcalc.vertical import CLIP


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _fast_path(wk, muh, epsh, smax, bn, Uh, rlim, has_cen, out):
    """Fast path on the normalised problem in ``wk``; True if its minimiser is the answer.

    Writes sigma_min and the singular flag to ``out`` and the multipliers
    [m0, m1, m2, n0, n1] of the unconstrained minimiser to wk[_W:_W+5] (the dual Newton's
    start). ``muh``, ``epsh``: the normalised weights (with and without the proximal weight);
    ``smax``: the matrix's scale; ``bn``: the request's scale (0: nothing requested, only
    sigma_min is computed); ``Uh``: the U_diff^0DC bound; ``rlim``: phase limits at or below
    it count as zero.
    """
    # Gram matrix G = A A^T (normalised), Cholesky of G + mu I
    a0x = wk[_AX]
    a1x = wk[_AX + 1]
    a2x = wk[_AX + 2]
    a0y = wk[_AY]
    a1y = wk[_AY + 1]
    a2y = wk[_AY + 2]
    c0 = wk[_C]
    c1 = wk[_C + 1]
    c2 = wk[_C + 2]
    g00 = 2.0 * (a0x * a0x + a0y * a0y) + c0 * c0 + muh
    g11 = 2.0 * (a1x * a1x + a1y * a1y) + c1 * c1 + muh
    g22 = 2.0 * (a2x * a2x + a2y * a2y) + c2 * c2 + muh
    g01 = -(a0x * a1x + a0y * a1y) + c0 * c1
    g02 = -(a0x * a2x + a0y * a2y) + c0 * c2
    g12 = -(a1x * a2x + a1y * a2y) + c1 * c2
    l00 = math.sqrt(g00)
    l10 = g01 / l00
    l20 = g02 / l00
    t11 = g11 - l10 * l10
    l11 = math.sqrt(t11) if t11 > muh else math.sqrt(muh)
    l21 = (g12 - l20 * l10) / l11
    t22 = g22 - l20 * l20 - l21 * l21
    l22 = math.sqrt(t22) if t22 > muh else math.sqrt(muh)
    dl = l00 * l11 * l22
    lam = _smallest_eig_gram(g00, g11, g22, g01, g02, g12, dl * dl)
    lam = lam * lam - muh
    out[O5_SIGMA_MIN] = min(math.sqrt(lam) * smax, CLIP) if lam > 0.0 else 0.0
    out[O5_SINGULAR] = 1.0 if lam <= epsh else 0.0
    if bn == 0.0:
        return False
    # m = (G + mu I)^-1 (b - A c), x = c + A^T m, one step of refinement
    b0 = wk[_B]
    b1 = wk[_B + 1]
    b2 = wk[_B + 2]
    if has_cen:
        b0 -= a0x * wk[_CEN] + a0y * wk[_CEN + 1] + c0 * wk[_CEN + 6]
        b1 -= a1x * wk[_CEN + 2] + a1y * wk[_CEN + 3] + c1 * wk[_CEN + 6]
        b2 -= a2x * wk[_CEN + 4] + a2y * wk[_CEN + 5] + c2 * wk[_CEN + 6]
    r0 = b0
    r1 = b1
    r2 = b2
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    # the two substitutions are a chain of six dependent steps per pass: multiplications by
    # the reciprocals of the diagonal (a division is 4x a multiply's latency)
    il00 = 1.0 / l00
    il11 = 1.0 / l11
    il22 = 1.0 / l22
    for _ in range(2):
        z0 = r0 * il00
        z1 = (r1 - l10 * z0) * il11
        z2 = (r2 - l20 * z0 - l21 * z1) * il22
        y2 = z2 * il22
        y1 = (z1 - l21 * y2) * il11
        y0 = (z0 - l10 * y1 - l20 * y2) * il00
        m0 += y0
        m1 += y1
        m2 += y2
        r0 = b0 - (g00 * m0 + g01 * m1 + g02 * m2)
        r1 = b1 - (g01 * m0 + g11 * m1 + g12 * m2)
        r2 = b2 - (g02 * m0 + g12 * m1 + g22 * m2)
    n0 = -(m0 * a0x + m1 * a1x + m2 * a2x) / 3.0
    n1 = -(m0 * a0y + m1 * a1y + m2 * a2y) / 3.0
    wk[_W] = m0
    wk[_W + 1] = m1
    wk[_W + 2] = m2
    wk[_W + 3] = n0
    wk[_W + 4] = n1
    t = wk[_CEN + 6] + m0 * c0 + m1 * c1 + m2 * c2
    inside = abs(t) <= Uh
    # a phase limit at or below rlim counts as zero (method5_zero_phase); such a phase is
    # inside only with no current at all (its squares can underflow: a current of 1e-184 once
    # passed as inside a limit of 1e-205, found by the property test in CI)
    for k in range(3):
        vx = wk[_CEN + 2 * k] + 3.0 * (wk[_W + k] * wk[_AX + k] + n0)
        vy = wk[_CEN + 2 * k + 1] + 3.0 * (wk[_W + k] * wk[_AY + k] + n1)
        if vx * vx + vy * vy > wk[_RHO + k] * wk[_RHO + k]:
            inside = False
        elif wk[_RHO + k] <= rlim and (vx != 0.0 or vy != 0.0):
            inside = False
    return inside
