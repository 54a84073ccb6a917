r"""Method 5: one joint allocation of the vertical power over I_sum^+, I_sum^- and U_diff^0DC.

Model (Method 4's, ``docs/theory.md`` section "Method 5"): the identity with
:math:`U_{sum}^\pm = -2 Z_{arm} I_{sum}^\pm`,

.. math:: P^k = -2\,\mathrm{Re}\{E^k\,\overline{I_{sum}^k}\} - 2\,U_{diff}^{0DC} I_{sum}^{kDC},
          \qquad E^k = U_{diff}^k + \tfrac12\,\overline{Z_{arm}}\,I_s^k,

i.e. phase k's vertical power depends on the AC additive current only through that phase's own
phasor :math:`I_{sum}^k = I_{sum}^+ e^{j\alpha_k} + I_{sum}^- e^{-j\alpha_k}` and an effective
voltage :math:`E^k`. :math:`E^k` is not re-derived here: it is read off the Method-4 model of
:mod:`mmcsim.refcalc.vertical` (``_unit_current_powers``), and the DC column from
``vertical_power_phase``.

Problem, in scaled units (currents over ``I_ref``, :math:`U_{diff}^{0DC}` over ``U_ref``,
powers over ``S_ref``; :data:`SCALE_SI`, :data:`SCALE_PU`, :func:`method5_scale`):

.. math:: \min_{x \in C}\ \tfrac12 \|A x - b\|^2 + \tfrac{\varepsilon}{2} \|x\|^2,\qquad
          C = \{|I_{sum}^k| \le I_{max}^k\ (k = a, b, c),\ |U_{diff}^{0DC}| \le U_0^{max}\}

with :math:`\|x\|^2 = (|I_{sum}^+|^2 + |I_{sum}^-|^2)/I_{ref}^2 + (U_{diff}^{0DC}/U_{ref})^2`
(cost: fraction of each resource's rated range, squared) and a tiny a-priori
:math:`\varepsilon` (:data:`EPS_DEFAULT`). It is strictly convex, so its minimiser is unique
and continuous in every input (no full-rank assumption). As :math:`\varepsilon \to 0` it is the
lexicographic problem "deliver the closest achievable power to ``P_ref``, and among the
allocations that do, take the cheapest"; with :math:`\varepsilon = 10^{-12}` it delivers
``P_ref`` to a relative :math:`\varepsilon/\sigma_{min}^2` wherever that is possible within
the limits.

Solver (bounded, allocation-free):

1. Fast path: the unconstrained minimiser :math:`x = A^T (A A^T + \varepsilon I)^{-1} b`
   (3x3 Cholesky, one refinement step). If it is within the limits it is the answer.
2. Otherwise the dual in phase coordinates: with multipliers :math:`m \in R^3` (powers) and
   :math:`n \in R^2` (the constraint :math:`\sum_k I_{sum}^k = 0`) the primal is separable,
   :math:`i^k = \Pi_{|i| \le \rho_k}(3(m_k a_k + n))`, :math:`u = \Pi_{[-\hat U, \hat U]}(c^T m)`,
   and :math:`(m, n)` minimises a convex, C^1, piecewise-smooth function :math:`\Psi`.
   Semismooth Newton with Armijo backtracking, warm-started at the fast-path multipliers, at most
   :data:`MAX_NEWTON` iterations of at most :data:`MAX_BACKTRACK` halvings (with a
   Levenberg-Marquardt shift where no halving descends).
3. If Newton fails, an interior-point method on the same problem, whose answer is polished
   onto its active limits (KKT equations of the active set, Newton); ``status`` = 4, or 2 if
   it does not converge (the returned point is then the best iterate, within the limits).
4. A phase limit at or below ``max(ZERO_EFFORT, ZERO_LIMIT_REL * max limit)`` (normalised
   units) counts as zero and the exact reduced problem of :mod:`~mmcsim.refcalc.method5_zero_phase`
   is solved instead (no degenerate cone for the solvers above); a zero U_diff^0DC bound drops
   U_diff^0DC's column.

Output vector of :func:`method5_core` (:data:`OUT5_SIZE` entries; index constants ``O5_*``):

=====  ==========================================================================
0-3    Re I_sum+, Im I_sum+, Re I_sum-, Im I_sum-   (unit of ``I_max``)
4      limited: 1 if any limit (a phase current or a non-zero U_diff^0DC bound) is active
5      sigma_min of the scaled 3x5 matrix (dimensionless, S_ref per scaled unit; 3x4 when
       the U_diff^0DC bound is zero)
6      undelivered power ||P_ref - A x||_2 (unit of ``P_ref``)
7      singular: 1 if sigma_min <= sqrt(eps) (a direction is damped, not delivered)
8      U_diff^0DC (unit of ``U0max``)
9-11   undelivered power per phase P_ref^k - P^k(x)
12     ||A||_F of the scaled 3x5 matrix
13     Newton iterations (0: fast path)
14     status: 0 fast path, 1 constrained (converged), 2 iteration cap hit, 3 trivial
=====  ==========================================================================

Entries 0-7 mean what they mean in :func:`mmcsim.refcalc.vertical.ac_additive_reference`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mmcsim.refcalc.method5_zero_phase import (
    ZERO_EFFORT,
    ZERO_LIMIT_REL,
    ZP_WORK,
    no_current_u,
    zero_phase_solve,
)
from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.vertical import (
    _EA,
    CLIP,
    SQ_SAFE_LO,
    _build_matrix,
    _sc,
    _sf,
    _smallest_eig_gram,
    _unit_current_powers,
    vertical_power_phase,
)

#: Name of the method (``mmcsim.refcalc.METHOD_NAMES`` lists it with the paper's 0-4).
METHOD5_NAME = "Method 5: U_diff + U_sum, joint I_sum+, I_sum-, U_diff^0DC allocation (QP)"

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

#: Length of the float64 scratch vector ``work`` of :func:`method5_core`.
WORK5_SIZE = 308 + ZP_WORK
#: Length of the ``scale`` vector: [I_ref, U_ref, S_ref, eps].
SCALE5_SIZE = 4

#: Regularisation weight in scaled units. A direction is given up (delivered at most by half)
#: only where a full rated range of effort (one I_ref of current, or one U_ref of U_diff^0DC)
#: moves less than sqrt(eps) = 1e-6 S_ref (~0.3 kW in SI units): far below the accuracy of the
#: model and the converter's losses. Elsewhere P_ref is delivered to eps/sigma_min^2.
EPS_DEFAULT = 1e-12
#: Alternative weight for a practically continuous allocation across Method 5's own singular
#: ring ``|E+| = |E-|``: a direction is given up where a full rated range of effort moves less than
#: 1e-3 S_ref (~0.3 MW); P_ref is then delivered only to eps/sigma_min^2 (5e-7 at the rated
#: point, 2e-4 at the paper's internal type-C point). See docs/theory.md, "Method 5".
EPS_SMOOTH = 1e-6
#: Newton iteration cap and backtracking cap (worst case ~MAX_NEWTON*(MAX_BACKTRACK+1) cheap
#: evaluations of the dual; typical constrained points need 3-10 iterations).
MAX_NEWTON = 40
MAX_BACKTRACK = 30
#: Halvings of a step recomputed with the Levenberg-Marquardt shift (its length is that of the
#: gradient, so a few must do).
MAX_BACKTRACK_SHIFTED = 6
#: Shifted steps per solve. The deliverable point where the shift was found necessary needs
#: one; where shifts keep being needed the multipliers are on the 1/eps scale (the demand
#: cannot be delivered) and the interior point is the better solver: without a cap the shifts
#: added 13 slow Newton iterations per interior-point point at demands 30x the typical ones
#: (mean iterations 10.8 -> 14.4 per point; 13.0 with this cap).
MAX_SHIFTED = 1
#: Convergence tolerance on the normalised dual gradient (powers / max|P_ref|).
TOL_NEWTON = 1e-12
#: Interior-point fallback: iteration cap and tolerance (residual and complementarity gap).
MAX_IPM = 40
TOL_IPM = 1e-12
#: Interior-point result accepted as converged below this merit (else status 2).
TOL_IPM_ACCEPT = 1e-8
#: Relative closeness to a limit at which a constraint counts as active for the flag.
ACTIVE_TOL = 1e-9

_SQ2 = math.sqrt(2.0)


# --------------------------------------------------------------------------------------------
# A-priori scaling
# --------------------------------------------------------------------------------------------
def method5_scale(
    S_n: float = 1000e6,
    U_n: float = 325e3,
    U_dc: float = 640e3,
    z_s_pu: complex = 0.005 + 0.18j,
    z_arm_pu: complex = 0.01 + 0.15j,
    I_sum_max_pu: float = 0.5,
    P_pu: float = 0.95,
    Q_pu: float = 0.31,
    eps: float = EPS_DEFAULT,
    per_unit: bool = False,
) -> np.ndarray:
    r"""A-priori scales and weight of Method 5 from the converter's ratings.

    - ``I_ref`` = the rated AC additive current range :math:`I_{sum,max}` (0.5 pu, 888 A):
      the cost of a current is its fraction of the rating set aside for it, squared (the arm
      losses :math:`2 R_a \sum_k |I_{sum}^k|^2 = 6 R_a (|I^+|^2 + |I^-|^2)` have the same form).
    - ``U_ref`` = the rated :math:`U_{diff}^{0DC}` headroom :math:`U_{dc}/2 - \sqrt2 |U_{diff}|`
      at the rated point (:math:`U_{diff} = U_g + Z_{eq} I_s`, :math:`I_s = P - jQ`): 24.3 kV
      for Table II. The cost of :math:`U_{diff}^{0DC}` is its fraction of that range, squared.
    - ``S_ref`` = :math:`2 U_{ph} I_{ref}`, the vertical power a rated-range current moves at
      rated phase voltage (the 2 of :math:`-2\mathrm{Re}(U \bar I)`), so the scaled matrix is
      O(1).

    Parameters
    ----------
    S_n : float
        Rated power (VA, three-phase).
    U_n : float
        Rated line-to-line RMS voltage (V).
    U_dc : float
        DC voltage pole to pole (V).
    z_s_pu, z_arm_pu : complex
        Phase-reactor and arm impedance (pu).
    I_sum_max_pu : float
        Rated AC additive current range (pu of the rated current).
    P_pu, Q_pu : float
        Rated operating point (pu, Q > 0 capacitive).
    eps : float
        Regularisation weight (:data:`EPS_DEFAULT`).
    per_unit : bool
        False: SI scales (A, V, W); True: the phase per-unit system of ``refcalc.compare``
        (phase RMS voltage and current 1 pu, per-phase power S_n/3 = 1 pu).

    Returns
    -------
    ndarray of float64, shape (4,)
        ``[I_ref, U_ref, S_ref, eps]``.
    """
    u_ph = U_n / math.sqrt(3.0)
    i_b = S_n / (math.sqrt(3.0) * U_n)
    z_eq = complex(z_s_pu) + complex(z_arm_pu) / 2.0
    ud = abs(1.0 + z_eq * complex(P_pu, -Q_pu))  # pu of the phase voltage
    head = U_dc / 2.0 - _SQ2 * ud * u_ph
    if not head > 0.0:
        raise ValueError(f"no U_diff^0DC headroom at the rated point ({head:.3g} V)")
    if per_unit:
        i_ref = I_sum_max_pu
        return np.array([i_ref, head / u_ph, 2.0 * i_ref, float(eps)])
    i_ref = I_sum_max_pu * i_b
    return np.array([i_ref, head, 2.0 * u_ph * i_ref, float(eps)])


def proximal_weight(I_dc: float, scale: np.ndarray, f_cc: float, T_update: float) -> float:
    r"""Proximal weight of Method 5 in the closed loop (``docs/theory.md`` 12.7).

    With the proximal term :math:`\tfrac{\rho}{2}\|x - x_{prev}\|^2` and a fixed request,
    the allocation approaches its target along a direction of scaled authority
    :math:`\sigma` by the factor :math:`\rho/(\rho + \sigma^2)` per update, a time constant
    of about :math:`T_{update}\,\rho/\sigma^2`. The weakest direction Method 5 is built to
    use is U_diff^0DC's, of authority :math:`\sigma_u = 2 I_{dc} U_{ref}/S_{ref}` (its column
    :math:`-2 I_{dc}^k`); the weight makes that direction, at the rated DC current, follow
    within the additive-current loop's own time constant :math:`1/(2\pi f_{cc})`, so every
    direction at least as strong adds no lag beyond the inner loop's, while the allocation no
    longer jumps between the vertices of its feasible set from one update to the next:

    .. math:: \rho = \frac{\sigma_u^2}{2\pi f_{cc} T_{update}}

    (0.041 for Table II at the rated point, T_s = 100 us, f_cc = 200 Hz.) Chosen after a
    first rule was measured (the limiter's usable directions, 2.8: it slowed the recovery),
    ``docs/theory.md`` 12.7.

    Parameters
    ----------
    I_dc : float
        Rated DC additive current of a phase in A (:math:`P/(3 U_{dc})`).
    scale : ndarray, shape (4,)
        :func:`method5_scale` in SI units ``[I_ref, U_ref, S_ref, eps]``.
    f_cc : float
        Bandwidth of the additive current loop in Hz.
    T_update : float
        Period of the reference updates in s.

    Returns
    -------
    float
        :math:`\rho` in Method 5's scaled units.
    """
    sig = 2.0 * abs(I_dc) * scale[1] / scale[2]
    return float(sig * sig / (2.0 * math.pi * f_cc * T_update))


#: Scales for SI inputs (A, V, W), Table II ratings: [888 A, 24.3 kV, 333 MW, 1e-12].
SCALE_SI = method5_scale()
#: Scales for the phase per-unit system of ``refcalc.compare``: [0.5, 0.130, 1.0, 1e-12].
SCALE_PU = method5_scale(per_unit=True)


# --------------------------------------------------------------------------------------------
# Kernel helpers
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy", _nrt=False)
def _pos(x):
    """Non-negative finite limit: NaN or < 0 -> 0, > CLIP -> CLIP."""
    if x != x or x < 0.0:
        return 0.0
    if x > CLIP:
        return CLIP
    return x


@njit(cache=True, error_model="numpy", _nrt=False)
def _scale_or_one(x):
    """A positive finite scale, else 1."""
    if x != x or not x > 0.0 or not x < CLIP:
        return 1.0
    return x


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _disk(vx, vy, r):
    """Projection of (vx, vy) on the disk of radius r: (px, py, f, h).

    ``f`` = r/|v| when outside (0 if r = 0 or v = 0 there), -1 when inside;
    ``h`` = 1/2|v|^2 - 1/2 dist^2, the Moreau function whose gradient is the projection.
    """
    nv = math.sqrt(vx * vx + vy * vy)
    if nv < r:
        return vx, vy, -1.0, 0.5 * nv * nv
    if nv > 0.0:
        f = r / nv
    else:
        f = 0.0
    return f * vx, f * vy, f, r * nv - 0.5 * r * r


# work layout (offsets into the caller's 1-D scratch)
_AX, _AY, _C, _RHO, _B, _W, _F, _D, _T, _FT, _H = 0, 3, 6, 9, 12, 15, 20, 25, 30, 35, 40
# proximal centre (normalised): phase currents x, y of the three phases, then u
# (after _XB = 290-294 of the interior-point block below): 296-302 phase currents x, y of the
# three phases and u; 303-307 the same in sequence coordinates [Re I+, Im I+, Re I-, Im I-, u]
_CEN = 296
_ZP = 308  # ZP_WORK floats: the zero-phase solver's tableau (method5_zero_phase)


@njit(cache=True, error_model="numpy", _nrt=False)
def _dual_eval(wk, x0, Uh, eps, fo, want_h):
    """Dual function Psi at wk[x0:x0+5] = [m0, m1, m2, n0, n1].

    Writes the gradient to wk[fo:fo+5] and, if ``want_h``, the Hessian to wk[_H:_H+25]
    (row major). Problem data are read from the fixed offsets of ``wk``.
    """
    t = wk[_CEN + 6] + wk[x0] * wk[_C] + wk[x0 + 1] * wk[_C + 1] + wk[x0 + 2] * wk[_C + 2]
    if t > Uh:
        u = Uh
        hu = Uh * t - 0.5 * Uh * Uh
        chi = 0.0
    elif t < -Uh:
        u = -Uh
        hu = -Uh * t - 0.5 * Uh * Uh
        chi = 0.0
    else:
        u = t
        hu = 0.5 * t * t
        chi = 1.0
    n0 = wk[x0 + 3]
    n1 = wk[x0 + 4]
    psi = hu
    sx = 0.0
    sy = 0.0
    if want_h:
        for i in range(25):
            wk[_H + i] = 0.0
    for k in range(3):
        mk = wk[x0 + k]
        axk = wk[_AX + k]
        ayk = wk[_AY + k]
        psi += 0.5 * eps * mk * mk - wk[_B + k] * mk
        vx = wk[_CEN + 2 * k] + 3.0 * (mk * axk + n0)
        vy = wk[_CEN + 2 * k + 1] + 3.0 * (mk * ayk + n1)
        px, py, f, h = _disk(vx, vy, wk[_RHO + k])
        psi += h / 3.0
        sx += px
        sy += py
        wk[fo + k] = axk * px + ayk * py + wk[_C + k] * u + eps * mk - wk[_B + k]
        if want_h:
            if f < 0.0:
                j00 = 1.0
                j01 = 0.0
                j11 = 1.0
            elif f > 0.0:
                nv2 = vx * vx + vy * vy
                j00 = f * (1.0 - vx * vx / nv2)
                j01 = -f * (vx * vy / nv2)
                j11 = f * (1.0 - vy * vy / nv2)
            else:
                j00 = 0.0
                j01 = 0.0
                j11 = 0.0
            ja0 = j00 * axk + j01 * ayk
            ja1 = j01 * axk + j11 * ayk
            wk[_H + k * 5 + k] += 3.0 * (axk * ja0 + ayk * ja1) + eps
            wk[_H + k * 5 + 3] = 3.0 * ja0
            wk[_H + k * 5 + 4] = 3.0 * ja1
            wk[_H + 15 + k] = 3.0 * ja0
            wk[_H + 20 + k] = 3.0 * ja1
            wk[_H + 18] += 3.0 * j00
            wk[_H + 19] += 3.0 * j01
            wk[_H + 23] += 3.0 * j01
            wk[_H + 24] += 3.0 * j11
    wk[fo + 3] = sx
    wk[fo + 4] = sy
    if want_h and chi > 0.0:
        for k in range(3):
            for j in range(3):
                wk[_H + k * 5 + j] += wk[_C + k] * wk[_C + j]
    return psi


@njit(cache=True, error_model="numpy", _nrt=False)
def _chol5_solve(wk, reg):
    """Solve (H + reg I) d = -F (H at wk[_H:], F at wk[_F:], d to wk[_D:]); H overwritten."""
    for i in range(5):
        wk[_H + i * 5 + i] += reg
    for j in range(5):
        s = wk[_H + j * 5 + j]
        for k in range(j):
            s -= wk[_H + j * 5 + k] * wk[_H + j * 5 + k]
        if not s > 0.0:
            s = reg if reg > 0.0 else 1e-300
        ljj = math.sqrt(s)
        wk[_H + j * 5 + j] = ljj
        for i in range(j + 1, 5):
            s = wk[_H + i * 5 + j]
            for k in range(j):
                s -= wk[_H + i * 5 + k] * wk[_H + j * 5 + k]
            wk[_H + i * 5 + j] = s / ljj
    for i in range(5):
        s = -wk[_F + i]
        for k in range(i):
            s -= wk[_H + i * 5 + k] * wk[_D + k]
        wk[_D + i] = s / wk[_H + i * 5 + i]
    for i in range(4, -1, -1):
        s = wk[_D + i]
        for k in range(i + 1, 5):
            s -= wk[_H + k * 5 + i] * wk[_D + k]
        wk[_D + i] = s / wk[_H + i * 5 + i]


@njit(cache=True, error_model="numpy", _nrt=False)
def _newton(wk, Uh, eps):
    """Semismooth Newton on the dual from wk[_W:_W+5]; returns (status, iterations)."""
    rmax = max(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2])
    tol = TOL_NEWTON * (1.0 + rmax)
    psi = _dual_eval(wk, _W, Uh, eps, _F, True)
    nshift = 0
    for it in range(MAX_NEWTON + 1):
        fn = 0.0
        fn2 = 0.0
        for i in range(5):
            fn = max(fn, abs(wk[_F + i]))
            fn2 += wk[_F + i] * wk[_F + i]
        if fn <= tol:
            return STATUS_CONSTRAINED, it
        if it == MAX_NEWTON:
            break
        dmax = 0.0
        for i in range(5):
            dmax = max(dmax, abs(wk[_H + i * 5 + i]))
        ok = False
        for attempt in range(3 if nshift < MAX_SHIFTED else 1):
            if attempt == 0:
                reg = 1e-13 * dmax + 1e-300
            else:
                # the step was useless: a direction with curvature only at the kinks of Psi
                # (a phase saturated radially, so that its multiplier moves nothing until the
                # current leaves the limit) made the Newton step ~1e9 times too long for any
                # of the halvings; a Levenberg-Marquardt shift of the gradient's size (then
                # 1e3 times that) shortens it (found at a deliverable point of the 10^4 check)
                reg = max(reg, fn) * (1.0 if attempt == 1 else 1e3)
                _dual_eval(wk, _W, Uh, eps, _F, True)
                if attempt == 1:
                    nshift += 1
            _chol5_solve(wk, reg)
            gd = 0.0
            for i in range(5):
                gd += wk[_F + i] * wk[_D + i]
            step = 1.0
            # the shifted steps are of the gradient's length: a few halvings must do
            nbt = MAX_BACKTRACK if attempt == 0 else MAX_BACKTRACK_SHIFTED
            for _ in range(nbt + 1):
                for i in range(5):
                    wk[_T + i] = wk[_W + i] + step * wk[_D + i]
                pt = _dual_eval(wk, _T, Uh, eps, _FT, False)
                ft2 = 0.0
                for i in range(5):
                    ft2 += wk[_FT + i] * wk[_FT + i]
                if pt <= psi + 1e-4 * step * gd or ft2 < (1.0 - 1e-4 * step) * fn2:
                    ok = True
                    break
                step *= 0.5
            if ok:
                break
        if not ok:
            return STATUS_CAP, it
        for i in range(5):
            wk[_W + i] = wk[_T + i]
        psi = _dual_eval(wk, _W, Uh, eps, _F, True)
    return STATUS_CAP, MAX_NEWTON


# --------------------------------------------------------------------------------------------
# Interior-point fallback (primal-dual, Nesterov-Todd scaling, Mehrotra predictor-corrector)
# --------------------------------------------------------------------------------------------
# problem in z-coordinates x = [Re I+, Im I+, Re I-, Im I-, u] (normalised scaled units):
#   min 1/2 x'Qx + q'x,  Q = A'A + eps I, q = -A'b,
#   G x + s = h, s in K = Q3 x Q3 x Q3 x R+^2 (SOC k: s_k = (rho_k, L_k z); box: U -+ u).
_Q, _QV, _X, _S, _Z = 65, 90, 95, 100, 111
_WM, _WIM, _BW, _LAM, _K = 122, 149, 176, 178, 189
_DX, _DS, _DZ, _RX, _XI, _DSA, _DZA, _TMP11 = 214, 219, 230, 241, 246, 257, 268, 279
_XB = 290  # 5 floats: last good iterate


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _lrow(k, r, j):
    """Entry (r, j) of the 2x4 map L_k from [Re I+, Im I+, Re I-, Im I-] to phase k's phasor."""
    er = _EA[k].real
    ei = _EA[k].imag
    if r == 0:
        if j == 0:
            return er
        if j == 1:
            return -ei
        if j == 2:
            return er
        return ei
    if j == 0:
        return ei
    if j == 1:
        return er
    if j == 2:
        return -ei
    return er


@njit(cache=True, error_model="numpy", _nrt=False)
def _gx(wk, xo, so):
    """wk[so:so+11] = G x for x at wk[xo:xo+5]."""
    for k in range(3):
        wk[so + 3 * k] = 0.0
        for r in range(2):
            acc = 0.0
            for j in range(4):
                acc += _lrow(k, r, j) * wk[xo + j]
            wk[so + 3 * k + 1 + r] = -acc
    wk[so + 9] = wk[xo + 4]
    wk[so + 10] = -wk[xo + 4]


@njit(cache=True, error_model="numpy", _nrt=False)
def _gtz(wk, zo, oo):
    """wk[oo:oo+5] = G' z for z at wk[zo:zo+11]."""
    for j in range(4):
        acc = 0.0
        for k in range(3):
            for r in range(2):
                acc -= _lrow(k, r, j) * wk[zo + 3 * k + 1 + r]
        wk[oo + j] = acc
    wk[oo + 4] = wk[zo + 9] - wk[zo + 10]


@njit(cache=True, error_model="numpy", _nrt=False)
def _soc_max_step(wk, vo, do):
    """Largest alpha in (0, inf] with v + alpha d in the 3-D second-order cone."""
    v0 = wk[vo]
    d0 = wk[do]
    c = v0 * v0 - wk[vo + 1] ** 2 - wk[vo + 2] ** 2
    b = v0 * d0 - wk[vo + 1] * wk[do + 1] - wk[vo + 2] * wk[do + 2]
    a = d0 * d0 - wk[do + 1] ** 2 - wk[do + 2] ** 2
    amax = np.inf
    if d0 < 0.0:
        amax = -v0 / d0
    if c <= 0.0:
        return 0.0
    # roots of a t^2 + 2 b t + c = 0 (c > 0)
    if a == 0.0:
        if b < 0.0:
            amax = min(amax, -c / (2.0 * b))
    else:
        disc = b * b - a * c
        if disc >= 0.0:
            sq = math.sqrt(disc)
            q = -(b + sq) if b >= 0.0 else -(b - sq)
            r1 = q / a
            r2 = c / q if q != 0.0 else np.inf
            if r1 > 0.0:
                amax = min(amax, r1)
            if r2 > 0.0:
                amax = min(amax, r2)
    return amax


@njit(cache=True, error_model="numpy", _nrt=False)
def _max_step(wk, so, do):
    """Largest step keeping wk[so:] + alpha wk[do:] in K (capped at 1e300)."""
    a = 1e300
    for k in range(3):
        a = min(a, _soc_max_step(wk, so + 3 * k, do + 3 * k))
    for j in range(9, 11):
        if wk[do + j] < 0.0:
            a = min(a, -wk[so + j] / wk[do + j])
    return a


@njit(cache=True, error_model="numpy", _nrt=False)
def _nt_scaling(wk):
    """NT scaling W, W^-1 of each cone at (s, z) and lambda = W z."""
    for k in range(3):
        so = _S + 3 * k
        zo = _Z + 3 * k
        sn = math.sqrt(max(wk[so] ** 2 - wk[so + 1] ** 2 - wk[so + 2] ** 2, 1e-300))
        zn = math.sqrt(max(wk[zo] ** 2 - wk[zo + 1] ** 2 - wk[zo + 2] ** 2, 1e-300))
        sb0 = wk[so] / sn
        sb1 = wk[so + 1] / sn
        sb2 = wk[so + 2] / sn
        zb0 = wk[zo] / zn
        zb1 = wk[zo + 1] / zn
        zb2 = wk[zo + 2] / zn
        gam = math.sqrt(max(0.5 * (1.0 + sb0 * zb0 + sb1 * zb1 + sb2 * zb2), 1e-300))
        # NT point of the normalised pair, then its Jordan square root v: W = eta P(v)
        w0 = (sb0 + zb0) / (2.0 * gam)
        w1 = (sb1 - zb1) / (2.0 * gam)
        w2 = (sb2 - zb2) / (2.0 * gam)
        cv = math.sqrt(2.0 * (w0 + 1.0))
        w0 = (w0 + 1.0) / cv
        w1 = w1 / cv
        w2 = w2 / cv
        eta = math.sqrt(sn / zn)
        wv = (w0, w1, w2)
        jw = (w0, -w1, -w2)
        for r in range(3):
            for c in range(3):
                jrc = (1.0 if r == 0 else -1.0) if r == c else 0.0
                wk[_WM + 9 * k + 3 * r + c] = eta * (2.0 * wv[r] * wv[c] - jrc)
                wk[_WIM + 9 * k + 3 * r + c] = (2.0 * jw[r] * jw[c] - jrc) / eta
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += wk[_WM + 9 * k + 3 * r + c] * wk[zo + c]
            wk[_LAM + 3 * k + r] = acc
    for j in range(9, 11):
        sj = max(wk[_S + j], 1e-300)
        zj = max(wk[_Z + j], 1e-300)
        wk[_BW + j - 9] = math.sqrt(sj / zj)
        wk[_LAM + j] = math.sqrt(sj * zj)


@njit(cache=True, error_model="numpy", _nrt=False)
def _apply_w(wk, inverse, vo, oo):
    """wk[oo:oo+11] = W v (or W^-1 v) for v at wk[vo:vo+11]."""
    base = _WIM if inverse else _WM
    for k in range(3):
        for r in range(3):
            acc = 0.0
            for c in range(3):
                acc += wk[base + 9 * k + 3 * r + c] * wk[vo + 3 * k + c]
            wk[oo + 3 * k + r] = acc
    for j in range(9, 11):
        w = wk[_BW + j - 9]
        wk[oo + j] = wk[vo + j] / w if inverse else wk[vo + j] * w


@njit(cache=True, error_model="numpy", _nrt=False)
def _lam_solve(wk, ro, oo):
    """wk[oo:] = the inverse Jordan product of lambda applied to r (r at wk[ro:])."""
    for k in range(3):
        lo = _LAM + 3 * k
        l0 = wk[lo]
        l1 = wk[lo + 1]
        l2 = wk[lo + 2]
        r0 = wk[ro + 3 * k]
        r1 = wk[ro + 3 * k + 1]
        r2 = wk[ro + 3 * k + 2]
        den = l0 * l0 - l1 * l1 - l2 * l2
        x0 = (l0 * r0 - l1 * r1 - l2 * r2) / den
        wk[oo + 3 * k] = x0
        wk[oo + 3 * k + 1] = (r1 - x0 * l1) / l0
        wk[oo + 3 * k + 2] = (r2 - x0 * l2) / l0
    for j in range(9, 11):
        wk[oo + j] = wk[ro + j] / wk[_LAM + j]


@njit(cache=True, error_model="numpy", _nrt=False)
def _ipm_solve_dir(wk):
    """Direction (dx, ds, dz) of the interior-point step.

    Uses xi (lambda^-1 applied to r_c) at wk[_XI:], residual r_x at wk[_RX:] and the factor
    of K at wk[_K:].
    r_s = 0 (the iterates stay primal feasible).
    """
    # t = W xi (11) -> use _DS as temporary
    _apply_w(wk, False, _XI, _DS)
    # u = W^-2 t = W^-1 (W^-1 t)
    _apply_w(wk, True, _DS, _DZ)
    _apply_w(wk, True, _DZ, _DS)
    # rhs = -r_x - G' W^-2 (W xi)
    _gtz(wk, _DS, _DX)
    for i in range(5):
        wk[_DX + i] = -wk[_RX + i] - wk[_DX + i]
    # solve K dx = rhs with the Cholesky factor (lower, row major) in _K
    for i in range(5):
        acc = wk[_DX + i]
        for k in range(i):
            acc -= wk[_K + 5 * i + k] * wk[_DX + k]
        wk[_DX + i] = acc / wk[_K + 5 * i + i]
    for i in range(4, -1, -1):
        acc = wk[_DX + i]
        for k in range(i + 1, 5):
            acc -= wk[_K + 5 * k + i] * wk[_DX + k]
        wk[_DX + i] = acc / wk[_K + 5 * i + i]
    # ds = -G dx ; dz = W^-2 (G dx + W xi) = W^-2 (W xi - ds)
    _gx(wk, _DX, _DS)
    for i in range(11):
        wk[_DS + i] = -wk[_DS + i]
    _apply_w(wk, False, _XI, _DZ)
    for i in range(11):
        wk[_DZ + i] -= wk[_DS + i]
    _apply_w(wk, True, _DZ, _TMP11)
    _apply_w(wk, True, _TMP11, _DZ)


@njit(cache=True, error_model="numpy", _nrt=False)
def _ipm(wk, Uh, eps):
    """Interior-point solve of the normalised problem; solution to wk[_X:_X+5].

    Returns (status, iterations). The iterates are strictly within the limits throughout; the
    best one (merit: max of the scaled dual residual and complementarity gap) is returned.
    """
    # Q = A'A + eps I and q = -A'b, with row k of A = [a_k' L_k, c_k]
    for i in range(25):
        wk[_Q + i] = 0.0
    for i in range(5):
        wk[_QV + i] = 0.0
    for k in range(3):
        for j in range(5):
            if j < 4:
                akj = wk[_AX + k] * _lrow(k, 0, j) + wk[_AY + k] * _lrow(k, 1, j)
            else:
                akj = wk[_C + k]
            wk[_TMP11 + j] = akj
        for i in range(5):
            wk[_QV + i] -= wk[_TMP11 + i] * wk[_B + k]
            for j in range(5):
                wk[_Q + 5 * i + j] += wk[_TMP11 + i] * wk[_TMP11 + j]
    for i in range(5):
        wk[_Q + 6 * i] += eps
        wk[_QV + i] -= eps * wk[_CEN + 7 + i]
    rmax = max(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2], Uh)
    # a zero limit has an empty cone interior: the interior point keeps 1e-10 of the largest
    # limit of its kind (the guard in the kernel allows 1e-9 of the largest current limit)
    floor = 1e-10 * max(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2])
    # a zero (or tiny) U_diff^0DC bound: an interior of 1e-10 of the largest limit left the
    # Newton systems singular to working precision (a case with U0max = 0 ended at the
    # iteration cap far from the optimum); 1e-8 of the largest limit keeps them regular, and
    # the kernel clamps U_diff^0DC to its true bound afterwards
    floor_u = max(1e-10 * Uh, 1e-8 * rmax)
    for i in range(5):
        wk[_X + i] = 0.0
    for k in range(3):
        wk[_S + 3 * k] = max(wk[_RHO + k], floor, 1e-300)
        wk[_S + 3 * k + 1] = 0.0
        wk[_S + 3 * k + 2] = 0.0
        wk[_Z + 3 * k] = 1.0
        wk[_Z + 3 * k + 1] = 0.0
        wk[_Z + 3 * k + 2] = 0.0
    wk[_S + 9] = max(Uh, floor_u, 1e-300)
    wk[_S + 10] = max(Uh, floor_u, 1e-300)
    wk[_Z + 9] = 1.0
    wk[_Z + 10] = 1.0
    qn = 0.0
    for i in range(5):
        qn = max(qn, abs(wk[_QV + i]))
    best = np.inf
    nit = 0
    for it in range(MAX_IPM):
        nit = it
        # residual r_x = Q x + q + G' z
        _gtz(wk, _Z, _RX)
        for i in range(5):
            acc = wk[_QV + i] + wk[_RX + i]
            for j in range(5):
                acc += wk[_Q + 5 * i + j] * wk[_X + j]
            wk[_RX + i] = acc
        gap = 0.0
        for i in range(11):
            gap += wk[_S + i] * wk[_Z + i]
        rx = 0.0
        for i in range(5):
            rx = max(rx, abs(wk[_RX + i]))
        merit = max(rx / (1.0 + qn), gap / ((1.0 + qn) * (1.0 + rmax)))
        if not merit < np.inf:
            break
        if merit < best:
            best = merit
            for i in range(5):
                wk[_XB + i] = wk[_X + i]
        if merit <= TOL_IPM or gap <= 1e-3 * TOL_IPM * (1.0 + qn) * (1.0 + rmax):
            break
        mu = gap / 5.0
        _nt_scaling(wk)
        # K = Q + G' W^-2 G: SOC blocks L_k' (W^-2)[1:,1:] L_k, box (z/s) on u
        for i in range(25):
            wk[_K + i] = wk[_Q + i]
        for k in range(3):
            b = _WIM + 9 * k
            m11 = 0.0
            m12 = 0.0
            m22 = 0.0
            for c in range(3):
                m11 += wk[b + 3 + c] * wk[b + 3 * c + 1]
                m12 += wk[b + 3 + c] * wk[b + 3 * c + 2]
                m22 += wk[b + 6 + c] * wk[b + 3 * c + 2]
            for i in range(4):
                li0 = _lrow(k, 0, i)
                li1 = _lrow(k, 1, i)
                for j in range(4):
                    lj0 = _lrow(k, 0, j)
                    lj1 = _lrow(k, 1, j)
                    wk[_K + 5 * i + j] += (li0 * (m11 * lj0 + m12 * lj1)
                                           + li1 * (m12 * lj0 + m22 * lj1))
        wk[_K + 24] += wk[_Z + 9] / wk[_S + 9] + wk[_Z + 10] / wk[_S + 10]
        # Cholesky of K in place (lower)
        kmax = 0.0
        for i in range(5):
            kmax = max(kmax, wk[_K + 6 * i])
        for j in range(5):
            acc = wk[_K + 6 * j]
            for k in range(j):
                acc -= wk[_K + 5 * j + k] ** 2
            if not acc > 1e-15 * kmax:
                acc = 1e-15 * kmax + 1e-300
            ljj = math.sqrt(acc)
            wk[_K + 6 * j] = ljj
            for i in range(j + 1, 5):
                acc = wk[_K + 5 * i + j]
                for k in range(j):
                    acc -= wk[_K + 5 * i + k] * wk[_K + 5 * j + k]
                wk[_K + 5 * i + j] = acc / ljj
        # predictor: r_c = -lambda o lambda -> xi = -lambda
        for i in range(11):
            wk[_XI + i] = -wk[_LAM + i]
        _ipm_solve_dir(wk)
        a_aff = min(1.0, _max_step(wk, _S, _DS), _max_step(wk, _Z, _DZ))
        gap_a = 0.0
        for i in range(11):
            gap_a += (wk[_S + i] + a_aff * wk[_DS + i]) * (wk[_Z + i] + a_aff * wk[_DZ + i])
        sig = (max(gap_a, 0.0) / gap) ** 3 if gap > 0.0 else 0.0
        if sig > 1.0:
            sig = 1.0
        # corrector: r_c = -lambda o lambda - (W^-1 ds_a) o (W dz_a) + sigma mu e
        _apply_w(wk, True, _DS, _DSA)
        _apply_w(wk, False, _DZ, _DZA)
        for k in range(3):
            o = 3 * k
            l0 = wk[_LAM + o]
            l1 = wk[_LAM + o + 1]
            l2 = wk[_LAM + o + 2]
            p0 = wk[_DSA + o]
            p1 = wk[_DSA + o + 1]
            p2 = wk[_DSA + o + 2]
            q0 = wk[_DZA + o]
            q1 = wk[_DZA + o + 1]
            q2 = wk[_DZA + o + 2]
            r0 = -(l0 * l0 + l1 * l1 + l2 * l2) - (p0 * q0 + p1 * q1 + p2 * q2) + sig * mu
            r1 = -2.0 * l0 * l1 - (p0 * q1 + q0 * p1)
            r2 = -2.0 * l0 * l2 - (p0 * q2 + q0 * p2)
            wk[_DSA + o] = r0
            wk[_DSA + o + 1] = r1
            wk[_DSA + o + 2] = r2
        for j in range(9, 11):
            wk[_DSA + j] = (-wk[_LAM + j] ** 2 - wk[_DSA + j] * wk[_DZA + j] + sig * mu)
        _lam_solve(wk, _DSA, _XI)
        _ipm_solve_dir(wk)
        a = min(1.0, 0.99 * min(_max_step(wk, _S, _DS), _max_step(wk, _Z, _DZ)))
        bad = not (a > 0.0)
        for i in range(5):
            if not abs(wk[_DX + i]) < np.inf:
                bad = True
        for i in range(11):
            if not (abs(wk[_DS + i]) < np.inf and abs(wk[_DZ + i]) < np.inf):
                bad = True
        if bad:
            break
        for i in range(5):
            wk[_X + i] += a * wk[_DX + i]
        for i in range(11):
            wk[_S + i] += a * wk[_DS + i]
            wk[_Z + i] += a * wk[_DZ + i]
    # the best iterate (rounding makes the residual grow again once the gap is ~1e-16)
    for i in range(5):
        wk[_X + i] = wk[_XB + i] if best < np.inf else 0.0
    return (STATUS_CONSTRAINED if best <= TOL_IPM_ACCEPT else STATUS_CAP), nit


