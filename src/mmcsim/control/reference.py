r"""The AC additive current references of the paper's Fig. 2 and the U_diff^0DC loop.

Both run at the outer rate (every ``refcalc_every`` samples; :func:`outer_rate_sample`) and
hold their outputs in between. Each block is a compiled function inlined into
:func:`mmcsim.control.controller.controller_step`, with records of its own:

- :func:`udiff0_limit`: the U_diff^0DC bound that keeps the arm references in
  ``[0, v_Csum]`` (:func:`mmcsim.refcalc.udiff0.udiff0_bound`);
- :func:`ac_current_limits`: the allowed AC additive current of each phase from the AC
  additive current limiter (:mod:`mmcsim.refcalc.limiter`: the arm current, voltage and
  energy headroom, or the fixed ``I_max``);
- :func:`method_input` and :func:`reference_method`: the method selection of Fig. 2. The
  method (:mod:`mmcsim.methods`, called through the address of its compiled kernel) receives
  the phasors, the limits and the power requests and returns ``I_sum+``, ``I_sum-`` and, if it
  declares them, U_diff^0DC, the DC additive currents and a zero-sequence ``U_z``; a
  non-finite output sets the error flag (:data:`REFCALC_STATE`, :data:`REFCALC_PARAMS`);
- :func:`udiff0_control`: U_diff^0DC, the method's own clamped to the bound if it sets it,
  else the paper's PI on the unregulated estimate ``-sum_k P_{u->l}^k* / (2 sum_k
  I_sum^kDC*)`` (or on the power the method leaves undelivered, ``mode`` 1), saturated at the
  bound (:data:`U0_STATE`, :data:`U0_PARAMS`).

Every sample, :func:`udiff0_applied` and :func:`method_outputs` apply the held outputs: the
DC additive currents and ``U_z`` of a method that sets them, and the cumulative times at the
bound and at the limits.
"""

from __future__ import annotations

import math

from numba import njit

from mmcsim.control.blocks import block_array
from mmcsim.control.pi import PI_PAR_SIZE, PI_STATE_SIZE, pi_step_lim
from mmcsim.methods.compiled import call_method_at
from mmcsim.records import Record, Var
from mmcsim.refcalc.limiter import HEAD_OUT_SIZE, ac_headroom, arm_mean_energies
from mmcsim.refcalc.udiff0 import udiff0_bound, udiff0_estimate

_SQ2 = math.sqrt(2.0)

REFCALC_STATE = Record("reference calculation state", [
    Var("count", "", "sample counter of the outer (reference) rate", dtype="i8"),
    Var("head", "", "refcalc.limiter.ac_headroom output of the last update (I_max[3] in A, "
        "binding constraints[3], margins)", (HEAD_OUT_SIZE,)),
    Var("hold", "1", "AC references limited at the last update (holds the vertical PIs)"),
    Var("t_limited", "s", "cumulative time the AC references are limited"),
    Var("E_bar", "J", "scratch: mean arm energies from the filtered energies", (6,)),
], doc="state of the AC additive current reference calculation (the method's own state, "
   "input and output are records of mmcsim.methods)")

REFCALC_PARAMS = Record("reference calculation parameters", [
    Var("every", "", "samples between AC reference updates", dtype="i8"),
    Var("headroom", "", "allowed AC additive current: 1 from the arm headroom "
        "(refcalc.limiter.ac_headroom), 0 the fixed limit I_max", dtype="i8"),
    Var("I_max", "A", "fixed limit of the AC additive current references (RMS per phase)"),
    Var("Z_arm_re", "ohm", "nominal arm resistance (the methods' Z_arm)"),
    Var("Z_arm_im", "ohm", "nominal arm reactance omega L_arm"),
    Var("sets_I_dc", "", "1: the reference method sets the DC additive currents",
        dtype="i8"),
    Var("sets_U_z", "", "1: the reference method adds a zero-sequence U_z to u_diff*",
        dtype="i8"),
], doc="constants of the AC additive current reference calculation")

