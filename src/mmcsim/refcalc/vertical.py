r"""Methods 0-4 of the paper (Sections IV-V): the AC additive currents for the vertical powers.

Each method's model of the vertical power identity (:mod:`mmcsim.refcalc.power_identity`:
the voltage standing for :math:`U_{diff}`, with or without the :math:`U_{sum}` term) is linear
in the real unknowns
:math:`x = [\mathrm{Re}\,I_{sum}^-,\ \mathrm{Im}\,I_{sum}^-,\ \mathrm{Re}\,I_{sum}^+,\
\mathrm{Im}\,I_{sum}^+]`, with the method's matrix :math:`M` (eq:matrix,
:func:`~mmcsim.refcalc.power_identity.method_matrix`). Methods 0, 2, 4 impose
:math:`\mathrm{Im}\,I_{sum}^+ = 0` and solve the 3x3 system; Methods 1, 3 take the
minimum-norm (Moore-Penrose) solution over all four unknowns. The frame in which
:math:`\mathrm{Im}\,I_{sum}^+ = 0` is imposed is the frame of the phasors passed in; the
controller passes phasors in the PLL frame aligned with :math:`U_g^+`.

Solution, limit and diagnostics (used identically by every entry point):

- Right-hand side :math:`b = P_{ref} + 2 U_{diff}^{0DC} I^{DC}` (:math:`U_{diff}^{0DC}` is ignored,
  i.e. taken as 0, by Method 0), so that :math:`M x - 2 U_{diff}^{0DC} I^{DC} = P_{ref}`
  (the corrected eq:final_Ref).
- The matrix and :math:`b` are normalised by their largest entries (multiplied by their
  reciprocals: a largest entry at or below :data:`TINY` counts as zero, a matrix without
  authority gives no current and the *singular* flag); the 3x3 system is solved by its
  adjugate (Cramer's rule), the 3x4 one by an LQ factorisation :math:`M = LQ` (Gram-Schmidt
  applied twice; minimum-norm solution :math:`Q^T L^{-1} b`), each with one step of iterative
  refinement.
- The smallest singular value :math:`\sigma_{min}` is computed from
  :math:`\sigma_1\sigma_2\sigma_3 = |\det M|` (3x3) or :math:`|l_{11} l_{22} l_{33}|` (3x4), the
  closed-form (trigonometric) eigenvalues of :math:`M M^T` and Newton's method on its
  characteristic polynomial. If
  :math:`\sigma_{min} \le` :data:`RCOND` :math:`\cdot\|M\|_F` the point is flagged *singular*
  and the truncated-SVD (minimum-norm least-squares, rcond = :data:`RCOND`) solution is returned
  instead.
- Limit: the AC additive current of phase k has RMS phasor
  :math:`I_{sum}^k = I_{sum}^+ e^{j\alpha_k} + I_{sum}^- e^{-j\alpha_k}`. If
  :math:`\max_k |I_{sum}^k| > I_{max}` the whole solution is scaled by
  :math:`I_{max}/\max_k|I_{sum}^k|` (direction kept) and the *limited* flag is set.
- Undelivered power: :math:`\|b - M x\|_2`, the Euclidean norm of the vertical power (same unit as
  ``P_ref``) that the returned currents and :math:`U_{diff}^{0DC}` do not deliver according to the
  method's own model.
- Inputs are sanitised: non-finite numbers become 0, magnitudes are clipped to :data:`CLIP`, a
  negative or NaN ``I_max`` acts as 0 and an infinite one as :data:`CLIP`. No output is ever NaN
  or inf.

The solve (normalisation, :math:`\sigma_{min}`, the exact, minimum-norm or truncated-SVD
solution) is :func:`_matrix_scale` and :func:`_method_solve`, shared with the AC additive
current limiter (:func:`mmcsim.refcalc.limiter.limited_reference_core`, which adds its damped
rule and its per-phase limits and normalises by dividing instead); the linear algebra is
:mod:`mmcsim.refcalc.linalg3`. The identity, the method matrices and the delivered power are
defined in :mod:`mmcsim.refcalc.power_identity` and importable from here as well.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mmcsim.refcalc.linalg3 import (
    _cofactor_solve_refined,
    _cofactors3,
    _damped_coefficients,
    _gram_col,
    _lq_rows,
    _lq_solve_refined,
    _smallest_eig_gram,
    _svd_solve,
)
from mmcsim.refcalc.power_identity import (
    _EA,
    GRID_VOLTAGE_METHODS,
    METHOD_NAMES,
    PINV_METHODS,
    _check_method,
    _matrix_rows,
    delivered_power,
    leg_power_phase,
    matrix_diagnostics,
    method_matrix,
    undelivered_power,
    vertical_power_phase,
)

__all__ = [
    "CLIP",
    "GRID_VOLTAGE_METHODS",
    "METHOD_NAMES",
    "OUT_SIZE",
    "PINV_METHODS",
    "RCOND",
    "SQ_SAFE_HI",
    "SQ_SAFE_LO",
    "TINY",
    "ReferenceBatch",
    "ReferenceResult",
    "ac_additive_reference",
    "ac_additive_reference_batch",
    "ac_additive_reference_loop",
    "delivered_power",
    "leg_power_phase",
    "matrix_diagnostics",
    "method_matrix",
    "solve_reference",
    "undelivered_power",
    "vertical_power_phase",
]

#: Relative threshold on singular values: sigma <= RCOND * ||M||_F counts as zero.
RCOND = 1e-10
#: Magnitude to which every input is clipped (keeps all products finite in float64).
CLIP = 1e100
#: Largest entry of a matrix (V) or request (W) below which it counts as zero: far below any
#: physical value, and above the subnormal range where a reciprocal overflows to inf (the same
#: bound as Method 5's "no authority" test).
TINY = 1e-150
#: Range of magnitudes whose squares neither underflow nor overflow in float64: inside it a
#: magnitude or an "inside the disk" test may use x^2 + y^2, outside it needs hypot
#: (:func:`_mag`; the one place this range is defined).
SQ_SAFE_LO = 1e-150
SQ_SAFE_HI = 1e150
#: Number of entries of the kernel's output vector.
OUT_SIZE = 8



# --------------------------------------------------------------------------------------------
# Sanitising helpers
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy", _nrt=False)
def _sf(x):
    """Finite float clipped to [-CLIP, CLIP]; NaN -> 0."""
    if x != x:
        return 0.0
    if x > CLIP:
        return CLIP
    if x < -CLIP:
        return -CLIP
    return x


@njit(cache=True, error_model="numpy", _nrt=False)
def _sc(z):
    """Finite complex with |z| <= CLIP (per component), non-finite parts -> 0 / clipped."""
    return complex(_sf(z.real), _sf(z.imag))


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _mag(z):
    """|z| as sqrt(re^2 + im^2) where that cannot overflow or underflow, hypot otherwise.

    Within 1 ulp of ``abs(z)`` and several times faster (no scaling in the common range
    ``SQ_SAFE_LO .. SQ_SAFE_HI``). The one underflow-safe magnitude of the reference library.
    """
    x = abs(z.real)
    y = abs(z.imag)
    m = x if x > y else y
    if SQ_SAFE_LO < m < SQ_SAFE_HI:
        return math.sqrt(x * x + y * y)
    return abs(z)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _sanitised_point(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, b):
    """An operating point as the kernels use it (sanitised as the module docstring says).

    Writes the request :math:`b = P_{ref} + 2 U_{diff}^{0DC} I^{DC}` (:math:`U_{diff}^{0DC}`
    taken as 0 by Method 0) to ``b[0:3]`` and returns the seven phasors, finite and clipped,
    and max_k |b_k|. The one sanitising of the reference kernel and the limiter.
    """
    u0 = 0.0 if method == 0 else _sf(U0dc)
    bmax = 0.0
    for k in range(3):
        b[k] = _sf(P_ref[k]) + 2.0 * u0 * _sf(I_dc[k])
        if abs(b[k]) > bmax:
            bmax = abs(b[k])
    return _sc(Ug_p), _sc(Ug_n), _sc(Ud_p), _sc(Ud_n), _sc(Is_p), _sc(Is_n), _sc(Z_arm), bmax


@njit(cache=True, error_model="numpy", _nrt=False)
def _norm3(b, bmax):
    """Overflow-safe Euclidean norm of a 3-vector with max |entry| ``bmax``, clipped to CLIP."""
    if not bmax > 0.0:
        return 0.0
    acc = 0.0
    for k in range(3):
        r = b[k] / bmax
        acc += r * r
    return min(bmax * math.sqrt(acc), CLIP)


@njit(cache=True, error_model="numpy", _nrt=False)
def _peak_phase_current(x0, x1, x2, x3):
    """max_k |I_sum^k| for I_sum^- = x0 + j x1, I_sum^+ = x2 + j x3.

    The squares are used where they can neither overflow nor underflow (``SQ_SAFE_LO ..
    SQ_SAFE_HI``); outside that range (found by the property test in CI: phase currents of
    1e-291 squared to 0, so that a zero limit did not act) the magnitudes are :func:`_mag`'s.
    """
    Ip = complex(x2, x3)
    In = complex(x0, x1)
    pk2 = 0.0
    m = 0.0
    for k in range(3):
        e = _EA[k]
        z = Ip * e + In * e.conjugate()
        a2 = z.real * z.real + z.imag * z.imag
        if a2 > pk2:
            pk2 = a2
        m = max(m, abs(z.real), abs(z.imag))
    if SQ_SAFE_LO < m < SQ_SAFE_HI or m == 0.0:
        return math.sqrt(pk2)
    pk = 0.0
    for k in range(3):
        e = _EA[k]
        pk = max(pk, _mag(Ip * e + In * e.conjugate()))
    return pk


# --------------------------------------------------------------------------------------------


# --------------------------------------------------------------------------------------------
# The solve of Methods 0-4
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _absmax(s, a):
    """max(s, |a|) as the kernel's scans compare (a NaN entry is skipped)."""
    a = abs(a)
    return a if a > s else s


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _matrix_scale(n, r0, r1, r2, reciprocal):
    """Largest magnitude s of a method's matrix, and whether the matrix has authority.

    Over the first n columns of the rows r0, r1, r2 (:func:`_matrix_rows`). A matrix without
    authority (s zero or not finite, or with ``reciprocal`` at or below :data:`TINY`, see
    :func:`_method_solve`) is not solved: the kernels return no current and flag it singular.
    Returns ``(s, has_authority)``.
    """
    s = 0.0
    for j in range(n):
        s = _absmax(s, r0[j])
    for j in range(n):
        s = _absmax(s, r1[j])
    for j in range(n):
        s = _absmax(s, r2[j])
    # no authority: a zero matrix, or one so small (below TINY, as in Method 5) that the
    # reciprocal of its scale would overflow (1 / 2.2e-311 = inf, found by the property test)
    tiny = TINY if reciprocal else 0.0
    return s, (s > tiny and s < np.inf)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _method_solve(n, r0, r1, r2, s, c0, c1, c2, cmax, reciprocal, damped, lam, rcond,
                  M, A, v, bn, y):
    """Solve a method's system M x = c: normalised, with its smallest singular value.

    The one solve of Methods 0-4, used by the reference kernel (:func:`_reference_core`) and
    by the limiter (:func:`mmcsim.refcalc.limiter.limited_reference_core`), for a matrix with
    authority (:func:`_matrix_scale`). The matrix and the request are normalised by their
    largest entries (s, ``cmax``); sigma_min follows from the Gram matrix and
    sigma_1 sigma_2 sigma_3 (|det| or the LQ diagonal); the solution is the cofactor (n = 3)
    or LQ (n = 4) one refined once, the truncated SVD's when the matrix counts as singular
    (sigma_min <= rcond ||M||_F), or the damped one. Everything is held in scalars (the
    compiler keeps them in registers; through the scratch arrays, which it must assume may
    alias, the same arithmetic was 1.5x slower); the truncated SVD runs on the arrays. The
    helpers are the array kernels' (:mod:`mmcsim.refcalc.linalg3`) in the same order, so bit
    for bit those.

    Parameters
    ----------
    n : int
        3 (Methods 0, 2, 4: the first three columns, Im I_sum+ = 0) or 4 (Methods 1, 3).
    r0, r1, r2 : tuple of float
        The rows of the method's matrix, four entries each (:func:`_matrix_rows`).
    s : float
        Their largest magnitude (:func:`_matrix_scale`), positive and finite.
    c0, c1, c2 : float
        The request (vertical powers to deliver, finite).
    cmax : float
        Its largest magnitude, max_k |c_k|.
    reciprocal : bool
        Normalise by the reciprocals of the two scales (one division each, the reference
        kernel's form; a scale at or below :data:`TINY` then counts as zero, since its
        reciprocal could overflow) or by dividing by them (the limiter's form; any positive
        scale counts). The two forms differ in the last bit of most entries.
    damped : bool
        Return the damped (Tikhonov) solution M^T (M M^T + lambda^2 I)^{-1} c instead of the
        exact one (the limiter's ``RULE_DAMP``).
    lam : float
        Damping lambda in the units of M (W/A); read only if ``damped``.
    rcond : float
        Rank tolerance (:data:`RCOND` in the public kernels).
    M, A, v : ndarray
        Scratch of shapes (3, 4), (4, 4), (3, 4) for the truncated SVD.
    bn, y : ndarray
        Scratch vectors of at least 4 floats for the truncated SVD.

    Returns
    -------
    tuple
        ``(inv_s, r0, r1, r2, bn0, bn1, bn2, y0, y1, y2, y3, smin, singular)``: 1/s, the
        normalised rows, the normalised request (0 for no request), the normalised solution
        (y3 = 0 for n = 3; the physical one is y cmax / s), sigma_min of the normalised
        matrix and whether it counts as singular.
    """
    inv_s = 1.0 / s
    if reciprocal:
        r0 = (r0[0] * inv_s, r0[1] * inv_s, r0[2] * inv_s, r0[3] * inv_s)
        r1 = (r1[0] * inv_s, r1[1] * inv_s, r1[2] * inv_s, r1[3] * inv_s)
        r2 = (r2[0] * inv_s, r2[1] * inv_s, r2[2] * inv_s, r2[3] * inv_s)
    else:
        r0 = (r0[0] / s, r0[1] / s, r0[2] / s, r0[3] / s)
        r1 = (r1[0] / s, r1[1] / s, r1[2] / s, r1[3] / s)
        r2 = (r2[0] / s, r2[1] / s, r2[2] / s, r2[3] / s)
    fro = 0.0
    for j in range(n):
        fro += r0[j] * r0[j]
    for j in range(n):
        fro += r1[j] * r1[j]
    for j in range(n):
        fro += r2[j] * r2[j]
    fro = math.sqrt(fro)
    if reciprocal:
        # a request below TINY is none (its reciprocal would overflow)
        inv_c = 1.0 / cmax if cmax > TINY else 0.0
        bn0 = c0 * inv_c
        bn1 = c1 * inv_c
        bn2 = c2 * inv_c
    else:
        bn0 = c0 / cmax if cmax > 0.0 else 0.0
        bn1 = c1 / cmax if cmax > 0.0 else 0.0
        bn2 = c2 / cmax if cmax > 0.0 else 0.0
    if n == 3:
        c00, c01, c02, c10, c11, c12, c20, c21, c22, r_prod = _cofactors3(
            r0[0], r0[1], r0[2], r1[0], r1[1], r1[2], r2[0], r2[1], r2[2])
        q0, q1, q2, lq = r0, r1, r2, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    else:
        q0, q1, q2, lq = _lq_rows(r0, r1, r2)
        r_prod = lq[0] * lq[2] * lq[5]
        c00 = c01 = c02 = c10 = c11 = c12 = c20 = c21 = c22 = 0.0
    g = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for j in range(n):
        g = _gram_col(g, r0[j], r1[j], r2[j])
    a_prod = abs(r_prod)
    smin = _smallest_eig_gram(g[0], g[1], g[2], g[3], g[4], g[5], a_prod * a_prod)
    singular = r_prod == 0.0 or smin <= rcond * fro
    y0 = y1 = y2 = y3 = 0.0
    if damped:
        lam_n = lam / s  # lambda in the normalised units: M/s (c/cmax cancels)
        ok, d0, d1, d2 = _damped_coefficients(g[0], g[1], g[2], g[3], g[4], g[5],
                                              lam_n * lam_n, bn0, bn1, bn2)
        if ok:
            y0 = r0[0] * d0 + r1[0] * d1 + r2[0] * d2
            y1 = r0[1] * d0 + r1[1] * d1 + r2[1] * d2
            y2 = r0[2] * d0 + r1[2] * d1 + r2[2] * d2
            if n == 4:
                y3 = r0[3] * d0 + r1[3] * d1 + r2[3] * d2
    elif singular:
        for j in range(n):
            M[0, j] = r0[j]
            M[1, j] = r1[j]
            M[2, j] = r2[j]
        bn[0], bn[1], bn[2] = bn0, bn1, bn2
        _svd_solve(M, n, bn, y, rcond, A, v)
        y0, y1, y2 = y[0], y[1], y[2]
        if n == 4:
            y3 = y[3]
    elif n == 3:
        y0, y1, y2 = _cofactor_solve_refined(c00, c01, c02, c10, c11, c12, c20, c21, c22,
                                             1.0 / r_prod, r0[0], r0[1], r0[2], r1[0], r1[1],
                                             r1[2], r2[0], r2[1], r2[2], bn0, bn1, bn2)
    else:
        y0, y1, y2, y3 = _lq_solve_refined(q0, q1, q2, lq, r0, r1, r2, bn0, bn1, bn2)
    return inv_s, r0, r1, r2, bn0, bn1, bn2, y0, y1, y2, y3, smin, singular


