r"""The grid side of the paper's Fig. 2: synchronisation, AC current reference and control.

Each block is a compiled function inlined into
:func:`mmcsim.control.controller.controller_step`, with records of its own for its state and
its constants:

- :func:`synchronisation`: DSOGI sequence decomposition of the grid voltage ``u_g`` and the
  grid current ``i_s`` and the SRF-PLL on ``U_g+``; every phasor is referred to the PLL angle
  of the sample, so ``U_g+`` is real when locked (:data:`SYNC_STATE`, :data:`SYNC_PARAMS`).
  :func:`differential_sequences` decomposes the differential voltage reference ``u_diff*``
  with the same block;
- :func:`ac_current_reference`: the positive-sequence reference ``I_s+*`` from ``P*``, ``Q*``
  and ``|U_g+|`` (``I_s-* = 0``), limited in magnitude to ``i_lim``, or the scenario's
  fault-ride-through set-point while one is defined (:data:`AC_CURRENT_REF_PARAMS`);
- :func:`ac_current_control`: PI + resonant at ``omega`` on the alpha and beta errors in the
  stationary frame plus the measured grid voltage fed forward; output ``u_diff*``
  (:data:`AC_CURRENT_STATE`, :data:`AC_CURRENT_PARAMS`).
"""

from __future__ import annotations

import math

from numba import njit

from mmcsim.control.blocks import block_array
from mmcsim.control.pi import PI_PAR_SIZE, PI_STATE_SIZE
from mmcsim.control.pll import PLL_OMEGA, PLL_PAR_SIZE, PLL_STATE_SIZE, PLL_THETA, pll_step
from mmcsim.control.resonant import RES_PAR_SIZE, RES_STATE_SIZE, pir_step
from mmcsim.control.sequence import (
    SEQ_OUT_SIZE,
    SEQ_PAR_SIZE,
    SEQ_STATE_SIZE,
    seq_phasors_cs,
    seq_step,
)
from mmcsim.faults.schedule import frt_current_at
from mmcsim.records import Record, Var
from mmcsim.refcalc.conditioning import grid_current_reference
from mmcsim.refcalc.vertical import _mag

_SQ2 = math.sqrt(2.0)
_INV_SQ3 = 1.0 / math.sqrt(3.0)
_S120 = math.sqrt(3.0) / 2.0

#: Sizes of the AC current regulator's arrays: PI + one resonant term (mmcsim.control.resonant).
PIR1_PAR_SIZE = PI_PAR_SIZE + 1 + RES_PAR_SIZE
PIR1_STATE_SIZE = PI_STATE_SIZE + RES_STATE_SIZE

SYNC_STATE = Record("synchronisation state", [
    block_array("u_g", SEQ_STATE_SIZE, "DSOGI sequence extraction of the grid voltage"),
    block_array("i_s", SEQ_STATE_SIZE, "DSOGI sequence extraction of the grid current"),
    block_array("u_diff", SEQ_STATE_SIZE,
                "DSOGI sequence extraction of the differential voltage reference"),
    block_array("pll", PLL_STATE_SIZE, "SRF-PLL [theta, x_pi, omega, eps]"),
    Var("out", "", "scratch: phasor output of a sequence extraction", (SEQ_OUT_SIZE,)),
], doc="state of the sequence decomposition and the PLL")

SYNC_PARAMS = Record("synchronisation parameters", [
    block_array("seq", SEQ_PAR_SIZE, "DSOGI sequence extraction (mmcsim.control.sequence)"),
    block_array("pll", PLL_PAR_SIZE, "SRF-PLL (mmcsim.control.pll)"),
], doc="constants of the sequence decomposition and the PLL")

AC_CURRENT_REF_PARAMS = Record("AC current reference parameters", [
    Var("P_ref", "W", "active power set-point"),
    Var("Q_ref", "var", "reactive power set-point (> 0 capacitive)"),
    Var("i_lim", "A", "grid current magnitude limit (RMS)"),
    Var("U_min", "V", "floor of |U_g+| in the current references"),
    Var("I_base", "A", "rated RMS current (scale of the FRT set-points)"),
], doc="constants of the grid current reference")

