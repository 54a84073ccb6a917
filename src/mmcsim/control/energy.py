r"""The energy side of the paper's Fig. 2: energy filters, the six energy loops, I_sum^kDC*.

Each block is a compiled function inlined into
:func:`mmcsim.control.controller.controller_step`, with records of its own:

- :func:`energy_filters`: the total, horizontal and vertical energies ``E_t``,
  ``E_{a->b}``, ``E_{a->c}``, ``E_{u->l}^k`` from the measured arm energies, each through the
  50 Hz + 100 Hz notch cascade (:data:`ENERGY_FILTER_STATE`);
- :func:`total_energy_control`, :func:`horizontal_energy_control` and
  :func:`vertical_energy_control`: the six PI regulators giving ``P_t*``, ``P_{a->b}*``,
  ``P_{a->c}*`` and ``P_{u->l}^k*`` (:data:`ENERGY_STATE`; the constants of the filters and
  the loops in :data:`ENERGY_PARAMS`);
- :func:`dc_additive_current_references`: ``I_sum^kDC* = (P_ac^k + P_t*/3 + dP^k) / U_dc``
  with the AC power of each leg from the sequence phasors and the zero-sum horizontal
  distribution ``dP``.
"""

from __future__ import annotations

from numba import njit

from mmcsim.control.blocks import block_array
from mmcsim.control.filters import notch_cascade_params, sos_state_size, sos_step
from mmcsim.control.pi import PI_PAR_SIZE, PI_STATE_SIZE, pi_step
from mmcsim.records import Record, Var
from mmcsim.refcalc.sequences import phase_phasor

_NOTCH = notch_cascade_params(100e-6)  # only its size matters here (2 sections)
#: Sizes of the notch cascade's arrays (mmcsim.control.filters).
NOTCH_PAR_SIZE = _NOTCH.shape[0]
NOTCH_STATE_SIZE = sos_state_size(_NOTCH)

ENERGY_FILTER_STATE = Record("energy filter state", [
    block_array("E_t", NOTCH_STATE_SIZE, "notch filters of E_t"),
    block_array("E_ab", NOTCH_STATE_SIZE, "notch filters of E_a->b"),
    block_array("E_ac", NOTCH_STATE_SIZE, "notch filters of E_a->c"),
    block_array("E_ul", NOTCH_STATE_SIZE, "notch filters of E_u->l^k", rows=3),
], doc="state of the energy filters")

ENERGY_STATE = Record("energy loop state", [
    block_array("E_t", PI_STATE_SIZE, "total energy PI integrator"),
    block_array("E_ab", PI_STATE_SIZE, "horizontal energy PI integrator a->b"),
    block_array("E_ac", PI_STATE_SIZE, "horizontal energy PI integrator a->c"),
    block_array("E_ul", PI_STATE_SIZE, "vertical energy PI integrators", rows=3),
], doc="state of the six energy regulators")

ENERGY_PARAMS = Record("energy control parameters", [
    block_array("notch", NOTCH_PAR_SIZE, "50 Hz + 100 Hz notch cascade (mmcsim.control.filters)"),
    Var("E_t_ref", "J", "total energy reference (6 E_arm,n)"),
    block_array("pi_t", PI_PAR_SIZE, "total energy PI (mmcsim.control.pi)"),
    block_array("pi_h", PI_PAR_SIZE, "horizontal energy PIs"),
    block_array("pi_ul", PI_PAR_SIZE, "vertical energy PIs"),
    Var("vertical_on", "", "1 = vertical energy loops on", dtype="i8"),
], doc="constants of the energy filters and the energy regulators")


@njit(cache=True, inline="always", _nrt=False)
def energy_filters(st, par, E_arm, sig):
    """Total, horizontal and vertical energies, each through the notch cascade.

    Parameters
    ----------
    st : record
        :data:`ENERGY_FILTER_STATE`, advanced in place.
    par : record
        :data:`ENERGY_PARAMS`.
    E_arm : ndarray, shape (6,)
        Measured arm energies (upper a, b, c, lower a, b, c).
    sig : record
        Recorded signals (:data:`mmcsim.control.signals.CONTROLLER_SIGNALS`): writes the
        filtered energies, ``E_{u->l}^k`` into ``sig.E_ul_f``.

    Returns
    -------
    tuple of float
        Filtered ``E_t``, ``E_{a->b}``, ``E_{a->c}``.
    """
    E = E_arm
    Et = E[0] + E[1] + E[2] + E[3] + E[4] + E[5]
    leg0 = E[0] + E[3]
    leg1 = E[1] + E[4]
    leg2 = E[2] + E[5]
    Et_f = sos_step(st.E_t, par.notch, Et)
    Eab_f = sos_step(st.E_ab, par.notch, leg0 - leg1)
    Eac_f = sos_step(st.E_ac, par.notch, leg0 - leg2)
    Eul_f = sig.E_ul_f
    for k in range(3):
        Eul_f[k] = sos_step(st.E_ul[k], par.notch, E[k] - E[3 + k])
    sig.E_t_f = Et_f
    sig.E_ab_f = Eab_f
    sig.E_ac_f = Eac_f
    return Et_f, Eab_f, Eac_f