# --------------------------------------------------------------------------------------------
# Active-set polish of the interior point's answer
# --------------------------------------------------------------------------------------------
# The interior point stops at a complementarity gap of ~1e-12 with its iterate strictly inside
# every limit; a limit that is active is then missed by gap/multiplier, which with a small
# multiplier is ~1e-8 of the limit and was measured to put 1e-6-1e-5 relative error on the
# undelivered power (8 points of the 10^4-point check). The polish takes the limits the
# answer is within 1e-4 of as active, solves the equality-constrained problem (the KKT
# equations of  min F  s.t.  |i^k|^2 = rho_k^2 for the active phases, u = +-U if the bound is
# active) by Newton from the interior point's answer and multipliers, and keeps the result
# only if it is within every limit, its multipliers are non-negative and F does not increase.
_PT = 122  # (8 x 9) tableau, in the interior point's scratch (free once it has returned)
_PX = 214  # 5 floats: polished x
_PL = 219  # 3 floats: multipliers of the active phases
_PA = 222  # 3 floats: 1 if phase k is active
POLISH_ITER = 4
POLISH_ACTIVE = 1e-4


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _phase_current(wk, xo, k):
    """Phase k's additive current (Re, Im) = L_k x for x at wk[xo:xo+5]."""
    ix = 0.0
    iy = 0.0
    for j in range(4):
        ix += _lrow(k, 0, j) * wk[xo + j]
        iy += _lrow(k, 1, j) * wk[xo + j]
    return ix, iy


