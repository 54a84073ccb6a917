"""Independent model and reference solves for Method 6 (``mmcsim.methods.whole``).

The model is written here from the identity (``docs/theory.md`` §2, §12.1) and the leg power
balance, not from the kernel's helpers: per phase k, with
:math:`E^k = U_d^k + \\tfrac12\\overline{Z_{arm}} I_s^k` and the same zero-sequence
:math:`W = U^0 + U_z` in every phase,

    P^k = -2 Re((E^k + W) conj I^k) - 2 U0 (I_dc^k + d^k),
    d^k = (Re(U_z conj I_s^k) - mean_j Re(U_z conj I_s^j)) / U_dc.

The convex sub-problems (U_z fixed, or the currents and U_diff^0DC fixed) are solved with
cvxpy/Clarabel; the bilinear problem by a grid over U_z (each grid point a convex solve).
Everything in SI units; the scaled problem of the kernel is rebuilt from its ``par``.
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np

from mmcsim.control.interface import method_params, rated_input
from mmcsim.methods import METHOD_INPUT, METHOD_OUTPUT, resolve_method
from mmcsim.methods import whole as W
from mmcsim.plant.steady import steady_state
from mmcsim.studies.paper import paper_scenario

A = [complex(1.0, 0.0), complex(-0.5, -math.sqrt(3) / 2), complex(-0.5, math.sqrt(3) / 2)]
SQ2 = math.sqrt(2.0)


def phase(p, n, k):
    """Phase k's phasor from positive and negative sequence."""
    return p * A[k] + n * A[k].conjugate()


def setup():
    """Table II: (params, par, rated input record) of Method 6 as a run builds them."""
    s = paper_scenario("internal_C", 6, "averaged")
    params, cc, op = s.params, s.control, s.op
    par = method_params(resolve_method(6), params, op, cc)
    ss = steady_state(params, op)
    return params, par, rated_input(params, cc, ss)


def dc_shifts(Uz, Is_p, Is_n, U_dc):
    """The DC additive current shifts that keep every leg's power with U_z (A)."""
    q = np.array([(Uz * phase(Is_p, Is_n, k).conjugate()).real for k in range(3)])
    return (q - q.mean()) / U_dc


def powers(r, Ip, In, U0, Uz):
    """Vertical powers (W) of allocation (I+, I-, U0, U_z) at input record r."""
    Zc = complex(r["Z_arm"]).conjugate()
    Wz = complex(r["Ud_0"]) + Uz
    d = dc_shifts(Uz, complex(r["Is_p"]), complex(r["Is_n"]), float(r["U_dc"]))
    P = np.empty(3)
    for k in range(3):
        E = phase(complex(r["Ud_p"]), complex(r["Ud_n"]), k) + 0.5 * Zc * phase(
            complex(r["Is_p"]), complex(r["Is_n"]), k)
        Ik = phase(Ip, In, k)
        P[k] = -2 * ((E + Wz) * Ik.conjugate()).real - 2 * U0 * (r["I_dc"][k] + d[k])
    return P


def arm_head(r, par, U0):
    """Radius (V, RMS) of U_z's disks: (min(Udc/2, v - Udc/2) - margin - |U0|)/sqrt2."""
    U_dc = float(r["U_dc"])
    v = float(np.mean(r["v_sum"]))
    head = min(U_dc / 2, v - U_dc / 2) - par[W.PAR_MARGIN]
    return max((head - abs(U0)) / SQ2, 0.0)