# --------------------------------------------------------------------------------------------
# The kernel
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def ac_additive_reference(
    method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max, out
):
    r"""AC additive current references for one operating point (scalar numba kernel).

    Callable from Python and from other ``@njit`` code. Never produces NaN or inf.

    Parameters
    ----------
    method : int
        0..4. Any other value returns zero currents with the singular flag set.
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n : complex
        Sequence RMS phasors of grid voltage, differential voltage and grid current, all in the
        same rotating frame; :math:`\mathrm{Im}\,I_{sum}^+ = 0` is imposed in *this* frame
        (Methods 0, 2, 4). The controller passes them in the PLL frame aligned with
        :math:`U_g^+`.
    Z_arm : complex
        Arm impedance (Method 4 only).
    P_ref : ndarray of float64, shape (3,)
        Vertical power references :math:`P_{u\to l}^{a,b,c}` (W, or pu consistently).
    I_dc : ndarray of float64, shape (3,)
        DC additive currents :math:`I_{sum}^{kDC}`.
    U0dc : float
        :math:`U_{diff}^{0DC}` applied by the controller (ignored, i.e. 0, for Method 0).
    I_max : float
        Limit on the RMS magnitude of each phase's AC additive current
        :math:`\max_k|I_{sum}^+e^{j\alpha_k} + I_{sum}^-e^{-j\alpha_k}|`; the solution is scaled
        down to it when exceeded.
    out : ndarray of float64, shape (8,)
        Filled with ``[Re I_sum+, Im I_sum+, Re I_sum-, Im I_sum-, limited (0/1),
        sigma_min (smallest singular value of the method's matrix, units of M),
        undelivered power ||b - M x||_2, singular (0/1)]``.
    """
    M = np.empty((3, 4))
    A = np.empty((4, 4))
    v = np.empty((3, 4))
    w = np.empty((8, 4))
    _reference_core(
        method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max, out,
        M, A, v, w[0], w[1], w[2], w[3], w[4], w[5], w[6], RCOND,
    )