@njit(cache=True, error_model="numpy", _nrt=False)
def _primal_obj(wk, xo, mu):
    """F(x) = 1/2 ||A x - b||^2 + mu/2 ||x - c||^2 (normalised) for x at wk[xo:xo+5]."""
    f = 0.0
    for k in range(3):
        ix, iy = _phase_current(wk, xo, k)
        r = wk[_B + k] - (wk[_AX + k] * ix + wk[_AY + k] * iy + wk[_C + k] * wk[xo + 4])
        f += 0.5 * r * r
    for j in range(5):
        d = wk[xo + j] - wk[_CEN + 7 + j]
        f += 0.5 * mu * d * d
    return f


@njit(cache=True, error_model="numpy", _nrt=False)
def _gauss_solve(wk, o, n):
    """Solve the n x n system of the row-major tableau wk[o:] (n + 1 columns, last the rhs).

    Partial pivoting; the solution overwrites the rhs column. Returns False if singular.
    """
    w = n + 1
    for j in range(n):
        p = j
        best = abs(wk[o + j * w + j])
        for r in range(j + 1, n):
            v = abs(wk[o + r * w + j])
            if v > best:
                best = v
                p = r
        if not best > 0.0 or not best < np.inf:
            return False
        if p != j:
            for c in range(w):
                t = wk[o + j * w + c]
                wk[o + j * w + c] = wk[o + p * w + c]
                wk[o + p * w + c] = t
        piv = wk[o + j * w + j]
        for r in range(j + 1, n):
            f = wk[o + r * w + j] / piv
            if f != 0.0:
                for c in range(j, w):
                    wk[o + r * w + c] -= f * wk[o + j * w + c]
    for j in range(n - 1, -1, -1):
        acc = wk[o + j * w + n]
        for c in range(j + 1, n):
            acc -= wk[o + j * w + c] * wk[o + c * w + n]
        wk[o + j * w + n] = acc / wk[o + j * w + j]
    return True