def step1_reference(r, par, Uz, centre, mu_rho):
    """Clarabel: currents and U_diff^0DC at fixed U_z (the kernel's step 1, scaled).

    Minimises 1/2 |P(x) - P_ref|^2/S^2 + eps/2 |x|^2 + rho/2 |x - c|^2 over the limits, with x
    the scaled [Re I+, Im I+, Re I-, Im I-, U0]. Returns (x_opt, objective function f).
    """
    i_ref, u_ref, s_ref, eps = par[0], par[1], par[2], par[3]
    rho = mu_rho
    # the affine map, columns by finite evaluation of the (exactly affine) model
    base = powers(r, 0j, 0j, 0.0, Uz)
    cols = []
    units = [(1, 0, 0), (1j, 0, 0), (0, 1, 0), (0, 1j, 0), (0, 0, 1)]
    for ip, inn, u in units:
        cols.append(powers(r, ip * i_ref, inn * i_ref, u * u_ref, Uz) - base)
    Amat = np.array(cols).T / s_ref
    b = (np.asarray(r["P_ul"], float) - base) / s_ref
    c = np.asarray(centre, float)

    def f(x):
        x = np.asarray(x, float)
        return (0.5 * np.sum((Amat @ x - b) ** 2) + 0.5 * eps * x @ x
                + 0.5 * rho * np.sum((x - c) ** 2))

    x = cp.Variable(5)
    cons = []
    for k in range(3):
        e = A[k]
        L = np.array([[e.real, -e.imag, e.real, e.imag], [e.imag, e.real, -e.imag, e.real]])
        lim = r["I_max"][k] / i_ref
        # a phase allowed no current: an equality (a degenerate cone stalls the solver)
        cons.append(L @ x[:4] == 0 if lim <= 0 else cp.norm(L @ x[:4]) <= lim)
    cons.append(cp.abs(x[4]) <= r["U0_max"] / u_ref)
    # normalised objective (the solver's tolerances are absolute)
    sc = max(float(f(c)), float(f(np.zeros(5))), 1e-30)
    obj = (0.5 * cp.sum_squares(Amat @ x - b) + 0.5 * eps * cp.sum_squares(x)
           + 0.5 * rho * cp.sum_squares(x - c)) / sc
    cp.Problem(cp.Minimize(obj), cons).solve(solver="CLARABEL")
    xs = np.array(x.value)
    # made feasible (Clarabel's tolerance): a phase allowed no current projected out exactly,
    # then the currents scaled into each disk, U0 clipped
    for k in range(3):
        if r["I_max"][k] <= 0:
            e = A[k]
            L = np.array([[e.real, -e.imag, e.real, e.imag], [e.imag, e.real, -e.imag, e.real]])
            xs[:4] -= np.linalg.pinv(L) @ (L @ xs[:4])
    g = 1.0
    for k in range(3):
        e = A[k]
        n = abs(complex(xs[0], xs[1]) * e + complex(xs[2], xs[3]) * e.conjugate())
        lim = r["I_max"][k] / i_ref
        if n > lim and lim > 0:
            g = min(g, lim / n)
    xs[:4] *= g
    u = r["U0_max"] / u_ref
    xs[4] = min(max(xs[4], -u), u)
    return xs, f


def step2_reference(r, par, Ip, In, U0, centre):
    """Clarabel: U_z at fixed currents and U_diff^0DC (the kernel's step 2, scaled by zr).

    Returns (z_opt feasible, objective f, disks [(cx, cy, R)]) in the kernel's scaled units.
    """
    s_ref, eps, rho, zr = par[2], par[3], par[W.PAR_RHOZ], par[W.PAR_ZREF]
    base = powers(r, Ip, In, U0, 0j)
    G = np.array([(powers(r, Ip, In, U0, zr) - base), (powers(r, Ip, In, U0, 1j * zr) - base)]).T
    G /= s_ref
    e = (np.asarray(r["P_ul"], float) - base) / s_ref
    disks = _disks(r, par, U0)
    c = np.asarray(centre, float)

    def f(z):
        z = np.asarray(z, float)
        return (0.5 * np.sum((G @ z - e) ** 2) + 0.5 * eps * z @ z
                + 0.5 * rho * np.sum((z - c) ** 2))

    z = cp.Variable(2)
    cons = [cp.norm(z - np.array([cx, cy])) <= rr for cx, cy, rr in disks]
    sc = max(float(f(c)), float(f(np.zeros(2))), 1e-30)
    obj = (0.5 * cp.sum_squares(G @ z - e) + 0.5 * eps * cp.sum_squares(z)
           + 0.5 * rho * cp.sum_squares(z - c)) / sc
    cp.Problem(cp.Minimize(obj), cons).solve(solver="CLARABEL")
    zs = np.array(z.value)
    # made feasible: pulled towards the centre of the cap (inside every disk that holds 0)
    for _ in range(60):
        if all(math.hypot(zs[0] - cx, zs[1] - cy) <= rr for cx, cy, rr in disks):
            break
        zs *= 1 - 1e-9
    return zs, f, disks


