"""The controller as the engine sees it: one bundle and one step call.

The engine calls :func:`control_step` every ``T_s`` with the measurement record and receives a
:data:`~mmcsim.control.signals.CONTROL_OUTPUT` record. Which controller runs is data
(:attr:`Controller.kind`), not a compiled-in choice, so the engine compiles once for both:

- ``PAPER``: the paper's controller (:mod:`mmcsim.control.controller`);
- ``OPENLOOP``: the phasor steady-state references (:mod:`mmcsim.control.openloop`), for plant
  tests and benchmarks.

A numba function taking another compiled *dispatcher* as an argument cannot be cached on disk;
a branch on the kind keeps the whole loop cacheable. The reference method is different: the
controller holds the address of its compiled kernel, of one fixed signature
(:class:`mmcsim.methods.compiled.MethodPointer`), so the loop is compiled and cached once and
calls any method, built-in or the user's, through that address.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from mmcsim.control.controller import (
    CONTROLLER_PARAMS,
    CONTROLLER_STATE,
    ControlConfig,
    controller_initial_state,
    controller_params,
    controller_step,
    frt_table_array,
)
from mmcsim.control.design import design_energy_pi
from mmcsim.control.openloop import openloop_step
from mmcsim.methods import (
    METHOD_INPUT,
    METHOD_OUTPUT,
    MethodContext,
    MethodError,
    ReferenceMethod,
    call_method,
    method_pointer,
    resolve_method,
)
from mmcsim.methods.compiled import IDLE
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import SteadyState
from mmcsim.refcalc.udiff0 import udiff0_bound

OPENLOOP = 0
PAPER = 1


class Controller(NamedTuple):
    """A controller for the engine.

    Attributes
    ----------
    kind : int
        :data:`PAPER` or :data:`OPENLOOP`.
    st : ndarray
        One-element :data:`~mmcsim.control.controller.CONTROLLER_STATE` record (modified by the
        run; zeros for the open loop).
    par : ndarray
        One-element :data:`~mmcsim.control.controller.CONTROLLER_PARAMS` record.
    frt : ndarray, shape (n, 3)
        Fault-ride-through current table.
    ol : ndarray
        Open-loop parameters (:func:`mmcsim.control.openloop.openloop_params`).
    method : int
        Address of the reference method's compiled kernel
        (:attr:`mmcsim.methods.compiled.MethodPointer.address`).
    m_in, m_out : ndarray
        One-element :data:`~mmcsim.methods.METHOD_INPUT` and
        :data:`~mmcsim.methods.METHOD_OUTPUT` records of the method.
    m_par, m_state : ndarray
        The method's constants and persistent state.
    """

    kind: int
    st: np.ndarray
    par: np.ndarray
    frt: np.ndarray
    ol: np.ndarray
    method: int
    m_in: np.ndarray
    m_par: np.ndarray
    m_state: np.ndarray
    m_out: np.ndarray


def paper_controller(params: MMCParams, op: OperatingPoint, cc: ControlConfig,
                     ss: SteadyState, frt_table: np.ndarray | None = None,
                     delay_samples: int = 1) -> Controller:
    """The paper's controller started in the steady state ``ss``.

    Parameters
    ----------
    params : MMCParams
        Plant parameters.
    op : OperatingPoint
        Set-points.
    cc : ControlConfig
        Controller settings.
    ss : SteadyState
        Steady state of the operating point (presets the controller's states).
    frt_table : ndarray of shape (n, 3), optional
        Fault-ride-through current set-points (``GridSchedule.frt_table()``).
    delay_samples : int
        Computation delay of the engine in samples.

    Returns
    -------
    Controller

    Raises
    ------
    MethodError
        If the reference method does not compile for the interface, its ``params`` are not
        a finite 1-D array, it sets U_z with an earthed neutral, or its probe call at the
        rated point writes outside its arrays or returns a non-finite output.
    """
    par = controller_params(params, op, cc, delay_samples)
    st = controller_initial_state(params, par, ss, cc)
    m = resolve_method(cc.method)
    m_par = method_params(m, params, op, cc)
    ptr = method_pointer(m, m_par)
    probe_method(m, m_par, rated_input(params, cc, ss))
    return Controller(PAPER, st, par, frt_table_array(frt_table), np.zeros(7), ptr.address,
                      METHOD_INPUT.zeros(), m_par, np.zeros(m.state_size),
                      METHOD_OUTPUT.zeros())


def method_params(m: ReferenceMethod, params: MMCParams, op: OperatingPoint,
                  cc: ControlConfig) -> np.ndarray:
    """A method's constants for a run (its ``params`` function, checked).

    Parameters
    ----------
    m : ReferenceMethod
        The method.
    params : MMCParams
        Plant parameters.
    op : OperatingPoint
        Set-points.
    cc : ControlConfig
        Controller settings.

    Returns
    -------
    ndarray
        C-contiguous 1-D float64 array.

    Raises
    ------
    MethodError
        If the method sets U_z with an earthed neutral, or its ``params`` fails or does not
        give a finite 1-D array.
    """
    if "U_z" in m.sets and params.neutral != "isolated":
        raise MethodError(
            f"reference method {m.name!r} sets a zero-sequence differential voltage U_z, which "
            f"needs an isolated AC neutral (params.neutral = {params.neutral!r}: with an "
            "earthed neutral U_z would drive a zero-sequence grid current)")
    ctx = MethodContext(params, op, cc, design_energy_pi(cc.f_E_vertical)[0],
                        cc.T_s * cc.refcalc_every)
    try:
        raw = m.params(ctx)
        par = np.ascontiguousarray(raw, dtype=np.float64)
    except Exception as exc:  # noqa: BLE001 - a failing params function is the method's
        raise MethodError(f"reference method {m.name!r}: its params function failed: "
                          f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}") from None
    if par.ndim != 1 or not np.all(np.isfinite(par)):
        raise MethodError(f"reference method {m.name!r}: its params function must return a "
                          f"finite 1-D array, got shape {par.shape}")
    return par


def rated_input(params: MMCParams, cc: ControlConfig, ss: SteadyState) -> np.ndarray:
    """The method input of the steady state ``ss``, as the controller would write it.

    The phasors are referred to the grid voltage (the PLL frame when locked); the vertical
    power request is 1 % of the rated power out of phase a into phases b and c, so that the
    probe exercises the method's solution; the limits are those of the fixed limiter.

    Parameters
    ----------
    params : MMCParams
        Plant parameters.
    cc : ControlConfig
        Controller settings.
    ss : SteadyState
        The steady state of the run's operating point.

    Returns
    -------
    ndarray
        One-element :data:`~mmcsim.methods.METHOD_INPUT` record.
    """
    rot = np.exp(-1j * np.angle(ss.U_g))
    rec = METHOD_INPUT.zeros()
    r = rec[0]
    r["Ug_p"] = ss.U_g * rot
    r["Ud_p"] = ss.U_diff * rot
    r["Is_p"] = ss.I_s * rot
    r["Z_arm"] = params.Z_arm
    r["P_ul"] = np.array([0.01, -0.005, -0.005]) * params.S_n
    r["I_dc"] = ss.I_dc
    r["I_max"] = cc.I_sum_max * params.I_base
    r["U0_max"] = udiff0_bound(params.U_dc, complex(r["Ud_p"]), 0j,
                               cc.U0_margin * params.U_dc / 2.0, params.U_dc)
    r["v_sum"] = ss.vsum0
    r["U_dc"] = params.U_dc
    r["omega"] = params.omega
    r["T"] = cc.T_s * cc.refcalc_every
    return rec


def probe_method(m: ReferenceMethod, m_par: np.ndarray, inp: np.ndarray) -> None:
    """Call a method twice at a point before a run (:func:`mmcsim.methods.call_method`).

    Parameters
    ----------
    m : ReferenceMethod
        The method.
    m_par : ndarray
        Its constants.
    inp : ndarray
        One-element :data:`~mmcsim.methods.METHOD_INPUT` record (:func:`rated_input`).

    Raises
    ------
    MethodError
        If a call writes outside the method's arrays or returns a non-finite output.
    """
    state = np.zeros(m.state_size)
    out = call_method(m, inp, m_par, state)
    nxt = inp.copy()
    nxt[0]["Isum_p_prev"] = out[0]["Isum_p"]
    nxt[0]["Isum_n_prev"] = out[0]["Isum_n"]
    call_method(m, nxt, m_par, state)


def openloop_controller(cpar: np.ndarray) -> Controller:
    """The open-loop reference generator as a :class:`Controller`.

    Parameters
    ----------
    cpar : ndarray
        Parameters from :func:`mmcsim.control.openloop.openloop_params`.

    Returns
    -------
    Controller
    """
    return Controller(OPENLOOP, CONTROLLER_STATE.zeros(), CONTROLLER_PARAMS.zeros(),
                      frt_table_array(None), np.ascontiguousarray(cpar, dtype=np.float64),
                      method_pointer(IDLE).address, METHOD_INPUT.zeros(), np.zeros(0), np.zeros(0),
                      METHOD_OUTPUT.zeros())


@njit(cache=True, inline="always", _nrt=False)
def control_step(c, meas, t, out):
    """One controller sample: write ``out`` from ``meas`` at time ``t``.

    Parameters
    ----------
    c : Controller
        The controller (its state is advanced in place).
    meas : record
        :data:`~mmcsim.plant.signals.MEASUREMENTS`.
    t : float
        Time in s.
    out : record
        :data:`~mmcsim.control.signals.CONTROL_OUTPUT`.
    """
    if c.kind == OPENLOOP:
        openloop_step(c.ol, meas, t, out)
    else:
        controller_step(c.st[0], c.par[0], c.frt, meas, t, out, c.method, c.m_in[0], c.m_par,
                        c.m_state, c.m_out[0])