@njit(cache=True, error_model="numpy", _nrt=False)
def _ipm_polish(wk, Uh, mu):
    """Polish the interior point's answer at wk[_X:_X+5] in place (see the block comment).

    Needs Q and q of the interior point (wk[_Q:], wk[_QV:]) and its last multipliers wk[_Z:].
    Returns 0 if the interior point's answer is kept, 1 if the polished one is (its last
    Newton step below 1e-10 of the answer's size: converged), 2 if it is kept but not converged.
    """
    for j in range(5):
        wk[_PX + j] = wk[_X + j]
    na = 0
    for k in range(3):
        ix, iy = _phase_current(wk, _X, k)
        rk = wk[_RHO + k]
        wk[_PA + k] = 0.0
        wk[_PL + k] = 0.0
        if rk > 0.0 and math.hypot(ix, iy) >= rk * (1.0 - POLISH_ACTIVE):
            wk[_PA + k] = 1.0
            wk[_PL + k] = max(wk[_Z + 3 * k], 0.0) / rk
            na += 1
    nv = 5
    if Uh > 0.0 and abs(wk[_X + 4]) >= Uh * (1.0 - POLISH_ACTIVE):
        wk[_PX + 4] = Uh if wk[_X + 4] > 0.0 else -Uh
        nv = 4
    if na == 0 and nv == 5:
        return 0  # nothing active: the interior point's answer is an unconstrained one
    n = nv + na
    w = n + 1
    dlast = np.inf
    for _ in range(POLISH_ITER):
        for i in range(n * w):
            wk[_PT + i] = 0.0
        # stationarity rows: (Q + sum_k lam_k D_k) x + q, Jacobian Q + sum lam D, columns D_k x
        for i in range(nv):
            acc = wk[_QV + i]
            for j in range(5):
                acc += wk[_Q + 5 * i + j] * wk[_PX + j]
            for j in range(nv):
                wk[_PT + i * w + j] = wk[_Q + 5 * i + j]
            wk[_PT + i * w + n] = -acc
        col = nv
        for k in range(3):
            if wk[_PA + k] == 0.0:
                continue
            lam = wk[_PL + k]
            ix, iy = _phase_current(wk, _PX, k)
            for i in range(min(nv, 4)):
                dxi = _lrow(k, 0, i) * ix + _lrow(k, 1, i) * iy  # (D_k x)_i = L_k^T (L_k x)
                wk[_PT + i * w + n] -= lam * dxi
                wk[_PT + i * w + col] = dxi
                wk[_PT + col * w + i] = dxi
                for j in range(min(nv, 4)):
                    wk[_PT + i * w + j] += lam * (_lrow(k, 0, i) * _lrow(k, 0, j)
                                                  + _lrow(k, 1, i) * _lrow(k, 1, j))
            wk[_PT + col * w + n] = -0.5 * (ix * ix + iy * iy - wk[_RHO + k] ** 2)
            col += 1
        if not _gauss_solve(wk, _PT, n):
            return 0
        dlast = 0.0
        xs = 0.0
        for j in range(nv):
            wk[_PX + j] += wk[_PT + j * w + n]
            dlast = max(dlast, abs(wk[_PT + j * w + n]))
            xs = max(xs, abs(wk[_PX + j]))
        dlast /= xs + 1e-300
        col = nv
        for k in range(3):
            if wk[_PA + k] != 0.0:
                wk[_PL + k] += wk[_PT + col * w + n]
                col += 1
    # keep it only if it is a KKT point of the original problem and no worse
    for k in range(3):
        if wk[_PA + k] != 0.0 and not wk[_PL + k] >= 0.0:
            return 0
        ix, iy = _phase_current(wk, _PX, k)
        if not math.hypot(ix, iy) <= wk[_RHO + k] * (1.0 + 1e-12):
            return 0
    if not abs(wk[_PX + 4]) <= Uh:
        return 0
    if nv == 4:
        # the bound's multiplier: dF/du must push u outward (d/du of F at the bound)
        g = wk[_QV + 4]
        for j in range(5):
            g += wk[_Q + 20 + j] * wk[_PX + j]
        if not g * wk[_PX + 4] <= 0.0:
            return 0
    if not _primal_obj(wk, _PX, mu) <= _primal_obj(wk, _X, mu):
        return 0
    for j in range(5):
        wk[_X + j] = wk[_PX + j]
    return 1 if dlast <= 1e-10 else 2


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _add_phase(k, px, py, ipx, ipy, inx, iny):
    """Add phase k's current px + j py to the sequence sums; returns the four updated sums.

    I+ = 1/3 sum_k i^k e^{-j alpha_k}, I- = 1/3 sum_k i^k e^{+j alpha_k}.
    """
    er = _EA[k].real
    ei = _EA[k].imag
    return (ipx + (px * er + py * ei) / 3.0, ipy + (py * er - px * ei) / 3.0,
            inx + (px * er - py * ei) / 3.0, iny + (py * er + px * ei) / 3.0)


