r"""Method 5 when a phase is allowed no current: the exact reduced problem.

If phase k's limit is zero, :math:`i^k = 0`, and with :math:`\sum_m i^m = 0` the other two
phases carry opposite currents, :math:`i^j = w`, :math:`i^l = -w` (j = k+1, l = k+2 mod 3).
Method 5's problem (``docs/theory.md`` §12.4, normalised units of the kernel) becomes, in
:math:`y = (u, w) \in R^3`,

.. math:: \min\ \tfrac12 \|M y - b\|^2 + \tfrac{\mu}{2}\Big(\tfrac23 |w - \hat w|^2
          + (u - \hat u)^2\Big),\qquad |w| \le \min(\rho_j, \rho_l),\ |u| \le \hat U,

with rows :math:`(c_k, 0)`, :math:`(c_j, a_j^T)`, :math:`(c_l, -a_l^T)` of :math:`M`, the
proximal centre :math:`\hat w = (\hat c^j - \hat c^l)/2`, :math:`\hat u` (zero without a
centre), and :math:`\mu` the kernel's normalised weight. One disk and one interval: the
second-order cone of the zero phase, degenerate for an interior point (a cone with an empty
interior), is gone. The solution, exact to rounding and with a bounded number of operations:

1. :math:`u` free: least squares by Householder QR of the stacked matrix
   :math:`[M; \sqrt\mu\,D]` (never the normal equations, whose condition number is squared);
   its trailing 2x2 block is the problem in :math:`w` with :math:`u` eliminated, solved as a
   two-dimensional trust-region problem (below). If :math:`|u| \le \hat U` this is the answer.
2. Otherwise the optimum has :math:`u = \mathrm{sign}(u)\,\hat U` (a convex problem with one
   interval constraint on one variable: if the optimum without it lies beyond one end, the
   optimum with it lies on that end), and the 2x2 problem in :math:`w` is solved with that
   :math:`u`.

Trust-region problem :math:`\min \tfrac12\|R w - z\|^2,\ |w| \le r` (R 2x2 upper triangular
and regular): the unconstrained solution if it is inside; else the closed-form SVD of R
(angles from ``atan2``, the small singular value as det/σ_max) and Newton on the secular
equation :math:`1/\|w(\lambda)\| = 1/r` from :math:`\lambda = 0`, which is concave and
increasing, so the iterates increase monotonically to the root (at most :data:`MAX_SECULAR`
steps); the result is put exactly on the circle.

Two or three phases allowed no current: all currents are zero and :math:`u` is the clipped
one-dimensional least squares.
"""

from __future__ import annotations

import math

from numba import njit

#: A phase limit at or below this fraction of the largest phase limit counts as zero (the
#: phase then carries no current). The interior point keeps 1e-10 of the largest limit as the
#: interior of such a cone and meets ill-conditioned scalings there (the 10^4-point check
#: ended at its iteration cap at 161 of 486 points with an exactly zero limit). Treating a
#: limit of at most 1e-9 of the largest as zero changes the allowed current by that much, far
#: below the model's accuracy. Just above it the general solvers can still end at their cap
#: (3 of 486 points with the limit at 1e-9 pu, none from 1e-8 pu); 1e-7 was tried and rejected:
#: dropping that much current costs more accuracy on nearly deliverable points (up to 5.9e-4
#: of the squared residual) than the caps it removes (docs/theory.md §12.4).
ZERO_LIMIT_REL = 1e-9
#: In the kernel's normalised units (largest entry of the matrix 1, largest requested power 1),
#: a limit at or below this moves at most ~1e-12 of the request: it counts as zero whatever
#: the other limits are (a phase limit, or the U_diff^0DC bound, whose column is then dropped).
ZERO_EFFORT = 1e-12
#: Newton steps on the secular equation (monotone; typically 3-8 are needed).
MAX_SECULAR = 60
#: Scratch needed in the kernel's work vector: a 6x4 least-squares tableau.
ZP_WORK = 24

_S32 = math.sqrt(1.5)  # w = sqrt(3/2) w' makes the regulariser (mu/2)|w' - w'_c|^2