@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _reference_core(
    method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max, out,
    M, A, v, b, bn, y, res, dy, col, betas, rcond,
):
    """Body of :func:`ac_additive_reference` with caller-provided scratch arrays.

    M (3x4), A (4x4), v (3x4) and b, bn, y, res, dy, col, betas (each >= 4 floats); passing
    them avoids allocations and reference counting of views in the vectorised loop (res, dy,
    col and betas are not used). ``rcond`` is the rank tolerance (:data:`RCOND` in the public
    kernels): a matrix with sigma_min <= rcond ||M||_F is solved by the truncated SVD with
    that relative tolerance.
    """
    for i in range(OUT_SIZE):
        out[i] = 0.0
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, bmax = _sanitised_point(
        method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, b)
    imax = I_max
    if imax != imax or imax < 0.0:
        imax = 0.0
    elif imax > CLIP:
        imax = CLIP
    if method < 0 or method > 4:
        out[6] = _norm3(b, bmax)
        out[7] = 1.0
        return
    # the two sizes as two copies of the path, each compiled for its n (no loop over a
    # variable size)
    if method == 1 or method == 3:
        _reference_path(4, method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, imax, bmax, out,
                        M, A, v, b, bn, y, rcond)
    else:
        _reference_path(3, method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, imax, bmax, out,
                        M, A, v, b, bn, y, rcond)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _reference_path(n, method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, imax, bmax, out,
                    M, A, v, b, bn, y, rcond):
    """:func:`_reference_core` after the sanitising: the solve and the outputs (3 x n)."""
    r0, r1, r2 = _matrix_rows(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm)
    s, ok = _matrix_scale(n, r0, r1, r2, True)
    if not ok:  # no authority
        out[6] = _norm3(b, bmax)
        out[7] = 1.0
        return
    (inv_s, r0, r1, r2, bn0, bn1, bn2, y0, y1, y2, y3, smin,
     singular) = _method_solve(n, r0, r1, r2, s, b[0], b[1], b[2], bmax, True, False, 0.0,
                               rcond, M, A, v, bn, y)
    _reference_finish(out, y0, y1, y2, y3, r0[0], r0[1], r0[2], r0[3], r1[0], r1[1], r1[2],
                      r1[3], r2[0], r2[1], r2[2], r2[3], n, bn0, bn1, bn2, bmax, s, inv_s,
                      imax, smin, singular)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _reference_finish(out, y0, y1, y2, y3, m00, m01, m02, m03, m10, m11, m12, m13,
                      m20, m21, m22, m23, n, bn0, bn1, bn2, bmax, s, inv_s, imax, smin,
                      singular):
    """Limit, undelivered power and outputs of :func:`_reference_core`.

    From the normalised solution y (unknowns I_sum^- re, im, I_sum^+ re, im; y3 = 0 for
    n = 3) of the normalised matrix m (scale ``s``) and request bn (scale ``bmax``).
    """
    # guard (should not trigger: |y| <= ~1/(RCOND*fro) by construction)
    if not abs(y0) < 1e250:
        y0 = 0.0
    if not abs(y1) < 1e250:
        y1 = 0.0
    if not abs(y2) < 1e250:
        y2 = 0.0
    if not abs(y3) < 1e250:
        y3 = 0.0
    pk = _peak_phase_current(y0, y1, y2, y3)
    limited = False
    lam = 1.0  # fraction of the normalised solution kept
    if bmax > 0.0 and pk > 0.0 and pk * bmax > imax * s:
        limited = True
        lam = (imax * s) / (pk * bmax)
    if bmax == 0.0:
        lam = 0.0
    # undelivered power: bmax * ||b_n - lam * M_n y_n||
    und = 0.0
    if bmax > 0.0:
        a0 = ((bn0 - lam * m00 * y0) - lam * m01 * y1) - lam * m02 * y2
        a1 = ((bn1 - lam * m10 * y0) - lam * m11 * y1) - lam * m12 * y2
        a2 = ((bn2 - lam * m20 * y0) - lam * m21 * y1) - lam * m22 * y2
        if n == 4:
            a0 -= lam * m03 * y3
            a1 -= lam * m13 * y3
            a2 -= lam * m23 * y3
        und = ((0.0 + a0 * a0) + a1 * a1) + a2 * a2
        und = min(bmax * math.sqrt(und), CLIP)
    # physical currents
    if limited:
        f = imax / pk
    elif bmax > 0.0:
        f = bmax * inv_s
    else:
        f = 0.0
    out[0] = y2 * f
    out[1] = y3 * f
    out[2] = y0 * f
    out[3] = y1 * f
    out[4] = 1.0 if limited else 0.0
    out[5] = min(s * smin, CLIP)
    out[6] = und
    out[7] = 1.0 if singular else 0.0


