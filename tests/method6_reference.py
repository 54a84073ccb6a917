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
        cons.append(cp.norm(L @ x[:4]) <= r["I_max"][k] / i_ref)
    cons.append(cp.abs(x[4]) <= r["U0_max"] / u_ref)
    obj = (0.5 * cp.sum_squares(Amat @ x - b) + 0.5 * eps * cp.sum_squares(x)
           + 0.5 * rho * cp.sum_squares(x - c))
    cp.Problem(cp.Minimize(obj), cons).solve(solver="CLARABEL")
    xs = np.array(x.value)
    # made feasible (Clarabel's tolerance): scaled into each disk, U0 clipped
    g = 1.0
    for k in range(3):
        e = A[k]
        n = abs(complex(xs[0], xs[1]) * e + complex(xs[2], xs[3]) * e.conjugate())
        lim = r["I_max"][k] / i_ref
        if n > lim:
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
    Rh = arm_head(r, par, U0)
    disks = []
    for k in range(3):
        V = phase(complex(r["Ud_p"]), complex(r["Ud_n"]), k) + complex(r["Ud_0"])
        disks.append((-V.real / zr, -V.imag / zr, max(Rh, abs(V)) / zr))
    disks.append((0.0, 0.0, par[W.PAR_ZCAP] / zr))
    c = np.asarray(centre, float)

    def f(z):
        z = np.asarray(z, float)
        return (0.5 * np.sum((G @ z - e) ** 2) + 0.5 * eps * z @ z
                + 0.5 * rho * np.sum((z - c) ** 2))

    z = cp.Variable(2)
    cons = [cp.norm(z - np.array([cx, cy])) <= rr for cx, cy, rr in disks]
    obj = (0.5 * cp.sum_squares(G @ z - e) + 0.5 * eps * cp.sum_squares(z)
           + 0.5 * rho * cp.sum_squares(z - c))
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