def call(r, par, Uz_prev=0j, state=None):
    """Method 6 at one update; returns (output record, state)."""
    inp = np.array([r], dtype=METHOD_INPUT.dtype) if np.ndim(r) == 0 else r
    out = METHOD_OUTPUT.zeros()
    out[0]["U_z"] = Uz_prev
    st = np.zeros(W.STATE_SIZE) if state is None else state
    W.whole_rows(inp, par, st, out)
    return out[0], st


def iterate(r, par, n, Uz=0j, Ip=0j, In=0j, U0=0.0):
    """n updates with the inputs held, each starting from the last (a fixed point)."""
    r = r.copy()
    o = None
    for _ in range(n):
        r["Isum_p_prev"], r["Isum_n_prev"], r["U0"] = Ip, In, U0
        o, _ = call(r, par, Uz)
        Ip, In, U0, Uz = complex(o["Isum_p"]), complex(o["Isum_n"]), float(o["U0"]), complex(
            o["U_z"])
    return o


def random_inputs(n, seed=0, singular_fraction=0.15):
    """Random Method 6 inputs in SI: list of (input record, previous U_z).

    The operating points of ``tests/method5_reference.random_points`` (pu; a fraction exactly
    on the rings of Methods 0/1, 2/3 and 4/5, ``singular_points``) with a random zero sequence
    of the differential voltage, random previous allocations within the limits, random
    capacitor voltage sums around the rated one (some below U_dc: no U_z headroom) and a
    random previous U_z within the cap.
    """
    import method5_reference as M5

    params, par, rec = setup()
    Ub, Ib, Sn = params.U_base, params.I_base, params.S_n
    rng = np.random.default_rng(seed)
    pts5 = M5.random_points(n, seed=seed, singular_fraction=singular_fraction)
    zcap = par[W.PAR_ZCAP]
    out = []
    for op, P, idc, Im, U0 in pts5:
        r = rec[0].copy()
        r["Ud_p"] = op["Ud_p"] * Ub
        r["Ud_n"] = op["Ud_n"] * Ub
        r["Ug_p"] = (op["Ud_p"] - M5.Z_EQ * op["Is_p"]) * Ub
        r["Ug_n"] = (op["Ud_n"] - M5.Z_EQ * op["Is_n"]) * Ub
        r["Is_p"] = op["Is_p"] * Ib
        r["Is_n"] = op["Is_n"] * Ib
        r["Ud_0"] = complex(*rng.normal(scale=0.02, size=2)) * Ub if rng.random() < 0.3 else 0j
        r["P_ul"] = np.asarray(P) * Sn / 3.0
        r["I_dc"] = np.asarray(idc) * Ib
        r["I_max"] = np.asarray(Im) * Ib
        r["U0_max"] = U0 * Ub
        r["v_sum"] = params.U_dc * rng.uniform(0.95, 1.25, size=6)
        g = rng.uniform(0, 1)
        ip = complex(*rng.normal(scale=0.2, size=2)) * Ib * g
        inn = complex(*rng.normal(scale=0.2, size=2)) * Ib * g
        # previous currents scaled into this update's limits (as the last update left them)
        f = 1.0
        for k in range(3):
            m = abs(phase(ip, inn, k))
            if m > r["I_max"][k]:
                f = min(f, r["I_max"][k] / m)
        r["Isum_p_prev"], r["Isum_n_prev"] = ip * f, inn * f
        r["U0"] = rng.uniform(-1, 1) * r["U0_max"]
        uz = complex(*rng.normal(size=2))
        uz *= zcap * rng.uniform(0, 1) / max(abs(uz), 1e-300)
        out.append((r, uz if rng.random() < 0.8 else 0j))
    return out


