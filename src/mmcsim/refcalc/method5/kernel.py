r"""Method 5's compiled kernels of one operating point, with the caller's scratch.

:func:`method5_core` (and its variants with a proximal centre and with a zero-sequence
voltage) reads the problem off the Method-4 model, normalises it, and solves it with the fast
path (:mod:`~mmcsim.refcalc.method5.fast`), the exact reduced problem where a phase is allowed
no current (:mod:`mmcsim.refcalc.method5_zero_phase`), the dual Newton
(:mod:`~mmcsim.refcalc.method5.newton`) or, where that fails, the interior point and its polish
(:mod:`~mmcsim.refcalc.method5.interior`, :mod:`~mmcsim.refcalc.method5.polish`). The output
vector's layout is in :mod:`mmcsim.refcalc.method5`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mmcsim.refcalc.method5.fast import _fast_path
from mmcsim.refcalc.method5.interior import _ipm
from mmcsim.refcalc.method5.layout import (
    _AX,
    _AY,
    _B,
    _C,
    _CEN,
    _RHO,
    _W,
    _X,
    _ZP,
    O5_FRO,
    O5_IN_IM,
    O5_IN_RE,
    O5_IP_IM,
    O5_IP_RE,
    O5_ITER,
    O5_LIMITED,
    O5_RES,
    O5_SINGULAR,
    O5_STATUS,
    O5_U0,
    O5_UNDELIVERED,
    OUT5_SIZE,
    STATUS_CAP,
    STATUS_CONSTRAINED,
    STATUS_FAST,
    STATUS_IPM,
    STATUS_TRIVIAL,
)
from mmcsim.refcalc.method5.newton import _disk, _newton
from mmcsim.refcalc.method5.polish import _ipm_polish
from mmcsim.refcalc.method5_zero_phase import (
    ZERO_EFFORT,
    ZERO_LIMIT_REL,
    no_current_u,
    zero_phase_solve,
)
from mmcsim.refcalc.power_identity import _EA, _unit_current_powers, vertical_power_phase
from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.vertical import CLIP, SQ_SAFE_LO, _sc, _sf

#: Name of the method (``mmcsim.refcalc.METHOD_NAMES`` lists it with the paper's 0-4).
METHOD5_NAME = "Method 5: U_diff + U_sum, joint I_sum+, I_sum-, U_diff^0DC allocation (QP)"
#: Relative closeness to a limit at which a constraint counts as active for the flag.
ACTIVE_TOL = 1e-9

_SQ2 = math.sqrt(2.0)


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
def _add_phase(k, px, py, ipx, ipy, inx, iny):
    """Add phase k's current px + j py to the sequence sums; returns the four updated sums.

    I+ = 1/3 sum_k i^k e^{-j alpha_k}, I- = 1/3 sum_k i^k e^{+j alpha_k}.
    """
    er = _EA[k].real
    ei = _EA[k].imag
    return (ipx + (px * er + py * ei) / 3.0, ipy + (py * er - px * ei) / 3.0,
            inx + (px * er - py * ei) / 3.0, iny + (py * er + px * ei) / 3.0)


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
        Output vector, layout in :mod:`mmcsim.refcalc.method5`.
    mat : ndarray of float64, shape (>= 3, >= 3)
        A 2-D scratch slot of the kernels' signature; Method 5 does not use it.
    work : ndarray of float64, shape (>= WORK5_SIZE,)
        Scratch (1-D).
    """
    _method5_impl(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale,
                  out, work, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0j)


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
                  out, work, rho, x_prev[0], x_prev[1], x_prev[2], x_prev[3], x_prev[4], 0j)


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
                  out, work, rho, x_prev[0], x_prev[1], x_prev[2], x_prev[3], x_prev[4],
                  U_zero)


@njit(cache=True, error_model="numpy", _nrt=False)
def _method5_impl(
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, P_ref, I_dc, I_max, U0max, scale, out, work,
    rho, xp0, xp1, xp2, xp3, xp4, U_zero,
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
    # ---- fast path: the unconstrained minimiser, if it is within the limits; a phase limit at
    # or below rlim counts as zero (method5_zero_phase)
    rlim = max(ZERO_EFFORT, ZERO_LIMIT_REL * max(wk[_RHO], wk[_RHO + 1], wk[_RHO + 2]))
    inside = _fast_path(wk, muh, epsh, smax, bn, Uh, rlim, has_cen, out)
    if bn == 0.0:
        return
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
            ccs = (wk[_C], wk[_C + 1], wk[_C + 2])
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
        t = wk[_CEN + 6] + wk[_W] * wk[_C] + wk[_W + 1] * wk[_C + 1] + wk[_W + 2] * wk[_C + 2]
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
