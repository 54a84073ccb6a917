r"""The physical balance bound of a sag, from a scenario or from (sag, params, control config).

:func:`physical_bound` is the plain function ``(sag or scenario, params, control config) ->``
:class:`~mmcsim.refcalc.balance_bound.BalanceBound` (feasible flag, status, margins). It builds
the inputs of :func:`mmcsim.refcalc.balance_bound.balance_bound` the way the simulated
controller sees the fault:

- the grid voltage sequences of the sag, rotated into the PLL frame (:math:`U_g^+` real);
- the grid current the controller injects (:func:`mmcsim.refcalc.conditioning.
  grid_current_reference`: the prescribed fault-ride-through current, else the P/Q references
  over :math:`\max(|U_g^+|, U_{min})`, limited to ``i_lim``), :math:`I_s^- = 0`;
- :math:`U_{diff} = U_g + Z_{eq} I_s` (steady state of the grid-current loop);
- the limits of the controller's AC additive current limiter, taken from the controller's own
  parameter record (:func:`mmcsim.control.controller.controller_params`, ``lim_par``).

With ``neutral = "earthed"`` the zero-sequence differential voltages are not free (they drive
zero-sequence current through the neutral): U_z and U_diff^0DC are left out, and a grid
zero-sequence voltage (which would drive such a current) is refused.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from mmcsim.control.controller import ControlConfig, controller_params
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.refcalc.balance_bound import BalanceBound, balance_bound
from mmcsim.refcalc.balance_model import DOF_ALL, DOF_METHODS, DOF_NONE
from mmcsim.refcalc.conditioning import U_MIN_PU, grid_current_reference

#: Named degree-of-freedom sets: the physical bound, those of Methods 0-5, DC currents only.
DOF_SETS = {"all": DOF_ALL, "methods": DOF_METHODS, "none": DOF_NONE}


def _dof(dof) -> tuple:
    if isinstance(dof, str):
        if dof not in DOF_SETS:
            raise ValueError(f"parameter 'dof' = {dof!r} is not allowed: must be one of "
                             f"{sorted(DOF_SETS)} or a tuple of degree-of-freedom names")
        return DOF_SETS[dof]
    return tuple(dof)


def bound_inputs(u_pos: complex, u_neg: complex, u_zero: complex, i_frt: complex | None,
                 params: MMCParams, control: ControlConfig, op: OperatingPoint) -> dict:
    """Inputs of :func:`~mmcsim.refcalc.balance_bound.balance_bound` for a sag (SI, PLL frame).

    Parameters
    ----------
    u_pos, u_neg, u_zero : complex
        Grid voltage sequence phasors during the fault (pu of the rated phase voltage).
    i_frt : complex or None
        Prescribed fault-ride-through current I_s+ (pu, PLL frame); None: P/Q references.
    params, control, op
        Plant parameters, controller configuration, operating point.

    Returns
    -------
    dict
        ``Ud_p, Ud_n, Is_p, Is_n`` (complex, SI), ``par`` (the limiter's parameters),
        ``earthed`` (bool), ``u_pos``, ``u_neg`` (pu, PLL frame), ``i_s`` (pu).
    """
    up, un, u0 = complex(u_pos), complex(u_neg), complex(u_zero)
    rot = cmath.exp(-1j * cmath.phase(up)) if abs(up) > 0 else 1.0
    up, un = up * rot, un * rot
    frt = complex(math.nan, math.nan) if i_frt is None else complex(i_frt)
    i_s = complex(grid_current_reference(float(op.P), float(op.Q), abs(up), U_MIN_PU,
                                         float(control.i_lim), 1.0, frt))
    earthed = params.neutral == "earthed"
    if earthed and abs(u0) > 1e-9:
        raise ValueError(f"parameter 'fault.u_zero' = {u_zero!r} is not allowed for the bound "
                         "with neutral = 'earthed': the zero-sequence grid voltage drives a "
                         "zero-sequence current the model does not have (isolated neutral only)")
    Ub, Ib = params.U_base, params.I_base
    Is_p = i_s * Ib
    par = np.array(controller_params(params, op, control)[0]["lim_par"], dtype=float)
    return {"Ud_p": up * Ub + params.Z_eq * Is_p, "Ud_n": un * Ub, "Is_p": Is_p, "Is_n": 0j,
            "par": par, "earthed": earthed, "u_pos": up, "u_neg": un, "i_s": i_s}


def sag_sequences(sag) -> tuple[complex, complex, complex, complex | None]:
    """``(U+, U-, U0, I_s+ prescribed or None)`` of a fault library sag object.

    Parameters
    ----------
    sag : object
        With ``sequence_pu()`` and ``frt_current_pu()`` (:mod:`mmcsim.faults.sags`).

    Returns
    -------
    tuple
    """
    up, un, u0 = sag.sequence_pu()
    return complex(up), complex(un), complex(u0), sag.frt_current_pu()


def physical_bound(sag, params: MMCParams | None = None, control: ControlConfig | None = None,
                   op: OperatingPoint | None = None, dof="all", **kw) -> BalanceBound:
    """The balance bound of a sag: can the six arm energies be held balanced, with what margin.

    Parameters
    ----------
    sag : Scenario, sag object or tuple
        A :class:`~mmcsim.studies.scenario.Scenario` (its params, op and control are used
        unless given), a fault library sag (``sequence_pu()``, ``frt_current_pu()``), or a
        tuple ``(u_pos, u_neg)`` / ``(u_pos, u_neg, i_frt)`` of sequence phasors in pu.
    params, control, op : optional
        Plant parameters, controller configuration and operating point (defaults: the
        scenario's, else Table II, the default controller and the rated point).
    dof : str or tuple
        ``"all"`` (every degree of freedom: the physical bound), ``"methods"`` (those Methods
        0-5 use: I+-, I_dc^k, U_diff^0DC) or ``"none"`` (DC currents only), or a tuple.
    **kw
        Passed to :func:`~mmcsim.refcalc.balance_bound.balance_bound` (``margins``,
        ``outer_budget``, ``refine``, ...).

    Returns
    -------
    BalanceBound
        Its ``info["inputs"]`` holds the PLL-frame sequences and the grid current (pu).
    """
    if hasattr(sag, "fault") and hasattr(sag, "control"):
        params = sag.params if params is None else params
        control = sag.control if control is None else control
        op = sag.op if op is None else op
        s = sag.fault.sag()
        seq = sag_sequences(s) if s is not None else (1 + 0j, 0j, 0j, None)
    elif hasattr(sag, "sequence_pu"):
        seq = sag_sequences(sag)
    else:
        t = tuple(sag)
        seq = (complex(t[0]), complex(t[1]), 0j, complex(t[2]) if len(t) > 2 and t[2]
               is not None else None)
    params = MMCParams() if params is None else params
    control = ControlConfig() if control is None else control
    op = OperatingPoint() if op is None else op
    inp = bound_inputs(*seq, params, control, op)
    dofs = _dof(dof)
    if inp["earthed"]:
        dofs = tuple(d for d in dofs if d not in ("Uz", "U0"))
    res = balance_bound(inp["Ud_p"], inp["Ud_n"], inp["Is_p"], inp["Is_n"], inp["par"],
                        dof=dofs, **kw)
    res.info["inputs"] = {"u_pos": [inp["u_pos"].real, inp["u_pos"].imag],
                          "u_neg": [inp["u_neg"].real, inp["u_neg"].imag],
                          "i_s": [inp["i_s"].real, inp["i_s"].imag]}
    return res


def canonical_sequence(u_pos: complex, u_neg: complex) -> tuple[float, float, float]:
    """``(|U+|, |U-|, angle of U- to U+ in [0, 120) deg)``: the bound's symmetry class.

    Relabelling the phases (a, b, c) -> (b, c, a) turns a sag into the one with U- rotated by
    -120 deg relative to U+ (and the time origin shifted); with I_s- = 0 and I_s+ in the PLL
    frame the grid current is unchanged and the limits are the same for every phase, so the
    bound is the same. ``|U-| = 0`` gives angle 0.

    Parameters
    ----------
    u_pos, u_neg : complex
        Sequence phasors (any common frame).

    Returns
    -------
    tuple of float
    """
    up, un = complex(u_pos), complex(u_neg)
    if abs(un) <= 1e-12 * max(abs(up), 1.0):
        return abs(up), 0.0, 0.0
    ang = math.degrees(cmath.phase(un / up)) % 120.0 if abs(up) > 0 else 0.0
    if ang > 120.0 - 1e-9:
        ang = 0.0
    return abs(up), abs(un), ang
