r"""Vertical (upper-to-lower) power references: Methods 0-4 of the paper (Sections IV-V).

Everything in this module is derived from one identity (``docs/theory.md``, eq:Pu_l_abc):

.. math::

    P_{u\to l}^k = -2\,\mathrm{Re}\{U_{diff}^k \overline{I_{sum}^k}\}
                   + \tfrac12\,\mathrm{Re}\{U_{sum}^k \overline{I_s^k}\}
                   - 2\,U_{diff}^{0DC} I_{sum}^{kDC},

with RMS phasors and :math:`X^k = X^+ e^{j\alpha_k} + X^- e^{-j\alpha_k}`. A method chooses the
voltage that stands for :math:`U_{diff}` (grid voltage :math:`U_g` for Methods 0-1, differential
voltage for 2-4) and whether the :math:`U_{sum}` term is kept (Method 4, with
:math:`U_{sum}^\pm = -2 Z_{arm} I_{sum}^\pm`, eq:Usum_new) or neglected (Methods 0-3). The AC part
of the identity is then linear in the real unknowns

.. math::

    x = [\mathrm{Re}\,I_{sum}^-,\ \mathrm{Im}\,I_{sum}^-,\ \mathrm{Re}\,I_{sum}^+,\
         \mathrm{Im}\,I_{sum}^+]
      = [I_{sum}^-\cos\phi_{sum}^-,\ I_{sum}^-\sin\phi_{sum}^-,\ I_{sum}^+\cos\phi_{sum}^+,\
         I_{sum}^+\sin\phi_{sum}^+],

and its matrix (eq:matrix) is obtained here by evaluating the identity on unit unknowns, never
from the printed closed forms. Methods 0, 2, 4 impose :math:`\mathrm{Im}\,I_{sum}^+ = 0` and solve
the 3x3 system; Methods 1, 3 take the minimum-norm (Moore-Penrose) solution over all four
unknowns. The frame in which :math:`\mathrm{Im}\,I_{sum}^+ = 0` is imposed is the frame of the
phasors passed in; the controller passes phasors in the PLL frame aligned with :math:`U_g^+`.

Solution, limit and diagnostics (used identically by every entry point):

- Right-hand side :math:`b = P_{ref} + 2 U_{diff}^{0DC} I^{DC}` (:math:`U_{diff}^{0DC}` is ignored,
  i.e. taken as 0, by Method 0), so that :math:`M x - 2 U_{diff}^{0DC} I^{DC} = P_{ref}`
  (the corrected eq:final_Ref).
- The matrix and :math:`b` are normalised by their largest entries; the system is solved by a
  Householder QR of :math:`M^T` (exact solve for 3x3, minimum-norm solution for 3x4).
- The smallest singular value :math:`\sigma_{min}` is computed from
  :math:`\sigma_1\sigma_2\sigma_3 = |r_{11} r_{22} r_{33}|` and Newton's method on the
  characteristic polynomial of :math:`M M^T`. If :math:`\sigma_{min} \le` :data:`RCOND`
  :math:`\cdot\|M\|_F` the point is flagged *singular* and the truncated-SVD (minimum-norm
  least-squares, rcond = :data:`RCOND`) solution is returned instead.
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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

#: Relative threshold on singular values: sigma <= RCOND * ||M||_F counts as zero.
RCOND = 1e-10
#: Magnitude to which every input is clipped (keeps all products finite in float64).
CLIP = 1e100
#: Number of entries of the kernel's output vector.
OUT_SIZE = 8
#: Methods using the grid voltage, the differential voltage, and the pseudoinverse.
GRID_VOLTAGE_METHODS = (0, 1)
PINV_METHODS = (1, 3)
METHOD_NAMES = {
    0: "Method 0: U_g, 3x3, no U_diff^0DC",
    1: "Method 1: U_g, pinv 3x4, U_diff^0DC",
    2: "Method 2: U_diff, 3x3, U_diff^0DC",
    3: "Method 3: U_diff, pinv 3x4, U_diff^0DC",
    4: "Method 4: U_diff + U_sum=-2 Z_arm I_sum, 3x3, U_diff^0DC",
}

_C120 = -0.5
_S120 = math.sqrt(3.0) / 2.0
_EA = (complex(1.0, 0.0), complex(_C120, -_S120), complex(_C120, _S120))  # e^{j alpha_k}


# --------------------------------------------------------------------------------------------
# The identity
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def vertical_power_phase(U_diff, U_sum, I_sum, I_s, U0dc, I_sum_dc):
    r"""Vertical power of one phase from its phasors (the identity, eq:Pu_l_abc).

    Parameters
    ----------
    U_diff, U_sum, I_sum, I_s : complex
        AC RMS phasors of the phase's differential voltage, additive voltage, additive current
        and grid current.
    U0dc : float
        DC differential zero-sequence voltage :math:`U_{diff}^{0DC}`.
    I_sum_dc : float
        DC additive current of the phase :math:`I_{sum}^{kDC}`.

    Returns
    -------
    float
        :math:`-2\mathrm{Re}(U_{diff}\bar I_{sum}) + \frac12\mathrm{Re}(U_{sum}\bar I_s)
        - 2 U_{diff}^{0DC} I_{sum}^{kDC}`, the period average of :math:`p_u - p_l`.
    """
    return (
        -2.0 * (U_diff.real * I_sum.real + U_diff.imag * I_sum.imag)
        + 0.5 * (U_sum.real * I_s.real + U_sum.imag * I_s.imag)
        - 2.0 * U0dc * I_sum_dc
    )


@njit(cache=True, error_model="numpy")
def _method_ac_power(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, Isum_p, Isum_n, P):
    """AC part of the identity (no U_diff^0DC term) as seen by ``method``; writes P[0..2]."""
    if method == 0 or method == 1:
        Vp = Ug_p
        Vn = Ug_n
    else:
        Vp = Ud_p
        Vn = Ud_n
    for k in range(3):
        e = _EA[k]
        ec = e.conjugate()
        V = Vp * e + Vn * ec
        Isk = Is_p * e + Is_n * ec
        Isumk = Isum_p * e + Isum_n * ec
        if method == 4:
            Usumk = -2.0 * Z_arm * Isumk
        else:
            Usumk = 0.0j
        P[k] = vertical_power_phase(V, Usumk, Isumk, Isk, 0.0, 0.0)


@njit(cache=True, error_model="numpy")
def _build_matrix(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, M, col):
    """Fill the 3x4 matrix M column by column from the identity on unit unknowns."""
    for j in range(4):
        if j == 0:
            Ip, In = 0.0j, 1.0 + 0.0j
        elif j == 1:
            Ip, In = 0.0j, 1.0j
        elif j == 2:
            Ip, In = 1.0 + 0.0j, 0.0j
        else:
            Ip, In = 1.0j, 0.0j
        _method_ac_power(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, Ip, In, col)
        for i in range(3):
            M[i, j] = col[i]


def method_matrix(
    method: int,
    Ug_p: complex,
    Ug_n: complex,
    Ud_p: complex,
    Ud_n: complex,
    Is_p: complex = 0j,
    Is_n: complex = 0j,
    Z_arm: complex = 0j,
) -> np.ndarray:
    r"""Real matrix mapping a method's unknowns to the three vertical powers (eq:matrix).

    Built numerically from the identity (:func:`vertical_power_phase`) evaluated on unit
    unknowns; the AC part of :math:`(P^a, P^b, P^c)` equals ``M @ x``.

    Parameters
    ----------
    method : int
        0..4 (see the module docstring and ``docs/theory.md``).
    Ug_p, Ug_n : complex
        Positive/negative sequence grid voltage (used by Methods 0, 1).
    Ud_p, Ud_n : complex
        Positive/negative sequence differential voltage (used by Methods 2, 3, 4).
    Is_p, Is_n : complex
        Positive/negative sequence grid current (Method 4 only).
    Z_arm : complex
        Arm impedance :math:`R_a + j\omega L_a` (Method 4 only).

    Returns
    -------
    ndarray
        Shape (3, 3) for Methods 0, 2, 4 with unknowns
        ``[I_sum^- cos phi^-, I_sum^- sin phi^-, I_sum^+ cos phi^+]``; shape (3, 4) for the
        pseudoinverse Methods 1, 3 with ``I_sum^+ sin phi^+`` appended.
    """
    _check_method(method)
    M = np.empty((3, 4))
    _build_matrix(
        int(method), complex(Ug_p), complex(Ug_n), complex(Ud_p), complex(Ud_n),
        complex(Is_p), complex(Is_n), complex(Z_arm), M, np.empty(3),
    )
    return M if method in PINV_METHODS else M[:, :3].copy()


def _check_method(method: int) -> None:
    if int(method) != method or not 0 <= int(method) <= 4:
        raise ValueError(f"method must be an integer 0..4, got {method!r}")


# --------------------------------------------------------------------------------------------
# Sanitising helpers
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _sf(x):
    """Finite float clipped to [-CLIP, CLIP]; NaN -> 0."""
    if x != x:
        return 0.0
    if x > CLIP:
        return CLIP
    if x < -CLIP:
        return -CLIP
    return x


@njit(cache=True, error_model="numpy")
def _sc(z):
    """Finite complex with |z| <= CLIP (per component), non-finite parts -> 0 / clipped."""
    return complex(_sf(z.real), _sf(z.imag))


# --------------------------------------------------------------------------------------------
# Linear algebra kernels (3 x n, n = 3 or 4), allocation-light
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy")
def _smallest_sv(M, n, r_prod):
    """Smallest singular value of the 3 x n matrix M (first n columns).

    ``r_prod`` = sigma_1 sigma_2 sigma_3 (accurate, from the QR diagonal). Newton's method from 0
    on det(lambda I - M M^T) converges monotonically to the smallest eigenvalue of M M^T.
    """
    g00 = g11 = g22 = g01 = g02 = g12 = 0.0
    for j in range(n):
        a0 = M[0, j]
        a1 = M[1, j]
        a2 = M[2, j]
        g00 += a0 * a0
        g11 += a1 * a1
        g22 += a2 * a2
        g01 += a0 * a1
        g02 += a0 * a2
        g12 += a1 * a2
    t = g00 + g11 + g22
    c = (g00 * g11 - g01 * g01) + (g00 * g22 - g02 * g02) + (g11 * g22 - g12 * g12)
    d = r_prod * r_prod
    if d <= 0.0 or c <= 0.0:
        return 0.0
    lam = 0.0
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


@njit(cache=True, error_model="numpy")
def _qr_factor(M, n, A, v, betas):
    """Householder QR of M[:, :n]^T (n x 3) in place in A; reflectors in v, betas.

    Returns r11*r22*r33 (signed); |r11 r22 r33| = sigma_1 sigma_2 sigma_3 of M.
    """
    for i in range(n):
        for j in range(3):
            A[i, j] = M[j, i]
    for j in range(3):
        norm2 = 0.0
        for i in range(j, n):
            norm2 += A[i, j] * A[i, j]
        nrm = math.sqrt(norm2)
        beta = 0.0
        for i in range(4):
            v[j, i] = 0.0
        if nrm > 0.0:
            alpha = -nrm if A[j, j] >= 0.0 else nrm
            v[j, j] = A[j, j] - alpha
            for i in range(j + 1, n):
                v[j, i] = A[i, j]
            vv = 0.0
            for i in range(j, n):
                vv += v[j, i] * v[j, i]
            if vv > 0.0:
                beta = 2.0 / vv
                for jj in range(j, 3):
                    s = 0.0
                    for i in range(j, n):
                        s += v[j, i] * A[i, jj]
                    s *= beta
                    for i in range(j, n):
                        A[i, jj] -= s * v[j, i]
        betas[j] = beta
    return A[0, 0] * A[1, 1] * A[2, 2]


@njit(cache=True, error_model="numpy")
def _qr_apply(A, v, betas, n, b, y):
    """Minimum-norm solution y of M y = b from the factors of :func:`_qr_factor` (R nonsingular).

    With M^T = Q R: R^T z = b (forward substitution), y = Q [z; 0].
    """
    z0 = b[0] / A[0, 0]
    z1 = (b[1] - A[0, 1] * z0) / A[1, 1]
    z2 = (b[2] - A[0, 2] * z0 - A[1, 2] * z1) / A[2, 2]
    y[0] = z0
    y[1] = z1
    y[2] = z2
    y[3] = 0.0
    for j in range(2, -1, -1):
        beta = betas[j]
        if beta == 0.0:
            continue
        s = 0.0
        for i in range(j, n):
            s += v[j, i] * y[i]
        s *= beta
        for i in range(j, n):
            y[i] -= s * v[j, i]


@njit(cache=True, error_model="numpy")
def _svd_solve(M, n, b, y, rcond):
    """Truncated-SVD minimum-norm least-squares solution (``rcond`` relative to sigma_1)."""
    A = np.ascontiguousarray(M[:, :n])
    u, sv, vt = np.linalg.svd(A)
    for i in range(n):
        y[i] = 0.0
    if sv[0] <= 0.0:
        return
    for r in range(sv.shape[0]):
        if sv[r] <= rcond * sv[0]:
            continue
        c = (u[0, r] * b[0] + u[1, r] * b[1] + u[2, r] * b[2]) / sv[r]
        for i in range(n):
            y[i] += c * vt[r, i]


@njit(cache=True, error_model="numpy")
def _norm3(b, bmax):
    """Overflow-safe Euclidean norm of a 3-vector with max |entry| ``bmax``, clipped to CLIP."""
    if not bmax > 0.0:
        return 0.0
    acc = 0.0
    for k in range(3):
        r = b[k] / bmax
        acc += r * r
    return min(bmax * math.sqrt(acc), CLIP)


@njit(cache=True, error_model="numpy")
def _peak_phase_current(x0, x1, x2, x3):
    """max_k |I_sum^k| for I_sum^- = x0 + j x1, I_sum^+ = x2 + j x3."""
    Ip = complex(x2, x3)
    In = complex(x0, x1)
    pk = 0.0
    for k in range(3):
        e = _EA[k]
        a = abs(Ip * e + In * e.conjugate())
        if a > pk:
            pk = a
    return pk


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


@njit(cache=True, error_model="numpy", inline="always")
def _reference_core(
    method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max, out,
    M, A, v, b, bn, y, res, dy, col, betas, rcond,
):
    """Body of :func:`ac_additive_reference` with caller-provided scratch arrays.

    M (3x4), A (4x4), v (3x4) and b, bn, y, res, dy, col, betas (each >= 4 floats); passing
    them avoids allocations and reference counting of views in the vectorised loop. ``rcond``
    is the rank tolerance (:data:`RCOND` in the public kernels): a matrix with
    sigma_min <= rcond ||M||_F is solved by the truncated SVD with that relative tolerance.
    """
    for i in range(OUT_SIZE):
        out[i] = 0.0
    Ug_p = _sc(Ug_p)
    Ug_n = _sc(Ug_n)
    Ud_p = _sc(Ud_p)
    Ud_n = _sc(Ud_n)
    Is_p = _sc(Is_p)
    Is_n = _sc(Is_n)
    Z_arm = _sc(Z_arm)
    u0 = 0.0 if method == 0 else _sf(U0dc)
    imax = I_max
    if imax != imax or imax < 0.0:
        imax = 0.0
    elif imax > CLIP:
        imax = CLIP
    bmax = 0.0
    for k in range(3):
        b[k] = _sf(P_ref[k]) + 2.0 * u0 * _sf(I_dc[k])
        if abs(b[k]) > bmax:
            bmax = abs(b[k])
    if method < 0 or method > 4:
        out[6] = _norm3(b, bmax)
        out[7] = 1.0
        return
    n = 4 if (method == 1 or method == 3) else 3
    _build_matrix(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, M, col)
    s = 0.0
    for i in range(3):
        for j in range(n):
            a = abs(M[i, j])
            if a > s:
                s = a
    if not s > 0.0 or not s < np.inf:
        out[6] = _norm3(b, bmax)
        out[7] = 1.0
        return
    fro = 0.0
    for i in range(3):
        for j in range(n):
            M[i, j] /= s
            fro += M[i, j] * M[i, j]
    fro = math.sqrt(fro)
    for k in range(3):
        bn[k] = b[k] / bmax if bmax > 0.0 else 0.0
    r_prod = _qr_factor(M, n, A, v, betas)
    smin = _smallest_sv(M, n, abs(r_prod))
    singular = r_prod == 0.0 or smin <= rcond * fro
    if singular:
        _svd_solve(M, n, bn, y, rcond)
    else:
        _qr_apply(A, v, betas, n, bn, y)
        # one step of iterative refinement with the same factors
        for i in range(3):
            acc = bn[i]
            for j in range(n):
                acc -= M[i, j] * y[j]
            res[i] = acc
        _qr_apply(A, v, betas, n, res, dy)
        for j in range(n):
            y[j] += dy[j]
    for j in range(n, 4):
        y[j] = 0.0
    # guard (should not trigger: |y| <= ~1/(RCOND*fro) by construction)
    for j in range(4):
        if not abs(y[j]) < 1e250:
            y[j] = 0.0
    pk = _peak_phase_current(y[0], y[1], y[2], y[3])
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
        for i in range(3):
            acc = bn[i]
            for j in range(n):
                acc -= lam * M[i, j] * y[j]
            und += acc * acc
        und = min(bmax * math.sqrt(und), CLIP)
    # physical currents
    for j in range(4):
        if limited:
            y[j] = y[j] * (imax / pk)
        elif bmax > 0.0:
            y[j] = (y[j] * bmax) / s
        else:
            y[j] = 0.0
    out[0] = y[2]
    out[1] = y[3]
    out[2] = y[0]
    out[3] = y[1]
    out[4] = 1.0 if limited else 0.0
    out[5] = min(s * smin, CLIP)
    out[6] = und
    out[7] = 1.0 if singular else 0.0


@njit(cache=True, error_model="numpy")
def undelivered_power(
    method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, Isum_p, Isum_n, P_ref, I_dc, U0dc, res
):
    r"""Vertical power that given currents leave undelivered, per phase (scalar numba kernel).

    ``res[k] = P_ref[k] - (P_AC^k(I_sum^\pm) - 2 U_diff^{0DC} I_sum^{kDC})`` with the AC part as
    seen by ``method`` (for Method 0, :math:`U_{diff}^{0DC}` is taken as 0). Feed ``res`` to
    :func:`mmcsim.refcalc.udiff0.udiff0_estimate` to get the :math:`U_{diff}^{0DC}` error signal.

    Parameters
    ----------
    method : int
        0..4.
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        As in :func:`ac_additive_reference`.
    Isum_p, Isum_n : complex
        AC additive current phasors (e.g. the kernel's output).
    P_ref, I_dc : ndarray of float64, shape (3,)
        Vertical power references and DC additive currents.
    U0dc : float
        Applied :math:`U_{diff}^{0DC}`.
    res : ndarray of float64, shape (3,)
        Output.
    """
    u0 = 0.0 if method == 0 else U0dc
    _method_ac_power(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, Isum_p, Isum_n, res)
    for k in range(3):
        res[k] = P_ref[k] - (res[k] - 2.0 * u0 * I_dc[k])


def delivered_power(
    method: int,
    Ug_p: complex,
    Ug_n: complex,
    Ud_p: complex,
    Ud_n: complex,
    Is_p: complex,
    Is_n: complex,
    Z_arm: complex,
    Isum_p: complex,
    Isum_n: complex,
    I_dc: np.ndarray | None = None,
    U0dc: float = 0.0,
) -> np.ndarray:
    r"""Vertical powers :math:`(P^a, P^b, P^c)` that a method's model assigns to given currents.

    Parameters
    ----------
    method : int
        0..4.
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        As in :func:`ac_additive_reference`.
    Isum_p, Isum_n : complex
        AC additive current phasors.
    I_dc : array_like of float, shape (3,), optional
        DC additive currents (default zeros).
    U0dc : float
        :math:`U_{diff}^{0DC}` (ignored by Method 0).

    Returns
    -------
    ndarray, shape (3,)
        The identity evaluated with the method's voltages.
    """
    _check_method(method)
    idc = np.zeros(3) if I_dc is None else np.ascontiguousarray(I_dc, dtype=float)
    res = np.empty(3)
    undelivered_power(
        int(method), complex(Ug_p), complex(Ug_n), complex(Ud_p), complex(Ud_n),
        complex(Is_p), complex(Is_n), complex(Z_arm), complex(Isum_p), complex(Isum_n),
        np.zeros(3), idc, float(U0dc), res,
    )
    return -res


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
    b = np.empty(4)
    bn = np.empty(4)
    y = np.empty(4)
    res = np.empty(4)
    dy = np.empty(4)
    col = np.empty(4)
    betas = np.empty(4)
    p = np.empty(3)
    idc = np.empty(3)
    o = np.empty(OUT_SIZE)
    # element copies instead of row views: creating views costs more than the copies
    for i in range(Ug_p.shape[0]):
        for k in range(3):
            p[k] = P_ref[i, k]
            idc[k] = I_dc[i, k]
        _reference_core(
            method, Ug_p[i], Ug_n[i], Ud_p[i], Ud_n[i], Is_p[i], Is_n[i], Z_arm[i],
            p, idc, U0dc[i], I_max[i], o,
            M, A, v, b, bn, y, res, dy, col, betas, RCOND,
        )
        for k in range(OUT_SIZE):
            out[i, k] = o[k]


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


def matrix_diagnostics(M: np.ndarray) -> dict[str, float]:
    """Compute the determinant (square matrices) and singular values of a method matrix.

    Parameters
    ----------
    M : ndarray, shape (3, 3) or (3, 4)
        A matrix from :func:`method_matrix`.

    Returns
    -------
    dict
        ``det`` (NaN for 3x4), ``sigma_max``, ``sigma_min`` and ``rcond`` = sigma_min/sigma_max
        (0 for the zero matrix).
    """
    M = np.asarray(M, dtype=float)
    sv = np.linalg.svd(M, compute_uv=False)
    det = float(np.linalg.det(M)) if M.shape[0] == M.shape[1] else float("nan")
    smax = float(sv[0])
    smin = float(sv[-1])
    return {"det": det, "sigma_max": smax, "sigma_min": smin,
            "rcond": smin / smax if smax > 0 else 0.0}
