r"""Method 5 as a reference method: one joint allocation over I_sum+, I_sum- and U_diff^0DC.

The allocation (:func:`mmcsim.refcalc.method5.method5_core_prox`, ``docs/theory.md`` §12) runs
at every update inside the limiter's per-phase limits ``inp.I_max`` and the U_diff^0DC bound
``inp.U0_max``, with the proximal term centred on the previous allocation (``inp.Isum_p_prev``,
``inp.Isum_n_prev``, ``inp.U0``). It sets U_diff^0DC itself (no separate U_diff^0DC loop) and
holds the vertical integrators while more than :data:`mmcsim.refcalc.limiter.UND_HOLD_FRAC` of
the request (plus a floor of :data:`P_UND_FLOOR_PU` of the rated power) is undelivered, the
limiter's rule for Methods 0-4.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mmcsim.methods.interface import ReferenceMethod, state_matrix
from mmcsim.methods.paper import builtin_conditioning
from mmcsim.refcalc.limiter import UND_HOLD_FRAC
from mmcsim.refcalc.method5 import (
    O5_RES,
    O5_SIGMA_MIN,
    O5_U0,
    O5_UNDELIVERED,
    OUT5_SIZE,
    SCALE5_SIZE,
    WORK5_SIZE,
    method5_core_prox,
    method5_scale,
    proximal_weight,
)

#: Method 5's undelivered vertical power counts as "limited" (the vertical integrators hold)
#: above :data:`P_UND_REL` of the request ``||P_ref||`` plus :data:`P_UND_FLOOR_PU` of the
#: rated power.
P_UND_REL = UND_HOLD_FRAC
P_UND_FLOOR_PU = 1e-4

#: ``par`` layout: the scales ``[I_ref (A), U_ref (V), S_ref (W), eps]``
#: (:func:`~mmcsim.refcalc.method5.method5_scale`), the proximal weight, the hold floor (W),
#: the hold fraction.
PAR_SCALE, PAR_RHO, PAR_FLOOR, PAR_REL = 0, SCALE5_SIZE, SCALE5_SIZE + 1, SCALE5_SIZE + 2
PAR_SIZE = SCALE5_SIZE + 3
#: ``state`` layout: the kernel output, its 3x3 matrix, its work vector (scratch), the
#: proximal centre (5).
_OUT, _MAT, _WORK = 0, OUT5_SIZE, OUT5_SIZE + 9
_XP = _WORK + WORK5_SIZE
STATE_SIZE = _XP + 5


@njit(cache=True, error_model="numpy", _nrt=False)
def joint_kernel(inp, par, state, out):
    """Method 5 at one update (the reference-method interface, ``mmcsim.methods``).

    Parameters
    ----------
    inp : record
        :data:`~mmcsim.methods.interface.METHOD_INPUT`.
    par : ndarray
        :data:`PAR_SIZE` constants (:func:`joint_params`).
    state : ndarray
        :data:`STATE_SIZE` entries of scratch.
    out : record
        :data:`~mmcsim.methods.interface.METHOD_OUTPUT`, filled.
    """
    o = state[_OUT:_MAT]
    mat = state_matrix(state, _MAT, 3, 3)
    work = state[_WORK:_XP]
    xp = state[_XP:STATE_SIZE]
    xp[0] = inp.Isum_p_prev.real
    xp[1] = inp.Isum_p_prev.imag
    xp[2] = inp.Isum_n_prev.real
    xp[3] = inp.Isum_n_prev.imag
    xp[4] = inp.U0
    scale = par[PAR_SCALE:PAR_RHO]
    method5_core_prox(inp.Ug_p, inp.Ug_n, inp.Ud_p, inp.Ud_n, inp.Is_p, inp.Is_n, inp.Z_arm,
                      inp.P_ul, inp.I_dc, inp.I_max, inp.U0_max, scale, o, mat, work, xp,
                      par[PAR_RHO])
    out.Isum_p = complex(o[0], o[1])
    out.Isum_n = complex(o[2], o[3])
    out.U0 = o[O5_U0]
    for k in range(3):
        out.P_und[k] = o[O5_RES + k]
    und = o[O5_UNDELIVERED]
    out.undelivered = und
    out.limited = o[4]
    out.singular = o[7]
    # sigma_min in V (W per A of AC additive current, as for Methods 0-4): the scaled value
    # times S_ref / I_ref
    out.sigma_min = o[O5_SIGMA_MIN] * scale[2] / scale[0]
    P = inp.P_ul
    req = math.sqrt(P[0] ** 2 + P[1] ** 2 + P[2] ** 2)
    out.scale = 1.0
    out.delivered = 1.0 - und / req if req > 0.0 else 1.0
    # the vertical integrators hold when less than half of the request is delivered (a bound
    # that is active while the power is delivered does not stop them)
    out.hold = 1.0 if und > par[PAR_REL] * req + par[PAR_FLOOR] else 0.0


def joint_params(ctx) -> np.ndarray:
    """Method 5's constants for a run: scales, proximal weight, hold rule.

    Parameters
    ----------
    ctx : MethodContext
        :class:`~mmcsim.methods.interface.MethodContext`.

    Returns
    -------
    ndarray
        :data:`PAR_SIZE` entries.
    """
    p, op, cc = ctx.plant, ctx.op, ctx.control
    scale = method5_scale(p.S_n, p.U_n, p.U_dc, p.z_s_pu, p.z_arm_pu, cc.I_sum_max, op.P,
                          op.Q, cc.method5_eps)
    rho = (proximal_weight(op.P * p.S_n / (3.0 * p.U_dc), scale, cc.f_cc, ctx.T)
           if cc.method5_rho == "auto" else float(cc.method5_rho))
    return np.concatenate((scale, [rho, P_UND_FLOOR_PU * p.S_n, P_UND_REL]))


#: Method 5, one registered reference method.
JOINT_METHOD = ReferenceMethod(
    "5", joint_kernel, STATE_SIZE, ("U0",), joint_params,
    "Method 5: joint allocation of I_sum+, I_sum- and U_diff^0DC (not in the paper)", 5,
    builtin_conditioning(5))