@dataclass(frozen=True)
class ReferenceResult:
    """Result of :func:`solve_reference` (one operating point).

    Attributes
    ----------
    I_sum_p, I_sum_n : complex
        AC additive current references (RMS phasors, frame of the inputs).
    limited : bool
        True if the solution was scaled down to ``I_max``.
    sigma_min : float
        Smallest singular value of the method's matrix.
    undelivered : float
        ``||b - M x||_2`` (unit of ``P_ref``).
    singular : bool
        True if ``sigma_min <= RCOND * ||M||_F`` (truncated-SVD solution returned).
    """

    I_sum_p: complex
    I_sum_n: complex
    limited: bool
    sigma_min: float
    undelivered: float
    singular: bool


def solve_reference(
    method: int,
    Ug_p: complex,
    Ug_n: complex,
    Ud_p: complex,
    Ud_n: complex,
    Is_p: complex,
    Is_n: complex,
    Z_arm: complex,
    P_ref: np.ndarray,
    I_dc: np.ndarray,
    U0dc: float = 0.0,
    I_max: float = np.inf,
) -> ReferenceResult:
    """Python-friendly wrapper of :func:`ac_additive_reference` for one operating point.

    Parameters
    ----------
    method : int
        0..4.
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        As in :func:`ac_additive_reference`.
    P_ref, I_dc : array_like of float, shape (3,)
        Vertical power references and DC additive currents.
    U0dc : float
        Applied :math:`U_{diff}^{0DC}`.
    I_max : float
        Limit on the per-phase AC additive current magnitude (default: effectively none,
        :data:`CLIP`).

    Returns
    -------
    ReferenceResult
        Currents and diagnostics.
    """
    _check_method(method)
    out = np.empty(OUT_SIZE)
    ac_additive_reference(
        int(method), complex(Ug_p), complex(Ug_n), complex(Ud_p), complex(Ud_n),
        complex(Is_p), complex(Is_n), complex(Z_arm),
        np.ascontiguousarray(P_ref, dtype=float), np.ascontiguousarray(I_dc, dtype=float),
        float(U0dc), float(I_max), out,
    )
    return ReferenceResult(
        complex(out[0], out[1]), complex(out[2], out[3]), bool(out[4]), float(out[5]),
        float(out[6]), bool(out[7]),
    )