# --------------------------------------------------------------------------------------------
# The kernel
# --------------------------------------------------------------------------------------------
@njit(cache=True, error_model="numpy", _nrt=False)
def method5_core(
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale, out, mat,
    work,
):
    r"""Method 5 references for one operating point (scalar numba kernel, caller's scratch).

    Never allocates, never returns NaN or inf, and uses a bounded number of operations.

    Parameters
    ----------
    Ug_p, Ug_n : complex
        Grid voltage sequence phasors: accepted for the interface of
        :func:`~mmcsim.refcalc.vertical.ac_additive_reference`; Method 5's model (Method 4's)
        does not use them.
    Ud_p, Ud_n : complex
        Differential voltage sequence phasors (RMS), same frame as the currents.
    Is_p, Is_n : complex
        Grid current sequence phasors (RMS).
    Z_arm : complex
        Arm impedance :math:`R_a + j\omega L_a`.
    P_ref : ndarray of float64, shape (3,)
        Vertical power references :math:`P_{u\to l}^{a,b,c}`.
    I_dc : ndarray of float64, shape (3,)
        DC additive currents :math:`I_{sum}^{kDC}`.
    I_max : ndarray of float64, shape (3,)
        Allowed RMS AC additive current of each phase, :math:`|I_{sum}^k| \le I_{max}^k`
        (NaN or < 0 acts as 0).
    U0max : float
        Bound :math:`|U_{diff}^{0DC}| \le U_0^{max}` (NaN or < 0 acts as 0).
    scale : ndarray of float64, shape (4,)
        ``[I_ref, U_ref, S_ref, eps]`` in the units of the inputs (:data:`SCALE_SI`,
        :data:`SCALE_PU`); a non-positive or non-finite scale acts as 1, ``eps`` is clipped to
        [1e-16, 1e6].
    out : ndarray of float64, shape (>= OUT5_SIZE,)
        Output vector, layout in the module docstring.
    mat : ndarray of float64, shape (>= 3, >= 3)
        Scratch (2-D).
    work : ndarray of float64, shape (>= WORK5_SIZE,)
        Scratch (1-D).
    """
    _method5_impl(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                  out, mat, work, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0j)


@njit(cache=True, error_model="numpy", _nrt=False)
def method5_core_prox(
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale, out, mat,
    work, x_prev, rho,
):
    r"""Method 5 with a proximal term: :func:`method5_core` plus a cost on the change.

    The cost becomes :math:`\tfrac12\|Ax - b\|^2 + \tfrac{\varepsilon}{2}\|x\|^2
    + \tfrac{\rho}{2}\|x - x_p\|^2` (scaled units): among allocations that deliver nearly
    the same power it takes the one closest to the previous one, so that the allocation does
    not jump between the vertices of its feasible set from one sample to the next
    (``docs/theory.md`` section 12.7). Still strictly convex (unique, continuous minimiser);
    with ``rho = 0`` it is :func:`method5_core` to the last bit.

    Parameters
    ----------
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale, out, mat, work
        As in :func:`method5_core`.
    x_prev : ndarray of float64, shape (5,)
        Centre :math:`x_p` in the units of the inputs: Re I_sum+, Im I_sum+, Re I_sum-,
        Im I_sum- (unit of ``I_max``), U_diff^0DC (unit of ``U0max``); non-finite entries act
        as 0.
    rho : float
        Proximal weight in scaled units (NaN or < 0 acts as 0, clipped to 1e6).
    """
    _method5_impl(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                  out, mat, work, rho, x_prev[0], x_prev[1], x_prev[2], x_prev[3], x_prev[4], 0j)


@njit(cache=True, error_model="numpy", _nrt=False)
def method5_core_prox_zero(
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale, out, mat,
    work, x_prev, rho, U_zero,
):
    r""":func:`method5_core_prox` with a zero-sequence differential voltage in the model.

    A fundamental zero-sequence differential voltage :math:`U^0` (the same phasor in every
    phase) adds :math:`-2\,\mathrm{Re}(U^0\,\overline{I_{sum}^k})` to phase k's vertical power
    (the identity of ``docs/theory.md`` §2 with :math:`U_{diff}^k + U^0`), so the effective
    voltages become :math:`E^k + U^0`; the problem, the limits and the solvers are otherwise
    those of :func:`method5_core_prox`. With ``U_zero = 0`` it is that kernel to the last bit.
    Method 6 (:mod:`mmcsim.methods.whole`) calls it with the zero-sequence voltage it applies.

    Parameters
    ----------
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale, out, mat, work
        As in :func:`method5_core`.
    x_prev, rho
        As in :func:`method5_core_prox`.
    U_zero : complex
        Zero-sequence differential voltage (RMS phasor, same frame; non-finite acts as 0).
    """
    _method5_impl(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                  out, mat, work, rho, x_prev[0], x_prev[1], x_prev[2], x_prev[3], x_prev[4],
                  U_zero)