U0_STATE = Record("U_diff^0DC state", [
    block_array("pi", PI_STATE_SIZE, "U_diff^0DC PI integrator"),
    Var("U0", "V", "U_diff^0DC applied"),
    Var("U0_max", "V", "U_diff^0DC bound of the last outer-rate update"),
    Var("t_sat", "s", "cumulative time U_diff^0DC sits at its bound"),
], doc="state of the U_diff^0DC loop")

U0_PARAMS = Record("U_diff^0DC parameters", [
    block_array("pi", PI_PAR_SIZE, "U_diff^0DC PI (paper gains, run at the outer rate; limits "
                "+-U0_max at run time)"),
    Var("margin", "V", "margin of the U_diff^0DC bound"),
    Var("mode", "", "U_diff^0DC error: 0 paper (references), 1 residual", dtype="i8"),
    Var("I_dc_min", "A", "regularisation current of the U_diff^0DC estimate"),
    Var("from_method", "", "1: the reference method sets U_diff^0DC (no PI)", dtype="i8"),
], doc="constants of the U_diff^0DC loop")


@njit(cache=True, inline="always", _nrt=False)
def outer_rate_sample(st, par):
    """Whether this sample updates the references (every ``par.every`` samples).

    Parameters
    ----------
    st : record
        :data:`REFCALC_STATE` (its sample counter advances).
    par : record
        :data:`REFCALC_PARAMS`.

    Returns
    -------
    bool
    """
    cnt = st.count
    st.count = (cnt + 1) % par.every
    return cnt == 0


@njit(cache=True, inline="always", _nrt=False)
def held_zero_sequence(par, m_out):
    """The zero-sequence ``U_z`` the method's last update applies (0 if it sets none).

    Parameters
    ----------
    par : record
        :data:`REFCALC_PARAMS`.
    m_out : record
        The method's output (:data:`~mmcsim.methods.METHOD_OUTPUT`).

    Returns
    -------
    complex
        ``U_z`` (RMS), part of every phase's differential voltage.
    """
    return m_out.U_z if par.sets_U_z == 1 else 0.0j


@njit(cache=True, inline="always", _nrt=False)
def udiff0_limit(st, par, U_dc, v_sum, Ud_p, Ud_n, U_z):
    """The U_diff^0DC bound of this update (the saturation of the U_diff^0DC loop).

    It uses the mean capacitor-voltage sum of the six arms: the ripple of each arm is not in
    phase with its voltage demand, and the margin covers the remainder.

    Parameters
    ----------
    st : record
        :data:`U0_STATE`: writes ``U0_max``.
    par : record
        :data:`U0_PARAMS`.
    U_dc : float
        DC voltage in V.
    v_sum : ndarray, shape (6,)
        Measured capacitor-voltage sums of the arms.
    Ud_p, Ud_n : complex
        ``U_diff+``, ``U_diff-``.
    U_z : complex
        Zero-sequence differential voltage applied (:func:`held_zero_sequence`).
    """
    vs = v_sum
    vmean_sum = (vs[0] + vs[1] + vs[2] + vs[3] + vs[4] + vs[5]) / 6.0
    st.U0_max = udiff0_bound(U_dc, Ud_p, Ud_n, par.margin, vmean_sum, U_z)