@njit(cache=True, error_model="numpy")
def ac_additive_reference_loop(
    method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max, out
):
    """Loop of :func:`ac_additive_reference` over N operating points (numba, one core).

    Parameters
    ----------
    method : int
        0..4, the same for every point.
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : ndarray of complex128, shape (N,)
        Phasors per point.
    P_ref, I_dc : ndarray of float64, shape (N, 3), C-contiguous
        Vertical power references and DC additive currents per point.
    U0dc, I_max : ndarray of float64, shape (N,)
        Per point.
    out : ndarray of float64, shape (N, 8)
        Kernel outputs, row by row.
    """
    M = np.empty((3, 4))
    A = np.empty((4, 4))
    v = np.empty((3, 4))
    w = np.empty((8, 4))
    _reference_loop(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max,
                    out, M, A, v, w)


@njit(cache=True, error_model="numpy", _nrt=False)
def _reference_loop(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max,
                    out, M, A, v, w):
    for i in range(Ug_p.shape[0]):
        _reference_core(
            method, Ug_p[i], Ug_n[i], Ud_p[i], Ud_n[i], Is_p[i], Is_n[i], Z_arm[i],
            P_ref[i], I_dc[i], U0dc[i], I_max[i], out[i],
            M, A, v, w[0], w[1], w[2], w[3], w[4], w[5], w[6], RCOND,
        )