@njit(cache=True, error_model="numpy", _nrt=False)
def _house_ls(wk, o, nr, nc):
    """Householder QR of the nr x nc tableau at wk[o:], row-major with nc + 1 columns.

    The last column is the right-hand side. Afterwards the first nc rows hold R (upper
    triangular, diagonal made non-negative) and Q^T rhs.
    """
    w = nc + 1
    for j in range(nc):
        smax = 0.0
        for r in range(j, nr):
            smax = max(smax, abs(wk[o + r * w + j]))
        if smax == 0.0:
            continue
        s = 0.0
        for r in range(j, nr):
            t = wk[o + r * w + j] / smax
            s += t * t
        nrm = smax * math.sqrt(s)
        x0 = wk[o + j * w + j]
        alpha = -nrm if x0 >= 0.0 else nrm
        # v = x - alpha e1 stored in place of column j (rows j..), v0 = x0 - alpha
        v0 = x0 - alpha
        vv = v0 * v0
        for r in range(j + 1, nr):
            vv += wk[o + r * w + j] ** 2
        if vv == 0.0:
            continue
        for c in range(j + 1, w):
            d = v0 * wk[o + j * w + c]
            for r in range(j + 1, nr):
                d += wk[o + r * w + j] * wk[o + r * w + c]
            f = 2.0 * d / vv
            wk[o + j * w + c] -= f * v0
            for r in range(j + 1, nr):
                wk[o + r * w + c] -= f * wk[o + r * w + j]
        wk[o + j * w + j] = alpha
        for r in range(j + 1, nr):
            wk[o + r * w + j] = 0.0
    # non-negative diagonal: flip rows of R and Q^T rhs together
    for j in range(nc):
        if wk[o + j * w + j] < 0.0:
            for c in range(j, w):
                wk[o + j * w + c] = -wk[o + j * w + c]


@njit(cache=True, error_model="numpy", _nrt=False)
def trust_region_2x2(r00: float, r01: float, r11: float, z0: float, z1: float,
                     rad: float) -> tuple:
    r"""Solve :math:`\min \tfrac12 \|R w - z\|^2` subject to :math:`|w| \le r`.

    Parameters
    ----------
    r00, r01, r11 : float
        Upper-triangular :math:`R = [[r_{00}, r_{01}], [0, r_{11}]]`, with
        :math:`r_{00}, r_{11} > 0` (else the answer is w = 0).
    z0, z1 : float
        Right-hand side :math:`z`.
    rad : float
        Radius :math:`r \ge 0`.

    Returns
    -------
    w0, w1 : float
        The minimiser (on the circle to rounding when the constraint is active).
    iterations : int
        Newton steps on the secular equation (0: the unconstrained solution is inside).
    """
    if not (r00 > 0.0 and r11 > 0.0):
        return 0.0, 0.0, 0
    w1 = z1 / r11
    w0 = (z0 - r01 * w1) / r00
    if math.hypot(w0, w1) <= rad:
        return w0, w1, 0
    if not rad > 0.0:
        return 0.0, 0.0, 0
    # closed-form SVD R = U diag(s1, s2) V^T (rotations by phi and theta)
    e = 0.5 * (r00 + r11)
    f = 0.5 * (r00 - r11)
    g = 0.5 * r01
    h = -0.5 * r01
    q = math.hypot(e, h)
    rr = math.hypot(f, g)
    s1 = q + rr
    s2 = (r00 * r11) / s1  # = q - rr without cancellation (det R = r00 r11 > 0)
    a1 = math.atan2(g, f)
    a2 = math.atan2(h, e)
    th = 0.5 * (a2 - a1)
    ph = 0.5 * (a2 + a1)
    cu = math.cos(ph)
    su = math.sin(ph)
    cv = math.cos(th)
    sv = math.sin(th)
    # R = U diag(s1, s2) V^T with U = rot(ph), V^T = rot(th), rot(x) = [[cos x, -sin x],
    # [sin x, cos x]] (checked against numpy's SVD in the tests); zeta = U^T z
    zt0 = cu * z0 + su * z1
    zt1 = -su * z0 + cu * z1
    b0 = s1 * zt0
    b1 = s2 * zt1
    d0 = s1 * s1
    d1 = s2 * s2
    lam = 0.0
    nit = 0
    for it in range(MAX_SECULAR):
        nit = it + 1
        t0 = b0 / (d0 + lam)
        t1 = b1 / (d1 + lam)
        n2 = t0 * t0 + t1 * t1
        n = math.sqrt(n2)
        if n <= rad * (1.0 + 1e-15):
            break
        s3 = t0 * t0 / (d0 + lam) + t1 * t1 / (d1 + lam)
        step = n2 * (n / rad - 1.0) / s3
        if not step > 1e-17 * (lam + d0 + d1):
            break
        lam += step
    y0 = b0 / (d0 + lam)
    y1 = b1 / (d1 + lam)
    # w = V y, V = rot(-th)
    w0 = cv * y0 + sv * y1
    w1 = -sv * y0 + cv * y1
    n = math.hypot(w0, w1)
    if n > 0.0:
        w0 *= rad / n
        w1 *= rad / n
    return w0, w1, nit