@njit(cache=True, inline="always", _nrt=False)
def ac_current_limits(st, par, lim_par, Ud_p, Ud_n, Is_p, Is_n, I_dc, U0, E_t_f, E_ab_f, E_ac_f,
                      E_ul_f, U_z):
    """The allowed AC additive current of each phase (``docs/transients.md``).

    With the headroom limiter, the arm current, voltage and energy headroom that the grid
    current, the DC additive currents and U_diff^0DC leave
    (:func:`mmcsim.refcalc.limiter.ac_headroom`); else the fixed ``I_max`` in every phase.

    Parameters
    ----------
    st : record
        :data:`REFCALC_STATE`: writes ``head``.
    par : record
        :data:`REFCALC_PARAMS`.
    lim_par : ndarray
        Constants of the limiter (:func:`mmcsim.refcalc.limiter.headroom_params`).
    Ud_p, Ud_n : complex
        ``U_diff+``, ``U_diff-``.
    Is_p, Is_n : complex
        ``I_s+``, ``I_s-``.
    I_dc : ndarray, shape (3,)
        ``I_sum^kDC*``.
    U0 : float
        U_diff^0DC applied.
    E_t_f, E_ab_f, E_ac_f : float
        Filtered total and horizontal energies.
    E_ul_f : ndarray, shape (3,)
        Filtered vertical energies.
    U_z : complex
        Zero-sequence differential voltage applied.
    """
    hd = st.head
    if par.headroom == 1:
        arm_mean_energies(E_t_f, E_ab_f, E_ac_f, E_ul_f, st.E_bar)
        ac_headroom(Ud_p, Ud_n, Is_p, Is_n, I_dc, U0, st.E_bar, lim_par, hd, U_z)
    else:
        for k in range(3):
            hd[k] = par.I_max
            hd[3 + k] = 0.0


@njit(cache=True, inline="always", _nrt=False)
def method_input(m_in, m_out, cs, cp, v_sum, Ug_p, Ug_n, Ud_p, Ud_n, Ud_0, Is_p, Is_n, P_t,
                 P_ab, P_ac, P_ul, I_dc, omega, t):
    """Write the reference method's input record for this update (:mod:`mmcsim.methods`).

    Parameters
    ----------
    m_in : record
        Written: :data:`~mmcsim.methods.METHOD_INPUT`.
    m_out : record
        The method's output of the last update (its ``I_sum+``, ``I_sum-``).
    cs : record
        Controller state (:data:`mmcsim.control.controller.CONTROLLER_STATE`): the limits of
        this update and the applied U_diff^0DC.
    cp : record
        Controller parameters (:data:`mmcsim.control.controller.CONTROLLER_PARAMS`).
    v_sum : ndarray, shape (6,)
        Measured capacitor-voltage sums of the arms.
    Ug_p, Ug_n : complex
        ``U_g+``, ``U_g-``.
    Ud_p, Ud_n, Ud_0 : complex
        ``U_diff+``, ``U_diff-``, ``U_diff0``.
    Is_p, Is_n : complex
        ``I_s+``, ``I_s-``.
    P_t, P_ab, P_ac : float
        ``P_t*``, ``P_{a->b}*``, ``P_{a->c}*``.
    P_ul : ndarray, shape (3,)
        ``P_{u->l}^k*``.
    I_dc : ndarray, shape (3,)
        ``I_sum^kDC*``.
    omega : float
        PLL frequency in rad/s.
    t : float
        Time of this sample in s.
    """
    m_in.Ug_p = Ug_p
    m_in.Ug_n = Ug_n
    m_in.Ud_p = Ud_p
    m_in.Ud_n = Ud_n
    m_in.Ud_0 = Ud_0
    m_in.Is_p = Is_p
    m_in.Is_n = Is_n
    m_in.Z_arm = complex(cp.refcalc.Z_arm_re, cp.refcalc.Z_arm_im)
    for k in range(3):
        m_in.P_ul[k] = P_ul[k]
        m_in.I_dc[k] = I_dc[k]
        m_in.I_max[k] = cs.refcalc.head[k]
    m_in.P_t = P_t
    m_in.P_ab = P_ab
    m_in.P_ac = P_ac
    m_in.U0_max = cs.U0.U0_max
    m_in.U0 = cs.U0.U0
    m_in.Isum_p_prev = m_out.Isum_p
    m_in.Isum_n_prev = m_out.Isum_n
    for j in range(6):
        m_in.v_sum[j] = v_sum[j]
    m_in.U_dc = cp.U_dc
    m_in.omega = omega
    m_in.T = cp.T_s * cp.refcalc.every
    m_in.t = t