AC_CURRENT_STATE = Record("AC current control state", [
    block_array("alpha", PIR1_STATE_SIZE, "grid current regulator, alpha axis"),
    block_array("beta", PIR1_STATE_SIZE, "grid current regulator, beta axis"),
], doc="state of the grid current control")

AC_CURRENT_PARAMS = Record("AC current control parameters", [
    block_array("pir", PIR1_PAR_SIZE,
                "grid current PI + resonant at omega (mmcsim.control.resonant)"),
    Var("ff_zero", "1", "1 = feed the grid zero-sequence voltage forward into u_diff*"),
], doc="constants of the grid current control")


@njit(cache=True, _nrt=False)
def sequence_phasors(state, par, xa, xb, xc, cos_theta, sin_theta, out):
    """Sequence phasors (+, -, 0) of one three-phase signal, referred to the angle theta.

    Parameters
    ----------
    state : ndarray
        State of the DSOGI extraction (:mod:`mmcsim.control.sequence`), advanced in place.
    par : ndarray
        Its parameters.
    xa, xb, xc : float
        Phase samples.
    cos_theta, sin_theta : float
        Cosine and sine of the reference angle.
    out : ndarray
        Scratch of ``SEQ_OUT_SIZE`` elements.

    Returns
    -------
    tuple of complex
        ``X+``, ``X-``, ``X0`` (RMS).
    """
    seq_step(state, par, xa, xb, xc)
    seq_phasors_cs(state, cos_theta, sin_theta, out)
    return complex(out[0], out[1]), complex(out[2], out[3]), complex(out[4], out[5])


@njit(cache=True, inline="always", _nrt=False)
def synchronisation(st, par, u_g, i_s, sig):
    """Sequence decomposition of ``u_g`` and ``i_s`` and the PLL on ``U_g+``.

    The phasors are referred to the PLL angle of this sample; the PLL then advances to the
    next one.

    Parameters
    ----------
    st : record
        :data:`SYNC_STATE`, advanced in place.
    par : record
        :data:`SYNC_PARAMS`.
    u_g, i_s : ndarray, shape (3,)
        Measured grid voltage and grid current.
    sig : record
        Recorded signals (:data:`mmcsim.control.signals.CONTROLLER_SIGNALS`): writes the PLL
        angle and frequency and the sequence phasors of ``u_g`` and ``i_s``.

    Returns
    -------
    tuple
        ``e^{j theta}``, ``omega`` (rad/s), ``U_g+``, ``U_g-``, ``I_s+``, ``I_s-``.
    """
    theta = st.pll[PLL_THETA]
    omega = st.pll[PLL_OMEGA]
    # e^{j theta} once for the three sequence extractions and the references
    ej = complex(math.cos(theta), math.sin(theta))
    Ug_p, Ug_n, Ug_0 = sequence_phasors(st.u_g, par.seq, u_g[0], u_g[1], u_g[2], ej.real,
                                        ej.imag, st.out)
    pll_step(st.pll, par.pll, Ug_p.real, Ug_p.imag)
    Is_p, Is_n, _ = sequence_phasors(st.i_s, par.seq, i_s[0], i_s[1], i_s[2], ej.real,
                                     ej.imag, st.out)
    sig.theta = theta
    sig.omega_pll = omega
    sig.U_g_pos_re, sig.U_g_pos_im = Ug_p.real, Ug_p.imag
    sig.U_g_neg_re, sig.U_g_neg_im = Ug_n.real, Ug_n.imag
    sig.U_g_zero_re, sig.U_g_zero_im = Ug_0.real, Ug_0.imag
    sig.I_s_pos_re, sig.I_s_pos_im = Is_p.real, Is_p.imag
    sig.I_s_neg_re, sig.I_s_neg_im = Is_n.real, Is_n.imag
    return ej, omega, Ug_p, Ug_n, Is_p, Is_n


