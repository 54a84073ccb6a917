"""A-priori scales of Method 5's problem and the proximal weight of the closed loop.

Method 5 solves its problem in scaled units: currents over ``I_ref``, U_diff^0DC over
``U_ref``, powers over ``S_ref``, with the regularisation weight ``eps``; the kernels take
these four numbers as their ``scale`` vector (:data:`SCALE_SI`, :data:`SCALE_PU`,
:func:`method5_scale`).
"""

from __future__ import annotations

import math

import numpy as np

#: Length of the ``scale`` vector: [I_ref, U_ref, S_ref, eps].
SCALE5_SIZE = 4

#: Regularisation weight in scaled units. A direction is given up (delivered at most by half)
#: only where a full rated range of effort (one I_ref of current, or one U_ref of U_diff^0DC)
#: moves less than sqrt(eps) = 1e-6 S_ref (~0.3 kW in SI units): far below the accuracy of the
#: model and the converter's losses. Elsewhere P_ref is delivered to eps/sigma_min^2.
EPS_DEFAULT = 1e-12
#: Alternative weight for a practically continuous allocation across Method 5's own singular
#: ring ``|E+| = |E-|``: a direction is given up where a full rated range of effort moves less than
#: 1e-3 S_ref (~0.3 MW); P_ref is then delivered only to eps/sigma_min^2 (5e-7 at the rated
#: point, 2e-4 at the paper's internal type-C point). See docs/theory.md, "Method 5".
EPS_SMOOTH = 1e-6


def method5_scale(
    S_n: float = 1000e6,
    U_n: float = 325e3,
    U_dc: float = 640e3,
    z_s_pu: complex = 0.005 + 0.18j,
    z_arm_pu: complex = 0.01 + 0.15j,
    I_sum_max_pu: float = 0.5,
    P_pu: float = 0.95,
    Q_pu: float = 0.31,
    eps: float = EPS_DEFAULT,
    per_unit: bool = False,
) -> np.ndarray:
    r"""A-priori scales and weight of Method 5 from the converter's ratings.

    - ``I_ref`` = the rated AC additive current range :math:`I_{sum,max}` (0.5 pu, 888 A):
      the cost of a current is its fraction of the rating set aside for it, squared (the arm
      losses :math:`2 R_a \sum_k |I_{sum}^k|^2 = 6 R_a (|I^+|^2 + |I^-|^2)` have the same form).
    - ``U_ref`` = the rated :math:`U_{diff}^{0DC}` headroom :math:`U_{dc}/2 - \sqrt2 |U_{diff}|`
      at the rated point (:math:`U_{diff} = U_g + Z_{eq} I_s`, :math:`I_s = P - jQ`): 24.3 kV
      for Table II. The cost of :math:`U_{diff}^{0DC}` is its fraction of that range, squared.
    - ``S_ref`` = :math:`2 U_{ph} I_{ref}`, the vertical power a rated-range current moves at
      rated phase voltage (the 2 of :math:`-2\mathrm{Re}(U \bar I)`), so the scaled matrix is
      O(1).

    Parameters
    ----------
    S_n : float
        Rated power (VA, three-phase).
    U_n : float
        Rated line-to-line RMS voltage (V).
    U_dc : float
        DC voltage pole to pole (V).
    z_s_pu, z_arm_pu : complex
        Phase-reactor and arm impedance (pu).
    I_sum_max_pu : float
        Rated AC additive current range (pu of the rated current).
    P_pu, Q_pu : float
        Rated operating point (pu, Q > 0 capacitive).
    eps : float
        Regularisation weight (:data:`EPS_DEFAULT`).
    per_unit : bool
        False: SI scales (A, V, W); True: the phase per-unit system of ``refcalc.compare``
        (phase RMS voltage and current 1 pu, per-phase power S_n/3 = 1 pu).

    Returns
    -------
    ndarray of float64, shape (4,)
        ``[I_ref, U_ref, S_ref, eps]``.
    """
    u_ph = U_n / math.sqrt(3.0)
    i_b = S_n / (math.sqrt(3.0) * U_n)
    z_eq = complex(z_s_pu) + complex(z_arm_pu) / 2.0
    ud = abs(1.0 + z_eq * complex(P_pu, -Q_pu))  # pu of the phase voltage
    head = U_dc / 2.0 - math.sqrt(2.0) * ud * u_ph
    if not head > 0.0:
        raise ValueError(f"no U_diff^0DC headroom at the rated point ({head:.3g} V)")
    if per_unit:
        i_ref = I_sum_max_pu
        return np.array([i_ref, head / u_ph, 2.0 * i_ref, float(eps)])
    i_ref = I_sum_max_pu * i_b
    return np.array([i_ref, head, 2.0 * u_ph * i_ref, float(eps)])


def proximal_weight(I_dc: float, scale: np.ndarray, f_cc: float, T_update: float) -> float:
    r"""Proximal weight of Method 5 in the closed loop (``docs/theory.md`` 12.7).

    With the proximal term :math:`\tfrac{\rho}{2}\|x - x_{prev}\|^2` and a fixed request,
    the allocation approaches its target along a direction of scaled authority
    :math:`\sigma` by the factor :math:`\rho/(\rho + \sigma^2)` per update, a time constant
    of about :math:`T_{update}\,\rho/\sigma^2`. The weakest direction Method 5 is built to
    use is U_diff^0DC's, of authority :math:`\sigma_u = 2 I_{dc} U_{ref}/S_{ref}` (its column
    :math:`-2 I_{dc}^k`); the weight makes that direction, at the rated DC current, follow
    within the additive-current loop's own time constant :math:`1/(2\pi f_{cc})`, so every
    direction at least as strong adds no lag beyond the inner loop's, while the allocation no
    longer jumps between the vertices of its feasible set from one update to the next:

    .. math:: \rho = \frac{\sigma_u^2}{2\pi f_{cc} T_{update}}

    (0.041 for Table II at the rated point, T_s = 100 us, f_cc = 200 Hz.) Chosen after a
    first rule was measured (the limiter's usable directions, 2.8: it slowed the recovery),
    ``docs/theory.md`` 12.7.

    Parameters
    ----------
    I_dc : float
        Rated DC additive current of a phase in A (:math:`P/(3 U_{dc})`).
    scale : ndarray, shape (4,)
        :func:`method5_scale` in SI units ``[I_ref, U_ref, S_ref, eps]``.
    f_cc : float
        Bandwidth of the additive current loop in Hz.
    T_update : float
        Period of the reference updates in s.

    Returns
    -------
    float
        :math:`\rho` in Method 5's scaled units.
    """
    sig = 2.0 * abs(I_dc) * scale[1] / scale[2]
    return float(sig * sig / (2.0 * math.pi * f_cc * T_update))


#: Scales for SI inputs (A, V, W), Table II ratings: [888 A, 24.3 kV, 333 MW, 1e-12].
SCALE_SI = method5_scale()
#: Scales for the phase per-unit system of ``refcalc.compare``: [0.5, 0.130, 1.0, 1e-12].
SCALE_PU = method5_scale(per_unit=True)