@njit(cache=True, inline="always", _nrt=False)
def reference_method(st, par, par_U0, method, m_in, m_par, m_state, m_out, out):
    """Call the reference method on its input and check its outputs.

    Parameters
    ----------
    st : record
        :data:`REFCALC_STATE`: writes ``hold`` (the method's anti-windup request).
    par : record
        :data:`REFCALC_PARAMS`.
    par_U0 : record
        :data:`U0_PARAMS` (which optional outputs the controller reads).
    method : int
        Address of the method's compiled kernel
        (:attr:`mmcsim.methods.compiled.MethodPointer.address`).
    m_in, m_out : record
        Its input (written by :func:`method_input`) and output (held between updates).
    m_par, m_state : ndarray
        Its constants and its persistent state.
    out : record
        Controller output: ``out.error`` = 1 when an output that the controller reads is
        not finite.
    """
    call_method_at(method, m_in, m_par, m_state, m_out)
    if not outputs_finite(m_out, par, par_U0):
        out.error = 1.0
    st.hold = m_out.hold


@njit(cache=True, inline="always", _nrt=False)
def outputs_finite(o, par, par_U0):
    """True when every output of the method that the controller reads is finite.

    ``x * 0`` is 0 for a finite ``x`` and NaN otherwise, so one sum of them tests them all
    (a sum of the values themselves could overflow).

    Parameters
    ----------
    o : record
        The method's output (:data:`~mmcsim.methods.METHOD_OUTPUT`).
    par : record
        :data:`REFCALC_PARAMS`.
    par_U0 : record
        :data:`U0_PARAMS`.

    Returns
    -------
    bool
    """
    z = (o.Isum_p.real * 0.0 + o.Isum_p.imag * 0.0 + o.Isum_n.real * 0.0
         + o.Isum_n.imag * 0.0 + o.undelivered * 0.0 + o.sigma_min * 0.0 + o.limited * 0.0
         + o.hold * 0.0 + o.singular * 0.0 + o.scale * 0.0 + o.delivered * 0.0)
    if par_U0.mode == 1:
        z += o.P_und[0] * 0.0 + o.P_und[1] * 0.0 + o.P_und[2] * 0.0
    if par_U0.from_method == 1:
        z += o.U0 * 0.0
    if par.sets_I_dc == 1:
        z += o.I_dc[0] * 0.0 + o.I_dc[1] * 0.0 + o.I_dc[2] * 0.0
    if par.sets_U_z == 1:
        z += o.U_z.real * 0.0 + o.U_z.imag * 0.0
    return z == 0.0


@njit(cache=True, inline="always", _nrt=False)
def udiff0_control(st, par, m_out, P_ul, I_dc):
    """U_diff^0DC of this update, inside ``[-U0_max, U0_max]``.

    The method's value, clamped, if it sets U_diff^0DC; else the paper's PI (Fig. 5) on the
    unregulated estimate from the vertical power references (``mode`` 0) or from the vertical
    power the method's AC currents leave undelivered (``mode`` 1), saturated at the bound.

    Parameters
    ----------
    st : record
        :data:`U0_STATE`, advanced in place: writes ``U0``.
    par : record
        :data:`U0_PARAMS`.
    m_out : record
        The method's output of this update.
    P_ul : ndarray, shape (3,)
        ``P_{u->l}^k*``.
    I_dc : ndarray, shape (3,)
        ``I_sum^kDC*``.
    """
    if par.from_method == 1:
        u0 = m_out.U0  # within the bound (a value inside it passes unchanged)
        if u0 > st.U0_max:
            u0 = st.U0_max
        elif u0 < -st.U0_max:
            u0 = -st.U0_max
    elif par.mode == 0:
        u0 = pi_step_lim(st.pi, par.pi, udiff0_estimate(P_ul, I_dc, par.I_dc_min),
                         -st.U0_max, st.U0_max)
    else:
        # the vertical power the method's AC currents leave undelivered
        u0 = pi_step_lim(st.pi, par.pi, udiff0_estimate(m_out.P_und, I_dc, par.I_dc_min),
                         -st.U0_max, st.U0_max)
    st.U0 = u0