@njit(cache=True, inline="always", _nrt=False)
def total_energy_control(st, par, E_t_f, sig):
    """Total energy loop: ``P_t*`` from ``E_t* - E_t``.

    Parameters
    ----------
    st : record
        :data:`ENERGY_STATE`, advanced in place.
    par : record
        :data:`ENERGY_PARAMS`.
    E_t_f : float
        Filtered total energy.
    sig : record
        Recorded signals: writes ``P_t*``.

    Returns
    -------
    float
        ``P_t*`` in W.
    """
    P_t = pi_step(st.E_t, par.pi_t, par.E_t_ref - E_t_f)
    sig.P_t_ref = P_t
    return P_t


@njit(cache=True, inline="always", _nrt=False)
def horizontal_energy_control(st, par, E_ab_f, E_ac_f, sig):
    """Horizontal energy loops: ``P_{a->b}*``, ``P_{a->c}*`` drive the leg differences to zero.

    Parameters
    ----------
    st : record
        :data:`ENERGY_STATE`, advanced in place.
    par : record
        :data:`ENERGY_PARAMS`.
    E_ab_f, E_ac_f : float
        Filtered ``E_{a->b}`` and ``E_{a->c}``.
    sig : record
        Recorded signals: writes ``P_{a->b}*`` and ``P_{a->c}*``.

    Returns
    -------
    tuple of float
        ``P_{a->b}*``, ``P_{a->c}*`` in W.
    """
    P_ab = pi_step(st.E_ab, par.pi_h, -E_ab_f)
    P_ac = pi_step(st.E_ac, par.pi_h, -E_ac_f)
    sig.P_ab_ref = P_ab
    sig.P_ac_ref = P_ac
    return P_ab, P_ac


@njit(cache=True, inline="always", _nrt=False)
def vertical_energy_control(st, par, E_ul_f, hold, P_ul):
    """Vertical energy loops: ``P_{u->l}^k*`` driving ``E_{u->l}^k`` to zero.

    While the AC additive current references are at their limit (``hold``, from the last
    reference update) the integrators hold (conditional integration).

    Parameters
    ----------
    st : record
        :data:`ENERGY_STATE`, advanced in place.
    par : record
        :data:`ENERGY_PARAMS` (``vertical_on`` = 0: the references stay zero).
    E_ul_f : ndarray, shape (3,)
        Filtered ``E_{u->l}^k``.
    hold : float
        1: hold the integrators, 0: integrate.
    P_ul : ndarray, shape (3,)
        Written: ``P_{u->l}^k*`` in W (a recorded signal).
    """
    P_ul[:] = 0.0
    if par.vertical_on != 0:
        frozen = hold > 0.5
        for k in range(3):
            if frozen:
                P_ul[k] = par.pi_ul[0] * (-E_ul_f[k]) + st.E_ul[k, 0]
            else:
                P_ul[k] = pi_step(st.E_ul[k], par.pi_ul, -E_ul_f[k])


@njit(cache=True, inline="always", _nrt=False)
def dc_additive_current_references(U_dc, Ud_p, Ud_n, Ud_0, Is_p, Is_n, P_t, P_ab, P_ac, P_ph,
                                   I_dc):
    """DC additive current references ``I_sum^kDC* = (P_ac^k + P_t*/3 + dP^k) / U_dc``.

    The average power leaving each leg through its AC terminal, ``<u_diff^k i_s^k> =
    Re(U_diff^k conj(I_s^k))``, comes from the extracted sequence phasors: a notch filter on
    the instantaneous product would settle in about 15 ms, during which a sag's power step
    lands in the capacitors (0.5 pu for 15 ms is a quarter of the stored energy). ``dP`` is
    the zero-sum distribution of ``P_{a->b}*`` and ``P_{a->c}*`` to the legs.

    Parameters
    ----------
    U_dc : float
        DC voltage in V.
    Ud_p, Ud_n, Ud_0 : complex
        ``U_diff+``, ``U_diff-``, ``U_diff0``.
    Is_p, Is_n : complex
        ``I_s+``, ``I_s-``.
    P_t, P_ab, P_ac : float
        ``P_t*``, ``P_{a->b}*``, ``P_{a->c}*`` in W.
    P_ph : ndarray, shape (3,)
        Written: ``P_ac^k`` of each leg in W (a recorded signal).
    I_dc : ndarray, shape (3,)
        Written: ``I_sum^kDC*`` in A (a recorded signal).
    """
    for k in range(3):
        Udk = phase_phasor(Ud_p, Ud_n, k) + Ud_0
        Isk = phase_phasor(Is_p, Is_n, k)
        P_ph[k] = (Udk * Isk.conjugate()).real
    dP0 = (P_ab + P_ac) / 3.0
    dP1 = (-2.0 * P_ab + P_ac) / 3.0
    dP2 = (P_ab - 2.0 * P_ac) / 3.0
    I_dc[0] = (P_ph[0] + P_t / 3.0 + dP0) / U_dc
    I_dc[1] = (P_ph[1] + P_t / 3.0 + dP1) / U_dc
    I_dc[2] = (P_ph[2] + P_t / 3.0 + dP2) / U_dc
