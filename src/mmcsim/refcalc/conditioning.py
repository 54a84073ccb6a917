r"""Conditioning of the reference methods over sag space, and the grid current behind it.

A method's matrix (:func:`mmcsim.refcalc.power_identity.method_matrix`) depends on the grid voltage
sequences, on the grid current the controller injects and, through the differential voltage
:math:`U_{diff} = U_g + Z_{eq} I_s`, on the phase reactor and arm impedances. This module
evaluates that dependence the way the controller sees it:

- :func:`grid_current_reference` is *the* positive-sequence grid current reference of the
  controller (P/Q references over :math:`\max(|U_g^+|, U_{min})`, or a prescribed
  fault-ride-through current, limited in magnitude); the compiled controller calls it every
  sample and :func:`controller_current` evaluates it over arrays;
- :func:`rcond_of` gives :math:`\sigma_{min}/\sigma_{max}` of a method's matrix at many points;
- :func:`singular_ratios` finds the rings :math:`|U^-|/|U^+|` on which each method's matrix is
  exactly singular in the plane of a sequence map.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mmcsim.refcalc.method5 import SCALE_PU, method5_matrix
from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.vertical import PINV_METHODS, _mag, method_matrix

#: DC voltage in pu of the rated phase RMS voltage (Table II: 640 kV / (325 kV / sqrt 3)).
U_DC_PU = 640.0 / (325.0 / 3.0 ** 0.5)

#: Floor of :math:`|U_g^+|` (pu) under the P/Q current references: below it the references
#: would exceed the current limit anyway (at P = 0.95 pu, 1 pu of current at 0.95 pu of
#: voltage), and the floor keeps them finite when the positive sequence collapses.
U_MIN_PU = 0.1


@njit(cache=True)
def grid_current_reference(P, Q, u_pos, u_min, i_lim, m, i_frt):
    """Positive-sequence grid current reference of the controller, PLL frame.

    Parameters
    ----------
    P, Q : float
        Active and reactive power references (Q > 0 capacitive), W and var or pu.
    u_pos : float
        :math:`|U_g^+|` (RMS phase voltage, V or pu).
    u_min : float
        Floor of ``u_pos`` (same unit).
    i_lim : float
        Current magnitude limit (RMS, A or pu).
    m : float
        Number of phases the power is shared by: 3 with SI per-phase quantities, 1 in per
        unit (S_base = 3 U_base I_base).
    i_frt : complex
        Prescribed fault-ride-through current (same unit as the output); NaN = none.

    Returns
    -------
    complex
        ``(P - jQ)/(m max(u_pos, u_min))`` or ``i_frt``, scaled down to ``i_lim``.
    """
    if i_frt.real == i_frt.real:
        ref = i_frt
    else:
        um = max(u_pos, u_min)
        ref = complex(P, -Q) / (m * um)
    a = _mag(ref)
    if a > i_lim:
        ref = ref * (i_lim / a)
    return ref


def controller_current(u_pos: np.ndarray, P: float, Q: float, i_lim: float,
                       i_s: complex | None = None) -> np.ndarray:
    """:func:`grid_current_reference` in per unit over an array of ``|U_g+|``.

    Parameters
    ----------
    u_pos : ndarray
        :math:`|U_g^+|` (pu).
    P, Q : float
        Active and reactive power references (pu, Q > 0 capacitive).
    i_lim : float
        Current limit (pu).
    i_s : complex, optional
        Prescribed fault-ride-through current (replaces the P/Q references).

    Returns
    -------
    ndarray of complex
    """
    u = np.abs(np.asarray(u_pos, dtype=float))
    frt = complex(np.nan, np.nan) if i_s is None else complex(i_s)
    out = np.empty(u.shape, dtype=complex)
    for idx, ui in np.ndenumerate(u):
        out[idx] = grid_current_reference(float(P), float(Q), float(ui), U_MIN_PU,
                                          float(i_lim), 1.0, frt)
    return out


def rcond_of(method: int, Ug_p: np.ndarray, Ug_n: np.ndarray, Is_p: np.ndarray,
             z_s: complex, z_arm: complex) -> np.ndarray:
    r"""Reciprocal condition number of a method's matrix at many operating points.

    Method 5's matrix is its scaled 3x5 matrix (:func:`mmcsim.refcalc.method5.method5_matrix`,
    per-unit scales), with the DC additive current of each phase carrying that phase's AC power,
    :math:`I_{sum}^{kDC} = \mathrm{Re}(U_{diff}^k \bar I_s^k)/U_{dc}`, as the controller sets it.

    Parameters
    ----------
    method : int
        0..5.
    Ug_p, Ug_n : ndarray of complex
        Grid voltage sequence phasors (any frame: they are rotated so that ``Ug_p`` is real).
    Is_p : ndarray of complex
        Positive-sequence grid current in the PLL frame (``I_s- = 0``).
    z_s, z_arm : complex
        Phase reactor and arm impedances (pu).

    Returns
    -------
    ndarray
        :math:`\sigma_{min}/\sigma_{max}`, same shape as the inputs.
    """
    Ug_p, Ug_n, Is_p = np.broadcast_arrays(np.asarray(Ug_p, complex), np.asarray(Ug_n, complex),
                                           np.asarray(Is_p, complex))
    shape = Ug_p.shape
    rot = np.exp(-1j * np.angle(Ug_p))
    up, un, isp = (a.ravel() for a in (Ug_p * rot, Ug_n * rot, Is_p))
    z_eq = complex(z_s) + complex(z_arm) / 2
    ncol = 5 if method == 5 else (4 if method in PINV_METHODS else 3)
    M = np.empty((up.size, 3, ncol))
    for i in range(up.size):
        ud_p, ud_n = up[i] + z_eq * isp[i], un[i]
        if method == 5:
            idc = np.array([(phase_phasor(ud_p, ud_n, k) * phase_phasor(isp[i], 0j, k)
                             .conjugate()).real / U_DC_PU for k in range(3)])
            M[i] = method5_matrix(ud_p, ud_n, isp[i], 0j, complex(z_arm), idc, SCALE_PU)
            continue
        M[i] = method_matrix(method, up[i], un[i], ud_p, ud_n, isp[i], 0j, complex(z_arm))
    sv = np.linalg.svd(M, compute_uv=False)
    with np.errstate(invalid="ignore", divide="ignore"):
        rc = np.where(sv[:, 0] > 0, sv[:, -1] / sv[:, 0], 0.0)
    return rc.reshape(shape)


def singular_ratios(u_pos: float, i_s: complex, z_s: complex, z_arm: complex,
                    r_max: float = 2.0) -> dict[int, list[float]]:
    r"""Ratios :math:`|U^-|/|U^+|` at which each method's matrix is exactly singular.

    In the plane of a ``sequence`` map (fixed :math:`|U^+|`, prescribed FRT current
    :math:`I_s^+`, :math:`I_s^- = 0`) every method's matrix is singular on whole rings of
    constant ratio (any angle of :math:`U^-`): Methods 0/1 (built on :math:`U_g`) at
    :math:`|U^-| = |U^+|`, Methods 2/3 (:math:`U_{diff}`) at :math:`|U_{diff}^-| =
    |U_{diff}^+|`, i.e. ratio :math:`|U^+ + Z_{eq} I_s^+|/|U^+|`, and Method 4 where the
    determinant of its matrix changes sign along the radius (found by bisection to machine
    precision on the ray of angle 0).

    Parameters
    ----------
    u_pos : float
        :math:`|U^+|` (pu).
    i_s : complex
        Positive-sequence grid current the controller injects, PLL frame (pu).
    z_s, z_arm : complex
        Phase reactor and arm impedances (pu).
    r_max : float
        Largest ratio searched for Method 4.

    Returns
    -------
    dict
        method -> sorted list of singular ratios in ``(0, r_max]``.
    """
    up = abs(float(u_pos))
    z_eq = complex(z_s) + complex(z_arm) / 2
    i_s = complex(i_s)
    r_diff = abs(up + z_eq * i_s) / up

    def det4(r: float) -> float:
        return float(np.linalg.det(method_matrix(4, up, up * r, up + z_eq * i_s, up * r,
                                                 i_s, 0j, complex(z_arm))))

    roots = []
    grid = np.linspace(0.0, r_max, 401)[1:]
    vals = [det4(r) for r in grid]
    for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:], strict=True):
        if fa == 0.0:
            roots.append(float(a))
        elif fa * fb < 0.0:
            for _ in range(200):
                c = 0.5 * (a + b)
                if c in (a, b):
                    break
                fc = det4(c)
                if fc == 0.0:
                    a = b = c
                    break
                if (fc < 0.0) == (fa < 0.0):
                    a, fa = c, fc
                else:
                    b = c
            roots.append(0.5 * (a + b))
    within = [r for r in (1.0,) if r <= r_max]
    diff = [r_diff] if r_diff <= r_max else []
    return {0: within, 1: within, 2: diff, 3: diff, 4: sorted(roots)}
