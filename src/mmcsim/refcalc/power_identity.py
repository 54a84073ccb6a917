r"""The vertical power identity and the model of it that each of Methods 0-4 uses.

Everything here is derived from one identity (``docs/theory.md``, eq:Pu_l_abc):

.. math::

    P_{u\to l}^k = -2\,\mathrm{Re}\{U_{diff}^k \overline{I_{sum}^k}\}
                   + \tfrac12\,\mathrm{Re}\{U_{sum}^k \overline{I_s^k}\}
                   - 2\,U_{diff}^{0DC} I_{sum}^{kDC},

with RMS phasors and :math:`X^k = X^+ e^{j\alpha_k} + X^- e^{-j\alpha_k}`. A method chooses the
voltage that stands for :math:`U_{diff}` (grid voltage :math:`U_g` for Methods 0-1, differential
voltage for 2-4, :func:`_method_voltage`) and whether the :math:`U_{sum}` term is kept (Method 4,
with :math:`U_{sum}^\pm = -2 Z_{arm} I_{sum}^\pm`, eq:Usum_new) or neglected (Methods 0-3,
:func:`_method_usum`). The AC part of the identity is then linear in the real unknowns

.. math::

    x = [\mathrm{Re}\,I_{sum}^-,\ \mathrm{Im}\,I_{sum}^-,\ \mathrm{Re}\,I_{sum}^+,\
         \mathrm{Im}\,I_{sum}^+]
      = [I_{sum}^-\cos\phi_{sum}^-,\ I_{sum}^-\sin\phi_{sum}^-,\ I_{sum}^+\cos\phi_{sum}^+,\
         I_{sum}^+\sin\phi_{sum}^+],

and its matrix (eq:matrix, :func:`method_matrix`) is obtained here by evaluating the identity on
unit unknowns, never from the printed closed forms. How a method solves it (3x3 or minimum-norm
3x4) is in :mod:`mmcsim.refcalc.vertical`; the power a method's model assigns to given currents
is :func:`delivered_power` (:func:`undelivered_power` in compiled code).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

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


# --------------------------------------------------------------------------------------------
# Each method's model of the identity, and its matrix
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _method_voltage(method, Ug_p, Ug_n, Ud_p, Ud_n):
    """The phasors (positive, negative sequence) of the voltage a method's model uses.

    The grid's for Methods 0 and 1, the differential voltage for Methods 2-4.
    """
    if method == 0 or method == 1:
        return Ug_p, Ug_n
    return Ud_p, Ud_n


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _keeps_usum(method):
    """Whether the method's model keeps the U_sum term of the identity (Method 4 only)."""
    return method == 4


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _usum_model(Z_arm, I_sum):
    """Method 4's additive voltage of a phase: U_sum = -2 Z_arm I_sum (eq:Usum_new)."""
    return -2.0 * Z_arm * I_sum


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _method_usum(method, Z_arm, I_sum):
    """The additive voltage a method's model sets against a phase's AC additive current.

    :func:`_usum_model` for Method 4 (:func:`_keeps_usum`), none (0) for Methods 0-3: with
    :func:`_method_voltage`, the whole of a method's model of the identity.
    """
    if _keeps_usum(method):
        return _usum_model(Z_arm, I_sum)
    return 0.0j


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
        P[k] = vertical_power_phase(V, _method_usum(method, Z_arm, Isumk), Isumk, Isk, 0.0, 0.0)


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
            Usumk = _method_usum(method, Z_arm, Isumk)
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
    if not _keeps_usum(method):  # U_sum = 0: the identity's terms written out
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
    return (vertical_power_phase(V, _usum_model(Z_arm, ec), ec, Isk, 0.0, 0.0),
            vertical_power_phase(V, _usum_model(Z_arm, i1), i1, Isk, 0.0, 0.0),
            vertical_power_phase(V, _usum_model(Z_arm, e), e, Isk, 0.0, 0.0),
            vertical_power_phase(V, _usum_model(Z_arm, i3), i3, Isk, 0.0, 0.0))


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
# The power a method's model assigns to given currents
# --------------------------------------------------------------------------------------------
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
        As in :func:`mmcsim.refcalc.vertical.ac_additive_reference`.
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
        As in :func:`mmcsim.refcalc.vertical.ac_additive_reference`.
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