@njit(cache=True, inline="always", _nrt=False)
def udiff0_applied(st, T_s, sig):
    """U_diff^0DC of this sample (held from the last update) and its time at the bound.

    The cumulative time is counted at the controller rate, so the metrics do not depend on
    the recording.

    Parameters
    ----------
    st : record
        :data:`U0_STATE`: ``t_sat`` advances.
    T_s : float
        Sampling period in s.
    sig : record
        Recorded signals (:data:`mmcsim.control.signals.CONTROLLER_SIGNALS`): writes
        U_diff^0DC, its bound and the time at the bound.

    Returns
    -------
    float
        U_diff^0DC in V.
    """
    U0max = st.U0_max
    u0 = st.U0
    if U0max > 0.0 and abs(u0) >= 0.99 * U0max:
        st.t_sat += T_s
    sig.U0dc = u0
    sig.U0dc_max = U0max
    sig.U0_saturated_time = st.t_sat
    return u0


@njit(cache=True, inline="always", _nrt=False)
def method_outputs(st, par, T_s, m_out, ej, I_dc, u_diff, sig):
    """Apply the method's held outputs to this sample.

    The DC additive currents replace ``I_sum^kDC*`` if the method sets them, and its
    zero-sequence ``U_z`` (the same in every phase) is added to ``u_diff*``.

    Parameters
    ----------
    st : record
        :data:`REFCALC_STATE`: ``t_limited`` advances.
    par : record
        :data:`REFCALC_PARAMS`.
    T_s : float
        Sampling period in s.
    m_out : record
        The method's output (:data:`~mmcsim.methods.METHOD_OUTPUT`).
    ej : complex
        ``e^{j theta}`` of this sample's PLL angle.
    I_dc : ndarray, shape (3,)
        ``I_sum^kDC*``, modified in place.
    u_diff : ndarray, shape (3,)
        ``u_diff*``, modified in place.
    sig : record
        Recorded signals: writes the AC additive current references, ``U_z``, the method's
        diagnostics and the limits.

    Returns
    -------
    tuple of complex
        ``I_sum+*``, ``I_sum-*``.
    """
    if m_out.limited > 0.5:
        st.t_limited += T_s
    Isum_p = m_out.Isum_p
    Isum_n = m_out.Isum_n
    if par.sets_I_dc == 1:
        for k in range(3):
            I_dc[k] = m_out.I_dc[k]
    Uz = 0.0j
    if par.sets_U_z == 1:
        Uz = m_out.U_z
        uz_t = _SQ2 * (Uz * ej).real  # the same in every phase
        for k in range(3):
            u_diff[k] += uz_t
    sig.I_sum_pos_re, sig.I_sum_pos_im = Isum_p.real, Isum_p.imag
    sig.I_sum_neg_re, sig.I_sum_neg_im = Isum_n.real, Isum_n.imag
    sig.U_z_re, sig.U_z_im = Uz.real, Uz.imag
    sig.refcalc_limited = m_out.limited
    sig.refcalc_sigma_min = m_out.sigma_min
    sig.refcalc_undelivered = m_out.undelivered
    sig.refcalc_singular = m_out.singular
    sig.refcalc_limited_time = st.t_limited
    for k in range(3):
        sig.I_max[k] = st.head[k]
        sig.lim_bind[k] = st.head[3 + k]
    sig.lim_scale = m_out.scale
    sig.lim_delivered = m_out.delivered
    return Isum_p, Isum_n
