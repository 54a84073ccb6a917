"""Independent reference for Method 5: the lexicographic problem solved with cvxpy (Clarabel).

Stage 1: r* = min ||A x - b|| over the limits. Stage 2: the cheapest x with ||A x - b|| <= r*
(r* = 0 when P_ref is deliverable). Scaled units of ``method5_matrix``.
"""

import math

import cvxpy as cp
import numpy as np

from mmcsim.refcalc.method5 import method5_matrix

_E = [complex(1.0, 0.0), complex(-0.5, -math.sqrt(3) / 2), complex(-0.5, math.sqrt(3) / 2)]


def phase_maps():
    """2x4 maps from [Re I+, Im I+, Re I-, Im I-] to (Re, Im) of each phase's I_sum^k."""
    L = []
    for e in _E:
        er, ei = e.real, e.imag
        L.append(np.array([[er, -ei, er, ei], [ei, er, -ei, er]]))
    return L


def reference(op, P_ref, I_dc, I_max, U0max, scale, solver="CLARABEL"):
    """Return dict(x, r, cost, status) of the lexicographic problem in scaled units."""
    A = method5_matrix(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], op["Z_arm"], I_dc, scale)
    b = np.asarray(P_ref, float) / scale[2]
    rho = np.broadcast_to(np.asarray(I_max, float), (3,)) / scale[0]
    U = U0max / scale[1]
    # normalise like the kernel (conditioning of the reference solve)
    s = np.abs(A).max()
    bm = np.abs(b).max()
    if bm == 0 or s == 0:
        return dict(x=np.zeros(5), r=float(np.linalg.norm(b)), cost=0.0, status="trivial")
    An, bn, g = A / s, b / bm, s / bm
    x = cp.Variable(5)
    cons = [cp.norm(Lk @ x[:4]) <= rk * g for Lk, rk in zip(phase_maps(), rho, strict=True)]
    cons.append(cp.abs(x[4]) <= U * g)
    p1 = cp.Problem(cp.Minimize(cp.norm(An @ x - bn)), cons)
    p1.solve(solver=solver)
    r1 = float(p1.value)
    feasible = r1 <= 1e-7
    if feasible:
        p2 = cp.Problem(cp.Minimize(cp.sum_squares(x)), cons + [An @ x == bn])
        p2.solve(solver=solver)
        if p2.status not in ("optimal", "optimal_inaccurate"):
            feasible = False
    x1 = None if x.value is None else np.array(x.value)
    if not feasible:
        p2 = cp.Problem(cp.Minimize(cp.sum_squares(x)),
                        cons + [cp.norm(An @ x - bn) <= r1 * (1 + 1e-9) + 1e-12])
        try:
            p2.solve(solver=solver)
        except cp.error.SolverError:
            pass
        if x.value is None or p2.status not in ("optimal", "optimal_inaccurate"):
            x.value = x1  # stage 2 degenerate: keep the stage-1 minimiser
    xs = np.asarray(x.value) / g
    xf = feasible_projection(xs, rho, U)
    return dict(x=xs, r=float(np.linalg.norm(A @ xs - b)), cost=float(0.5 * xs @ xs),
                status=p2.status, feasible=feasible, A=A, b=b, x_feasible=xf,
                r_feasible=float(np.linalg.norm(A @ xf - b)))


def feasible_projection(x, rho, U):
    """The reference made feasible: currents scaled into every phase limit, U0 clipped.

    Clarabel's answer may exceed a limit by its feasibility tolerance (~1e-8), which near a
    deliverable demand moves the residual by more than 1e-6 relative; its projection is a
    feasible point, so a correct kernel cannot end above it.
    """
    xf = np.array(x, float)
    f = 1.0
    for Lk, rk in zip(phase_maps(), rho, strict=True):
        n = float(np.linalg.norm(Lk @ xf[:4]))
        if n > rk:
            f = min(f, rk / n)
    xf[:4] *= f
    xf[4] = min(max(xf[4], -U), U)
    return xf


Z_S = 0.005 + 0.18j
Z_ARM = 0.01 + 0.15j
Z_EQ = Z_S + Z_ARM / 2
U_DC_PU = 640.0 / (325.0 / math.sqrt(3.0))


def controller_idc(Ud_p, Ud_n, Is_p, Is_n, p0=0.0):
    """DC additive currents the controller computes: (Re(U_diff^k conj I_s^k) + p0)/U_dc (pu)."""
    out = []
    for e in _E:
        Udk = Ud_p * e + Ud_n * e.conjugate()
        Isk = Is_p * e + Is_n * e.conjugate()
        out.append(((Udk * Isk.conjugate()).real + p0) / U_DC_PU)
    return np.array(out)