@dataclass(frozen=True)
class ReferenceBatch:
    """Result of :func:`ac_additive_reference_batch` (arrays of shape (N,)).

    Attributes
    ----------
    I_sum_p, I_sum_n : ndarray of complex
        AC additive current references.
    limited, singular : ndarray of bool
        Flags, as in :class:`ReferenceResult`.
    sigma_min, undelivered : ndarray of float
        Diagnostics, as in :class:`ReferenceResult`.
    raw : ndarray of float, shape (N, 8)
        The kernel's output rows.
    """

    I_sum_p: np.ndarray
    I_sum_n: np.ndarray
    limited: np.ndarray
    sigma_min: np.ndarray
    undelivered: np.ndarray
    singular: np.ndarray
    raw: np.ndarray


def ac_additive_reference_batch(
    method: int,
    Ug_p: np.ndarray | complex,
    Ug_n: np.ndarray | complex,
    Ud_p: np.ndarray | complex,
    Ud_n: np.ndarray | complex,
    Is_p: np.ndarray | complex,
    Is_n: np.ndarray | complex,
    Z_arm: np.ndarray | complex,
    P_ref: np.ndarray,
    I_dc: np.ndarray,
    U0dc: np.ndarray | float = 0.0,
    I_max: np.ndarray | float = np.inf,
) -> ReferenceBatch:
    """Vectorised :func:`ac_additive_reference` over many operating points.

    Scalars broadcast against arrays. Phasor arguments broadcast to shape (N,), ``P_ref`` and
    ``I_dc`` to (N, 3).

    Parameters
    ----------
    method : int
        0..4.
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex or array_like
        Phasors per point.
    P_ref, I_dc : array_like, shape (3,) or (N, 3)
        Vertical power references and DC additive currents.
    U0dc, I_max : float or array_like, shape (N,)
        Per point.

    Returns
    -------
    ReferenceBatch
        Currents and diagnostics per point.
    """
    _check_method(method)
    cplx = [np.asarray(a, dtype=np.complex128) for a in (Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm)]
    P_ref = np.asarray(P_ref, dtype=float)
    I_dc = np.asarray(I_dc, dtype=float)
    U0 = np.asarray(U0dc, dtype=float)
    Im = np.asarray(I_max, dtype=float)
    if P_ref.shape[-1:] != (3,) or I_dc.shape[-1:] != (3,):
        raise ValueError("P_ref and I_dc must have a last axis of length 3")
    shape = np.broadcast_shapes(
        *(a.shape for a in cplx), P_ref.shape[:-1], I_dc.shape[:-1], U0.shape, Im.shape, (1,)
    )
    if len(shape) != 1:
        raise ValueError(f"operating points must broadcast to a 1-D shape, got {shape}")
    N = shape[0]
    cplx = [np.ascontiguousarray(np.broadcast_to(a, shape)) for a in cplx]
    P_ref = np.ascontiguousarray(np.broadcast_to(P_ref, (N, 3)))
    I_dc = np.ascontiguousarray(np.broadcast_to(I_dc, (N, 3)))
    U0 = np.ascontiguousarray(np.broadcast_to(U0, shape))
    Im = np.ascontiguousarray(np.broadcast_to(Im, shape))
    out = np.empty((N, OUT_SIZE))
    ac_additive_reference_loop(int(method), *cplx, P_ref, I_dc, U0, Im, out)
    return ReferenceBatch(
        out[:, 0] + 1j * out[:, 1], out[:, 2] + 1j * out[:, 3], out[:, 4] > 0.5,
        out[:, 5].copy(), out[:, 6].copy(), out[:, 7] > 0.5, out,
    )
