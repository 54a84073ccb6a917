"""A reference method of one's own: damped least squares on Method 4's voltage model.

This module is what a researcher writes to put a method on the bench beside Methods 0-5
(``docs/methods.md``, "Write your own reference method"). It is an ordinary Python module:
run it with ``mmcsim run ac_C --method my_methods:damped_ls`` from this folder (or with
``PYTHONPATH=examples``), or give the object in Python: ``mmcsim.run("ac_C",
method=damped_ls)``.

The method: Method 4's model of the vertical powers (``docs/theory.md``, Method 5's model),

    P^k = -2 Re(E^k conj(I^k)) - 2 U_diff^0DC I_sum^kDC,   E^k = U_diff^k + conj(Z_arm) I_s^k / 2,

with I^k = I_sum+ e^{j alpha_k} + I_sum- e^{-j alpha_k}, solved for all four real unknowns
(Re and Im of I_sum+ and I_sum-) by damped least squares,

    x = A^T (A A^T + lambda^2 I)^{-1} b,    b = P_ul + 2 U_diff^0DC I_dc,

then scaled into the per-phase limits of the headroom limiter. lambda is the limiter's
damping (:func:`mmcsim.refcalc.limiter.damping_lambda`: a direction whose power per ampere is
below lambda is given up rather than chased), so the solve is never singular. U_diff^0DC is
left to the controller's loop (the paper's PI), as for Methods 1-4.

The kernel keeps its scratch (the matrix, the Gram matrix) in ``state`` and allocates
nothing, so a call costs about what the built-in methods cost.
"""

import math

import numpy as np
from numba import njit

from mmcsim.methods import reference_method
from mmcsim.refcalc.limiter import damping_lambda

_C = (1.0, -0.5, -0.5)  # cos(alpha_k), alpha = 0, -120, +120 deg
_S = (0.0, -math.sqrt(3.0) / 2.0, math.sqrt(3.0) / 2.0)  # sin(alpha_k)
#: state layout (scratch only): A (3x4, rows k), b (3), the Cholesky factor of
#: A A^T + lambda^2 I (3x3), the six entries of A A^T
_A, _B, _L, _G, STATE_SIZE = 0, 12, 15, 24, 30


def _params(ctx):
    """par = [lambda^2] in (W/A)^2, from the controller's vertical loop gain."""
    lam = damping_lambda(ctx.kp_vertical, ctx.plant.U_dc, ctx.plant.omega)
    return np.array([lam * lam])


@njit(cache=True)
def _smallest_eigenvalue(a, b, c, d, e, f):
    """Smallest eigenvalue of the symmetric matrix [[a, d, e], [d, b, f], [e, f, c]]."""
    q = (a + b + c) / 3.0
    p2 = (a - q) ** 2 + (b - q) ** 2 + (c - q) ** 2 + 2.0 * (d * d + e * e + f * f)
    if p2 <= 0.0:
        return q
    p = math.sqrt(p2 / 6.0)
    det = ((a - q) * ((b - q) * (c - q) - f * f) - d * (d * (c - q) - f * e)
           + e * (d * f - (b - q) * e)) / p ** 3
    phi = math.acos(min(1.0, max(-1.0, det / 2.0))) / 3.0
    return q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)


@reference_method(params=_params, state_size=STATE_SIZE)
def damped_ls(inp, par, state, out):
    """Damped least squares on Method 4's model, scaled into the per-phase limits."""
    lam2 = par[0]
    A = state[_A:_B]
    b = state[_B:_L]
    L = state[_L:_G]
    g = state[_G:STATE_SIZE]  # G00, G11, G22, G01, G02, G12 of A A^T
    zc = 0.5 * inp.Z_arm.conjugate()
    for k in range(3):
        ek = complex(_C[k], _S[k])
        E = (inp.Ud_p * ek + inp.Ud_n * ek.conjugate()
             + zc * (inp.Is_p * ek + inp.Is_n * ek.conjugate()))
        c, s = _C[k], _S[k]
        # d P^k / d(Re I+, Im I+, Re I-, Im I-) of -2 Re(E conj(I^k))
        A[4 * k + 0] = -2.0 * (E.real * c + E.imag * s)
        A[4 * k + 1] = -2.0 * (E.imag * c - E.real * s)
        A[4 * k + 2] = -2.0 * (E.real * c - E.imag * s)
        A[4 * k + 3] = -2.0 * (E.real * s + E.imag * c)
        b[k] = inp.P_ul[k] + 2.0 * inp.U0 * inp.I_dc[k]
    # G = A A^T + lambda^2 I and its Cholesky factor L (lower, row-major 3x3)
    g[:] = 0.0
    for n in range(4):
        a0, a1, a2 = A[n], A[4 + n], A[8 + n]
        g[0] += a0 * a0
        g[1] += a1 * a1
        g[2] += a2 * a2
        g[3] += a0 * a1
        g[4] += a0 * a2
        g[5] += a1 * a2
    L[0] = math.sqrt(g[0] + lam2)
    L[3] = g[3] / L[0]
    L[6] = g[4] / L[0]
    L[4] = math.sqrt(g[1] + lam2 - L[3] ** 2)
    L[7] = (g[5] - L[6] * L[3]) / L[4]
    L[8] = math.sqrt(g[2] + lam2 - L[6] ** 2 - L[7] ** 2)
    # m = G^-1 b (forward and back substitution), x = A^T m
    y0 = b[0] / L[0]
    y1 = (b[1] - L[3] * y0) / L[4]
    y2 = (b[2] - L[6] * y0 - L[7] * y1) / L[8]
    m2 = y2 / L[8]
    m1 = (y1 - L[7] * m2) / L[4]
    m0 = (y0 - L[3] * m1 - L[6] * m2) / L[0]
    x0 = m0 * A[0] + m1 * A[4] + m2 * A[8]
    x1 = m0 * A[1] + m1 * A[5] + m2 * A[9]
    x2 = m0 * A[2] + m1 * A[6] + m2 * A[10]
    x3 = m0 * A[3] + m1 * A[7] + m2 * A[11]
    # the largest common factor that keeps every phase current within its limit
    scale = 1.0
    for k in range(3):
        ek = complex(_C[k], _S[k])
        mag = abs(complex(x0, x1) * ek + complex(x2, x3) * ek.conjugate())
        if mag > inp.I_max[k]:
            scale = min(scale, inp.I_max[k] / mag)
    out.Isum_p = complex(x0, x1) * scale
    out.Isum_n = complex(x2, x3) * scale
    und2 = 0.0
    for k in range(3):
        pk = (A[4 * k] * x0 + A[4 * k + 1] * x1 + A[4 * k + 2] * x2 + A[4 * k + 3] * x3)
        out.P_und[k] = b[k] - scale * pk
        und2 += out.P_und[k] ** 2
    req = math.sqrt(inp.P_ul[0] ** 2 + inp.P_ul[1] ** 2 + inp.P_ul[2] ** 2)
    out.undelivered = math.sqrt(und2)
    out.sigma_min = math.sqrt(max(_smallest_eigenvalue(g[0], g[1], g[2], g[3], g[4], g[5]),
                                  0.0))
    out.limited = 1.0 if scale < 1.0 else 0.0
    out.hold = 1.0 if out.undelivered > 0.5 * req else 0.0
    out.singular = 0.0
    out.scale = scale
    out.delivered = 1.0 - out.undelivered / req if req > 0.0 else 1.0