def radial_centre(c, disks):
    """The largest g in [0, 1] with g c in every disk (each contains 0), by bisection."""
    def inside(z):
        return all(math.hypot(z[0] - cx, z[1] - cy) <= rr for cx, cy, rr in disks)

    c = np.asarray(c, float)
    if inside(c):
        return c
    lo, hi = 0.0, 1.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if inside(mid * c) else (lo, mid)
    return lo * c


def check_point(r, par, Uz_prev):
    """One update of the kernel against the model and Clarabel's sub-problems: a dict.

    ``viol_*``: limit violations (relative to the limit's scale); ``model``: the kernel's
    undelivered power against the model's, relative to the request; ``gap1``/``gap2``: the
    kernel's step objectives minus Clarabel's answer made feasible, relative to the larger
    of the two and 1e-12 (a correct kernel is never above it beyond the solvers' tolerance).
    """
    o, st = call(r, par, Uz_prev)
    i_ref, u_ref = par[0], par[1]
    zr, rho = par[W.PAR_ZREF], par[W.PAR_RHO]
    Ip, In, U0, Uz = (complex(o["Isum_p"]), complex(o["Isum_n"]), float(o["U0"]),
                      complex(o["U_z"]))
    res = {}
    lim = r["I_max"]
    res["viol_i"] = max(abs(phase(Ip, In, k)) - lim[k] for k in range(3)) / max(lim.max(), 1.0)
    res["viol_u0"] = (abs(U0) - r["U0_max"]) / max(r["U0_max"], 1.0)
    # model: the undelivered power the kernel reports is the model's at its outputs
    P = powers(r, Ip, In, U0, Uz)
    req = max(np.linalg.norm(r["P_ul"]), 1.0)
    res["model"] = float(np.max(np.abs((r["P_ul"] - P) - o["P_und"]))) / req
    res["dc_sum"] = abs(float(np.sum(o["I_dc"]) - np.sum(r["I_dc"]))) / max(
        np.abs(r["I_dc"]).max(), 1.0)
    # step 1 at the previous U_z
    c1 = np.array([r["Isum_p_prev"].real, r["Isum_p_prev"].imag, r["Isum_n_prev"].real,
                   r["Isum_n_prev"].imag, 0.0]) / i_ref
    c1[4] = r["U0"] / u_ref
    xs, f1 = step1_reference(r, par, Uz_prev, c1, rho)
    xk = np.array([Ip.real, Ip.imag, In.real, In.imag, 0.0]) / i_ref
    xk[4] = U0 / u_ref
    fk, fr = f1(xk), f1(xs)
    res["gap1"] = (fk - fr) / max(abs(fr), 1e-12)
    res["status1"] = int(st[W._OUT + 14])
    # step 2 at the step-1 answer
    zs, f2, disks = step2_reference(r, par, Ip, In, U0,
                                    radial_centre(np.array([Uz_prev.real, Uz_prev.imag]) / zr,
                                                  _disks(r, par, U0)))
    zk = np.array([Uz.real, Uz.imag]) / zr
    fk2, fr2 = f2(zk), f2(zs)
    res["gap2"] = (fk2 - fr2) / max(abs(fr2), 1e-12)
    res["viol_z"] = max(math.hypot(zk[0] - cx, zk[1] - cy) - rr for cx, cy, rr in disks)
    res["its2"] = int(st[W._ITZ])
    res["und"] = float(o["undelivered"]) / req
    return res


def _disks(r, par, U0):
    zr = par[W.PAR_ZREF]
    Rh = arm_head(r, par, U0)
    d = []
    for k in range(3):
        V = phase(complex(r["Ud_p"]), complex(r["Ud_n"]), k) + complex(r["Ud_0"])
        d.append((-V.real / zr, -V.imag / zr, max(Rh, abs(V)) / zr))
    d.append((0.0, 0.0, par[W.PAR_ZCAP] / zr))
    return d