@njit(cache=True, error_model="numpy", _nrt=False)
def _method5_impl(
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale, out, mat,
    work, rho, xp0, xp1, xp2, xp3, xp4, U_zero,
):
    """Body of the Method 5 kernels (``rho`` = 0: no centre; ``U_zero`` = 0: none)."""
    for i in range(OUT5_SIZE):
        out[i] = 0.0
    out[O5_STATUS] = STATUS_TRIVIAL
    Ud_p = _sc(Ud_p)
    Ud_n = _sc(Ud_n)
    Is_p = _sc(Is_p)
    Is_n = _sc(Is_n)
    Z_arm = _sc(Z_arm)
    i_ref = _scale_or_one(scale[0])
    u_ref = _scale_or_one(scale[1])
    s_ref = _scale_or_one(scale[2])
    eps = scale[3]
    if eps != eps or eps < 1e-16:
        eps = 1e-16
    elif eps > 1e6:
        eps = 1e6
    if rho != rho or rho < 0.0:
        rho = 0.0
    elif rho > 1e6:
        rho = 1e6
    wk = work
    # proximal centre in scaled units, weighted: (eps + rho)/2 ||x - c||^2, c = rho x_p/(eps + rho)
    cs0 = cs1 = cs2 = cs3 = cs4 = cmax = 0.0
    if rho > 0.0:
        wc = rho / (eps + rho)
        cs0 = wc * _sf(xp0) / i_ref
        cs1 = wc * _sf(xp1) / i_ref
        cs2 = wc * _sf(xp2) / i_ref
        cs3 = wc * _sf(xp3) / i_ref
        cs4 = wc * _sf(xp4) / u_ref
        cmax = max(abs(cs0), abs(cs1), abs(cs2), abs(cs3), abs(cs4))
        if not cmax < CLIP:
            cs0 = cs1 = cs2 = cs3 = cs4 = cmax = 0.0
    # ---- effective voltages from the Method-4 model on unit currents (I_sum+ = 1 and j):
    # P^k = -2 Re(E^k conj I^k) - 2 U0 I_dc^k, so -2 E^k = e^{j alpha_k} (P(1) + j P(j)).
    _unit_current_powers(4, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, wk, 0, wk, 3)
    U_zero = _sc(U_zero)
    if U_zero != 0.0:
        # a zero-sequence voltage adds its identity term to the unit-current powers of every
        # phase: -2 Re(U0 conj(e^{j alpha_k})) and -2 Re(U0 conj(j e^{j alpha_k}))
        for k in range(3):
            e = _EA[k]
            wk[k] += vertical_power_phase(U_zero, 0.0j, e, 0.0j, 0.0, 0.0)
            wk[3 + k] += vertical_power_phase(U_zero, 0.0j, 1.0j * e, 0.0j, 0.0, 0.0)
    p1a = wk[0]
    p1b = wk[1]
    p1c = wk[2]
    pja = wk[3]
    pjb = wk[4]
    pjc = wk[5]
    sa = i_ref / s_ref
    sc = u_ref / s_ref
    smax = 0.0
    bmax = 0.0
    for k in range(3):
        if k == 0:
            ak = _EA[0] * complex(p1a, pja) * sa  # a_k = -2 E^k I_ref / S_ref
        elif k == 1:
            ak = _EA[1] * complex(p1b, pjb) * sa
        else:
            ak = _EA[2] * complex(p1c, pjc) * sa
        wk[_AX + k] = ak.real
        wk[_AY + k] = ak.imag
        wk[_C + k] = vertical_power_phase(0.0j, 0.0j, 0.0j, 0.0j, 1.0, _sf(I_dc[k])) * sc
        wk[_B + k] = _sf(P_ref[k]) / s_ref
        smax = max(smax, abs(wk[_AX + k]), abs(wk[_AY + k]), abs(wk[_C + k]))
        bmax = max(bmax, abs(wk[_B + k]))
    if not smax < np.inf:
        smax = 0.0
    # ||A||_F^2 = trace(A A^T) = sum_k 2|a_k|^2 + c_k^2
    tr = 0.0
    for k in range(3):
        tr += 2.0 * (wk[_AX + k] ** 2 + wk[_AY + k] ** 2) + wk[_C + k] ** 2
    out[O5_FRO] = min(math.sqrt(tr), CLIP) if tr < np.inf else CLIP
    if (not smax > 1e-150 or eps / (smax * smax) > 1e250) and cmax > 0.0:
        # no authority, but a proximal centre: the answer is the centre's projection on the
        # limits, which the solver below finds with the matrix left unnormalised
        smax = 1.0
    if not smax > 1e-150 or eps / (smax * smax) > 1e250:
        # no authority at all: zero effort, everything undelivered
        acc = 0.0
        for k in range(3):
            r = _sf(P_ref[k])
            out[O5_RES + k] = r
            if bmax > 0.0:
                acc += (wk[_B + k] / bmax) ** 2
        out[O5_UNDELIVERED] = min(bmax * s_ref * math.sqrt(acc), CLIP)
        out[O5_SINGULAR] = 1.0
        return
    # ---- normalise: A = smax * Ahat, b = bn * bhat, x = (bn / smax) * xhat, with bn the scale
    # of the request or of the centre's power, whichever is larger (bn = bmax without a centre)
    inv_s = 1.0 / smax
    for k in range(9):
        wk[k] *= inv_s
    epsh = eps * inv_s * inv_s
    muh = (eps + rho) * inv_s * inv_s
    bn = max(bmax, smax * cmax)
    if not bn < CLIP:
        bn = bmax
        cs0 = cs1 = cs2 = cs3 = cs4 = 0.0
    gx = smax / bn if bn > 0.0 else 0.0
    for k in range(3):
        if bn > 0.0:
            wk[_B + k] /= bn
        wk[_RHO + k] = min(_pos(I_max[k]) / i_ref * gx, 1e200)
    Uh = min(_pos(U0max) / u_ref * gx, 1e200)
    if not _pos(U0max) > 0.0 or (bn > 0.0 and Uh <= ZERO_EFFORT):
        # no U_diff^0DC to use (a zero bound, or one that moves at most ZERO_EFFORT of the
        # request): its column is dropped, so that no solver meets an interval with an empty
        # interior (the interior point once ended 9 % off the optimum at such a point)
        Uh = 0.0
        for k in range(3):
            wk[_C + k] = 0.0
    # the centre, normalised, in sequence and in phase coordinates
    has_cen = cs0 != 0.0 or cs1 != 0.0 or cs2 != 0.0 or cs3 != 0.0 or cs4 != 0.0
    if has_cen:
        cen_p = complex(cs0 * gx, cs1 * gx)
        cen_n = complex(cs2 * gx, cs3 * gx)
        wk[_CEN + 6] = cs4 * gx
        wk[_CEN + 7] = cen_p.real
        wk[_CEN + 8] = cen_p.imag
        wk[_CEN + 9] = cen_n.real
        wk[_CEN + 10] = cen_n.imag
        wk[_CEN + 11] = cs4 * gx
        for k in range(3):
            ck = phase_phasor(cen_p, cen_n, k)
            wk[_CEN + 2 * k] = ck.real
            wk[_CEN + 2 * k + 1] = ck.imag
    else:
        for i in range(12):
            wk[_CEN + i] = 0.0
    # ---- no optimum carries more than R in any phase: (mu/2)|x* - c|^2 <= f(0) - const =
    # |b|^2/2 + (mu/2)|c|^2 gives |x*| <= |c| + sqrt(|b|^2/mu + |c|^2), and |i^k| <= sqrt2 |x|.
    # A larger limit (an infinite one) is capped at R: the optimum is the same, and the
    # solvers' scales (the interior point's floor, the guard below) stay those of the problem
    # instead of 1e200
    if bn > 0.0:
        nb2 = wk[_B] * wk[_B] + wk[_B + 1] * wk[_B + 1] + wk[_B + 2] * wk[_B + 2]
        nc2 = 0.0
        for i in range(7, 12):
            nc2 += wk[_CEN + i] * wk[_CEN + i]
        r_cap = _SQ2 * (math.sqrt(nc2) + math.sqrt(nb2 / muh + nc2)) * (1.0 + 1e-6)
        if r_cap < 1e200:
            for k in range(3):
                if wk[_RHO + k] > r_cap:
                    wk[_RHO + k] = r_cap
    # ---- Gram matrix G = A A^T (normalised), Cholesky of G + eps I into mat
    a0x = wk[_AX]
    a1x = wk[_AX + 1]
    a2x = wk[_AX + 2]
    a0y = wk[_AY]
    a1y = wk[_AY + 1]
    a2y = wk[_AY + 2]
    c0 = wk[_C]
    c1 = wk[_C + 1]
    c2 = wk[_C + 2]
    g00 = 2.0 * (a0x * a0x + a0y * a0y) + c0 * c0 + muh
    g11 = 2.0 * (a1x * a1x + a1y * a1y) + c1 * c1 + muh
    g22 = 2.0 * (a2x * a2x + a2y * a2y) + c2 * c2 + muh
    g01 = -(a0x * a1x + a0y * a1y) + c0 * c1
    g02 = -(a0x * a2x + a0y * a2y) + c0 * c2
    g12 = -(a1x * a2x + a1y * a2y) + c1 * c2
    l00 = math.sqrt(g00)
    l10 = g01 / l00
    l20 = g02 / l00
    t11 = g11 - l10 * l10
    l11 = math.sqrt(t11) if t11 > muh else math.sqrt(muh)
    l21 = (g12 - l20 * l10) / l11
    t22 = g22 - l20 * l20 - l21 * l21
    l22 = math.sqrt(t22) if t22 > muh else math.sqrt(muh)
    mat[0, 0] = l00
    mat[0, 1] = 0.0
    mat[0, 2] = 0.0
    mat[1, 0] = l10
    mat[1, 1] = l11
    mat[1, 2] = 0.0
    mat[2, 0] = l20
    mat[2, 1] = l21
    mat[2, 2] = l22
    dl = l00 * l11 * l22
    lam = _smallest_eig_gram(g00, g11, g22, g01, g02, g12, dl * dl)
    lam = lam * lam - muh
    out[O5_SIGMA_MIN] = min(math.sqrt(lam) * smax, CLIP) if lam > 0.0 else 0.0
    out[O5_SINGULAR] = 1.0 if lam <= epsh else 0.0
    if bn == 0.0:
        return
    # ---- fast path: m = (G + mu I)^-1 (b - A c), x = c + A^T m, one step of refinement
    b0 = wk[_B]
    b1 = wk[_B + 1]
    b2 = wk[_B + 2]
    if has_cen:
        b0 -= a0x * wk[_CEN] + a0y * wk[_CEN + 1] + c0 * wk[_CEN + 6]
        b1 -= a1x * wk[_CEN + 2] + a1y * wk[_CEN + 3] + c1 * wk[_CEN + 6]
        b2 -= a2x * wk[_CEN + 4] + a2y * wk[_CEN + 5] + c2 * wk[_CEN + 6]
    r0 = b0
    r1 = b1
    r2 = b2
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    # the two substitutions are a chain of six dependent steps per pass: multiplications by
    # the reciprocals of the diagonal (a division is 4x a multiply's latency)
    il00 = 1.0 / l00
    il11 = 1.0 / l11
    il22 = 1.0 / l22
    for _ in range(2):
        z0 = r0 * il00
        z1 = (r1 - l10 * z0) * il11
        z2 = (r2 - l20 * z0 - l21 * z1) * il22
        y2 = z2 * il22
        y1 = (z1 - l21 * y2) * il11
        y0 = (z0 - l10 * y1 - l20 * y2) * il00
        m0 += y0
        m1 += y1
        m2 += y2
        r0 = b0 - (g00 * m0 + g01 * m1 + g02 * m2)
        r1 = b1 - (g01 * m0 + g11 * m1 + g12 * m2)
        r2 = b2 - (g02 * m0 + g12 * m1 + g22 * m2)
    n0 = -(m0 * a0x + m1 * a1x + m2 * a2x) / 3.0
    n1 = -(m0 * a0y + m1 * a1y + m2 * a2y) / 3.0
    wk[_W] = m0
    wk[_W + 1] = m1
    wk[_W + 2] = m2
    wk[_W + 3] = n0
    wk[_W + 4] = n1
    t = wk[_CEN + 6] + m0 * c0 + m1 * c1 + m2 * c2
    inside = abs(t) <= Uh
    # a phase limit at or below rlim counts as zero (method5_zero_phase); such a phase is
    # inside only with no current at all (its squares can underflow: a current of 1e-184 once
    # passed as inside a limit of 1e-205, found by the property test in CI)
    rlim = max(ZERO_EFFORT, ZERO_LIMIT_REL * max(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2]))
    for k in range(3):
        vx = wk[_CEN + 2 * k] + 3.0 * (wk[_W + k] * wk[_AX + k] + n0)
        vy = wk[_CEN + 2 * k + 1] + 3.0 * (wk[_W + k] * wk[_AY + k] + n1)
        if vx * vx + vy * vy > wk[_RHO + k] * wk[_RHO + k]:
            inside = False
        elif wk[_RHO + k] <= rlim and (vx != 0.0 or vy != 0.0):
            inside = False
    status = STATUS_FAST
    iters = 0
    use_ipm = False
    reduced = False
    ipx = ipy = inx = iny = u = 0.0
    if not inside:
        # a phase allowed no current (limit <= ZERO_LIMIT_REL of the largest): its cone has no
        # interior, which the general solvers handle badly; the exact reduced problem instead
        nzero = 0
        kz = 0
        for k in range(3):
            if wk[_RHO + k] <= rlim:
                nzero += 1
                kz = k
        if nzero > 0:
            reduced = True
            status = STATUS_CONSTRAINED
            axs = (wk[_AX], wk[_AX + 1], wk[_AX + 2])
            ays = (wk[_AY], wk[_AY + 1], wk[_AY + 2])
            ccs = (c0, c1, c2)
            bbs = (wk[_B], wk[_B + 1], wk[_B + 2])
            if nzero >= 2:
                u = no_current_u(ccs, bbs, wk[_CEN + 6], Uh, muh)
            else:
                kj = (kz + 1) % 3
                kl = (kz + 2) % 3
                w0, w1, u, iters = zero_phase_solve(
                    wk, _ZP, kz, axs, ays, ccs, bbs,
                    0.5 * (wk[_CEN + 2 * kj] - wk[_CEN + 2 * kl]),
                    0.5 * (wk[_CEN + 2 * kj + 1] - wk[_CEN + 2 * kl + 1]),
                    wk[_CEN + 6], min(wk[_RHO + kj], wk[_RHO + kl]), Uh, muh)
                # i^kj = w, i^kl = -w
                for k in range(3):
                    if k == kz:
                        continue
                    sg = 1.0 if k == kj else -1.0
                    ipx, ipy, inx, iny = _add_phase(k, sg * w0, sg * w1, ipx, ipy, inx, iny)
            u = min(max(u, -Uh), Uh)
    if not inside and not reduced:
        status, iters = _newton(wk, Uh, muh)
        if status != STATUS_CONSTRAINED:
            st2, it2 = _ipm(wk, Uh, muh)
            if _ipm_polish(wk, Uh, muh) == 1:
                st2 = STATUS_CONSTRAINED
            status = STATUS_IPM if st2 == STATUS_CONSTRAINED else STATUS_CAP
            iters += it2
            use_ipm = True
    if reduced:
        pass
    elif use_ipm:
        ipx = wk[_X]
        ipy = wk[_X + 1]
        inx = wk[_X + 2]
        iny = wk[_X + 3]
        u = min(max(wk[_X + 4], -Uh), Uh)
    else:
        # primal from the multipliers: i^k = proj(3 (m_k a_k + n)), u = clip(c.m)
        t = wk[_CEN + 6] + wk[_W] * c0 + wk[_W + 1] * c1 + wk[_W + 2] * c2
        u = min(max(t, -Uh), Uh)
        ipx = 0.0
        ipy = 0.0
        inx = 0.0
        iny = 0.0
        for k in range(3):
            vx = wk[_CEN + 2 * k] + 3.0 * (wk[_W + k] * wk[_AX + k] + wk[_W + 3])
            vy = wk[_CEN + 2 * k + 1] + 3.0 * (wk[_W + k] * wk[_AY + k] + wk[_W + 4])
            px, py, _f, _h = _disk(vx, vy, wk[_RHO + k])
            ipx, ipy, inx, iny = _add_phase(k, px, py, ipx, ipy, inx, iny)
    Ip = complex(ipx, ipy)
    In = complex(inx, iny)
    # guard: dropping the (tolerance-sized) zero-sequence part may move a phase past its limit
    gam = 1.0
    limited = False
    # the slack is relative to the problem's current scale: the largest limit, or the
    # largest phase current where that is smaller (a very large limit on one phase must not
    # widen the slack of the others)
    # (the fast path needs none: its phase currents are the ones the inside check accepted, up
    # to the rounding of the sequence transform, 1e-16 of the 1e-9 slack; skipping it there is
    # 11 % of the kernel's instructions on typical points. Not where a limit is below 1e-150:
    # the inside check's squares may underflow there, and the guard's magnitudes are hypot)
    small = min(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2]) <= SQ_SAFE_LO
    nk = 0 if (status == STATUS_FAST and not small) else 3
    a0 = a1 = a2 = rmx = 0.0
    if nk > 0:
        a0 = abs(phase_phasor(Ip, In, 0))
        a1 = abs(phase_phasor(Ip, In, 1))
        a2 = abs(phase_phasor(Ip, In, 2))
        rmx = min(max(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2]), max(a0, a1, a2))
    for k in range(nk):
        a = a0 if k == 0 else (a1 if k == 1 else a2)
        rk = wk[_RHO + k]
        if a > rk + 1e-9 * rmx:
            gam = min(gam, (rk + 0.99e-9 * rmx) / a)
        if status != STATUS_FAST and a >= rk * (1.0 - ACTIVE_TOL):
            limited = True
    if status != STATUS_FAST and abs(u) >= Uh * (1.0 - ACTIVE_TOL):
        limited = True
    Ip = Ip * gam
    In = In * gam
    # ---- undelivered power with the returned allocation
    acc = 0.0
    for k in range(3):
        ik = phase_phasor(Ip, In, k)
        rk = wk[_B + k] - (wk[_AX + k] * ik.real + wk[_AY + k] * ik.imag + wk[_C + k] * u)
        acc += rk * rk
        out[O5_RES + k] = _sf(rk * bn * s_ref)
    und = math.sqrt(acc) * bn * s_ref
    out[O5_UNDELIVERED] = und if und < CLIP else CLIP  # (NaN cannot arise; guard anyway)
    f_i = (bn / smax) * i_ref
    f_u = (bn / smax) * u_ref
    out[O5_IP_RE] = _sf(Ip.real * f_i)
    out[O5_IP_IM] = _sf(Ip.imag * f_i)
    out[O5_IN_RE] = _sf(In.real * f_i)
    out[O5_IN_IM] = _sf(In.imag * f_i)
    u0lim = _pos(U0max)
    out[O5_U0] = min(max(_sf(u * f_u), -u0lim), u0lim)
    out[O5_LIMITED] = 1.0 if limited else 0.0
    out[O5_ITER] = float(iters)
    out[O5_STATUS] = float(status)