def singular_points():
    """Exactly singular operating points (pu): dict name -> (op, I_dc).

    Methods 0/1 (|U_g+| = |U_g-|), 2/3 (|U_diff+| = |U_diff-|), Method 4's 3x3 and Method 5's
    own ring (|E+| = |E-|, E = U_diff + conj(Z_arm) I_s / 2), U+ = U- = 0, I_dc = 0.
    """
    Is = 0.94 + 0j
    up = 0.5 + 0j
    pts = {}
    for ang in (0.0, 1.0, 2.5):
        rot = complex(math.cos(ang), math.sin(ang))
        # Methods 0/1: |U_g-| = |U_g+| (U_diff from KVL)
        un = abs(up) * rot
        pts[f"ring1_{ang}"] = dict(Ud_p=up + Z_EQ * Is, Ud_n=un, Is_p=Is, Is_n=0j, Z_arm=Z_ARM)
        # Methods 2/3: |U_diff-| = |U_diff+|
        udp = up + Z_EQ * Is
        pts[f"ring_diff_{ang}"] = dict(Ud_p=udp, Ud_n=abs(udp) * rot, Is_p=Is, Is_n=0j,
                                       Z_arm=Z_ARM)
        # Method 5 / Method 4's ring: |E-| = |E+|
        ep = udp + Z_ARM.conjugate() * Is / 2
        pts[f"ring_E_{ang}"] = dict(Ud_p=udp, Ud_n=abs(ep) * rot, Is_p=Is, Is_n=0j,
                                    Z_arm=Z_ARM)
    pts["zero_voltage"] = dict(Ud_p=0j, Ud_n=0j, Is_p=0j, Is_n=0j, Z_arm=Z_ARM)
    pts["zero_voltage_Is"] = dict(Ud_p=0j, Ud_n=0j, Is_p=Is, Is_n=0j, Z_arm=Z_ARM)
    out = {}
    for name, op in pts.items():
        idc = controller_idc(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"])
        out[name + "_ctrl_idc"] = (op, idc)
        out[name + "_bal_idc"] = (op, np.full(3, 0.28))
        out[name + "_zero_idc"] = (op, np.zeros(3))
    # Method 5's ring with I_dc carrying AC power plus exactly the grid-current arm losses
    op = pts["ring_E_1.0"]
    p0 = 0.5 * Z_ARM.real * abs(op["Is_p"]) ** 2
    out["ring_E_exact_singular_5x3"] = (op, controller_idc(op["Ud_p"], op["Ud_n"], op["Is_p"],
                                                           op["Is_n"], p0))
    return out


def random_points(n, seed=0, singular_fraction=0.1):
    """Random operating points (pu): list of (op, P_ref, I_dc, I_max[3], U0max)."""
    rng = np.random.default_rng(seed)
    sing = list(singular_points().values())

    def rc(s=1.0):
        return complex(*rng.normal(scale=s, size=2))

    pts = []
    for _ in range(n):
        if rng.random() < singular_fraction:
            op, idc = sing[rng.integers(len(sing))]
        else:
            up = abs(rng.normal(0.7, 0.3)) * complex(1, 0)
            isp = rc(0.6)
            op = dict(Ud_p=up + Z_EQ * isp, Ud_n=rc(0.4), Is_p=isp, Is_n=rc(0.1), Z_arm=Z_ARM)
            idc = controller_idc(op["Ud_p"], op["Ud_n"], op["Is_p"], op["Is_n"], 0.003)
            if rng.random() < 0.5:
                idc = 0.28 + 0.1 * rng.normal(size=3)
        P = rng.normal(scale=rng.choice([0.005, 0.05, 0.3, 1.5]), size=3)
        Im = np.abs(rng.normal(0.4, 0.2, size=3))
        if rng.random() < 0.05:
            Im[rng.integers(3)] = 0.0
        U0 = abs(rng.normal(0.02, 0.02))
        if rng.random() < 0.05:
            U0 = 0.0
        pts.append((op, P, idc, Im, U0))
    return pts


def compare(res, op, P, idc, Im, U0, scale):
    """Compare a Method5Result with the cvxpy reference: dict of gaps and violations."""
    ref = reference(op, P, idc, Im, U0, scale)
    x = np.array([res.I_sum_p.real, res.I_sum_p.imag, res.I_sum_n.real, res.I_sum_n.imag,
                  0.0]) / scale[0]
    x[4] = res.U0dc / scale[1]
    if ref["status"] == "trivial":
        return dict(kind="trivial", obj_gap=0.0, viol=0.0, feasible=True, res_rel=0.0)
    A, b = ref["A"], ref["b"]
    r = float(np.linalg.norm(A @ x - b))
    cost = 0.5 * float(x @ x)
    bn = float(np.linalg.norm(b))
    rho = np.broadcast_to(np.asarray(Im, float), (3,)) / scale[0]
    viol = 0.0
    for Lk, rk in zip(phase_maps(), rho, strict=True):
        viol = max(viol, (np.linalg.norm(Lk @ x[:4]) - rk) / max(rho.max(), 1e-300))
    viol = max(viol, (abs(x[4]) - U0 / scale[1]) / max(U0 / scale[1], 1e-300))
    # the problem the kernel solves, at its answer and at the feasible reference point
    eps = float(scale[3])
    xf = ref["x_feasible"]
    f_k = 0.5 * r * r + 0.5 * eps * float(x @ x)
    f_ref = 0.5 * ref["r_feasible"] ** 2 + 0.5 * eps * float(xf @ xf)
    f_gap = (f_k - f_ref) / max(f_ref, 1e-300)
    if ref["feasible"]:
        gap = abs(cost - ref["cost"]) / max(ref["cost"], 1e-300)
        return dict(kind="feasible", obj_gap=gap, viol=viol, feasible=True, res_rel=r / bn,
                    f_gap=f_gap)
    r1 = ref["r"]
    gap = abs(r * r - r1 * r1) / max(r1 * r1, 1e-12 * bn * bn)
    return dict(kind="infeasible", obj_gap=gap, viol=viol, feasible=False, res_rel=r / bn,
                f_gap=f_gap)