@njit(cache=True, error_model="numpy", _nrt=False)
def zero_phase_solve(wk, o, k, ax, ay, cc, bb, cw0, cw1, cu, rad, Uh, mu):
    r"""Method 5's normalised problem with phase k allowed no current (module docstring).

    Parameters
    ----------
    wk : ndarray of float64
        Scratch; ``wk[o:o + ZP_WORK]`` is overwritten.
    o : int
        Offset of the scratch in ``wk``.
    k : int
        The phase allowed no current (0, 1, 2 for a, b, c).
    ax, ay : tuple of 3 float
        Normalised effective-voltage rows :math:`a_m` (real and imaginary parts).
    cc : tuple of 3 float
        Normalised U_diff^0DC column :math:`c_m`.
    bb : tuple of 3 float
        Normalised vertical power requests :math:`b_m`.
    cw0, cw1 : float
        Proximal centre of :math:`w` (0 without a centre).
    cu : float
        Proximal centre of U_diff^0DC (0 without a centre).
    rad : float
        Limit of :math:`|w|`: the smaller of the other two phases' limits.
    Uh : float
        U_diff^0DC bound :math:`\hat U \ge 0`.
    mu : float
        Weight :math:`\mu > 0` (regularisation plus proximal weight, normalised).

    Returns
    -------
    w0, w1 : float
        :math:`w`: phase k+1 carries :math:`w`, phase k+2 carries :math:`-w`.
    u : float
        U_diff^0DC, within :math:`[-\hat U, \hat U]`.
    iterations : int
        Newton steps on the secular equations.
    """
    j = (k + 1) % 3
    m = (k + 2) % 3
    sm = math.sqrt(mu)
    # tableau rows [u, w'x, w'y | rhs]; w = sqrt(3/2) w', centre w'_c = sqrt(2/3) w_c
    cp0 = cw0 / _S32
    cp1 = cw1 / _S32
    wk[o + 0] = cc[k]
    wk[o + 1] = 0.0
    wk[o + 2] = 0.0
    wk[o + 3] = bb[k]
    wk[o + 4] = cc[j]
    wk[o + 5] = _S32 * ax[j]
    wk[o + 6] = _S32 * ay[j]
    wk[o + 7] = bb[j]
    wk[o + 8] = cc[m]
    wk[o + 9] = -_S32 * ax[m]
    wk[o + 10] = -_S32 * ay[m]
    wk[o + 11] = bb[m]
    for i in range(12):
        wk[o + 12 + i] = 0.0
    wk[o + 12] = sm
    wk[o + 15] = sm * cu
    wk[o + 17] = sm
    wk[o + 19] = sm * cp0
    wk[o + 22] = sm
    wk[o + 23] = sm * cp1
    _house_ls(wk, o, 6, 3)
    radp = rad / _S32
    r00 = wk[o + 0]
    w0, w1, nit = trust_region_2x2(wk[o + 5], wk[o + 6], wk[o + 10], wk[o + 7], wk[o + 11],
                                   radp)
    u = (wk[o + 3] - wk[o + 1] * w0 - wk[o + 2] * w1) / r00
    if abs(u) > Uh:
        u = Uh if u > 0.0 else -Uh
        # rows [w'x, w'y | rhs - c u], 3 model rows and 2 regulariser rows (5 x 3 tableau)
        wk[o + 0] = 0.0
        wk[o + 1] = 0.0
        wk[o + 2] = bb[k] - cc[k] * u
        wk[o + 3] = _S32 * ax[j]
        wk[o + 4] = _S32 * ay[j]
        wk[o + 5] = bb[j] - cc[j] * u
        wk[o + 6] = -_S32 * ax[m]
        wk[o + 7] = -_S32 * ay[m]
        wk[o + 8] = bb[m] - cc[m] * u
        wk[o + 9] = sm
        wk[o + 10] = 0.0
        wk[o + 11] = sm * cp0
        wk[o + 12] = 0.0
        wk[o + 13] = sm
        wk[o + 14] = sm * cp1
        _house_ls(wk, o, 5, 2)
        w0, w1, it2 = trust_region_2x2(wk[o + 0], wk[o + 1], wk[o + 4], wk[o + 2],
                                       wk[o + 5], radp)
        nit += it2
    return _S32 * w0, _S32 * w1, u, nit


@njit(cache=True, error_model="numpy", _nrt=False)
def no_current_u(cc, bb, cu, Uh, mu):
    r"""U_diff^0DC when no phase may carry current: clipped 1-D least squares (normalised).

    Parameters
    ----------
    cc : tuple of 3 float
        Normalised U_diff^0DC column :math:`c_m`.
    bb : tuple of 3 float
        Normalised vertical power requests :math:`b_m`.
    cu : float
        Proximal centre of U_diff^0DC (0 without a centre).
    Uh : float
        U_diff^0DC bound :math:`\hat U \ge 0`.
    mu : float
        Weight :math:`\mu > 0`.

    Returns
    -------
    float
        :math:`\arg\min_u \tfrac12\|c u - b\|^2 + \tfrac\mu2 (u - \hat u)^2` clipped to
        :math:`[-\hat U, \hat U]`.
    """
    num = mu * cu
    den = mu
    for i in range(3):
        num += cc[i] * bb[i]
        den += cc[i] * cc[i]
    u = num / den
    return min(max(u, -Uh), Uh)
