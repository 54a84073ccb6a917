"""Independent reference for the balance bound (``mmcsim.refcalc.balance_bound``).

Nothing here uses the bound's own model arrays or solvers:

- :func:`arm_waveforms`: the six arm voltages and currents of a state, built from the paper's
  definitions (u = U_sum/2 -/+ u_diff, i = +-i_s/2 + i_sum) with
  :func:`mmcsim.refcalc.sequences.phasor_to_inst`, the arm energy from
  :func:`scipy.integrate.cumulative_trapezoid`;
- :func:`violation`: the largest violation of the limits (V, A, J normalised) and the powers;
- :func:`search_state`: a different local solver (scipy ``trust-constr``) from several starts,
  over the same degrees of freedom, minimising the largest violation of the limits with the
  powers held at zero — used where the bound claims that no balanced steady state exists;
- :func:`relaxation_cvxpy`: the bound's conic rows rebuilt in cvxpy (its lifted variable,
  cones and canonicalisation) and solved there.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.optimize import minimize

from mmcsim.refcalc.sequences import phasor_to_inst, seq_to_abc

N_FINE = 3000


def arm_waveforms(x: dict, Ud_p, Ud_n, Is_p, lim, n: int = N_FINE) -> dict:
    """Arm waveforms of a state ``x`` (dict of physical unknowns, SI) on ``n`` samples."""
    w = lim.omega
    t = np.arange(n + 1) * (2 * math.pi / w) / n
    Z = complex(lim.Z_arm)
    R, L = Z.real, Z.imag / w
    Ud = seq_to_abc(complex(Ud_p), complex(Ud_n), complex(x["U_z"]))
    Is = seq_to_abc(complex(Is_p), 0j, 0j)
    Ia = seq_to_abc(complex(x["I_pos"]), complex(x["I_neg"]), 0j)
    J = x["J"]
    out = {"u": [], "i": [], "E": []}
    for s in (1.0, -1.0):
        for k in range(3):
            i_sum = (x["I_dc"][k] + phasor_to_inst(Ia[k], w, t)
                     + phasor_to_inst(J[k], 2 * w, t))
            di_sum = (phasor_to_inst(1j * w * Ia[k], w, t)
                      + phasor_to_inst(2j * w * J[k], 2 * w, t))
            u_sum_half = 0.5 * lim.U_dc - R * i_sum - L * di_sum
            u_diff = x["U0"] + phasor_to_inst(Ud[k], w, t)
            u = u_sum_half - s * u_diff
            i = s * 0.5 * phasor_to_inst(Is[k], w, t) + i_sum
            p = u * i
            p_mean = float(np.mean(p[:-1]))
            e = cumulative_trapezoid(p - p_mean, t, initial=0.0)[:-1]
            out["u"].append(u[:-1])
            out["i"].append(i[:-1])
            out["E"].append(lim.E_ref + e - np.mean(e))
            out.setdefault("p", []).append(p_mean)
    for key in ("u", "i", "E"):
        out[key] = np.array(out[key])
    p = np.array(out["p"])
    out["P_v"] = p[:3] - p[3:]
    out["P_leg"] = p[:3] + p[3:]
    return out


def violation(wf: dict, lim) -> dict:
    """Largest normalised violation of each limit (<= 0: held) and the power residuals (W)."""
    v = np.sqrt(np.maximum(2 * wf["E"] / lim.C_arm, 0.0))
    Vb = 0.5 * lim.U_dc
    rms = np.sqrt(np.mean(wf["i"] ** 2, axis=1))
    lims = {
        "bottom": float(np.max(lim.margin_v - wf["u"]) / Vb),
        "top": float(np.max(wf["u"] + lim.margin_v - v) / Vb),
        "peak": float((np.max(np.abs(wf["i"])) - lim.i_peak) / lim.I_rms),
        "rms": float((np.max(rms) - lim.I_rms) / lim.I_rms),
        "E_low": float(np.max(lim.E_lo - wf["E"]) / lim.E_ref),
        "E_high": float(np.max(wf["E"] - lim.E_hi) / lim.E_ref),
    }
    lims["worst"] = max(lims.values())
    lims["P_v"] = float(np.max(np.abs(wf["P_v"])))
    lims["P_leg"] = float(np.max(np.abs(wf["P_leg"])))
    return lims


def _unpack(y, free, lim):
    Vb, Ib = 0.5 * lim.U_dc, lim.I_rms
    v = dict.fromkeys(("U0", "Uzr", "Uzi", "Ipr", "Ipi", "Inr", "Ini", "Da", "Db", "Dc",
                       "Jar", "Jai", "Jbr", "Jbi"), 0.0)
    for name, val in zip(free, y, strict=True):
        v[name] = val
    J = np.array([complex(v["Jar"], v["Jai"]), complex(v["Jbr"], v["Jbi"])]) * Ib
    return {"U0": v["U0"] * Vb, "U_z": complex(v["Uzr"], v["Uzi"]) * Vb,
            "I_pos": complex(v["Ipr"], v["Ipi"]) * Ib, "I_neg": complex(v["Inr"], v["Ini"]) * Ib,
            "I_dc": np.array([v["Da"], v["Db"], v["Dc"]]) * Ib,
            "J": np.array([J[0], J[1], -J[0] - J[1]])}


DOF_NAMES = {"I": ("Ipr", "Ipi", "Inr", "Ini"), "Idc": ("Da", "Db", "Dc"), "U0": ("U0",),
             "Uz": ("Uzr", "Uzi"), "I2": ("Jar", "Jai", "Jbr", "Jbi")}


def search_state(Ud_p, Ud_n, Is_p, lim, dof, starts: int = 2, seed: int = 1,
                 n: int = 240) -> float:
    """Smallest worst violation of the limits found with the powers at zero (another solver).

    SLSQP with finite-difference gradients on this module's time-domain evaluation (nothing
    of the bound's model), minimising t subject to every limit's violation <= t and the six
    arm powers zero, from the DC currents that carry each leg's AC power and perturbed starts.
    Positive: every start ended violating a limit by that much (normalised).
    """
    free = [nm for d in dof for nm in DOF_NAMES[d]]
    Sb = 0.5 * lim.U_dc * lim.I_rms
    keys = ("bottom", "top", "peak", "rms", "E_low", "E_high")

    def evaluate(y):
        wf = arm_waveforms(_unpack(y[:-1], free, lim), Ud_p, Ud_n, Is_p, lim, n)
        vio = violation(wf, lim)
        return (np.concatenate([wf["P_v"], wf["P_leg"]]) / Sb,
                np.array([vio[k] for k in keys]))

    rng = np.random.default_rng(seed)
    best = math.inf
    for s in range(starts):
        y0 = np.zeros(len(free) + 1)
        for j, nm in enumerate(free):  # DC currents carrying each leg's AC power
            if nm in ("Da", "Db", "Dc"):
                k = "abc".index(nm[1])
                Ud = seq_to_abc(complex(Ud_p), complex(Ud_n), 0j)[k]
                Is = seq_to_abc(complex(Is_p), 0j, 0j)[k]
                y0[j] = (Ud * np.conj(Is)).real / lim.U_dc / lim.I_rms
        if s:
            y0[:-1] += 0.1 * rng.standard_normal(len(free))
        y0[-1] = float(np.max(evaluate(y0)[1])) + 0.01
        cons = [{"type": "eq", "fun": lambda y: evaluate(y)[0]},
                {"type": "ineq", "fun": lambda y: y[-1] - evaluate(y)[1]}]
        res = minimize(lambda y: y[-1], y0, method="SLSQP", constraints=cons,
                       options={"maxiter": 200, "ftol": 1e-10})
        pw, vio = evaluate(res.x)
        if np.max(np.abs(pw)) < 1e-6:
            best = min(best, float(np.max(vio)))
    return best


def relaxation_cvxpy(rx, eq, q, box=None, legs_zero=False, solver: str = "CLARABEL") -> dict:
    """The bound's relaxation rebuilt in cvxpy (its own canonicalisation) and solved there.

    The conic rows are the bound's (:meth:`Relaxation.assemble`), but the lifted variable, the
    PSD cone, the cone bookkeeping and the solver interface are cvxpy's: an error in the
    bound's svec order, cone sizes or sign conventions would show as a different value.
    """
    import cvxpy as cp

    from mmcsim.refcalc.balance_relax import _E0, NW

    d = rx.assemble(eq, box, legs_zero)
    A, b = d["A"].tocsr(), d["b"]
    n = _E0.size
    Zv = cp.Variable((n, n), PSD=True)
    iu = [(i, j) for j in range(n) for i in range(j + 1)]
    assert len(iu) == NW
    w = cp.hstack([Zv[i, j] * (1.0 if i == j else math.sqrt(2.0)) for i, j in iu])
    o, cons = 0, []
    ze, nn = d["n_eq"], d["n_nn"]
    cons.append(A[o:o + ze] @ w == b[o:o + ze])
    o += ze
    cons.append(A[o:o + nn] @ w <= b[o:o + nn])
    o += nn
    for size, count in ((3, d["n_top"]), (6, 6)):
        for _ in range(count):
            y = b[o:o + size] - A[o:o + size] @ w
            cons.append(cp.SOC(y[0], y[1:]))
            o += size
    assert A.shape[0] - o == NW  # the last block is the PSD cone, cvxpy's own here
    prob = cp.Problem(cp.Minimize(q @ w), cons)
    prob.solve(solver=getattr(cp, solver))
    return {"status": prob.status, "value": prob.value}
