r"""Method 6 as a reference method: one allocation of the internal energy powers.

Method 6 (not from the paper; ``docs/theory.md`` §14) allocates the vertical power requests of
the energy loops and keeps the horizontal ones over every degree of freedom a half-bridge MMC
has at the fundamental: the AC additive currents :math:`I_{sum}^+, I_{sum}^-`,
:math:`U_{diff}^{0DC}`, a fundamental zero-sequence differential voltage :math:`U_z`
(isolated neutral only) and the per-phase DC additive currents. With Method 4's model
(:math:`U_{sum}^\pm = -2 Z_{arm} I_{sum}^\pm`) and the identity of ``docs/theory.md`` §2, per
phase k

.. math::

    P_{u\to l}^k &= -2\,\mathrm{Re}\{(E^k + U^0 + U_z)\,\overline{I^k}\}
                     - 2\,U_{diff}^{0DC} (I_{dc}^k + \delta^k) \\
    P_{leg}^k &= U_{dc}(I_{dc}^k + \delta^k) - \mathrm{Re}\{(U_d^k + U^0)\overline{I_s^k}\}
                 - \mathrm{Re}\{U_z \overline{I_s^k}\}

(:math:`E^k` Method 5's effective voltage, :math:`U^0` the zero sequence of the differential
voltage reference, :math:`I_{dc}^k` the controller's DC additive current references, which give
each leg the power the total and horizontal energy loops ask for when :math:`U_z` and the AC
additive currents are zero; the arm losses are left to the total and horizontal loops, as the
controller leaves them). The DC currents have an authority of :math:`U_{dc}` per ampere over
the leg powers, so the horizontal requests are always met exactly: the DC shifts
:math:`\delta^k` (zero sum, the DC power is unchanged) cancel the leg power that :math:`U_z`
adds (:func:`dc_shift`). What is left is the vertical
allocation over :math:`y = (I^\pm, U_{diff}^{0DC}, U_z)` with the DC shifts substituted,

.. math:: \min_y\ \tfrac12\|P(y) - P_{ref}\|^2 + \tfrac{\varepsilon}{2}\|y\|^2
          + \tfrac{\rho}{2}\|y - y_p\|^2

(scaled units of Method 5, :math:`U_z` over :data:`U_Z_REF_FRAC` of U_diff^0DC's range), subject to
Method 5's limits (the limiter's per-phase :math:`|I^k| \le I_{max}^k` and
:math:`|U_{diff}^{0DC}| \le U_0^{max}`, both evaluated by the controller with the applied
:math:`U_z`) and the arm voltage limits of :math:`U_z`:
:math:`\sqrt2\,|U_d^k + U^0 + U_z| + |U_{diff}^{0DC}| \le \min(U_{dc}/2, v_{C\Sigma} - U_{dc}/2)
- m` (the U_diff^0DC bound's own form, :func:`mmcsim.refcalc.udiff0.udiff0_bound`) and
:math:`|U_z| \le` :data:`U_Z_CAP_FRAC` of U_diff^0DC's rated range.

:math:`P` is bilinear in :math:`(U_z, I)` and in :math:`(U_{diff}^{0DC}, \delta)`, but linear in
each of the two blocks :math:`(I^\pm, U_{diff}^{0DC})` and :math:`U_z` when the other is fixed.
Each update takes one proximal alternating step (a Gauss-Seidel sweep):

1. :math:`(I^\pm, U_{diff}^{0DC})` with :math:`U_z` at its previous value: Method 5's strictly
   convex problem with the effective voltages :math:`E^k + U^0 + U_z`
   (:func:`~mmcsim.refcalc.method5.method5_core_prox_zero`, bounded solvers);
2. :math:`U_z` with the new currents and U_diff^0DC: a strictly convex two-dimensional
   quadratic over the intersection of four disks, solved exactly (:func:`qp_disks`: the
   unconstrained minimiser, each disk's trust-region problem, each pair's intersection
   points; at most 4 trust-region solves of :data:`~mmcsim.refcalc.method5_zero_phase.MAX_SECULAR`
   Newton steps).

Both steps are unique minimisers of strictly convex problems whose data vary continuously, so
one update is a continuous function of its inputs and of the previous allocation; each
decreases the objective (a descent method on the joint problem, whose fixed points are its
stationary points within the limits), and in a steady state :math:`y = y_p` delivers the
power of the exact bilinear model. The proximal weight is Method 5's
(``control.method5_rho``); :math:`\varepsilon` is chosen a priori so that an unknown the
request does not need returns to zero within the vertical loops' time :math:`1/k_p`
(:func:`whole_params`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mmcsim.methods.interface import ReferenceMethod, state_matrix
from mmcsim.methods.joint import joint_params
from mmcsim.refcalc.linalg3 import _smallest_eig_gram
from mmcsim.refcalc.method5 import (
    O5_LIMITED,
    O5_U0,
    OUT5_SIZE,
    SCALE5_SIZE,
    WORK5_SIZE,
    method5_core_prox_zero,
)
from mmcsim.refcalc.method5_zero_phase import trust_region_2x2
from mmcsim.refcalc.power_identity import (
    _EA,
    _method_ac_power,
    _unit_current_powers,
    leg_power_phase,
    vertical_power_phase,
)
from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.udiff0 import udiff0_bound
from mmcsim.refcalc.vertical import CLIP, _sc, _sf

#: Cost scale of U_z as a fraction of U_diff^0DC's rated range ``U_ref`` (Method 5's scale,
#: the arm voltage headroom at the rated point, a peak value): U_z is an RMS phasor, so
#: ``U_ref / sqrt(2)`` spends the same headroom in a phase it is aligned with.
U_Z_REF_FRAC = 1.0 / math.sqrt(2.0)
#: Cap of ``|U_z|`` as a fraction of ``U_ref``: the same headroom as the cost scale. It bounds the
#: DC shift U_z asks for, ``|Re(U_z conj I_s^k)| / U_dc``: 52 A at the rated grid current of
#: Table II with i_lim = 1.1 pu, 4 % of the arm current rating (the limiter's allowed AC
#: current is computed with the controller's DC currents, without that shift).
U_Z_CAP_FRAC = 1.0 / math.sqrt(2.0)
#: Relative tolerance of the disk constraints in :func:`qp_disks` (a point counts as inside).
DISK_TOL = 1e-10

#: ``par`` layout: Method 5's (scales ``[I_ref, U_ref, S_ref, eps]``, proximal weight, hold
#: floor, hold fraction; :func:`~mmcsim.methods.joint.joint_params`) with Method 6's eps, then
#: the cost scale of U_z (V), its cap (V), the margin of the U_diff^0DC bound (V) and the
#: proximal weight of U_z (:func:`whole_params`).
PAR_SCALE, PAR_RHO, PAR_FLOOR, PAR_REL = 0, SCALE5_SIZE, SCALE5_SIZE + 1, SCALE5_SIZE + 2
PAR_ZREF, PAR_ZCAP, PAR_MARGIN = SCALE5_SIZE + 3, SCALE5_SIZE + 4, SCALE5_SIZE + 5
PAR_RHOZ = SCALE5_SIZE + 6
PAR_SIZE = SCALE5_SIZE + 7
#: ``state`` layout (scratch, nothing is carried between updates): step 1's output, its
#: matrix and work vector, the proximal centre (5), the DC currents (3), powers (3), DC shifts
#: (3), the unit-U_z shifts (6), the disks (4 x 3), the requests (3), step 2's rows G (3 x 2)
#: and the most Newton steps of one of step 2's trust-region solves (for tests).
_OUT, _MAT = 0, OUT5_SIZE
_WORK = _MAT + 9
_XP = _WORK + WORK5_SIZE
_IDC = _XP + 5
_P = _IDC + 3
_D = _P + 3
_DZ = _D + 3
_DSK = _DZ + 6
N_DISK = 4
_PR = _DSK + 3 * N_DISK
_G = _PR + 3
_ITZ = _G + 6
STATE_SIZE = _ITZ + 1

_SQ2 = math.sqrt(2.0)


@njit(cache=True, error_model="numpy", _nrt=False)
def dc_shift(U_z, Is_p, Is_n, U_dc, d):
    r"""DC additive current shifts that keep every leg's power with a zero-sequence U_z.

    :math:`U_z` adds the leg power :math:`p^k = -\mathrm{Re}(U_z \overline{I_s^k})` to phase k
    (:func:`~mmcsim.refcalc.power_identity.leg_power_phase`); the DC current cancels its zero-sum
    part, :math:`\delta^k = -(p^k - \bar p)/U_{dc}` (:math:`\bar p = 0` for a grid current
    without zero sequence). The sum of the shifts is zero, so the DC power is the controller's.

    Parameters
    ----------
    U_z : complex
        Zero-sequence differential voltage (V, RMS phasor).
    Is_p, Is_n : complex
        Grid current sequence phasors (A).
    U_dc : float
        DC voltage (V, > 0).
    d : ndarray, shape (>= 3,)
        Output: the shifts of phases a, b, c (A).
    """
    for k in range(3):
        d[k] = leg_power_phase(U_z, 0.0j, 0.0j, phase_phasor(Is_p, Is_n, k), 0.0, 0.0)
    m = (d[0] + d[1] + d[2]) / 3.0
    for k in range(3):
        d[k] = -(d[k] - m) / U_dc


@njit(cache=True, error_model="numpy", _nrt=False)
def vertical_powers(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, U_zero, Isum_p, Isum_n, U0,
                    I_dc, P):
    r"""Vertical power of each phase for an allocation: Method 4's model and a zero sequence.

    :math:`P^k = -2\mathrm{Re}\{(E^k + U^0)\overline{I^k}\} - 2 U_{diff}^{0DC} I_{dc}^k`: the
    Method-4 AC part of :func:`~mmcsim.refcalc.power_identity._method_ac_power` plus the identity's
    zero-sequence and DC terms (:func:`~mmcsim.refcalc.power_identity.vertical_power_phase`).

    Parameters
    ----------
    Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm : complex
        Phasors and arm impedance (RMS, V, A, ohm).
    U_zero : complex
        Zero-sequence differential voltage in every phase (V).
    Isum_p, Isum_n : complex
        AC additive currents (A).
    U0 : float
        U_diff^0DC (V).
    I_dc : ndarray, shape (3,)
        DC additive currents (A).
    P : ndarray, shape (>= 3,)
        Output (W).
    """
    _method_ac_power(4, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, Isum_p, Isum_n, P)
    for k in range(3):
        Ik = phase_phasor(Isum_p, Isum_n, k)
        P[k] += vertical_power_phase(U_zero, 0.0j, Ik, 0.0j, U0, I_dc[k])


@njit(cache=True, error_model="numpy", inline="always", _nrt=False)
def _inside(x, y, dsk, n):
    """True when (x, y) lies in every disk dsk[3i:3i+3] = (cx, cy, r) (relative DISK_TOL)."""
    for i in range(n):
        dx = x - dsk[3 * i]
        dy = y - dsk[3 * i + 1]
        r = dsk[3 * i + 2]
        if math.sqrt(dx * dx + dy * dy) > r * (1.0 + DISK_TOL) + 1e-300:
            return False
    return True


@njit(cache=True, error_model="numpy", _nrt=False)
def _radial_fraction(x, y, dsk, n):
    """The largest g in [0, 1] with g (x, y) in every disk (each disk contains the origin).

    On the segment from 0 to (x, y) the squared distance to a disk's centre c is the
    quadratic |g v - c|^2; it is at most r^2 for g in [0, g_k] with g_k its larger root.
    """
    vv = x * x + y * y
    g = 1.0
    if not vv > 0.0:
        return g
    for i in range(n):
        cx = dsk[3 * i]
        cy = dsk[3 * i + 1]
        r = dsk[3 * i + 2]
        # |g v - c|^2 <= r^2  <=>  vv g^2 - 2 (v.c) g + (|c|^2 - r^2) <= 0
        b = x * cx + y * cy
        c0 = cx * cx + cy * cy - r * r
        if vv - 2.0 * b + c0 <= 0.0:
            continue  # g = 1 is inside this disk
        disc = b * b - vv * c0
        gk = (b + math.sqrt(disc)) / vv if disc > 0.0 else 0.0
        if gk < g:
            g = gk if gk > 0.0 else 0.0
    return g


@njit(cache=True, error_model="numpy", _nrt=False)
def qp_disks(h00, h01, h11, g0, g1, dsk, n, x0, y0):
    r"""Minimise :math:`\tfrac12 z^T H z - g^T z` over the intersection of ``n`` disks.

    Exact for a positive definite 2x2 :math:`H`: the minimiser is the unconstrained one, or
    the minimiser over one disk that lies in all others, or an intersection point of two
    circles (at most two constraints are active in two dimensions); every candidate is
    evaluated and the feasible one of least value kept. Each one-disk problem is a
    trust-region problem (:func:`~mmcsim.refcalc.method5_zero_phase.trust_region_2x2` on the
    Cholesky factor of :math:`H`).

    Parameters
    ----------
    h00, h01, h11 : float
        :math:`H` (symmetric positive definite).
    g0, g1 : float
        :math:`g`.
    dsk : ndarray
        ``n`` disks as ``(centre x, centre y, radius)`` in ``dsk[3i:3i+3]`` (radii >= 0).
    n : int
        Number of disks.
    x0, y0 : float
        Returned if no candidate is feasible (the caller passes a point of the intersection:
        that can then only be rounding).

    Returns
    -------
    (x, y, active, iterations) : (float, float, int, int)
        The minimiser, the number of disks active at it (0: the unconstrained minimiser) and
        the most Newton steps one trust-region solve took (each is at most
        :data:`~mmcsim.refcalc.method5_zero_phase.MAX_SECULAR`).
    """
    if not h00 > 0.0:
        return x0, y0, 0, 0
    r00 = math.sqrt(h00)
    r01 = h01 / r00
    t = h11 - r01 * r01
    if not t > 0.0:
        return x0, y0, 0, 0
    r11 = math.sqrt(t)
    # unconstrained: R^T R z = g
    v0 = g0 / r00
    v1 = (g1 - r01 * v0) / r11
    zy = v1 / r11
    zx = (v0 - r01 * zy) / r00
    if _inside(zx, zy, dsk, n):
        return zx, zy, 0, 0
    best = math.inf
    itmax = 0
    bx = x0
    by = y0
    nact = 0
    for i in range(n):
        cx = dsk[3 * i]
        cy = dsk[3 * i + 1]
        r = dsk[3 * i + 2]
        # z = c + w: 1/2 w^T H w - (g - H c)^T w = 1/2 |R w - v|^2 + const, R^T v = g - H c
        hx = g0 - (h00 * cx + h01 * cy)
        hy = g1 - (h01 * cx + h11 * cy)
        v0 = hx / r00
        v1 = (hy - r01 * v0) / r11
        w0, w1, it = trust_region_2x2(r00, r01, r11, v0, v1, r)
        if it > itmax:
            itmax = it
        px = cx + w0
        py = cy + w1
        if _inside(px, py, dsk, n):
            q = 0.5 * (h00 * px * px + 2.0 * h01 * px * py + h11 * py * py) - g0 * px - g1 * py
            if q < best:
                best = q
                bx = px
                by = py
                nact = 1
    if nact == 1:
        return bx, by, 1, itmax
    for i in range(n):
        for j in range(i + 1, n):
            ax = dsk[3 * i]
            ay = dsk[3 * i + 1]
            ra = dsk[3 * i + 2]
            ex = dsk[3 * j] - ax
            ey = dsk[3 * j + 1] - ay
            rb = dsk[3 * j + 2]
            dd = math.sqrt(ex * ex + ey * ey)
            if not dd > 0.0 or dd > (ra + rb) * (1.0 + DISK_TOL) or dd < abs(ra - rb) * (
                    1.0 - DISK_TOL):
                continue
            a = (ra * ra - rb * rb + dd * dd) / (2.0 * dd)
            h2 = ra * ra - a * a
            h = math.sqrt(h2) if h2 > 0.0 else 0.0
            ux = ex / dd
            uy = ey / dd
            for s in (-1.0, 1.0):
                px = ax + a * ux - s * h * uy
                py = ay + a * uy + s * h * ux
                if _inside(px, py, dsk, n):
                    q = (0.5 * (h00 * px * px + 2.0 * h01 * px * py + h11 * py * py)
                         - g0 * px - g1 * py)
                    if q < best:
                        best = q
                        bx = px
                        by = py
                        nact = 2
    return bx, by, nact, itmax


@njit(cache=True, error_model="numpy", _nrt=False)
def zero_sequence_step(Ug_p, Ug_n, Ud_p, Ud_n, Ud_0, Is_p, Is_n, Z_arm, P_ref, I_dc, U_dc,
                       v_mean, Isum_p, Isum_n, U0, Uz_prev, par, wk):
    r"""Step 2 of Method 6: U_z with the currents and U_diff^0DC of step 1 fixed.

    With :math:`(I^\pm, U_{diff}^{0DC})` fixed the vertical powers (with the DC shifts of
    :func:`dc_shift` substituted) are affine in :math:`U_z`; the scaled problem
    :math:`\min \tfrac12\|G z - e\|^2 + \tfrac{\varepsilon}{2}|z|^2 + \tfrac{\rho}{2}|z - z_p|^2`
    over the arm voltage disks and the cap (module docstring) is solved by :func:`qp_disks`.
    A disk's radius is never below the distance of the previous :math:`U_z` from its centre,
    so the previous value is always feasible (a phase whose headroom is already spent keeps
    at least the headroom it had).

    Parameters
    ----------
    Ug_p, Ug_n, Ud_p, Ud_n, Ud_0, Is_p, Is_n, Z_arm : complex
        Phasors of the update (sanitised).
    P_ref, I_dc : ndarray, shape (3,)
        Vertical power requests (W) and the controller's DC additive currents (A).
    U_dc, v_mean : float
        DC voltage and mean capacitor voltage sum of the arms (V).
    Isum_p, Isum_n : complex
        Step 1's AC additive currents (A).
    U0 : float
        Step 1's U_diff^0DC (V).
    Uz_prev : complex
        The previous U_z (V).
    par : ndarray
        :data:`PAR_SIZE` constants.
    wk : ndarray
        The kernel's state (scratch at the offsets of this module).

    Returns
    -------
    (U_z, active) : (complex, int)
        The new U_z (V) and the number of active disks; the rows of :math:`G` (scaled) are
        left in ``wk[_G:_G + 6]`` for the conditioning diagnostic, the most Newton steps of
        a trust-region solve in ``wk[_ITZ]``.
    """
    s_ref = par[PAR_SCALE + 2]
    eps = par[PAR_SCALE + 3]
    rho = par[PAR_RHOZ]
    zr = par[PAR_ZREF]
    mu = eps + rho
    # powers with U_z = 0 (no DC shift)
    for k in range(3):
        wk[_IDC + k] = I_dc[k]
    vertical_powers(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z_arm, Ud_0, Isum_p, Isum_n, U0,
                    wk[_IDC:_IDC + 3], wk[_P:_P + 3])
    # the DC shifts of a unit U_z (1 and j): linear in U_z
    dc_shift(1.0 + 0.0j, Is_p, Is_n, U_dc, wk[_DZ:_DZ + 3])
    dc_shift(1.0j, Is_p, Is_n, U_dc, wk[_DZ + 3:_DZ + 6])
    h00 = h01 = h11 = g0 = g1 = 0.0
    f = zr / s_ref
    for k in range(3):
        Ik = phase_phasor(Isum_p, Isum_n, k)
        a0 = vertical_power_phase(1.0 + 0.0j, 0.0j, Ik, 0.0j, U0, wk[_DZ + k]) * f
        a1 = vertical_power_phase(1.0j, 0.0j, Ik, 0.0j, U0, wk[_DZ + 3 + k]) * f
        e = (P_ref[k] - wk[_P + k]) / s_ref
        wk[_G + 2 * k] = a0
        wk[_G + 2 * k + 1] = a1
        h00 += a0 * a0
        h01 += a0 * a1
        h11 += a1 * a1
        g0 += a0 * e
        g1 += a1 * e
    # disks (scaled by zr): each phase's arm voltage, |U_d^k + U^0 + U_z| <= R_k, and the cap.
    # R_k = R where U_z = 0 leaves the phase that headroom; a phase without it even at U_z = 0
    # must not be made worse than U_z = 0 makes it (R_k = |U_d^k + U^0|), so that U_z = 0 is
    # always feasible
    head = udiff0_bound(U_dc, 0.0j, 0.0j, par[PAR_MARGIN], v_mean)  # min(Udc/2, v - Udc/2) - m
    R = (head - abs(U0)) / _SQ2
    if not R > 0.0:
        R = 0.0
    dsk = wk[_DSK:_DSK + 3 * N_DISK]
    for k in range(3):
        V = phase_phasor(Ud_p, Ud_n, k) + Ud_0
        dsk[3 * k] = -V.real / zr
        dsk[3 * k + 1] = -V.imag / zr
        dsk[3 * k + 2] = max(R, abs(V)) / zr
    dsk[9] = 0.0
    dsk[10] = 0.0
    dsk[11] = par[PAR_ZCAP] / zr
    # the proximal centre: the previous U_z, brought back along the segment to 0 into the
    # disks where they no longer contain it (the headroom shrank since the last update)
    zpx = Uz_prev.real / zr
    zpy = Uz_prev.imag / zr
    gam = _radial_fraction(zpx, zpy, dsk, N_DISK)
    zpx *= gam
    zpy *= gam
    zx, zy, nact, its = qp_disks(h00 + mu, h01, h11 + mu, g0 + rho * zpx, g1 + rho * zpy, dsk,
                                 N_DISK, zpx, zpy)
    wk[_ITZ] = its
    Uz = complex(zx * zr, zy * zr)
    if not (abs(Uz.real) < CLIP and abs(Uz.imag) < CLIP):
        Uz = Uz_prev
        nact = 0
    return Uz, nact


@njit(cache=True, error_model="numpy", _nrt=False)
def whole_kernel(inp, par, state, out):
    """Method 6 at one update (the reference-method interface, ``mmcsim.methods``).

    Parameters
    ----------
    inp : record
        :data:`~mmcsim.methods.interface.METHOD_INPUT`.
    par : ndarray
        :data:`PAR_SIZE` constants (:func:`whole_params`).
    state : ndarray
        :data:`STATE_SIZE` entries of scratch.
    out : record
        :data:`~mmcsim.methods.interface.METHOD_OUTPUT`, filled; its ``U_z`` is read first
        as the previous update's (the output record is held between updates).
    """
    o = state[_OUT:_MAT]
    mat = state_matrix(state, _MAT, 3, 3)
    work = state[_WORK:_XP]
    xp = state[_XP:_IDC]
    Ug_p = _sc(inp.Ug_p)
    Ug_n = _sc(inp.Ug_n)
    Ud_p = _sc(inp.Ud_p)
    Ud_n = _sc(inp.Ud_n)
    Ud_0 = _sc(inp.Ud_0)
    Is_p = _sc(inp.Is_p)
    Is_n = _sc(inp.Is_n)
    Z = _sc(inp.Z_arm)
    Ipp = _sc(inp.Isum_p_prev)
    Inp = _sc(inp.Isum_n_prev)
    Uzp = _sc(out.U_z)
    U_dc = _sf(inp.U_dc)
    if not U_dc > 0.0:
        U_dc = 1.0
    scale = par[PAR_SCALE:PAR_RHO]
    # ---- step 1: currents and U_diff^0DC with the previous U_z and its DC shifts
    d = state[_D:_D + 3]
    dc_shift(Uzp, Is_p, Is_n, U_dc, d)
    idc = state[_IDC:_IDC + 3]
    for k in range(3):
        idc[k] = _sf(inp.I_dc[k]) + d[k]
    xp[0] = Ipp.real
    xp[1] = Ipp.imag
    xp[2] = Inp.real
    xp[3] = Inp.imag
    xp[4] = _sf(inp.U0)
    method5_core_prox_zero(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z, inp.P_ul, idc, inp.I_max,
                           inp.U0_max, scale, o, mat, work, xp, par[PAR_RHO], Ud_0 + Uzp)
    Ip = complex(o[0], o[1])
    In = complex(o[2], o[3])
    U0 = o[O5_U0]
    lim1 = o[O5_LIMITED]
    # ---- step 2: U_z with the new currents and U_diff^0DC
    vs = inp.v_sum
    v_mean = _sf((vs[0] + vs[1] + vs[2] + vs[3] + vs[4] + vs[5]) / 6.0)
    # the controller's DC currents, sanitised, in the first three entries of the output
    for k in range(3):
        out.I_dc[k] = _sf(inp.I_dc[k])
    P_ref = state[_PR:_PR + 3]
    for k in range(3):
        P_ref[k] = _sf(inp.P_ul[k])
    p0 = P_ref[0]
    p1 = P_ref[1]
    p2 = P_ref[2]
    Uz, nact = zero_sequence_step(
        Ug_p, Ug_n, Ud_p, Ud_n, Ud_0, Is_p, Is_n, Z, P_ref, out.I_dc, U_dc, v_mean, Ip, In,
        U0, Uzp, par, state)
    # ---- the allocation: DC shifts of the new U_z and currents, powers, residual
    dc_shift(Uz, Is_p, Is_n, U_dc, d)
    for k in range(3):
        out.I_dc[k] = out.I_dc[k] + d[k]
        idc[k] = out.I_dc[k]
    P = state[_P:_P + 3]
    vertical_powers(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z, Ud_0 + Uz, Ip, In, U0, idc, P)
    r0 = p0 - P[0]
    r1 = p1 - P[1]
    r2 = p2 - P[2]
    out.P_und[0] = r0
    out.P_und[1] = r1
    out.P_und[2] = r2
    und = min(math.sqrt(r0 * r0 + r1 * r1 + r2 * r2), CLIP)
    req = math.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
    out.Isum_p = Ip
    out.Isum_n = In
    out.U0 = U0
    out.U_z = Uz
    out.undelivered = und
    out.limited = 1.0 if (lim1 > 0.5 or nact > 0) else 0.0
    out.scale = 1.0
    out.delivered = 1.0 - und / req if req > 0.0 else 1.0
    out.hold = 1.0 if und > par[PAR_REL] * req + par[PAR_FLOOR] else 0.0
    # ---- conditioning: the smallest singular value of the map from all seven unknowns
    # (scaled) to the vertical powers at the allocation, in W per A of AC additive current
    sig = _joint_sigma_min(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z, Ud_0 + Uz, idc, scale,
                           state)
    out.sigma_min = sig * scale[2] / scale[0]
    eps = scale[3]
    out.singular = 1.0 if sig * sig <= eps else 0.0


@njit(cache=True, error_model="numpy", _nrt=False)
def _joint_sigma_min(Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z, U_zero, idc, scale, wk):
    """sigma_min of the scaled 3x7 map [currents (4), U_diff^0DC, U_z (2)] -> vertical powers.

    Its Gram matrix is the currents' part (Method 5's: 2|a_k|^2 on the diagonal, -a_j.a_k off
    it, a_k = -2 (E^k + U^0) I_ref/S_ref, read off the unit-current powers as Method 5 does)
    plus the U_diff^0DC column's outer product plus G G^T of step 2's rows (``wk[_G:]``).
    Overwrites ``wk[_P:_P + 3]`` and ``wk[_DZ:_DZ + 3]``.
    """
    i_ref = scale[0]
    u_ref = scale[1]
    s_ref = scale[2]
    sa = i_ref / s_ref
    _unit_current_powers(4, Ug_p, Ug_n, Ud_p, Ud_n, Is_p, Is_n, Z, wk, _P, wk, _DZ)
    a0x = a0y = a1x = a1y = a2x = a2y = c0 = c1 = c2 = 0.0
    for k in range(3):
        e = _EA[k]
        p1 = wk[_P + k] + vertical_power_phase(U_zero, 0.0j, e, 0.0j, 0.0, 0.0)
        pj = wk[_DZ + k] + vertical_power_phase(U_zero, 0.0j, 1.0j * e, 0.0j, 0.0, 0.0)
        ak = e * complex(p1, pj) * sa
        ck = vertical_power_phase(0.0j, 0.0j, 0.0j, 0.0j, 1.0, idc[k]) * u_ref / s_ref
        if k == 0:
            a0x, a0y, c0 = ak.real, ak.imag, ck
        elif k == 1:
            a1x, a1y, c1 = ak.real, ak.imag, ck
        else:
            a2x, a2y, c2 = ak.real, ak.imag, ck
    G = wk[_G:_G + 6]
    g00 = 2.0 * (a0x * a0x + a0y * a0y) + c0 * c0 + G[0] * G[0] + G[1] * G[1]
    g11 = 2.0 * (a1x * a1x + a1y * a1y) + c1 * c1 + G[2] * G[2] + G[3] * G[3]
    g22 = 2.0 * (a2x * a2x + a2y * a2y) + c2 * c2 + G[4] * G[4] + G[5] * G[5]
    g01 = -(a0x * a1x + a0y * a1y) + c0 * c1 + G[0] * G[2] + G[1] * G[3]
    g02 = -(a0x * a2x + a0y * a2y) + c0 * c2 + G[0] * G[4] + G[1] * G[5]
    g12 = -(a1x * a2x + a1y * a2y) + c1 * c2 + G[2] * G[4] + G[3] * G[5]
    det = (g00 * (g11 * g22 - g12 * g12) - g01 * (g01 * g22 - g12 * g02)
           + g02 * (g01 * g12 - g11 * g02))
    return _smallest_eig_gram(g00, g11, g22, g01, g02, g12, det)


@njit(cache=True, error_model="numpy", _nrt=False)
def whole_rows(inputs, par, state, outputs):
    """:func:`whole_kernel` on each input record (for batches, tests and benchmarks).

    Each update starts from its own output record: ``outputs[i].U_z`` is that update's
    previous U_z (and ``inputs[i]`` carries the previous currents and U_diff^0DC).

    Parameters
    ----------
    inputs : ndarray of METHOD_INPUT records, shape (N,)
        The inputs.
    par : ndarray
        :data:`PAR_SIZE` constants.
    state : ndarray
        :data:`STATE_SIZE` entries of scratch.
    outputs : ndarray of METHOD_OUTPUT records, shape (N,)
        Outputs, filled.
    """
    for i in range(inputs.shape[0]):
        whole_kernel(inputs[i], par, state, outputs[i])


def whole_params(ctx) -> np.ndarray:
    r"""Method 6's constants for a run.

    Method 5's scales, proximal weight and hold rule, its own :math:`\varepsilon`, the scale
    and cap of U_z, the U_diff^0DC bound's margin and U_z's proximal weight.

    :math:`\varepsilon` (a priori): with a request that does not need an unknown, the
    proximal step shrinks it by :math:`\rho/(\rho + \varepsilon)` per update, a time constant
    of :math:`T\rho/\varepsilon`; setting it to the vertical loops' time :math:`1/k_p` gives
    :math:`\varepsilon = \rho\,T\,k_p` (1.8e-4 for Table II: :math:`\rho = 0.041`,
    :math:`T` = 100 µs, :math:`k_p` = 44 1/s). An unknown is then given up only where its
    authority :math:`\sigma` (scaled) is below :math:`\sqrt\varepsilon` = 0.013: U_diff^0DC's
    is 0.072 at the rated DC current, U_z's 0.09 per rated AC additive current. Without it
    (Method 5's 1e-12) an unknown the request does not need keeps its value indefinitely
    (the proximal term holds it), U_z included.

    U_z's proximal weight is Method 5's :math:`\rho` (one weight on every scaled unknown, and
    the same return time :math:`1/k_p` for U_z as for the others). Near a ring the currents
    and U_z start from zero together (a saddle of the bilinear model: each has no authority
    without the other), and the weight sets how fast the alternating step leaves it: measured
    on the 1.0825 ring from a zero start with a request in the lost direction
    (``tests/test_method6.py``), about 60 updates with :math:`\rho`.

    Parameters
    ----------
    ctx : MethodContext
        :class:`~mmcsim.methods.interface.MethodContext`.

    Returns
    -------
    ndarray
        :data:`PAR_SIZE` entries.
    """
    base = joint_params(ctx)
    rho = float(base[PAR_RHO])
    eps = rho * ctx.T * ctx.kp_vertical
    base[PAR_SCALE + 3] = min(max(eps, float(ctx.control.method5_eps)), 1.0)
    u_ref = float(base[PAR_SCALE + 1])
    p = ctx.plant
    margin = ctx.control.U0_margin * p.U_dc / 2.0
    zr = U_Z_REF_FRAC * u_ref
    return np.concatenate((base, [zr, U_Z_CAP_FRAC * u_ref, margin, rho]))


#: Method 6, one registered reference method.
WHOLE_METHOD = ReferenceMethod(
    "6", whole_kernel, STATE_SIZE, ("U0", "I_dc", "U_z"), whole_params,
    "Method 6: one allocation of I_sum+-, U_diff^0DC, U_z and the DC currents (not in the "
    "paper)", 6, None)
