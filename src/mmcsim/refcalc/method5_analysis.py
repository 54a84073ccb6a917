r"""Rank and conditioning facts behind Method 5 (``docs/theory.md``, section "Method 5").

Everything is built from :mod:`mmcsim.refcalc.vertical` (the identity) and
:func:`mmcsim.refcalc.method5.method5_matrix`; nothing here is used by the kernel.
"""

from __future__ import annotations

import numpy as np

from mmcsim.refcalc.method5 import SCALE_PU
from mmcsim.refcalc.power_identity import _EA, _build_matrix, _unit_current_powers
from mmcsim.refcalc.sequences import abc_to_seq, phase_phasor

#: Voltage model -> vertical-module method whose 3x4 (all four AC unknowns) map it uses.
MODELS = {"grid": 1, "diff": 3, "method4": 4}


def effective_voltage(Ud_p: complex, Ud_n: complex, Is_p: complex, Is_n: complex,
                      Z_arm: complex) -> tuple[complex, complex]:
    r"""Sequence phasors of the effective voltage :math:`E^k` of the Method-4 model.

    Read off the identity as the kernel does (:math:`P^k = -2\mathrm{Re}(E^k \bar I^k)`); equals
    :math:`U_{diff}^\pm + \tfrac12 \overline{Z_{arm}} I_s^\pm`.

    Parameters
    ----------
    Ud_p, Ud_n, Is_p, Is_n : complex
        Differential voltage and grid current sequence phasors.
    Z_arm : complex
        Arm impedance.

    Returns
    -------
    (E_p, E_n) : tuple of complex
        Positive and negative sequence of :math:`E^k`.
    """
    p = np.empty(6)
    args = (0j, 0j, complex(Ud_p), complex(Ud_n), complex(Is_p), complex(Is_n), complex(Z_arm))
    _unit_current_powers(4, *args, p, 0, p, 3)
    E = [-0.5 * _EA[k] * complex(p[k], p[3 + k]) for k in range(3)]
    ep, en, _ = abc_to_seq(E[0], E[1], E[2])
    return complex(ep), complex(en)


def ring_ratio(u_pos: float, i_s: complex, z_s: complex, z_arm: complex) -> float:
    r"""Ratio :math:`|U^-|/|U^+|` of Method 5's singular ring in a sequence map.

    The family of ``mmcsim.sweep.maps`` (:math:`U_g^+` = ``u_pos`` real, :math:`I_s^-=0`,
    :math:`U_{diff} = U_g + Z_{eq} I_s`): the AC map of the Method-4 model has rank 2 where
    :math:`|E^+| = |E^-|`, i.e. :math:`|U_g^-| = |U_g^+ + (Z_s + R_{arm}) I_s^+|`.

    Parameters
    ----------
    u_pos : float
        :math:`|U_g^+|` (pu).
    i_s : complex
        Positive-sequence grid current (pu, PLL frame).
    z_s, z_arm : complex
        Phase reactor and arm impedances (pu).

    Returns
    -------
    float
        The ring's ratio (1.0825 for the paper's internal type-C case).
    """
    z_eq = complex(z_s) + complex(z_arm) / 2
    ep, _ = effective_voltage(u_pos + z_eq * i_s, 0j, i_s, 0j, z_arm)
    return abs(ep) / abs(u_pos)


def conditioning(model: str, Ug_p: complex, Ug_n: complex, Ud_p: complex, Ud_n: complex,
                 Is_p: complex, Is_n: complex, Z_arm: complex, I_dc: np.ndarray,
                 scale: np.ndarray | None = None) -> dict[str, float]:
    r"""Reciprocal condition numbers of the AC-only 3x4 map and of the 3x5 map with U_diff^0DC.

    Parameters
    ----------
    model : {"grid", "diff", "method4"}
        Voltage model: grid voltage (Methods 0/1), differential voltage (2/3), Method 4's.
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n : complex
        Sequence phasors.
    Z_arm : complex
        Arm impedance.
    I_dc : array_like, shape (3,)
        DC additive currents.
    scale : array_like, shape (4,), optional
        Scales of the unknowns (default :data:`~mmcsim.refcalc.method5.SCALE_PU`).

    Returns
    -------
    dict
        ``rcond_ac`` and ``rcond_5`` (sigma_min/sigma_max, scaled units), and ``sigma_min_5``.
    """
    s = SCALE_PU if scale is None else np.asarray(scale, float)
    M = np.empty((3, 4))
    _build_matrix(MODELS[model], complex(Ug_p), complex(Ug_n), complex(Ud_p), complex(Ud_n),
                  complex(Is_p), complex(Is_n), complex(Z_arm), M, np.empty(3))
    A = np.hstack([M * s[0], -2.0 * np.asarray(I_dc, float)[:, None] * s[1]]) / s[2]
    sa = np.linalg.svd(A[:, :4], compute_uv=False)
    s5 = np.linalg.svd(A, compute_uv=False)
    return {"rcond_ac": float(sa[-1] / sa[0]) if sa[0] > 0 else 0.0,
            "rcond_5": float(s5[-1] / s5[0]) if s5[0] > 0 else 0.0,
            "sigma_min_5": float(s5[-1])}


def zero_sequence_effect(Ud_p: complex, Ud_n: complex, Is_p: complex, U_z: complex,
                         Z_arm: complex, U_dc: float) -> dict[str, float]:
    r"""Effect of an AC zero-sequence differential voltage :math:`U_z` (isolated neutral).

    It adds :math:`-2\mathrm{Re}(U_z \bar I^k)` to every phase, i.e. shifts every
    :math:`E^k` by :math:`U_z`; the three :math:`E^k` stop being collinear with the origin.

    Parameters
    ----------
    Ud_p, Ud_n, Is_p : complex
        Differential voltage sequences and positive-sequence grid current (pu, I_s- = 0).
    U_z : complex
        Zero-sequence AC differential voltage (pu, RMS).
    Z_arm : complex
        Arm impedance (pu).
    U_dc : float
        DC voltage (pu of the phase voltage).

    Returns
    -------
    dict
        ``rcond_ac`` of the AC map with :math:`E^k + U_z`, ``peak`` = max_k sqrt2
        ``|U_diff^k + U_z|`` and the U_diff^0DC headroom ``U_dc/2 - peak`` (pu).
    """
    ep, en = effective_voltage(Ud_p, Ud_n, Is_p, 0j, Z_arm)
    rows = []
    for k in range(3):
        e = _EA[k]
        Ek = phase_phasor(ep, en, k) + U_z
        # P^k = -2 Re(E^k conj(I+ e + I- conj e)) as a row in [Re I+, Im I+, Re I-, Im I-]
        rows.append([-2 * (Ek * np.conj(e)).real, -2 * (Ek * np.conj(1j * e)).real,
                     -2 * (Ek * e).real, -2 * (Ek * np.conj(1j * np.conj(e))).real])
    sv = np.linalg.svd(np.array(rows), compute_uv=False)
    peak = max(np.sqrt(2) * abs(phase_phasor(Ud_p, Ud_n, k) + U_z) for k in range(3))
    return {"rcond_ac": float(sv[-1] / sv[0]), "peak": float(peak),
            "headroom": float(U_dc / 2 - peak)}
