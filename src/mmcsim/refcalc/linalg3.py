"""Small dense linear algebra of the 3 x n method matrices (n = 3 or 4), allocation-free.

The pieces from which :mod:`mmcsim.refcalc.vertical` solves a method's system
:math:`M x = b` (and the limiter, :mod:`mmcsim.refcalc.limiter`, its damped form): the Gram
matrix :math:`M M^T`, the smallest singular value from the closed-form eigenvalues of the Gram
matrix (:func:`_smallest_eig_gram`), the 3x3 solve by cofactors (Cramer's rule), the 3x4
minimum-norm solve by an LQ factorisation, each refined once, and the truncated-SVD
minimum-norm least-squares solution (:func:`_svd_solve`). The scalar forms (tuples, kept in
registers by the compiler) are the implementation; the array forms (:func:`_factor`,
:func:`_solve_refined`, :func:`_smallest_sv`) call them, for the tests and for analysis.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _gram3(M, n):
    """Entries (g00, g11, g22, g01, g02, g12) of the Gram matrix M M^T of the 3 x n matrix M.

    The array form of what the solve (:func:`mmcsim.refcalc.vertical._method_solve`) adds up
    column by column with :func:`_gram_col`; used by :func:`_smallest_sv`.
    """
    g = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for j in range(n):
        g = _gram_col(g, M[0, j], M[1, j], M[2, j])
    return g


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _gram_col(g, a0, a1, a2):
    """The Gram entries ``g`` = (g00, g11, g22, g01, g02, g12) plus column (a0, a1, a2)."""
    return (g[0] + a0 * a0, g[1] + a1 * a1, g[2] + a2 * a2,
            g[3] + a0 * a1, g[4] + a0 * a2, g[5] + a1 * a2)


@njit(cache=True, error_model="numpy", _nrt=False)
def _smallest_sv(M, n, r_prod):
    """Smallest singular value of the 3 x n matrix M (first n columns).

    ``r_prod`` = sigma_1 sigma_2 sigma_3 (|det M| or the LQ diagonal). The closed-form
    (trigonometric) smallest eigenvalue of G = M M^T is accurate to a few eps * trace(G) in
    absolute terms: kept, with one Newton polish, when it exceeds 1e-3 trace(G). Otherwise
    (near singular) Newton's method on det(lambda I - G) from the lower bound d / c climbs
    monotonically to it. Near a double smallest singular value both are limited to
    |d sigma| ~ sqrt(eps) sigma_max^2 / sigma_min (the root of a nearly flat polynomial).
    """
    g00, g11, g22, g01, g02, g12 = _gram3(M, n)
    return _smallest_eig_gram(g00, g11, g22, g01, g02, g12, r_prod * r_prod)


#: Coefficients (u^0 first) of the degree-11 polynomial in u = 2s - 1 of
#: :func:`_cubic_root_h`: the least-squares fit of h(s) on 400 Chebyshev nodes of [0, 1]
#: (``scripts/fit_cubic_root_start.py``; largest error 9.0e-12).
_H_POLY = (0.5320888862305333, -0.037270753577499996, 0.006252377249210879,
           -0.0013196714983987744, 0.00031141559585049037, -7.856756739233809e-05,
           2.0756553205198243e-05, -5.659652546150623e-06, 1.529012536314817e-06,
           -4.311450065203173e-07, 1.6994568587381737e-07, -5.115277416142771e-08)
_THIRD = 1.0 / 3.0
_SIXTH = 1.0 / 6.0


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _cubic_root_h(s):
    """H in [1/2, 1/sqrt3] with h^2 (3 + 2 s h) = 1, for s in [0, 1], to 1e-11 (docs/theory.md 4).

    x = -1/2 - s h is the smallest root of 4x^3 - 3x = r for s = sqrt((1 - r)/2), i.e.
    cos(acos(r)/3 + 2 pi/3), which the closed form of the cubic's smallest root needs. h is
    smooth on [0, 1] (its nearest singularity is at s = -1): a polynomial gives it to 9e-12,
    evaluated by Estrin's scheme (a dependency chain of four multiply-adds instead of the
    eleven of Horner's rule, and no library call: acos and cos in series were a third of the
    reference kernel's time on a Zen 1 host). The Newton polish of :func:`_smallest_eig_gram`
    takes the eigenvalue on to rounding level.
    """
    c = _H_POLY
    u = 2.0 * s - 1.0
    u2 = u * u
    u4 = u2 * u2
    u8 = u4 * u4
    q0 = (c[0] + c[1] * u) + u2 * (c[2] + c[3] * u)
    q1 = (c[4] + c[5] * u) + u2 * (c[6] + c[7] * u)
    q2 = (c[8] + c[9] * u) + u2 * (c[10] + c[11] * u)
    return q0 + u4 * q1 + u8 * q2


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _smallest_eig_gram(g00, g11, g22, g01, g02, g12, d):
    """Square root of the smallest eigenvalue of a symmetric positive semi-definite 3x3 G.

    G has the entries g.., and det(G) = ``d`` is given accurately; see :func:`_smallest_sv`.
    """
    t = g00 + g11 + g22
    c = (g00 * g11 - g01 * g01) + (g00 * g22 - g02 * g02) + (g11 * g22 - g12 * g12)
    if d <= 0.0 or c <= 0.0:
        return 0.0
    # closed form (trigonometric) for the eigenvalues of the symmetric 3x3 M M^T: accurate to
    # a few eps * trace in absolute terms, hence relatively when lambda_min is not small
    q = t * _THIRD
    p1 = g01 * g01 + g02 * g02 + g12 * g12
    h0 = g00 - q
    h1 = g11 - q
    h2 = g22 - q
    p2 = h0 * h0 + h1 * h1 + h2 * h2 + 2.0 * p1
    if p2 <= 0.0:
        return math.sqrt(q)
    pp = math.sqrt(p2 * _SIXTH)
    detB = (h0 * (h1 * h2 - g12 * g12) - g01 * (g01 * h2 - g12 * g02)
            + g02 * (g01 * g12 - h1 * g02))
    r = 0.5 * detB / (pp * pp * pp)
    if r < -1.0:
        r = -1.0
    elif r > 1.0:
        r = 1.0
    # lambda = q + 2 pp x with x = cos(acos(r)/3 + 2 pi/3), the smallest root of
    # 4x^3 - 3x = r, written x = -1/2 - s h(s) with s = sqrt((1 - r)/2) (no trigonometry)
    s = math.sqrt(0.5 * (1.0 - r))
    lt = (q - pp) - 2.0 * pp * (s * _cubic_root_h(s))
    if lt > 1e-3 * t:
        f = ((lt - t) * lt + c) * lt - d
        fp = (3.0 * lt - 2.0 * t) * lt + c
        if fp > 0.0:
            step = -f / fp
            if abs(step) <= 1e-6 * lt:
                lt += step
        return math.sqrt(lt)
    # d / c <= lambda_min (c >= lambda_2 lambda_3), and Newton's method from below the smallest
    # root of this cubic (concave and increasing there) climbs to it without overshoot: a start
    # close to the root when lambda_min << lambda_2, at worst lambda_min / 3
    lam = d / c
    for _ in range(200):
        f = ((lam - t) * lam + c) * lam - d
        fp = (3.0 * lam - 2.0 * t) * lam + c
        if fp <= 0.0:
            break
        step = -f / fp
        if step <= 0.0:
            break
        lam += step
        if step <= 1e-13 * lam:
            break
    return math.sqrt(lam)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _adjugate3(M, C):
    """Cofactors C (3x3, in the first 3 columns of a 4x4 scratch) of M[:, :3]; returns det."""
    (C[0, 0], C[0, 1], C[0, 2], C[1, 0], C[1, 1], C[1, 2], C[2, 0], C[2, 1], C[2, 2],
     det) = _cofactors3(M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2],
                        M[2, 0], M[2, 1], M[2, 2])
    return det


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _cofactors3(m00, m01, m02, m10, m11, m12, m20, m21, m22):
    """Cofactors c00 ... c22 (row by row) of the 3x3 matrix (m_ij), then its determinant."""
    c00 = m11 * m22 - m12 * m21
    c01 = m12 * m20 - m10 * m22
    c02 = m10 * m21 - m11 * m20
    c10 = m02 * m21 - m01 * m22
    c11 = m00 * m22 - m02 * m20
    c12 = m01 * m20 - m00 * m21
    c20 = m01 * m12 - m02 * m11
    c21 = m02 * m10 - m00 * m12
    c22 = m00 * m11 - m01 * m10
    return c00, c01, c02, c10, c11, c12, c20, c21, c22, m00 * c00 + m01 * c01 + m02 * c02


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _cofactor_solve(c00, c01, c02, c10, c11, c12, c20, c21, c22, inv_det, b0, b1, b2):
    """(y0, y1, y2) = C^T b / det from the cofactors of :func:`_cofactors3`."""
    return ((c00 * b0 + c10 * b1 + c20 * b2) * inv_det,
            (c01 * b0 + c11 * b1 + c21 * b2) * inv_det,
            (c02 * b0 + c12 * b1 + c22 * b2) * inv_det)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _cofactor_solve_refined(c00, c01, c02, c10, c11, c12, c20, c21, c22, inv_det,
                            m00, m01, m02, m10, m11, m12, m20, m21, m22, b0, b1, b2):
    """Solution of M y = b from the cofactors and one step of iterative refinement.

    The refinement (the residual solved with the same cofactors) recovers the accuracy that
    the closed-form 3x3 inverse loses on ill-conditioned (but not rank-deficient) matrices.
    The one 3x3 solve: :func:`_solve_refined` and the scalar solve
    (:func:`mmcsim.refcalc.vertical._method_solve`) both call it.
    """
    y0, y1, y2 = _cofactor_solve(c00, c01, c02, c10, c11, c12, c20, c21, c22, inv_det,
                                 b0, b1, b2)
    r0 = ((b0 - m00 * y0) - m01 * y1) - m02 * y2
    r1 = ((b1 - m10 * y0) - m11 * y1) - m12 * y2
    r2 = ((b2 - m20 * y0) - m21 * y1) - m22 * y2
    d0, d1, d2 = _cofactor_solve(c00, c01, c02, c10, c11, c12, c20, c21, c22, inv_det,
                                 r0, r1, r2)
    return y0 + d0, y1 + d1, y2 + d2


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _lq_rows(r0, r1, r2):
    """M (3x4, rows r0 r1 r2) = L Q: rows of Q orthonormal, L lower triangular.

    Gram-Schmidt applied twice (as orthogonal as Householder's). Returns the rows q0, q1, q2 of
    Q and ``l`` = (l00, l10, l11, l20, l21, l22, i0, i1, i2), where i_k = 1 / l_kk (0 where
    l_kk = 0) for the substitutions of :func:`_lq_solve` (multiplications: its two solves are
    a chain of six dependent steps, and a division is 4x a multiply's latency). l00 l11 l22 =
    sigma_1 sigma_2 sigma_3 of M; zero when a row is dependent. The one LQ factorisation, in
    scalars (tuples) so that the 3x4 solve keeps it in registers;
    :func:`_lq_factor` stores it for the array callers.
    """
    a0, a1, a2, a3 = r0
    l00 = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3)
    i0 = 1.0 / l00 if l00 > 0.0 else 0.0
    q00, q01, q02, q03 = a0 * i0, a1 * i0, a2 * i0, a3 * i0
    b0, b1, b2, b3 = r1
    l10 = 0.0
    for _ in range(2):
        c = b0 * q00 + b1 * q01 + b2 * q02 + b3 * q03
        l10 += c
        b0 -= c * q00
        b1 -= c * q01
        b2 -= c * q02
        b3 -= c * q03
    l11 = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2 + b3 * b3)
    i1 = 1.0 / l11 if l11 > 0.0 else 0.0
    q10, q11, q12, q13 = b0 * i1, b1 * i1, b2 * i1, b3 * i1
    d0, d1, d2, d3 = r2
    l20 = 0.0
    l21 = 0.0
    for _ in range(2):
        c = d0 * q00 + d1 * q01 + d2 * q02 + d3 * q03
        l20 += c
        d0 -= c * q00
        d1 -= c * q01
        d2 -= c * q02
        d3 -= c * q03
        c = d0 * q10 + d1 * q11 + d2 * q12 + d3 * q13
        l21 += c
        d0 -= c * q10
        d1 -= c * q11
        d2 -= c * q12
        d3 -= c * q13
    l22 = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3)
    i2 = 1.0 / l22 if l22 > 0.0 else 0.0
    return ((q00, q01, q02, q03), (q10, q11, q12, q13), (d0 * i2, d1 * i2, d2 * i2, d3 * i2),
            (l00, l10, l11, l20, l21, l22, i0, i1, i2))


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _lq_factor(M, Q, L):
    """:func:`_lq_rows` of the 3x4 M, stored for the array form (:func:`_factor`).

    Q in rows 0-2, L lower triangular with L[k, 3] = 1 / L[k, k]. Returns l00 l11 l22
    (= sigma_1 sigma_2 sigma_3 of M).
    """
    q0, q1, q2, lq = _lq_rows((M[0, 0], M[0, 1], M[0, 2], M[0, 3]),
                              (M[1, 0], M[1, 1], M[1, 2], M[1, 3]),
                              (M[2, 0], M[2, 1], M[2, 2], M[2, 3]))
    for j in range(4):
        Q[0, j] = q0[j]
        Q[1, j] = q1[j]
        Q[2, j] = q2[j]
    L[0, 0] = lq[0]
    L[1, 0] = lq[1]
    L[1, 1] = lq[2]
    L[2, 0] = lq[3]
    L[2, 1] = lq[4]
    L[2, 2] = lq[5]
    L[0, 3] = lq[6]
    L[1, 3] = lq[7]
    L[2, 3] = lq[8]
    return lq[0] * lq[2] * lq[5]


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _lq_solve(q0, q1, q2, lq, b0, b1, b2):
    """Minimum-norm (y0, y1, y2, y3) of M y = b from :func:`_lq_rows`: L z = b, y = Q^T z."""
    z0 = b0 * lq[6]
    z1 = (b1 - lq[1] * z0) * lq[7]
    z2 = (b2 - lq[3] * z0 - lq[4] * z1) * lq[8]
    return (q0[0] * z0 + q1[0] * z1 + q2[0] * z2, q0[1] * z0 + q1[1] * z1 + q2[1] * z2,
            q0[2] * z0 + q1[2] * z1 + q2[2] * z2, q0[3] * z0 + q1[3] * z1 + q2[3] * z2)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _lq_solve_refined(q0, q1, q2, lq, r0, r1, r2, b0, b1, b2):
    """Minimum-norm solution of M y = b (rows r0 r1 r2) from :func:`_lq_rows`, refined once.

    The residual solved with the same factors, as :func:`_cofactor_solve_refined` does for
    the 3x3 case. The one 3x4 solve: :func:`_solve_refined` and the scalar solve
    (:func:`mmcsim.refcalc.vertical._method_solve`) both call it.
    """
    y0, y1, y2, y3 = _lq_solve(q0, q1, q2, lq, b0, b1, b2)
    e0 = (((b0 - r0[0] * y0) - r0[1] * y1) - r0[2] * y2) - r0[3] * y3
    e1 = (((b1 - r1[0] * y0) - r1[1] * y1) - r1[2] * y2) - r1[3] * y3
    e2 = (((b2 - r2[0] * y0) - r2[1] * y1) - r2[2] * y2) - r2[3] * y3
    d0, d1, d2, d3 = _lq_solve(q0, q1, q2, lq, e0, e1, e2)
    return y0 + d0, y1 + d1, y2 + d2, y3 + d3


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _damped_coefficients(g00, g11, g22, g01, g02, g12, l2, bn0, bn1, bn2):
    """Cholesky solve c = (G + l2 I)^{-1} bn, G = M M^T (entries g..); the damped y is M^T c.

    Returns (ok, c0, c1, c2); ``ok`` is False when G + l2 I has no positive pivot (then the
    damped solution is zero). The one damped solve, in scalars (the limiter's rule
    ``RULE_DAMP`` through :func:`mmcsim.refcalc.vertical._method_solve`).
    """
    g00 += l2
    g11 += l2
    g22 += l2
    if not g00 > 0.0:
        return False, 0.0, 0.0, 0.0
    l00 = math.sqrt(g00)
    l10 = g01 / l00
    l20 = g02 / l00
    d1 = g11 - l10 * l10
    if not d1 > 0.0:
        d1 = 1e-300
    l11 = math.sqrt(d1)
    l21 = (g12 - l20 * l10) / l11
    d2 = g22 - l20 * l20 - l21 * l21
    if not d2 > 0.0:
        d2 = 1e-300
    l22 = math.sqrt(d2)
    z0 = bn0 / l00
    z1 = (bn1 - l10 * z0) / l11
    z2 = (bn2 - l20 * z0 - l21 * z1) / l22
    c2 = z2 / l22
    c1 = (z1 - l21 * c2) / l11
    c0 = (z0 - l10 * c1 - l20 * c2) / l00
    return True, c0, c1, c2


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _factor(M, n, A, v, betas):
    """Factor the normalised 3 x n matrix for :func:`_solve_refined`.

    Square (n = 3, Methods 0, 2, 4): cofactors in A (Cramer's rule); rectangular (n = 4,
    Methods 1, 3): M = L Q with orthonormal rows Q in A and L in v (Gram-Schmidt applied
    twice, as orthogonal as Householder's). Returns det(M) (n = 3) or l00 l11 l22 (n = 4),
    whose magnitude is sigma_1 sigma_2 sigma_3 in both cases. ``betas`` is unused (kept so
    that the callers' scratch layout does not change).

    The array forms (this, :func:`_solve_refined`, :func:`_smallest_sv`) are off the hot
    path: the kernel and the limiter hold the same values in scalars. They stay as the
    composition that ``test_register_paths_are_the_array_kernels_bit_for_bit`` checks the
    register paths against, and for analysis; they call the same scalar helpers.
    """
    if n == 3:
        return _adjugate3(M, A)
    return _lq_factor(M, A, v)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _solve_refined(M, n, A, v, betas, r_prod, b, y, res, dy):
    """Exact (n = 3) or minimum-norm (n = 4) solution of M y = b from :func:`_factor`.

    One step of iterative refinement with the same factors recovers the accuracy that the
    closed-form 3x3 inverse loses on ill-conditioned (but not rank-deficient) matrices.
    """
    if n == 3:
        y[0], y[1], y[2] = _cofactor_solve_refined(
            A[0, 0], A[0, 1], A[0, 2], A[1, 0], A[1, 1], A[1, 2], A[2, 0], A[2, 1], A[2, 2],
            1.0 / r_prod, M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2],
            M[2, 0], M[2, 1], M[2, 2], b[0], b[1], b[2])
        return
    y[0], y[1], y[2], y[3] = _lq_solve_refined(
        (A[0, 0], A[0, 1], A[0, 2], A[0, 3]), (A[1, 0], A[1, 1], A[1, 2], A[1, 3]),
        (A[2, 0], A[2, 1], A[2, 2], A[2, 3]),
        (v[0, 0], v[1, 0], v[1, 1], v[2, 0], v[2, 1], v[2, 2], v[0, 3], v[1, 3], v[2, 3]),
        (M[0, 0], M[0, 1], M[0, 2], M[0, 3]), (M[1, 0], M[1, 1], M[1, 2], M[1, 3]),
        (M[2, 0], M[2, 1], M[2, 2], M[2, 3]), b[0], b[1], b[2])


@njit(cache=True, error_model="numpy", _nrt=False)
def _svd_solve(M, n, b, y, rcond, W, V):
    """Truncated-SVD minimum-norm least-squares solution (``rcond`` relative to sigma_1).

    One-sided Jacobi (Hestenes) on the n x 3 matrix M^T: plane rotations V make the columns of
    W = M^T V orthogonal, so that M = V diag(sigma) U^T with sigma_r = ||W_r|| and
    U_r = W_r / sigma_r; then y = sum over sigma_r > rcond sigma_1 of W_r (V_r . b) / sigma_r^2.
    Allocation-free (W: >= 4x3 scratch, V: >= 3x3 scratch), so the reference kernels compile
    without numba's reference counting; accurate to the rounding of M (no squared
    conditioning, unlike an eigen-decomposition of M M^T). Checked against numpy's LAPACK SVD
    in tests/test_refcalc_vertical.py.
    """
    for i in range(n):
        for j in range(3):
            W[i, j] = M[j, i]
    for i in range(3):
        for j in range(3):
            V[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(60):
        rotated = False
        for p in range(2):
            for q in range(p + 1, 3):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(n):
                    alpha += W[i, p] * W[i, p]
                    beta += W[i, q] * W[i, q]
                    gamma += W[i, p] * W[i, q]
                if gamma == 0.0 or abs(gamma) <= 1e-15 * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                sn = c * t
                for i in range(n):
                    wp = W[i, p]
                    wq = W[i, q]
                    W[i, p] = c * wp - sn * wq
                    W[i, q] = sn * wp + c * wq
                for i in range(3):
                    vp = V[i, p]
                    vq = V[i, q]
                    V[i, p] = c * vp - sn * vq
                    V[i, q] = sn * vp + c * vq
        if not rotated:
            break
    for i in range(n):
        y[i] = 0.0
    s2max = 0.0
    for r in range(3):
        s2 = 0.0
        for i in range(n):
            s2 += W[i, r] * W[i, r]
        if s2 > s2max:
            s2max = s2
    if not s2max > 0.0:
        return
    smax = math.sqrt(s2max)
    for r in range(3):
        s2 = 0.0
        for i in range(n):
            s2 += W[i, r] * W[i, r]
        if math.sqrt(s2) <= rcond * smax:
            continue
        c = (V[0, r] * b[0] + V[1, r] * b[1] + V[2, r] * b[2]) / s2
        for i in range(n):
            y[i] += c * W[i, r]