@njit(cache=True, inline="always", _nrt=False)
def differential_sequences(st, par, u_diff, ej, sig):
    """Sequence decomposition of the differential voltage reference ``u_diff*``.

    Parameters
    ----------
    st : record
        :data:`SYNC_STATE`, advanced in place.
    par : record
        :data:`SYNC_PARAMS`.
    u_diff : ndarray, shape (3,)
        ``u_diff*`` of this sample.
    ej : complex
        ``e^{j theta}`` of this sample's PLL angle.
    sig : record
        Recorded signals: writes ``U_diff+`` and ``U_diff-``.

    Returns
    -------
    tuple of complex
        ``U_diff+``, ``U_diff-``, ``U_diff0``.
    """
    Ud_p, Ud_n, Ud_0 = sequence_phasors(st.u_diff, par.seq, u_diff[0], u_diff[1], u_diff[2],
                                        ej.real, ej.imag, st.out)
    sig.U_diff_pos_re, sig.U_diff_pos_im = Ud_p.real, Ud_p.imag
    sig.U_diff_neg_re, sig.U_diff_neg_im = Ud_n.real, Ud_n.imag
    return Ud_p, Ud_n, Ud_0


@njit(cache=True, inline="always", _nrt=False)
def ac_current_reference(par, frt, t, Ug_p, sig):
    """Positive-sequence grid current reference ``I_s+*`` in the PLL frame.

    From ``P*``, ``Q*`` and ``|U_g+|``
    (:func:`mmcsim.refcalc.conditioning.grid_current_reference`), or the fault-ride-through
    set-point at ``t`` where the table defines one.

    Parameters
    ----------
    par : record
        :data:`AC_CURRENT_REF_PARAMS`.
    frt : ndarray, shape (n, 3)
        Fault-ride-through current table (``[t_from, Re I_s+, Im I_s+]`` in s and pu).
    t : float
        Time of this sample in s.
    Ug_p : complex
        ``U_g+``.
    sig : record
        Recorded signals: writes ``I_s+*``.

    Returns
    -------
    complex
        ``I_s+*`` (RMS).
    """
    I_s_ref = grid_current_reference(par.P_ref, par.Q_ref, _mag(Ug_p), par.U_min, par.i_lim,
                                     3.0, frt_current_at(frt, t) * par.I_base)
    sig.I_s_ref_re, sig.I_s_ref_im = I_s_ref.real, I_s_ref.imag
    return I_s_ref


@njit(cache=True, inline="always", _nrt=False)
def ac_current_control(st, par, u_g, i_s, I_s_ref, ej, u_diff):
    """Grid current control in the stationary frame; output ``u_diff*``.

    PI + resonant at ``omega`` on the alpha and beta errors of the positive-sequence
    reference, plus the measured grid voltage fed forward (without its zero sequence unless
    ``ff_zero``).

    Parameters
    ----------
    st : record
        :data:`AC_CURRENT_STATE`, advanced in place.
    par : record
        :data:`AC_CURRENT_PARAMS`.
    u_g, i_s : ndarray, shape (3,)
        Measured grid voltage and grid current.
    I_s_ref : complex
        ``I_s+*`` (RMS, PLL frame).
    ej : complex
        ``e^{j theta}`` of this sample's PLL angle.
    u_diff : ndarray, shape (3,)
        Written: ``u_diff*`` of the three phases.
    """
    iab_ref = _SQ2 * I_s_ref * ej  # alpha + j beta of the positive-sequence reference
    isa, isb, isc = i_s[0], i_s[1], i_s[2]
    i_al = (2.0 * isa - isb - isc) / 3.0
    i_be = (isb - isc) * _INV_SQ3
    v_al = pir_step(st.alpha, par.pir, iab_ref.real - i_al)
    v_be = pir_step(st.beta, par.pir, iab_ref.imag - i_be)
    ua, ub, uc = u_g[0], u_g[1], u_g[2]
    u0g = (ua + ub + uc) / 3.0
    u_diff[0] = ua - (1.0 - par.ff_zero) * u0g + v_al
    u_diff[1] = ub - (1.0 - par.ff_zero) * u0g - 0.5 * v_al + _S120 * v_be
    u_diff[2] = uc - (1.0 - par.ff_zero) * u0g - 0.5 * v_al - _S120 * v_be
