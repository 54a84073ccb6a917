r"""The arm side of the paper's Fig. 2: additive current control, arm references, protection.

Each block is a compiled function inlined into
:func:`mmcsim.control.controller.controller_step`, with records of its own:

- :func:`additive_current_control`: ``i_sum^k* = I_sum^kDC* + sqrt(2) Re{(I_sum+* e^{j
  alpha_k} + I_sum-* e^{-j alpha_k}) e^{j theta}}`` tracked by PI + resonant at ``omega`` and
  ``2 omega`` per phase (tracks DC and the fundamental, rejects the double-frequency
  circulating current), plus the feed-forward ``R_a I_sum^kDC*``; output ``u_sum* = u_dc -
  2 v_c*`` (:data:`ADDITIVE_STATE`, :data:`ADDITIVE_PARAMS`);
- :func:`arm_voltage_references`: ``u_u* = -u_diff* + u_sum*/2 - U_diff^0DC``,
  ``u_l* = u_diff* + u_sum*/2 + U_diff^0DC``;
- :func:`protection`: submodule over-voltage, arm-average under-voltage, arm over-current and
  sustained over-modulation trip the converter (:data:`PROTECTION_STATE`,
  :data:`PROTECTION_PARAMS`; causes in :data:`mmcsim.control.signals.TRIP_CAUSES`).
"""

from __future__ import annotations

import math

from numba import njit

from mmcsim.control.blocks import block_array
from mmcsim.control.pi import PI_PAR_SIZE, PI_STATE_SIZE
from mmcsim.control.resonant import RES_PAR_SIZE, RES_STATE_SIZE, pir_step
from mmcsim.records import Record, Var
from mmcsim.refcalc.sequences import phase_phasor

_SQ2 = math.sqrt(2.0)

#: Sizes of the additive current regulator's arrays: PI + two resonant terms.
PIR2_PAR_SIZE = PI_PAR_SIZE + 1 + 2 * RES_PAR_SIZE
PIR2_STATE_SIZE = PI_STATE_SIZE + 2 * RES_STATE_SIZE

ADDITIVE_STATE = Record("additive current control state", [
    block_array("pir", PIR2_STATE_SIZE, "additive current regulators, one per phase", rows=3),
    Var("u_sum", "V", "scratch: u_sum* of this sample", (3,)),
], doc="state of the additive current control")

ADDITIVE_PARAMS = Record("additive current control parameters", [
    block_array("pir", PIR2_PAR_SIZE, "additive current PI + resonant at omega, 2 omega "
                "(mmcsim.control.resonant)"),
    Var("R_a", "ohm", "arm resistance incl. the inserted on-state resistances"),
], doc="constants of the additive current control")

PROTECTION_STATE = Record("protection state", [
    Var("om_timer", "s", "over-modulation leaky timer"),
], doc="state of the protection")

PROTECTION_PARAMS = Record("protection parameters", [
    Var("v_sm_max", "V", "submodule over-voltage trip level"),
    Var("v_arm_min", "V", "arm-average capacitor under-voltage trip level"),
    Var("i_arm_max", "A", "arm over-current trip level"),
    Var("om_margin", "1", "over-modulation margin (fraction of v_Csum)"),
    Var("om_time", "s", "over-modulation trip time"),
    Var("N", "", "submodules per arm", dtype="i8"),
    Var("on", "", "1 = protection trips enabled", dtype="i8"),
], doc="constants of the protection")


@njit(cache=True, inline="always", _nrt=False)
def additive_current_control(st, par, i_arm, u_dc, I_dc, Isum_p, Isum_n, ej, i_sum_ref):
    """Additive (circulating) current control of the three legs; output ``u_sum*``.

    Parameters
    ----------
    st : record
        :data:`ADDITIVE_STATE`, advanced in place; ``u_sum*`` is written to ``st.u_sum``.
    par : record
        :data:`ADDITIVE_PARAMS`.
    i_arm : ndarray, shape (6,)
        Measured arm currents (upper a, b, c, lower a, b, c).
    u_dc : float
        Measured DC voltage in V.
    I_dc : ndarray, shape (3,)
        ``I_sum^kDC*``.
    Isum_p, Isum_n : complex
        ``I_sum+*``, ``I_sum-*`` (RMS, PLL frame).
    ej : complex
        ``e^{j theta}`` of this sample's PLL angle.
    i_sum_ref : ndarray, shape (3,)
        Written: ``i_sum^k*`` (a recorded signal).
    """
    for k in range(3):
        iac = _SQ2 * (phase_phasor(Isum_p, Isum_n, k) * ej).real
        i_sum_ref[k] = I_dc[k] + iac
        isum = 0.5 * (i_arm[k] + i_arm[3 + k])
        vc = pir_step(st.pir[k], par.pir, i_sum_ref[k] - isum) + par.R_a * I_dc[k]
        st.u_sum[k] = u_dc - 2.0 * vc


@njit(cache=True, inline="always", _nrt=False)
def arm_voltage_references(u_diff, u_sum, U0, u_ref):
    """The six arm voltage references from ``u_diff*``, ``u_sum*`` and U_diff^0DC.

    Parameters
    ----------
    u_diff, u_sum : ndarray, shape (3,)
        ``u_diff*`` and ``u_sum*`` of the three phases.
    U0 : float
        U_diff^0DC in V.
    u_ref : ndarray, shape (6,)
        Written: ``u_u*`` of phases a, b, c, then ``u_l*``.
    """
    for k in range(3):
        u_ref[k] = -u_diff[k] + 0.5 * u_sum[k] - U0
        u_ref[3 + k] = u_diff[k] + 0.5 * u_sum[k] + U0


@njit(cache=True, inline="always", _nrt=False)
def protection(st, par, T_s, meas, out):
    """The trips: submodule over-voltage, arm under-voltage, arm over-current, over-modulation.

    An arm reference beyond ``(1 + om_margin) v_Csum`` or below ``-om_margin v_Csum`` counts
    as over-modulated; a leaky timer counts up while any arm is, down at half rate otherwise,
    and trips beyond ``om_time``.

    Parameters
    ----------
    st : record
        :data:`PROTECTION_STATE`, advanced in place.
    par : record
        :data:`PROTECTION_PARAMS` (``on`` = 0: the timer runs, nothing trips).
    T_s : float
        Sampling period in s.
    meas : record
        Measurements (:data:`mmcsim.plant.signals.MEASUREMENTS`).
    out : record
        Controller output (:data:`mmcsim.control.signals.CONTROL_OUTPUT`): reads the arm
        references, writes ``trip``, ``cause`` and the recorded timer.
    """
    trip = 0.0
    cause = 0.0
    om = False
    for j in range(6):
        vs = meas.v_sum[j]
        if out.u_ref[j] > (1.0 + par.om_margin) * vs or out.u_ref[j] < -par.om_margin * vs:
            om = True
    tmr = st.om_timer
    if om:
        tmr += T_s
    else:
        tmr = max(0.0, tmr - 0.5 * T_s)
    st.om_timer = tmr
    if par.on != 0:
        for j in range(6):
            if meas.v_max[j] > par.v_sm_max:
                trip = 1.0
                cause = 1.0
                break
            if meas.v_sum[j] / par.N < par.v_arm_min:
                trip = 1.0
                cause = 2.0
                break
            if abs(meas.i_arm[j]) > par.i_arm_max:
                trip = 1.0
                cause = 3.0
                break
        if trip == 0.0 and tmr > par.om_time:
            trip = 1.0
            cause = 4.0
    out.trip = trip
    out.cause = cause
    out.sig.om_timer = tmr
