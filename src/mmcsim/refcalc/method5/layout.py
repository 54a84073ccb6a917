"""Method 5's output vector, its status codes and the layout of the kernel's scratch vector.

The solvers of the package share one 1-D float64 scratch vector ``work`` (the caller's, of
:data:`WORK5_SIZE` entries) at the fixed offsets below. The problem data, the dual Newton
iterates and the proximal centre are live for the whole call; the interior point's block is
free before it runs and is reused by the polish after it.

The compiled (``@njit``) solvers freeze these values when they are compiled; the word "njit"
in this docstring puts this file into the source fingerprint of :mod:`mmcsim._jitcache`, so
that an edit here recompiles them instead of leaving cached kernels on the old layout.
"""

from __future__ import annotations

from mmcsim.refcalc.method5_zero_phase import ZP_WORK

#: Number of entries of the output vector.
OUT5_SIZE = 15
O5_IP_RE, O5_IP_IM, O5_IN_RE, O5_IN_IM = 0, 1, 2, 3
O5_LIMITED = 4
O5_SIGMA_MIN = 5
O5_UNDELIVERED = 6
O5_SINGULAR = 7
O5_U0 = 8
O5_RES = 9  # 9, 10, 11
O5_FRO = 12
O5_ITER = 13
O5_STATUS = 14
#: Status codes (``out[O5_STATUS]``).
STATUS_FAST, STATUS_CONSTRAINED, STATUS_CAP, STATUS_TRIVIAL, STATUS_IPM = 0, 1, 2, 3, 4

# ---- problem data and dual Newton (offsets into the caller's 1-D scratch)
# _AX, _AY, _C: the three rows [Re a_k, Im a_k, c_k] of the normalised matrix; _RHO: the phase
# limits; _B: the request; _W: the multipliers [m0, m1, m2, n0, n1]; _F: the dual gradient at
# _W; _D: the Newton step; _T, _FT: the trial point and its gradient; _H: the 5x5 Hessian
# (row major), overwritten by its Cholesky factor
_AX, _AY, _C, _RHO, _B, _W, _F, _D, _T, _FT, _H = 0, 3, 6, 9, 12, 15, 20, 25, 30, 35, 40

# ---- interior point (primal-dual, Nesterov-Todd scaling, Mehrotra predictor-corrector)
# problem in z-coordinates x = [Re I+, Im I+, Re I-, Im I-, u] (normalised scaled units):
#   min 1/2 x'Qx + q'x,  Q = A'A + eps I, q = -A'b,
#   G x + s = h, s in K = Q3 x Q3 x Q3 x R+^2 (SOC k: s_k = (rho_k, L_k z); box: U -+ u).
_Q, _QV, _X, _S, _Z = 65, 90, 95, 100, 111
_WM, _WIM, _BW, _LAM, _K = 122, 149, 176, 178, 189
_DX, _DS, _DZ, _RX, _XI, _DSA, _DZA, _TMP11 = 214, 219, 230, 241, 246, 257, 268, 279
_XB = 290  # 5 floats: last good iterate

# ---- active-set polish, in the interior point's scratch (free once it has returned)
_PT = 122  # (8 x 9) tableau
_PX = 214  # 5 floats: polished x
_PL = 219  # 3 floats: multipliers of the active phases
_PA = 222  # 3 floats: 1 if phase k is active

# ---- proximal centre (normalised), after _XB = 290-294: 295-301 phase currents x, y of the
# three phases and u; 302-306 the same in sequence coordinates [Re I+, Im I+, Re I-, Im I-, u]
_CEN = 295
_ZP = 307  # ZP_WORK floats: the zero-phase solver's tableau (method5_zero_phase)

#: Length of the float64 scratch vector ``work`` of the kernels
#: (:func:`~mmcsim.refcalc.method5.method5_core`).
WORK5_SIZE = _ZP + ZP_WORK