@njit(cache=True, error_model="numpy")
def method5_reference(
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale, out
):
    """:func:`method5_core` with its own scratch (allocates; for Python and tests).

    Parameters
    ----------
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        As in :func:`method5_core`.
    P_ref, I_dc, I_max : ndarray of float64, shape (3,)
        As in :func:`method5_core`.
    U0max : float
        As in :func:`method5_core`.
    scale : ndarray of float64, shape (4,)
        As in :func:`method5_core`.
    out : ndarray of float64, shape (OUT5_SIZE,)
        Output vector.
    """
    mat = np.empty((3, 3))
    work = np.empty(WORK5_SIZE)
    method5_core(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                 out, mat, work)


@njit(cache=True, error_model="numpy")
def method5_loop(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                 out):
    """Loop of :func:`method5_core` over N operating points (numba, one core).

    Parameters
    ----------
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : ndarray of complex128, shape (N,)
        Phasors per point.
    P_ref, I_dc, I_max : ndarray of float64, shape (N, 3), C-contiguous
        Vertical power references, DC additive currents and per-phase current limits.
    U0max : ndarray of float64, shape (N,)
        U_diff^0DC bound per point.
    scale : ndarray of float64, shape (4,)
        ``[I_ref, U_ref, S_ref, eps]``, the same for every point.
    out : ndarray of float64, shape (N, OUT5_SIZE)
        Kernel outputs, row by row.
    """
    mat = np.empty((3, 3))
    work = np.empty(WORK5_SIZE)
    _method5_rows(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                  out, mat, work)


