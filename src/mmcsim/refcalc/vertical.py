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
- The matrix and :math:`b` are normalised by their largest entries; the 3x3 system is solved
  by its adjugate (Cramer's rule), the 3x4 one by an LQ factorisation :math:`M = LQ`
  (Gram-Schmidt applied twice; minimum-norm solution :math:`Q^T L^{-1} b`), each with one
  step of iterative refinement.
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
@njit(cache=True, error_model="numpy", _nrt=False)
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


@njit(cache=True, error_model="numpy", _nrt=False)
def leg_power_phase(U_diff, U_sum, I_sum, I_s, U_sum_dc, I_sum_dc):
    r"""Power into one leg (both arms) from its phasors, the companion of the identity.

    With the definitions of ``docs/theory.md`` §1, :math:`u_u i_u + u_l i_l =
    u_{sum} i_{sum} - u_{diff} i_s` exactly; its period average (AC times DC products vanish,
    and :math:`i_s` carries no DC) is what this returns. :math:`U_{diff}^{0DC}` moves no leg
    power (it multiplies :math:`i_s`).

    Parameters
    ----------
    U_diff, U_sum, I_sum, I_s : complex
        AC RMS phasors of the phase's differential voltage, additive voltage, additive current
        and grid current.
    U_sum_dc : float
        DC additive voltage :math:`U_{sum}^{DC}` (about :math:`U_{dc}`).
    I_sum_dc : float
        DC additive current of the phase :math:`I_{sum}^{kDC}`.

    Returns
    -------
    float
        :math:`\mathrm{Re}(U_{sum}\bar I_{sum}) + U_{sum}^{DC} I_{sum}^{kDC}
        - \mathrm{Re}(U_{diff}\bar I_s)`, the period average of :math:`p_u + p_l`.
    """
    return (
        (U_sum.real * I_sum.real + U_sum.imag * I_sum.imag)
        + U_sum_dc * I_sum_dc
        - (U_diff.real * I_s.real + U_diff.imag * I_s.imag)
    )


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _method_voltage(method, Ug_p, Ug_n, Ud_p, Ud_n):
    """The phasors (positive, negative sequence) of the voltage a method's model uses.

    The grid's for Methods 0 and 1, the differential voltage for Methods 2-4.
    """
    if method == 0 or method == 1:
        return Ug_p, Ug_n
    return Ud_p, Ud_n


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _method_ac_power(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, Isum_p, Isum_n, P):
    """AC part of the identity (no U_diff^0DC term) as seen by ``method``; writes P[0..2]."""
    Vp, Vn = _method_voltage(method, Ug_p, Ug_n, Ud_p, Ud_n)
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


@njit(cache=True, error_model="numpy", _nrt=False)
def _unit_current_powers(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P1, o1, Pj, oj):
    """:func:`_method_ac_power` at I_sum+ = 1 and at I_sum+ = j, in one pass.

    Written to ``P1[o1:o1+3]`` and ``Pj[oj:oj+3]``.

    The power each phase moves per unit of positive-sequence additive current, in phase and in
    quadrature: the limiter's levers and Method 5's effective voltages are read off it. The
    phase voltage and grid current are formed once for both; every value is computed by the
    same operations as two calls of :func:`_method_ac_power` (bit for bit, tested).
    """
    Vp, Vn = _method_voltage(method, Ug_p, Ug_n, Ud_p, Ud_n)
    one = 1.0 + 0.0j
    zero = 0.0j
    for k in range(3):
        e = _EA[k]
        ec = e.conjugate()
        V = Vp * e + Vn * ec
        Isk = Is_p * e + Is_n * ec
        for h in range(2):
            Isumk = (one if h == 0 else 1.0j) * e + zero * ec
            if method == 4:
                Usumk = -2.0 * Z_arm * Isumk
            else:
                Usumk = 0.0j
            if h == 0:
                P1[o1 + k] = vertical_power_phase(V, Usumk, Isumk, Isk, 0.0, 0.0)
            else:
                Pj[oj + k] = vertical_power_phase(V, Usumk, Isumk, Isk, 0.0, 0.0)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _matrix_row(method, Vp, Vn, Is_p, Is_n, Z_arm, k):
    """Row k of the matrix of :func:`_build_matrix` (the one formula; Vp, Vn the method's voltage).

    Returns the four entries (unknowns I_sum^- = 1, j; I_sum^+ = 1, j) as scalars, so that the
    3x3 kernel path keeps the matrix in registers.
    """
    e = _EA[k]
    if method != 4:
        c = e.real
        sn = e.imag
        V = Vp * e + Vn * e.conjugate()
        vr = V.real
        vi = V.imag
        return (-2.0 * (vr * c + vi * (-sn)),  # I = conj(e)
                -2.0 * (vr * sn + vi * c),  # I = j conj(e)
                -2.0 * (vr * c + vi * sn),  # I = e
                -2.0 * (vr * (-sn) + vi * c))  # I = j e
    ec = e.conjugate()
    V = Vp * e + Vn * ec
    Isk = Is_p * e + Is_n * ec
    i1 = 1.0j * ec
    i3 = 1.0j * e
    return (vertical_power_phase(V, -2.0 * Z_arm * ec, ec, Isk, 0.0, 0.0),
            vertical_power_phase(V, -2.0 * Z_arm * i1, i1, Isk, 0.0, 0.0),
            vertical_power_phase(V, -2.0 * Z_arm * e, e, Isk, 0.0, 0.0),
            vertical_power_phase(V, -2.0 * Z_arm * i3, i3, Isk, 0.0, 0.0))


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _matrix_rows(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm):
    """The three rows (4-tuples, :func:`_matrix_row`) of the method's matrix."""
    Vp, Vn = _method_voltage(method, Ug_p, Ug_n, Ud_p, Ud_n)
    return (_matrix_row(method, Vp, Vn, Is_p, Is_n, Z_arm, 0),
            _matrix_row(method, Vp, Vn, Is_p, Is_n, Z_arm, 1),
            _matrix_row(method, Vp, Vn, Is_p, Is_n, Z_arm, 2))


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _build_matrix(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, M, col):
    """Fill the 3x4 matrix M from the identity on unit unknowns.

    Entry (k, j) is :func:`vertical_power_phase` of phase k with the unknown j set to one and
    the others to zero (I_sum^- = 1, j; I_sum^+ = 1, j), exactly as
    :func:`_method_ac_power` evaluates it; the phase voltage and current of each phase are
    formed once for the four columns. ``col`` is unused (kept for the callers' scratch).

    Methods 0-3 have no additive voltage (U_sum = 0), so their entries reduce to
    -2 Re(V conj(I)) with I one of e^{j alpha}, j e^{j alpha} and their conjugates; those are
    written out (the components of the unit currents are exact, and the dropped terms are
    exact zeros), which gives the values of the identity to the last bit, up to the sign of an
    entry that is exactly zero (tested).
    """
    rows = _matrix_rows(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm)
    for k in range(3):
        M[k, 0], M[k, 1], M[k, 2], M[k, 3] = rows[k]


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


# --------------------------------------------------------------------------------------------
# Linear algebra kernels (3 x n, n = 3 or 4), allocation-light
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _gram3(M, n):
    """Entries (g00, g11, g22, g01, g02, g12) of the Gram matrix M M^T of the 3 x n matrix M.

    The one implementation, used for sigma_min here and by the limiter's damped solve.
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
    The one 3x3 solve: :func:`_solve_refined` and the register path of
    :func:`_reference_core` both call it.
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
    scalars (tuples) so that the kernel's 3x4 path keeps it in registers;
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
    """:func:`_lq_rows` of the 3x4 M, stored for the array callers (the limiter).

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
    the 3x3 case. The one 3x4 solve: :func:`_solve_refined` and the register path of
    :func:`_reference_core4` both call it.
    """
    y0, y1, y2, y3 = _lq_solve(q0, q1, q2, lq, b0, b1, b2)
    e0 = (((b0 - r0[0] * y0) - r0[1] * y1) - r0[2] * y2) - r0[3] * y3
    e1 = (((b1 - r1[0] * y0) - r1[1] * y1) - r1[2] * y2) - r1[3] * y3
    e2 = (((b2 - r2[0] * y0) - r2[1] * y1) - r2[2] * y2) - r2[3] * y3
    d0, d1, d2, d3 = _lq_solve(q0, q1, q2, lq, e0, e1, e2)
    return y0 + d0, y1 + d1, y2 + d2, y3 + d3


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
    if method == 1 or method == 3:
        _reference_core4(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, imax, bmax, out,
                         M, A, v, b, bn, y, res, dy, col, betas, rcond)
        return
    # Methods 0, 2, 4 (3x3): the matrix, its cofactors and the solution in scalars (the
    # compiler keeps them in registers; through the scratch arrays, which it must assume may
    # alias, the same arithmetic was 1.5x slower). The same scalar helpers as the array
    # kernels that the limiter uses (_matrix_row, _cofactors3, _gram_col,
    # _cofactor_solve_refined), in the same order, so bit for bit those.
    r0, r1, r2 = _matrix_rows(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm)
    m00, m01, m02 = r0[0], r0[1], r0[2]
    m10, m11, m12 = r1[0], r1[1], r1[2]
    m20, m21, m22 = r2[0], r2[1], r2[2]
    s = _absmax(_absmax(_absmax(_absmax(_absmax(_absmax(_absmax(_absmax(_absmax(
        0.0, m00), m01), m02), m10), m11), m12), m20), m21), m22)
    if not s > TINY or not s < np.inf:  # no authority (see _reference_core4)
        out[6] = _norm3(b, bmax)
        out[7] = 1.0
        return
    inv_s = 1.0 / s
    m00 *= inv_s
    m01 *= inv_s
    m02 *= inv_s
    m10 *= inv_s
    m11 *= inv_s
    m12 *= inv_s
    m20 *= inv_s
    m21 *= inv_s
    m22 *= inv_s
    fro = math.sqrt(((((((((0.0 + m00 * m00) + m01 * m01) + m02 * m02) + m10 * m10)
                        + m11 * m11) + m12 * m12) + m20 * m20) + m21 * m21) + m22 * m22)
    inv_b = 1.0 / bmax if bmax > TINY else 0.0
    bn0 = b[0] * inv_b
    bn1 = b[1] * inv_b
    bn2 = b[2] * inv_b
    c00, c01, c02, c10, c11, c12, c20, c21, c22, det = _cofactors3(
        m00, m01, m02, m10, m11, m12, m20, m21, m22)
    g = _gram_col(_gram_col(_gram_col((0.0, 0.0, 0.0, 0.0, 0.0, 0.0), m00, m10, m20),
                            m01, m11, m21), m02, m12, m22)
    r_prod = abs(det)
    smin = _smallest_eig_gram(g[0], g[1], g[2], g[3], g[4], g[5], r_prod * r_prod)
    singular = det == 0.0 or smin <= rcond * fro
    if singular:
        M[0, 0], M[0, 1], M[0, 2] = m00, m01, m02
        M[1, 0], M[1, 1], M[1, 2] = m10, m11, m12
        M[2, 0], M[2, 1], M[2, 2] = m20, m21, m22
        bn[0], bn[1], bn[2] = bn0, bn1, bn2
        _svd_solve(M, 3, bn, y, rcond, A, v)
        y0, y1, y2 = y[0], y[1], y[2]
    else:
        y0, y1, y2 = _cofactor_solve_refined(c00, c01, c02, c10, c11, c12, c20, c21, c22,
                                             1.0 / det, m00, m01, m02, m10, m11, m12,
                                             m20, m21, m22, bn0, bn1, bn2)
    _reference_finish(out, y0, y1, y2, 0.0, m00, m01, m02, 0.0, m10, m11, m12, 0.0,
                      m20, m21, m22, 0.0, 3, bn0, bn1, bn2, bmax, s, inv_s, imax, smin,
                      singular)


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _absmax(s, a):
    """max(s, |a|) as the kernel's scans compare (a NaN entry is skipped)."""
    a = abs(a)
    return a if a > s else s


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _reference_core4(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, imax, bmax, out,
                     M, A, v, b, bn, y, res, dy, col, betas, rcond):
    """The 3x4 (minimum-norm, Methods 1 and 3) path of :func:`_reference_core`, in scalars.

    As the 3x3 path: the matrix rows, the LQ factors and the solution held in tuples of
    scalars (registers), from the same helpers as the array kernels (:func:`_matrix_row`,
    :func:`_lq_rows`, :func:`_gram_col`, :func:`_lq_solve_refined`) in the same order, so bit
    for bit those; the singular case (truncated SVD) runs on the arrays.
    """
    r0, r1, r2 = _matrix_rows(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm)
    s = 0.0
    for j in range(4):
        s = _absmax(s, r0[j])
    for j in range(4):
        s = _absmax(s, r1[j])
    for j in range(4):
        s = _absmax(s, r2[j])
    # no authority: a zero matrix, or one so small (below TINY, as in Method 5) that the
    # reciprocal of its scale would overflow (1 / 2.2e-311 = inf, found by the property test)
    if not s > TINY or not s < np.inf:
        out[6] = _norm3(b, bmax)
        out[7] = 1.0
        return
    inv_s = 1.0 / s
    r0 = (r0[0] * inv_s, r0[1] * inv_s, r0[2] * inv_s, r0[3] * inv_s)
    r1 = (r1[0] * inv_s, r1[1] * inv_s, r1[2] * inv_s, r1[3] * inv_s)
    r2 = (r2[0] * inv_s, r2[1] * inv_s, r2[2] * inv_s, r2[3] * inv_s)
    fro = 0.0
    for j in range(4):
        fro += r0[j] * r0[j]
    for j in range(4):
        fro += r1[j] * r1[j]
    for j in range(4):
        fro += r2[j] * r2[j]
    fro = math.sqrt(fro)
    # a request below TINY is none (its reciprocal would overflow)
    inv_b = 1.0 / bmax if bmax > TINY else 0.0
    bn0 = b[0] * inv_b
    bn1 = b[1] * inv_b
    bn2 = b[2] * inv_b
    q0, q1, q2, lq = _lq_rows(r0, r1, r2)
    r_prod = abs(lq[0] * lq[2] * lq[5])
    g = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for j in range(4):
        g = _gram_col(g, r0[j], r1[j], r2[j])
    smin = _smallest_eig_gram(g[0], g[1], g[2], g[3], g[4], g[5], r_prod * r_prod)
    singular = r_prod == 0.0 or smin <= rcond * fro
    if singular:
        for j in range(4):
            M[0, j] = r0[j]
            M[1, j] = r1[j]
            M[2, j] = r2[j]
        bn[0], bn[1], bn[2] = bn0, bn1, bn2
        _svd_solve(M, 4, bn, y, rcond, A, v)
        y0, y1, y2, y3 = y[0], y[1], y[2], y[3]
    else:
        y0, y1, y2, y3 = _lq_solve_refined(q0, q1, q2, lq, r0, r1, r2, bn0, bn1, bn2)
    _reference_finish(out, y0, y1, y2, y3, r0[0], r0[1], r0[2], r0[3], r1[0], r1[1], r1[2],
                      r1[3], r2[0], r2[1], r2[2], r2[3], 4, bn0, bn1, bn2, bmax, s, inv_s,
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


@njit(cache=True, error_model="numpy", _nrt=False)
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
