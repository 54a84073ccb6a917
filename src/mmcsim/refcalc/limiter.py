r"""AC additive current limiter: headroom per phase and how a method's solution is brought inside.

Two kernels, both ``@njit(cache=True)``, allocation-free and never NaN (``docs/transients.md``
gives the derivation and the comparison on the case studies):

1. :func:`ac_headroom` — the **allowed RMS AC additive current of each phase**,
   ``I_max[k]`` (A), from quantities the controller has: the differential-voltage and grid-current
   sequence phasors, the DC additive current references, the applied :math:`U_{diff}^{0DC}` and
   the notch-filtered energies. Three constraints, each "headroom left by the higher-priority
   quantities / worst-case sensitivity of that headroom to the AC additive current", evaluated for
   both arms of the phase:

   - **arm current rating** (RMS, and the peak below the over-current trip): what the grid current
     ``I_s/2`` and the DC additive current leave;
   - **arm voltage**: the arm reference must stay in :math:`[0, v_{C\Sigma}(t)]`; the top limit
     includes the capacitor-voltage ripple (phasor model, linearised about the mean arm voltage),
     the bottom one the peak differential voltage and :math:`U_{diff}^{0DC}`; the AC additive
     current enters through its arm-impedance drop and its own capacitor ripple;
   - **arm energy**: the arm energy swing (50 Hz and 100 Hz) must stay between the energies of the
     under-voltage and over-voltage protection levels, with a margin.

   The grid current, the DC additive currents (total and horizontal energy) and
   :math:`U_{diff}^{0DC}` enter as already taken: the AC additive current (the vertical balance)
   gets what they leave, so it yields first. The direction of the AC additive current is not
   known here, so every bound uses the worst-case alignment (triangle inequality): whatever
   direction a method chooses, a current within ``I_max[k]`` respects the three constraints to
   the accuracy of the phasor model. :math:`U_{diff}^{0DC}` keeps its own bound
   (:func:`mmcsim.refcalc.udiff0.udiff0_bound`, not tightened): its 5 % margin is the voltage the
   AC additive current's drop uses.

2. :func:`limited_reference` / :func:`limited_reference_core` — a method's AC additive current
   references inside ``I_max[k]``, with one of three rules for the (possibly ill-conditioned)
   solution of :math:`M x = b`:

   - ``RULE_SCALE``: the exact solution, the whole vector scaled by
     :math:`\min_k I_{max}^k / |I^k|` when a phase exceeds its limit (the fixed limiter's rule,
     per phase);
   - ``RULE_CLIP``: the request :math:`b^k` of each phase is first clipped to the power that phase
     can move with its allowed current, :math:`|b^k| \le g_k I_{max}^k`, where
     :math:`g_k = |w_k|` is the phase's lever (:math:`P^k = \mathrm{Re}(I^k w_k)`, from the
     identity), then solved and scaled;
   - ``RULE_DAMP``: the damped (Tikhonov) solution :math:`x = M^T (M M^T + \lambda^2 I)^{-1} b`,
     then scaled. With :math:`\lambda = \sqrt{3/2}\,k_{p,vert} U_{dc}/\omega` (see
     :func:`damping_lambda`) it minimises the energy error the request would leave over the
     vertical loop's time :math:`1/k_p` plus the arm-energy swing the currents impose, both in
     joules: singular directions with :math:`\sigma \ll \lambda` are damped as
     :math:`\sigma/\lambda^2`, those with :math:`\sigma \gg \lambda` pass as :math:`1/\sigma`, and
     the solution is continuous through a singularity.

   Output ``out[0:8]`` has the layout of :func:`mmcsim.refcalc.vertical.ac_additive_reference`
   (``[Re I+, Im I+, Re I-, Im I-, limited, sigma_min, undelivered, singular]``); ``limited`` is 1
   when the scale acted, when the clip rule clipped a request, or when the solution leaves more
   than half of the requested power undelivered (a damped or singular direction: for a request
   along the weak direction of the damped rule that is sigma < lambda) — the controller holds
   the vertical integrators then (conditional integration).
   ``out[8]`` is the scale factor, ``out[9]`` the delivered fraction ``1 - und/||b||``.

The identity and the matrix are those of :mod:`mmcsim.refcalc.power_identity`, the solve
(normalisation, sigma_min, the exact, minimum-norm, truncated-SVD or damped solution) is the
reference kernel's, :func:`mmcsim.refcalc.vertical._method_solve` (one implementation of each
formula).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mmcsim.refcalc.power_identity import _matrix_rows, _method_ac_power
from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.vertical import (
    CLIP,
    RCOND,
    _mag,
    _matrix_scale,
    _method_solve,
    _norm3,
    _sanitised_point,
    _sc,
    _sf,
)

#: Rules for bringing a method's solution inside the per-phase limits.
RULE_SCALE = 0
RULE_CLIP = 1
RULE_DAMP = 2
RULES = {"scale": RULE_SCALE, "clip": RULE_CLIP, "damp": RULE_DAMP}

#: A limited reference counts as "limited" for the vertical integrators (they hold) when more
#: than this fraction of the requested vertical power is undelivered (also Method 5's rule).
UND_HOLD_FRAC = 0.5

#: Binding-constraint codes written by :func:`ac_headroom` (``out[3:6]``).
BIND_NONE = 0
BIND_RATING = 1  # arm current rating (RMS or peak)
BIND_VOLT_TOP = 2  # arm reference against the capacitor voltage (over-modulation)
BIND_VOLT_BOT = 3  # arm reference against zero (half-bridge)
BIND_ENERGY_LO = 4  # arm energy swing against the under-voltage level
BIND_ENERGY_HI = 5  # arm energy swing against the over-voltage level
BIND_NAMES = {0: "", 1: "arm current rating", 2: "arm voltage (top)",
              3: "arm voltage (bottom)", 4: "arm energy (low)", 5: "arm energy (high)"}

# parameter vector of ac_headroom (see headroom_params)
(LP_UDC, LP_CARM, LP_OMEGA, LP_Z_RE, LP_Z_IM, LP_I_RMS, LP_I_PK, LP_E_LO, LP_E_HI,
 LP_MV, LP_E_REF) = range(11)
LIM_PAR_SIZE = 11
#: Output size of :func:`ac_headroom`: I_max[3], bind[3], margins: min voltage headroom (V) and
#: min energy headroom (J) over the phase's two arms with no AC additive current, per phase.
HEAD_OUT_SIZE = 12
#: Output size of the limited reference kernels.
REF_OUT_SIZE = 10

_SQ2 = math.sqrt(2.0)


#: Rated power factor of Table II (the rated point P = 0.95 pu at 1 pu current).
RATED_COS_PHI = 0.95


def rated_arm_rms_current(S_n: float, U_dc: float, I_base: float,
                          cos_phi: float = RATED_COS_PHI) -> float:
    """RMS arm current at the rated point: sqrt((cos(phi) S_n / (3 U_dc))^2 + (I_base / 2)^2).

    Each arm carries a third of the DC current and half of the phase current (1 pu = ``I_base``
    RMS); 1017 A for Table II.

    Parameters
    ----------
    S_n : float
        Rated power (VA).
    U_dc : float
        DC voltage (V).
    I_base : float
        Rated RMS phase current (A).
    cos_phi : float
        Rated power factor.

    Returns
    -------
    float
        A RMS.
    """
    return math.hypot(cos_phi * S_n / (3.0 * U_dc), 0.5 * I_base)


def headroom_params(
    U_dc: float, C_arm: float, omega: float, Z_arm: complex, I_arm_rms_max: float,
    i_arm_peak_max: float, E_lo: float, E_hi: float, margin_v: float, E_ref: float,
) -> np.ndarray:
    """Parameter vector of :func:`ac_headroom` (SI units).

    Parameters
    ----------
    U_dc : float
        DC voltage (V); ``U_dc/2`` is the DC part of each arm reference.
    C_arm : float
        Arm capacitance C_SM/N (F).
    omega : float
        Grid angular frequency (rad/s).
    Z_arm : complex
        Arm impedance R_a + j omega L_a (ohm).
    I_arm_rms_max : float
        Arm RMS current rating (A).
    i_arm_peak_max : float
        Arm peak current allowed (A), below the over-current trip.
    E_lo, E_hi : float
        Arm energy band (J) the swing must stay in (from the protection levels with a margin).
    margin_v : float
        Arm voltage margin (V): NLC quantisation, resistive drops, the additive 2 omega voltage.
    E_ref : float
        Arm energy reference (J, E_arm,n): the mean energy at which the top (over-modulation)
        voltage headroom is evaluated. Not the measured mean: a deficit of arm energy is what
        the energy loops (and the AC additive current) restore, so counting it would make the
        deficit block its own correction; a deficit that threatens the protection is bounded
        by the energy constraint, which uses the measured mean. ``E_ref <= 0``: the measured
        mean of each arm (used by the tests to compare the phasor model with a simulation).

    Returns
    -------
    ndarray of float64, shape (:data:`LIM_PAR_SIZE`,)
    """
    p = np.zeros(LIM_PAR_SIZE)
    p[LP_UDC] = U_dc
    p[LP_CARM] = C_arm
    p[LP_OMEGA] = omega
    p[LP_Z_RE] = complex(Z_arm).real
    p[LP_Z_IM] = complex(Z_arm).imag
    p[LP_I_RMS] = I_arm_rms_max
    p[LP_I_PK] = i_arm_peak_max
    p[LP_E_LO] = E_lo
    p[LP_E_HI] = E_hi
    p[LP_MV] = margin_v
    p[LP_E_REF] = E_ref
    return p


def damping_lambda(kp_vertical: float, U_dc: float, omega: float) -> float:
    r"""Damping :math:`\lambda` (W/A) of ``RULE_DAMP`` from the vertical loop and the plant.

    The damped solution minimises, in joules squared,

    .. math:: \sum_k \left(\frac{\delta P^k}{k_p}\right)^2
              + \sum_k \left(\frac{U_{dc} |I^k|}{\sqrt2\,\omega}\right)^2

    — the vertical energy error that the undelivered power :math:`\delta P^k` leaves over the
    loop's time :math:`1/k_p` (the loop asks :math:`P = k_p \Delta E`), plus the 50 Hz energy swing
    :math:`U_{dc}|I^k|/(\sqrt2\omega)` that the AC additive current of phase k imposes on each of
    its arms. With :math:`\sum_k |I^k|^2 = 3\|x\|^2` for positive and negative sequence currents,
    :math:`\lambda = \sqrt{3/2}\; k_p U_{dc}/\omega`.

    Parameters
    ----------
    kp_vertical : float
        Proportional gain of the vertical energy regulators (1/s).
    U_dc : float
        DC voltage (V).
    omega : float
        Angular frequency (rad/s).

    Returns
    -------
    float
        lambda in W/A (= V), the unit of the method matrices.
    """
    return math.sqrt(1.5) * kp_vertical * U_dc / omega


@njit(cache=True, error_model="numpy", _nrt=False)
def arm_mean_energies(Et_f, Eab_f, Eac_f, Eul_f, E):
    """Mean energies of the six arms from the notch-filtered total, horizontal, vertical energies.

    ``E[0:3]`` upper a, b, c; ``E[3:6]`` lower a, b, c. Inverts E_t = sum of legs,
    E_ab = leg_a - leg_b, E_ac = leg_a - leg_c, E_ul^k = E_u^k - E_l^k.

    Parameters
    ----------
    Et_f, Eab_f, Eac_f : float
        Filtered total and horizontal energies (J).
    Eul_f : ndarray, shape (3,)
        Filtered vertical energies E_u^k - E_l^k (J).
    E : ndarray, shape (6,)
        Output: the mean arm energies (J).
    """
    la = (Et_f + Eab_f + Eac_f) / 3.0
    leg0 = la
    leg1 = la - Eab_f
    leg2 = la - Eac_f
    E[0] = 0.5 * (leg0 + Eul_f[0])
    E[1] = 0.5 * (leg1 + Eul_f[1])
    E[2] = 0.5 * (leg2 + Eul_f[2])
    E[3] = 0.5 * (leg0 - Eul_f[0])
    E[4] = 0.5 * (leg1 - Eul_f[1])
    E[5] = 0.5 * (leg2 - Eul_f[2])


@njit(cache=True, error_model="numpy", _nrt=False)
def _fin(x, default):
    if x != x or not abs(x) < math.inf:
        return default
    return x


@njit(cache=True, error_model="numpy", _nrt=False)
def _lin_err(vbar, C, S, Eb):
    """Largest error of v ~ vbar + dE/(C vbar) over an energy swing of amplitude S (V, >= 0).

    At the bottom of the swing: vbar - S/(C vbar) - sqrt(vbar^2 - 2S/C); if the swing reaches
    zero energy the whole linear value counts as error.
    """
    if not S > 0.0:
        return 0.0
    lin = vbar - S / (C * vbar)
    r = vbar * vbar - 2.0 * S / C
    ex = math.sqrt(r) if r > 0.0 else 0.0
    e = lin - ex
    if S >= Eb:
        e = max(e, vbar)
    return e if e > 0.0 else 0.0


@njit(cache=True, error_model="numpy", _nrt=False)
def ac_headroom(Ud_p, Ud_n, Is_p, Is_n, I_dc, U0, E_arm, par, out, U_z=0j):
    r"""Allowed RMS AC additive current per phase (scalar numba kernel, no allocation, no NaN).

    Parameters
    ----------
    Ud_p, Ud_n : complex
        Differential voltage sequence phasors (RMS, V), any common frame.
    Is_p, Is_n : complex
        Grid current sequence phasors (RMS, A), same frame.
    I_dc : ndarray of float64, shape (3,)
        DC additive currents per phase (A).
    U0 : float
        Applied :math:`U_{diff}^{0DC}` (V).
    E_arm : ndarray of float64, shape (6,)
        Mean arm energies (J), upper a, b, c then lower a, b, c (:func:`arm_mean_energies`).
    par : ndarray of float64
        :func:`headroom_params`.
    out : ndarray of float64, shape (>= :data:`HEAD_OUT_SIZE`,)
        ``out[0:3]`` allowed current I_max per phase (A RMS, >= 0); ``out[3:6]`` binding
        constraint code per phase (:data:`BIND_NAMES`); ``out[6:9]`` the phase's smallest arm
        voltage headroom with no AC additive current (V, may be negative); ``out[9:12]`` its
        smallest arm energy headroom with no AC additive current (J, may be negative).
    U_z : complex
        Fundamental zero-sequence differential voltage (RMS phasor, same frame) added to every
        phase's :math:`u_{diff}^*` (a method's, ``mmcsim.methods``): each phase's differential
        voltage :math:`U_d` below is :math:`U_d^k + U_z`. Default 0.

    Notes
    -----
    Arm ``s = +1`` (upper) / ``-1`` (lower) of phase k, with the differential voltage
    :math:`U_d`, grid current :math:`I_s`, DC additive current :math:`I_{dc}`, the AC additive
    current :math:`I` and :math:`U_h = U_{dc}/2 - s U_0`:

    - arm voltage :math:`u = U_h - \sqrt2\,\mathrm{Re}((sU_d + Z I)e^{j\omega t})`,
      arm current :math:`i = I_{dc} + \sqrt2\,\mathrm{Re}((sI_s/2 + I)e^{j\omega t})`;
    - power phasors :math:`P_1 = U_h(sI_s/2 + I) - sU_d I_{dc}` (50 Hz, RMS-scaled) and
      :math:`P_2 = -sU_d(sI_s/2 + I)` (100 Hz, peak), energy
      :math:`E(t) = \bar E + \sqrt2\,\mathrm{Re}(P_1 e^{j\omega t}/(j\omega))
      + \mathrm{Re}(P_2 e^{2j\omega t}/(2j\omega))`;
    - capacitor voltage :math:`v(t) \approx \bar v + (E - \bar E)/(C\bar v)`, with
      :math:`\bar v = \sqrt{2 E_{ref}/C}` for the top constraint (the headroom of the
      operating point at the energy reference, ``headroom_params``) and the measured mean
      :math:`\bar E` for the energy constraint.

    Constraints (worst-case direction of I):

    - rating: :math:`I_{dc}^2 + (|I_s|/2 + |I|)^2 \le I_{rms}^2` and
      :math:`|I_{dc}| + \sqrt2(|I_s|/2 + |I|) \le \hat i`;
    - top: :math:`\bar v - U_h - \sqrt2|X_0| - |P_{2,0}|/(2\omega C\bar v) - m_v
      \ge |I|\,(\sqrt2|K| + |U_d|/(2\omega C\bar v))` with
      :math:`X_0 = P_{1,0}/(j\omega C\bar v) + sU_d`, :math:`K = U_h/(j\omega C\bar v) + Z`;
    - bottom: :math:`U_h - \sqrt2|U_d| - m_v \ge \sqrt2|Z||I|`;
    - energy: :math:`\min(\bar E - E_{lo}, E_{hi} - \bar E) - \sqrt2|P_{1,0}|/\omega
      - |P_{2,0}|/(2\omega) \ge |I|\,(\sqrt2|U_h|/\omega + |U_d|/(2\omega))`.
    """
    Udc = par[LP_UDC]
    C = par[LP_CARM]
    w = par[LP_OMEGA]
    Z = complex(par[LP_Z_RE], par[LP_Z_IM])
    Irms = par[LP_I_RMS]
    Ipk = par[LP_I_PK]
    Elo = par[LP_E_LO]
    Ehi = par[LP_E_HI]
    mv = par[LP_MV]
    vref = math.sqrt(2.0 * max(par[LP_E_REF], 0.0) / C)
    Ud_p = _sc(Ud_p)
    Ud_n = _sc(Ud_n)
    Is_p = _sc(Is_p)
    Is_n = _sc(Is_n)
    u0 = _sf(U0)
    absZ = abs(Z)
    inv_w = 1.0 / w
    inv_2w = 0.5 / w
    # floor of the mean arm energy (guards the square root and divisions; J)
    Emin_pos = 1e-6 * (par[LP_E_REF] if par[LP_E_REF] > 0.0 else max(abs(Elo), 1.0))
    # with an energy reference the top constraint's vbar is the same for all six arms
    Eb_ref = 0.5 * C * vref * vref
    inv_wcv_ref = 1.0 / (w * C * vref) if vref > 0.0 else 0.0
    U_z = _sc(U_z)
    for k in range(3):
        Ud = phase_phasor(Ud_p, Ud_n, k)
        if U_z != 0.0:
            Ud = Ud + U_z  # the zero-sequence voltage shifts every phase's (one mechanism)
        Is = phase_phasor(Is_p, Is_n, k)
        idc = _sf(I_dc[k])
        aIs = _mag(Is)
        aUd = _mag(Ud)  # = |Ua| of both arms
        aIa = 0.5 * aIs  # = |Ia| of both arms
        ZI = Z * idc
        # rating: what the grid and DC currents leave in the worst arm (aligned phasors)
        rr = Irms * Irms - idc * idc
        best = (math.sqrt(rr) if rr > 0.0 else 0.0) - 0.5 * aIs
        code = BIND_RATING
        ip = (Ipk - abs(idc)) / _SQ2 - 0.5 * aIs
        if ip < best:
            best = ip
        hv_min = CLIP
        he_min = CLIP
        i_cap = best  # the rating bound caps |I| in the (small) quadratic terms below
        if i_cap < 0.0:
            i_cap = 0.0
        for arm in range(2):
            s = 1.0 if arm == 0 else -1.0
            Ebar = _sf(E_arm[k + 3 * arm])
            if Ebar < Emin_pos:
                Ebar = Emin_pos
            # top headroom at the energy reference (see headroom_params, E_ref)
            if vref > 0.0:
                vbar = vref
                Eb_top = Eb_ref
                inv_wcv = inv_wcv_ref
            else:
                vbar = math.sqrt(2.0 * Ebar / C)
                Eb_top = 0.5 * C * vbar * vbar
                inv_wcv = 1.0 / (w * C * vbar)
            Uh = 0.5 * Udc - s * u0
            Ua = s * Ud  # AC arm voltage phasor is -(s U_d + Z I)
            Ia = 0.5 * s * Is  # AC arm current phasor is s I_s/2 + I
            # power phasors (u = Uh - sqrt2 Re(...), i = I_dc + sqrt2 Re(...)):
            # 50 Hz P1 = Uh (Ia + I) - (Ua + Z I) I_dc, 100 Hz |P2| = |(Ua + Z I)(Ia + I)|
            P1 = Uh * Ia - Ua * idc
            UZ = Uh - ZI
            kP1 = _mag(UZ)
            aP2 = aUd * aIa
            kP2 = aUd + absZ * aIa + absZ * i_cap
            # energy swing amplitude S(I) <= S0 + dS |I|
            S0 = _SQ2 * _mag(P1) * inv_w + aP2 * inv_2w
            dS = _SQ2 * kP1 * inv_w + kP2 * inv_2w
            # top: v(t) - u(t) >= 0 with v linearised about vbar (inv_wcv = 1 / (w C vbar)) ...
            # X0 = P1 / (j wcv) + Ua, K = (Uh - Z I_dc) / (j wcv) + Z (x / j = -j x)
            X0 = complex(P1.imag * inv_wcv + Ua.real, Ua.imag - P1.real * inv_wcv)
            K = complex(UZ.imag * inv_wcv + Z.real, Z.imag - UZ.real * inv_wcv)
            h_top = vbar - Uh - _SQ2 * _mag(X0) - 0.5 * aP2 * inv_wcv - mv
            d_top = _SQ2 * _mag(K) + 0.5 * kP2 * inv_wcv
            # ... minus the largest error of the linearisation over the swing, at its bottom:
            # delta(S) = vbar - S/(C vbar) - sqrt(vbar^2 - 2S/C) (convex in S, so below the
            # chord between I = 0 and the linear bound I_lin)
            dl0 = _lin_err(vbar, C, S0, Eb_top)
            i_lin = h_top / d_top if d_top > 0.0 else 0.0
            if i_lin > i_cap:
                i_lin = i_cap  # the chord only needs to cover the currents that can be allowed
            if i_lin > 0.0:
                dl1 = _lin_err(vbar, C, S0 + dS * i_lin, Eb_top)
                h_top = h_top - dl0
                d_top = d_top + (dl1 - dl0) / i_lin
            else:
                h_top = h_top - dl0
            # bottom: arm reference against zero
            h_bot = Uh - _SQ2 * aUd - mv
            d_bot = _SQ2 * absZ
            # energy: swing inside [E_lo, E_hi]
            h_lo = Ebar - Elo - S0
            h_hi = Ehi - Ebar - S0
            d_e = dS
            hv = min(h_top, h_bot)
            if hv < hv_min:
                hv_min = hv
            he = min(h_lo, h_hi)
            if he < he_min:
                he_min = he
            for c in range(4):
                if c == 0:
                    h, d, cc = h_top, d_top, BIND_VOLT_TOP
                elif c == 1:
                    h, d, cc = h_bot, d_bot, BIND_VOLT_BOT
                elif c == 2:
                    h, d, cc = h_lo, d_e, BIND_ENERGY_LO
                else:
                    h, d, cc = h_hi, d_e, BIND_ENERGY_HI
                if d > 0.0:
                    lim = h / d
                else:
                    lim = CLIP if h >= 0.0 else 0.0
                lim = _fin(lim, 0.0)
                if lim < best:
                    best = lim
                    code = cc
        if not best > 0.0:
            best = 0.0
        if best > CLIP:
            best = CLIP
        out[k] = best
        out[3 + k] = float(code)
        out[6 + k] = _fin(hv_min, 0.0)
        out[9 + k] = _fin(he_min, 0.0)


@njit(cache=True, error_model="numpy", _nrt=False)
def _phase_levers(M, g):
    """|w_k| with P^k = Re(I^k w_k): the power per ampere of each phase (from the identity).

    Read off the method's matrix before its normalisation
    (:func:`mmcsim.refcalc.power_identity._build_matrix`): its columns 2 and 3 are the powers
    of I_sum+ = 1 and I_sum+ = j, so g_k = |(M[k, 2], M[k, 3])|, the same values as from
    :func:`mmcsim.refcalc.power_identity._unit_current_powers` to the last bit (tested)
    without evaluating the identity a second time.
    """
    for k in range(3):
        g[k] = _phase_lever((M[k, 0], M[k, 1], M[k, 2], M[k, 3]))


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _phase_lever(row):
    """|w_k| of :func:`_phase_levers` from the row (4 entries) of phase k: the one formula."""
    return math.sqrt(row[2] * row[2] + row[3] * row[3])


@njit(cache=True, error_model="numpy", _nrt=False)
def limited_reference_core(
    method, rule, lam, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max,
    rcond, out, M, A, v, b, bn, y, res, dy, col, betas, g,
):
    """Body of :func:`limited_reference` with caller-provided scratch (no allocation).

    Parameters
    ----------
    method, rule, lam, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max
        As in :func:`limited_reference`.
    rcond : float
        Rank tolerance of the solution (:data:`mmcsim.refcalc.vertical.RCOND`).
    out : ndarray, shape (>= REF_OUT_SIZE,)
        Output.
    M, A, v : ndarray
        Scratch of shapes (3, 4), (4, 4), (3, 4).
    b, bn, y, res, dy, col, betas, g : ndarray
        Scratch vectors of at least 4 floats each.
    """
    for i in range(REF_OUT_SIZE):
        out[i] = 0.0
    out[8] = 1.0
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, bmax0 = _sanitised_point(
        method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, b)
    for k in range(3):
        im = I_max[k]
        if im != im or im < 0.0:
            im = 0.0
        elif im > CLIP:
            im = CLIP
        col[k] = im  # sanitised limits (col is reused below only after this loop's use)
    imx0 = col[0]
    imx1 = col[1]
    imx2 = col[2]
    bnorm = _norm3(b, bmax0)  # norm of the (unclipped) request
    if method < 0 or method > 4:
        out[6] = bnorm
        out[7] = 1.0
        return
    n = 4 if (method == 1 or method == 3) else 3
    # clip: each phase's request to what its allowed current can move (keep b for undelivered)
    clipped = False
    for k in range(3):
        res[k] = b[k]
    r0, r1, r2 = _matrix_rows(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm)
    if rule == RULE_CLIP:
        for k in range(3):
            rk = r0 if k == 0 else (r1 if k == 1 else r2)
            imk = imx0 if k == 0 else (imx1 if k == 1 else imx2)
            cap = _phase_lever(rk) * imk
            if res[k] > cap:
                res[k] = cap
                clipped = True
            elif res[k] < -cap:
                res[k] = -cap
                clipped = True
    bmax = 0.0
    for k in range(3):
        if abs(res[k]) > bmax:
            bmax = abs(res[k])
    # the solve of the reference kernel (vertical._method_solve), dividing by the scales
    s, ok = _matrix_scale(n, r0, r1, r2, False)
    if not ok:  # no authority
        out[6] = bnorm
        out[7] = 1.0
        out[8] = 0.0
        return
    (_inv_s, _r0, _r1, _r2, _bn0, _bn1, _bn2, y0, y1, y2, y3, smin,
     singular) = _method_solve(n, r0, r1, r2, s, res[0], res[1], res[2], bmax, False,
                               rule == RULE_DAMP, lam, rcond, M, A, v, bn, y)
    y[0] = y0
    y[1] = y1
    y[2] = y2
    y[3] = y3
    for j in range(4):
        if not abs(y[j]) < 1e250:
            y[j] = 0.0
    # physical currents (A) and the per-phase scale
    f = 1.0
    for j in range(4):
        y[j] = (y[j] * bmax) / s if bmax > 0.0 else 0.0
        if not abs(y[j]) < CLIP:
            y[j] = 0.0
    Ip = complex(y[2], y[3])
    In = complex(y[0], y[1])
    for k in range(3):
        ak = _mag(phase_phasor(Ip, In, k))
        imk = imx0 if k == 0 else (imx1 if k == 1 else imx2)
        if ak > imk:
            fk = imk / ak
            if fk < f:
                f = fk
    if not f >= 0.0:
        f = 0.0
    for j in range(4):
        y[j] *= f
    # undelivered power of the (unclipped) request with the method's model, in W
    und = 0.0
    if bmax0 > 0.0:
        _method_ac_power(method, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm,
                         complex(y[2], y[3]), complex(y[0], y[1]), dy)
        for k in range(3):
            dy[k] = b[k] - dy[k]
        dmax = max(abs(dy[0]), abs(dy[1]), abs(dy[2]))
        und = _norm3(dy, dmax)
    # limited (the controller holds the vertical integrators): the limits acted, or the
    # method's solution leaves more than half of the request undelivered (damped or singular
    # directions), where integrating the error would only wind up the request
    limited = f < 1.0 or clipped or (bnorm > 0.0 and und > UND_HOLD_FRAC * bnorm)
    out[0] = y[2]
    out[1] = y[3]
    out[2] = y[0]
    out[3] = y[1]
    out[4] = 1.0 if limited else 0.0
    out[5] = min(s * smin, CLIP)
    out[6] = min(und, CLIP)
    out[7] = 1.0 if singular else 0.0
    out[8] = f
    out[9] = (1.0 - und / bnorm) if bnorm > 0.0 else 1.0
    if not out[9] > -CLIP:
        out[9] = 0.0


@njit(cache=True, error_model="numpy")
def limited_reference(
    method, rule, lam, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, U0dc, I_max, out
):
    """AC additive current references inside per-phase limits (scalar numba kernel).

    Parameters
    ----------
    method : int
        0..4.
    rule : int
        :data:`RULE_SCALE`, :data:`RULE_CLIP` or :data:`RULE_DAMP` (:data:`RULES`).
    lam : float
        Damping of ``RULE_DAMP``, W/A (:func:`damping_lambda`).
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        As in :func:`mmcsim.refcalc.vertical.ac_additive_reference`.
    P_ref, I_dc : ndarray, shape (3,)
        Vertical power references (W) and DC additive currents (A).
    U0dc : float
        Applied U_diff^0DC (V).
    I_max : ndarray, shape (3,)
        Allowed RMS AC additive current of each phase (A).
    out : ndarray, shape (>= REF_OUT_SIZE,)
        Output (module docstring).
    """
    M = np.empty((3, 4))
    A = np.empty((4, 4))
    v = np.empty((3, 4))
    w = np.empty((8, 4))
    limited_reference_core(method, rule, lam, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm,
                           P_ref, I_dc, U0dc, I_max, RCOND, out, M, A, v, w[0], w[1], w[2],
                           w[3], w[4], w[5], w[6], w[7])
