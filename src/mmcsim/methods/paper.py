r"""The paper's Methods 0-4 as reference methods (one kernel, the method index a parameter).

Each method solves the vertical power identity with its own voltage model
(:mod:`mmcsim.refcalc.vertical`, ``docs/theory.md`` §3) inside the per-phase limits of the AC
additive current limiter: ``inp.I_max``, with the rule of ``control.limit_rule``
(:mod:`mmcsim.refcalc.limiter`). With ``control.limiter = "fixed"`` and the ``"scale"`` rule
the library kernel :func:`~mmcsim.refcalc.vertical.ac_additive_reference` runs (one limit for
every phase, the whole solution scaled).

Methods 1-4 leave the vertical power they do not deliver to the controller's U_diff^0DC loop;
Method 0 sets U_diff^0DC to zero (it does not use it). The per-phase undelivered power
``out.P_und`` is filled when the run reads it (``control.U0_mode = "residual"``) and left at
zero otherwise.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mmcsim.methods.interface import ReferenceMethod, state_matrix
from mmcsim.refcalc.conditioning import rcond_of
from mmcsim.refcalc.limiter import REF_OUT_SIZE, RULES, damping_lambda, limited_reference_core
from mmcsim.refcalc.vertical import (
    METHOD_NAMES,
    RCOND,
    _reference_core,
    undelivered_power,
)

#: ``par`` layout: method (0-4), limiter mode (0: fixed limit with the library's scaling,
#: 1: per-phase limits with a rule, the headroom limiter; 2: fixed limit with another rule),
#: rule code (:data:`mmcsim.refcalc.limiter.RULES`), damping lambda (W/A), rank tolerance,
#: 1 if the run reads the per-phase undelivered power (``control.U0_mode = "residual"``).
PAR_METHOD, PAR_MODE, PAR_RULE, PAR_LAMBDA, PAR_RCOND, PAR_UND = range(6)
PAR_SIZE = 6
#: ``state`` layout (scratch only, nothing is carried between updates): the matrix (3x4), the
#: QR factors (4x4), the Householder vectors (3x4), eight vectors of four, the kernel output.
_M, _A, _V, _W, _RO = 0, 12, 28, 40, 72
STATE_SIZE = _RO + REF_OUT_SIZE


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _scratch(state):
    """The views of the scratch: matrix, QR factors, Householder vectors, vectors, output."""
    return (state_matrix(state, _M, 3, 4), state_matrix(state, _A, 4, 4),
            state_matrix(state, _V, 3, 4), state_matrix(state, _W, 8, 4),
            state[_RO:STATE_SIZE])


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _write_outputs(method, inp, par, ro, out):
    """The method outputs from the kernel output ``ro`` (shared by both paths)."""
    Isum_p = complex(ro[0], ro[1])
    Isum_n = complex(ro[2], ro[3])
    out.Isum_p = Isum_p
    out.Isum_n = Isum_n
    out.U0 = 0.0  # read only for Method 0, which does not use U_diff^0DC
    if par[PAR_UND] != 0.0:
        # the identity once more for the currents found (300 instructions): only when the
        # U_diff^0DC loop runs on what the AC currents leave undelivered
        undelivered_power(method, inp.Ug_p, inp.Ug_n, inp.Ud_p, inp.Ud_n, inp.Is_p, inp.Is_n,
                          inp.Z_arm, Isum_p, Isum_n, inp.P_ul, inp.I_dc, inp.U0, out.P_und)
    out.limited = ro[4]
    out.hold = ro[4]
    out.sigma_min = ro[5]
    out.undelivered = ro[6]
    out.singular = ro[7]
    out.scale = ro[8]
    out.delivered = ro[9]


@njit(cache=True, error_model="numpy", _nrt=False)
def paper_limited_kernel(inp, par, state, out):
    """Methods 0-4 inside per-phase limits with a rule (limiter modes 1 and 2).

    Parameters
    ----------
    inp : record
        :data:`~mmcsim.methods.interface.METHOD_INPUT`.
    par : ndarray
        ``[method, limiter mode, rule, lambda, rcond, P_und wanted]`` (:func:`paper_params`).
    state : ndarray
        Scratch of :data:`STATE_SIZE` entries.
    out : record
        :data:`~mmcsim.methods.interface.METHOD_OUTPUT`, filled.
    """
    method = int(par[PAR_METHOD])
    M, A, v, w, ro = _scratch(state)
    limited_reference_core(method, int(par[PAR_RULE]), par[PAR_LAMBDA], inp.Ug_p,
                           inp.Ug_n, inp.Ud_p, inp.Ud_n, inp.Is_p, inp.Is_n, inp.Z_arm,
                           inp.P_ul, inp.I_dc, inp.U0, inp.I_max, par[PAR_RCOND], ro, M,
                           A, v, w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7])
    _write_outputs(method, inp, par, ro, out)


@njit(cache=True, error_model="numpy", _nrt=False)
def paper_scaled_kernel(inp, par, state, out):
    """Methods 0-4 by the library kernel: one fixed limit, the whole solution scaled (mode 0).

    Parameters
    ----------
    inp : record
        :data:`~mmcsim.methods.interface.METHOD_INPUT`.
    par : ndarray
        ``[method, limiter mode, rule, lambda, rcond, P_und wanted]`` (:func:`paper_params`).
    state : ndarray
        Scratch of :data:`STATE_SIZE` entries.
    out : record
        :data:`~mmcsim.methods.interface.METHOD_OUTPUT`, filled.
    """
    method = int(par[PAR_METHOD])
    M, A, v, w, ro = _scratch(state)
    _reference_core(method, inp.Ug_p, inp.Ug_n, inp.Ud_p, inp.Ud_n, inp.Is_p, inp.Is_n,
                    inp.Z_arm, inp.P_ul, inp.I_dc, inp.U0, inp.I_max[0], ro, M, A, v,
                    w[0], w[1], w[2], w[3], w[4], w[5], w[6], par[PAR_RCOND])
    ro[8] = 1.0
    ro[9] = 1.0
    _write_outputs(method, inp, par, ro, out)


@njit(cache=True, error_model="numpy", _nrt=False)
def paper_kernel(inp, par, state, out):
    """Methods 0-4 at one update (the reference-method interface, ``mmcsim.methods``).

    Runs :func:`paper_scaled_kernel` (limiter mode 0) or :func:`paper_limited_kernel`. A
    run compiles only the one its mode uses (:func:`paper_kernel_for`): the library
    kernel's solve, inlined for both matrix sizes, takes about as long to compile as the rest
    of the closed loop.

    Parameters
    ----------
    inp : record
        :data:`~mmcsim.methods.interface.METHOD_INPUT`.
    par : ndarray
        ``[method, limiter mode, rule, lambda, rcond, P_und wanted]`` (:func:`paper_params`).
    state : ndarray
        Scratch of :data:`STATE_SIZE` entries.
    out : record
        :data:`~mmcsim.methods.interface.METHOD_OUTPUT`, filled.
    """
    if int(par[PAR_MODE]) == 0:
        paper_scaled_kernel(inp, par, state, out)
    else:
        paper_limited_kernel(inp, par, state, out)


def paper_kernel_for(par: np.ndarray):
    """The kernel that runs with the constants ``par``: the one path of :func:`paper_kernel`.

    Parameters
    ----------
    par : ndarray
        :func:`paper_params` output.

    Returns
    -------
    numba dispatcher
        :func:`paper_scaled_kernel` for limiter mode 0, :func:`paper_limited_kernel` otherwise.
    """
    return paper_scaled_kernel if int(par[PAR_MODE]) == 0 else paper_limited_kernel


def paper_params(method: int):
    """The ``params`` function of Method ``method``: its kernel constants for a run.

    Parameters
    ----------
    method : int
        0..4.

    Returns
    -------
    callable
        ``params(ctx) -> ndarray`` (:class:`~mmcsim.methods.interface.MethodContext`).
    """
    def params(ctx) -> np.ndarray:
        cc = ctx.control
        rule = cc.limit_rule
        if rule == "auto":
            rule = "scale" if cc.limiter == "fixed" else "damp"
        mode = 1 if cc.limiter == "headroom" else (0 if rule == "scale" else 2)
        lam = damping_lambda(ctx.kp_vertical, ctx.plant.U_dc, ctx.plant.omega)
        # the rank tolerance only changes the pseudoinverse methods; the 3x3 methods keep the
        # library's tolerance so that their singularities stay what the paper describes
        rcond = cc.pinv_rcond if method in (1, 3) else RCOND
        und = 1.0 if cc.U0_mode == "residual" else 0.0
        return np.array([method, mode, RULES[rule], lam, rcond, und], dtype=np.float64)

    return params


def builtin_conditioning(method: int):
    """The ``conditioning`` function of built-in method ``method`` (0..5) for the maps.

    Parameters
    ----------
    method : int
        0..5.

    Returns
    -------
    callable
        ``(Ug_p, Ug_n, Is_p, z_s, z_arm) -> sigma_min/sigma_max``
        (:func:`mmcsim.refcalc.conditioning.rcond_of`).
    """
    def cond(Ug_p, Ug_n, Is_p, z_s, z_arm):
        return rcond_of(method, Ug_p, Ug_n, Is_p, z_s, z_arm)

    return cond


#: The paper's methods, each one registered reference method.
PAPER_METHODS = tuple(
    ReferenceMethod(str(m), paper_kernel, STATE_SIZE, ("U0",) if m == 0 else (),
                    paper_params(m), METHOD_NAMES[m], m, builtin_conditioning(m),
                    paper_kernel_for)
    for m in range(5))
