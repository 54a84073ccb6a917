r"""DC differential zero-sequence voltage :math:`U_{diff}^{0DC}`: estimate, bound and PI.

Sign and scale follow from the identity's own term (``docs/theory.md``, eq:Udiff_0DC):
:math:`U_{diff}^{0DC}` adds :math:`-2 U_{diff}^{0DC} I_{sum}^{kDC}` to :math:`P_{u\to l}^k`, so
summing over the phases, a zero-sequence vertical power :math:`\sum_k P^k` is delivered by

.. math:: U_{diff}^{0DC} = -\frac{\sum_k P^k}{2 \sum_k I_{sum}^{kDC}}

(the paper prints :math:`\sum_k P^k / (3 I_{sum}^{0DC})`, whose sign and factor do not follow
from the identity). All functions are ``@njit(cache=True)`` kernels taking floats and float64
arrays, so the controller can call them from compiled code.

Recommended signal flow (each control step): solve the AC references with the present
:math:`U_{diff}^{0DC}` (:func:`mmcsim.refcalc.vertical.ac_additive_reference`), compute the
undelivered power vector (:func:`mmcsim.refcalc.power_identity.undelivered_power`), take
``e = udiff0_estimate(res, I_dc, I_dc_min)`` (the extra :math:`U_{diff}^{0DC}` that would deliver
its zero-sequence part) and ``U0dc`` from a PI on ``e`` (gains :data:`KP_PAPER`,
:data:`KI_PAPER`, limits ``+-U0max``; the controller uses the project's one PI,
:func:`mmcsim.control.pi.pi_step_lim`). In
steady state the integrator stops only when the zero-sequence undelivered power is zero, i.e.
:math:`U_{diff}^{0DC}` delivers the part the AC currents cannot.
"""

from __future__ import annotations

import math

from numba import njit

from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.vertical import _mag, _sc

#: Paper gains of the U_diff^0DC PI: k_p (dimensionless, V/V) and k_i (1/s).
KP_PAPER = 0.25
KI_PAPER = 12.0

_SQRT2 = math.sqrt(2.0)


@njit(cache=True, _nrt=False)
def udiff0_estimate(P, I_dc, I_dc_min):
    r"""Unregulated :math:`U_{diff}^{0DC}` that delivers the zero-sequence part of ``P``.

    .. math:: U = -\frac{\Sigma_P\,\Sigma_I}{2(\Sigma_I^2 + I_{min}^2)},\quad
              \Sigma_P = \sum_k P^k,\ \Sigma_I = \sum_k I_{sum}^{kDC}

    which equals :math:`-\Sigma_P/(2\Sigma_I)` for :math:`|\Sigma_I| \gg I_{min}` and goes
    smoothly to 0 as :math:`\Sigma_I \to 0` (no DC current, no power through this term).

    Parameters
    ----------
    P : ndarray of float64, shape (3,)
        Vertical powers to be delivered by :math:`U_{diff}^{0DC}` (W or pu).
    I_dc : ndarray of float64, shape (3,)
        DC additive currents :math:`I_{sum}^{kDC}` (A or pu).
    I_dc_min : float
        Regularisation current (> 0, e.g. 1 % of rated :math:`\sum_k I_{sum}^{kDC}`).

    Returns
    -------
    float
        Estimate in V (or pu); 0 for non-finite inputs.
    """
    sp = P[0] + P[1] + P[2]
    si = I_dc[0] + I_dc[1] + I_dc[2]
    den = 2.0 * (si * si + I_dc_min * I_dc_min)
    if not (den > 0.0) or not (abs(den) < math.inf):
        return 0.0
    u = -sp * si / den
    if u != u or not abs(u) < math.inf:
        return 0.0
    return u


@njit(cache=True, _nrt=False)
def udiff0_bound(U_sum_dc, Ud_p, Ud_n, margin, v_csum, U_z=0j):
    r"""Saturation bound :math:`U_0^{max}` keeping half-bridge arm references realisable.

    Realisable means within :math:`[0, v_{C\Sigma}]`.

    The arm references are :math:`u_{u,l} = U_{sum}^{DC}/2 \mp U_{diff}^{0DC} \mp u_{diff}
    (+ u_{sum}^{AC}/2)`. With :math:`\hat u = \max_k \sqrt2 |U_{diff}^k|` (peak AC differential
    voltage of the phases, each with the zero-sequence :math:`U_z` a method adds to
    :math:`u_{diff}^*`), :math:`u \ge 0` needs
    :math:`|U_{diff}^{0DC}| \le U_{sum}^{DC}/2 - \hat u` and
    :math:`u \le v_{C\Sigma}` needs
    :math:`|U_{diff}^{0DC}| \le v_{C\Sigma} - U_{sum}^{DC}/2 - \hat u`.
    The small AC additive voltage and the NLC quantisation are left to ``margin``:

    .. math:: U_0^{max} = \min(U_{sum}^{DC}/2,\ v_{C\Sigma} - U_{sum}^{DC}/2) - \hat u
              - \mathrm{margin},\ \text{floored at } 0.

    With ``v_csum = U_sum_dc`` (arm capacitor voltage sum equal to the DC voltage, the default
    when ``v_csum <= 0``) this is :math:`U_{sum}^{DC}/2 - \hat u - \mathrm{margin}`.

    Parameters
    ----------
    U_sum_dc : float
        DC additive voltage :math:`U_{sum}^{DC}` (about :math:`U_{dc}`).
    Ud_p, Ud_n : complex
        Positive/negative sequence differential voltage (RMS).
    margin : float
        Safety margin (same unit).
    v_csum : float
        Sum of the arm's capacitor voltages; ``<= 0`` means ``U_sum_dc``.
    U_z : complex
        Fundamental zero-sequence differential voltage (RMS phasor, same frame) added to every
        phase's :math:`u_{diff}^*` (a method's, ``mmcsim.methods``); default 0.

    Returns
    -------
    float
        :math:`U_0^{max} \ge 0`.
    """
    vc = U_sum_dc if v_csum <= 0.0 else v_csum
    pk = 0.0
    U_z = _sc(U_z)
    for k in range(3):
        Ud = phase_phasor(Ud_p, Ud_n, k)
        if U_z != 0.0:
            Ud = Ud + U_z
        a = _SQRT2 * _mag(Ud)
        if a > pk:
            pk = a
    head = min(0.5 * U_sum_dc, vc - 0.5 * U_sum_dc)
    b = head - pk - margin
    if not b > 0.0:
        return 0.0
    if not b < math.inf:
        return 0.0
    return b