@njit(cache=True, error_model="numpy", _nrt=False)
def _method5_rows(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                  out, mat, work):
    """Body of :func:`method5_loop` without reference counting (row views cost nothing)."""
    for i in range(Ug_p.shape[0]):
        method5_core(Ug_p[i], Ug_n[i], Ud_p[i], Ud_n[i], Is_p[i], Is_n[i], Z_arm[i], P_ref[i],
                     I_dc[i], I_max[i], U0max[i], scale, out[i], mat, work)


def _scale_arg(scale: np.ndarray | None) -> np.ndarray:
    s = SCALE_SI if scale is None else np.ascontiguousarray(scale, dtype=float)
    if s.shape != (SCALE5_SIZE,):
        raise ValueError(f"scale must have shape ({SCALE5_SIZE},), got {s.shape}")
    return s


def _imax3(I_max: np.ndarray | float) -> np.ndarray:
    a = np.asarray(I_max, dtype=float)
    return np.ascontiguousarray(np.broadcast_to(a, (3,)) if a.ndim == 0 else a)


@dataclass(frozen=True)
class Method5Result:
    """Result of :func:`solve_method5` (one operating point).

    Attributes
    ----------
    I_sum_p, I_sum_n : complex
        AC additive current references (RMS phasors, frame of the inputs).
    U0dc : float
        :math:`U_{diff}^{0DC}` reference.
    limited : bool
        True if a limit (a phase current or the U_diff^0DC bound) is active.
    sigma_min : float
        Smallest singular value of the scaled 3x5 matrix (dimensionless).
    undelivered : float
        ``||P_ref - P(x)||_2`` (unit of ``P_ref``).
    singular : bool
        True if ``sigma_min <= sqrt(eps)`` (a direction is damped rather than delivered).
    residual : ndarray, shape (3,)
        Undelivered power per phase.
    fro : float
        Frobenius norm of the scaled matrix.
    iterations : int
        Newton iterations (0 on the fast path).
    status : int
        ``STATUS_FAST`` (0), ``STATUS_CONSTRAINED`` (1), ``STATUS_CAP`` (2), ``STATUS_TRIVIAL``
        (3).
    """

    I_sum_p: complex
    I_sum_n: complex
    U0dc: float
    limited: bool
    sigma_min: float
    undelivered: float
    singular: bool
    residual: np.ndarray
    fro: float
    iterations: int
    status: int


def solve_method5(
    Ud_p: complex,
    Ud_n: complex,
    Is_p: complex,
    Is_n: complex,
    Z_arm: complex,
    P_ref: np.ndarray,
    I_dc: np.ndarray,
    I_max: np.ndarray | float,
    U0max: float,
    scale: np.ndarray | None = None,
    Ug_p: complex = 0j,
    Ug_n: complex = 0j,
) -> Method5Result:
    """Python-friendly wrapper of :func:`method5_core` for one operating point.

    Parameters
    ----------
    Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        Differential voltage and grid current sequence phasors, arm impedance.
    P_ref, I_dc : array_like of float, shape (3,)
        Vertical power references and DC additive currents.
    I_max : float or array_like of float, shape (3,)
        Per-phase limits of the RMS AC additive current (a float applies to every phase).
    U0max : float
        Bound of :math:`|U_{diff}^{0DC}|`.
    scale : array_like, shape (4,), optional
        ``[I_ref, U_ref, S_ref, eps]`` (default :data:`SCALE_SI`, for SI inputs).
    Ug_p, Ug_n : complex
        Grid voltage (unused by the model; kept for the common interface).

    Returns
    -------
    Method5Result
        References and diagnostics.
    """
    out = np.empty(OUT5_SIZE)
    method5_reference(
        complex(Ug_p), complex(Ug_n), complex(Ud_p), complex(Ud_n), complex(Is_p),
        complex(Is_n), complex(Z_arm), np.ascontiguousarray(P_ref, dtype=float),
        np.ascontiguousarray(I_dc, dtype=float), _imax3(I_max), float(U0max),
        _scale_arg(scale), out,
    )
    return Method5Result(
        complex(out[0], out[1]), complex(out[2], out[3]), float(out[O5_U0]),
        bool(out[O5_LIMITED] > 0.5), float(out[O5_SIGMA_MIN]), float(out[O5_UNDELIVERED]),
        bool(out[O5_SINGULAR] > 0.5), out[O5_RES:O5_RES + 3].copy(), float(out[O5_FRO]),
        int(out[O5_ITER]), int(out[O5_STATUS]),
    )


@dataclass(frozen=True)
class Method5Batch:
    """Result of :func:`method5_batch` (arrays of shape (N,) unless stated).

    Attributes
    ----------
    I_sum_p, I_sum_n : ndarray of complex
        AC additive current references.
    U0dc : ndarray of float
        :math:`U_{diff}^{0DC}` references.
    limited, singular : ndarray of bool
        Flags, as in :class:`Method5Result`.
    sigma_min, undelivered : ndarray of float
        Diagnostics, as in :class:`Method5Result`.
    status : ndarray of int
        Solver status per point.
    raw : ndarray of float, shape (N, OUT5_SIZE)
        The kernel's output rows.
    """

    I_sum_p: np.ndarray
    I_sum_n: np.ndarray
    U0dc: np.ndarray
    limited: np.ndarray
    sigma_min: np.ndarray
    undelivered: np.ndarray
    singular: np.ndarray
    status: np.ndarray
    raw: np.ndarray


def method5_batch(
    Ud_p: np.ndarray | complex,
    Ud_n: np.ndarray | complex,
    Is_p: np.ndarray | complex,
    Is_n: np.ndarray | complex,
    Z_arm: np.ndarray | complex,
    P_ref: np.ndarray,
    I_dc: np.ndarray,
    I_max: np.ndarray | float,
    U0max: np.ndarray | float,
    scale: np.ndarray | None = None,
    Ug_p: np.ndarray | complex = 0j,
    Ug_n: np.ndarray | complex = 0j,
) -> Method5Batch:
    """Vectorised :func:`method5_core` over many operating points (one core).

    Phasors broadcast to shape (N,); ``P_ref``, ``I_dc`` and ``I_max`` to (N, 3) (a scalar or
    shape-(N,) ``I_max`` applies to all three phases); ``U0max`` to (N,).

    Parameters
    ----------
    Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex or array_like
        Phasors per point.
    P_ref, I_dc : array_like, shape (3,) or (N, 3)
        Vertical power references and DC additive currents.
    I_max : float or array_like, shape (N,), (3,) or (N, 3)
        Per-phase AC additive current limits.
    U0max : float or array_like, shape (N,)
        U_diff^0DC bounds.
    scale : array_like, shape (4,), optional
        ``[I_ref, U_ref, S_ref, eps]`` (default :data:`SCALE_SI`).
    Ug_p, Ug_n : complex or array_like
        Grid voltage (unused by the model).

    Returns
    -------
    Method5Batch
        References and diagnostics per point.
    """
    cplx = [np.asarray(a, dtype=np.complex128) for a in (Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n,
                                                         Z_arm)]
    P_ref = np.asarray(P_ref, dtype=float)
    I_dc = np.asarray(I_dc, dtype=float)
    Im = np.asarray(I_max, dtype=float)
    U0 = np.asarray(U0max, dtype=float)
    if P_ref.shape[-1:] != (3,) or I_dc.shape[-1:] != (3,):
        raise ValueError("P_ref and I_dc must have a last axis of length 3")
    if Im.ndim == 0 or (Im.ndim == 1 and Im.shape != (3,)):
        Im = Im[..., None]
    shape = np.broadcast_shapes(*(a.shape for a in cplx), P_ref.shape[:-1], I_dc.shape[:-1],
                                Im.shape[:-1], U0.shape, (1,))
    if len(shape) != 1:
        raise ValueError(f"operating points must broadcast to a 1-D shape, got {shape}")
    N = shape[0]
    cplx = [np.ascontiguousarray(np.broadcast_to(a, shape)) for a in cplx]
    P_ref = np.ascontiguousarray(np.broadcast_to(P_ref, (N, 3)))
    I_dc = np.ascontiguousarray(np.broadcast_to(I_dc, (N, 3)))
    Im = np.ascontiguousarray(np.broadcast_to(Im, (N, 3)))
    U0 = np.ascontiguousarray(np.broadcast_to(U0, shape))
    out = np.empty((N, OUT5_SIZE))
    method5_loop(*cplx, P_ref, I_dc, Im, U0, _scale_arg(scale), out)
    return Method5Batch(
        out[:, 0] + 1j * out[:, 1], out[:, 2] + 1j * out[:, 3], out[:, O5_U0].copy(),
        out[:, O5_LIMITED] > 0.5, out[:, O5_SIGMA_MIN].copy(), out[:, O5_UNDELIVERED].copy(),
        out[:, O5_SINGULAR] > 0.5, out[:, O5_STATUS].astype(int), out,
    )


def method5_matrix(
    Ud_p: complex,
    Ud_n: complex,
    Is_p: complex,
    Is_n: complex,
    Z_arm: complex,
    I_dc: np.ndarray,
    scale: np.ndarray | None = None,
) -> np.ndarray:
    r"""The scaled 3x5 matrix of Method 5 (for conditioning maps and checks).

    Built from the identity: the Method-4 model of ``vertical._build_matrix`` for the current
    columns, ``vertical_power_phase`` for the :math:`U_{diff}^{0DC}` column, then scaled.

    Parameters
    ----------
    Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        Differential voltage and grid current sequence phasors, arm impedance.
    I_dc : array_like of float, shape (3,)
        DC additive currents.
    scale : array_like, shape (4,), optional
        ``[I_ref, U_ref, S_ref, eps]`` (default :data:`SCALE_SI`).

    Returns
    -------
    ndarray, shape (3, 5)
        ``A`` with :math:`(P^a, P^b, P^c)/S_{ref} = A\,x` for the scaled unknowns
        :math:`x = [\mathrm{Re} I^+, \mathrm{Im} I^+, \mathrm{Re} I^-, \mathrm{Im} I^-]/I_{ref}`
        and :math:`x_5 = U_{diff}^{0DC}/U_{ref}` (the sequence order, ``+`` before ``-``).
    """
    s = _scale_arg(scale)
    M = np.empty((3, 4))
    _build_matrix(4, 0j, 0j, complex(Ud_p), complex(Ud_n), complex(Is_p), complex(Is_n),
                  complex(Z_arm), M, np.empty(3))
    idc = np.ascontiguousarray(I_dc, dtype=float)
    col = np.array([vertical_power_phase(0j, 0j, 0j, 0j, 1.0, float(idc[k])) for k in range(3)])
    A = np.empty((3, 5))
    A[:, 0:2] = M[:, 2:4] * s[0]
    A[:, 2:4] = M[:, 0:2] * s[0]
    A[:, 4] = col * s[1]
    return A / s[2]
