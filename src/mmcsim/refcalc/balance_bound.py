r"""The physical balance bound: can any controller hold the six arm energies balanced in a sag?

Offline analysis (not in the control loop) of the converter's periodic steady state
(:mod:`mmcsim.refcalc.balance_model`) over every degree of freedom a half-bridge MMC has once
the grid current is fixed: AC additive currents (both sequences), per-phase DC additive
currents, :math:`U_{diff}^{0DC}`, the fundamental zero-sequence differential voltage
:math:`U_z` (isolated neutral) and second-harmonic additive currents, within the limits of the
controller's AC additive current limiter. ``docs/theory.md`` ("The physical balance bound")
states the formulation, its assumptions and why it bounds every controller.

The question has two parts, each answered with a certificate from both sides:

- **Balanced steady state**: a state whose six mean arm powers are zero and which respects every
  limit at every instant. *Inner*: a local solver (SLSQP, analytic gradients) finds one that
  maximises the smallest normalised slack; it counts only after an independent evaluation on a
  fine time grid (:func:`~mmcsim.refcalc.balance_model.steady_state_waveforms`) finds every
  limit held and the powers zero. *Outer*: a convex relaxation of the non-convex problem (the
  powers and energies are quadratic in the state; :math:`U_z` and :math:`U_{diff}^{0DC}` enter
  bilinearly) — the state lifted to :math:`Z = z z^T`, :math:`Z \succeq 0`, with products of the
  per-instant voltage and current bounds (RLT) — solved by Clarabel; where it is infeasible,
  Clarabel's Farkas certificate is checked here (projected onto the dual cone, with an a-priori
  bound on the lifted variable), so "no balanced steady state exists" is proven.
- **Margins**: the smallest vertical (three upper-minus-lower arm powers) and horizontal (leg
  powers, zero sum) correcting power available in every direction, i.e. the inradius about 0
  of the convex hull of the achievable powers (a controller can alternate between steady
  states, so the hull is what it can deliver on average) with the other powers held at zero.
  Inner: the hull of certified achievable points found by support problems in directions refined
  at the nearest facet (a lower bound). Outer: the relaxation's support values in the same
  directions (an upper bound: no controller within the limits has more).

:func:`balance_bound` returns a :class:`BalanceBound`. Clarabel is an optional dependency
(``pip install "mmcsim[bound]"``), imported when the relaxation is first needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from mmcsim.refcalc.balance_model import (
    DOF_ALL,
    DOF_INDEX,
    N_STATE,
    Z_U0,
    Z_UZ,
    ArmLimits,
    BalanceModel,
    SteadyState,
    state_from_z,
    steady_state_waveforms,
)

#: Instants per period of the local (inner) solves and of the relaxation (outer): sampling is
#: itself a relaxation (fewer constraints), so the outer side stays valid at any resolution;
#: inner states are certified on :data:`N_VERIFY` instants.
N_THETA_INNER = 48
N_THETA_OUTER = 24
N_VERIFY = 2880
#: Tightening of every normalised limit in the local solves (fraction of V_b, I_b or E_ref,
#: i.e. 0.64 kV, 2.6 A, 9 kJ for Table II): it covers what a trigonometric polynomial can do
#: between the 48 instants, so that the fine-grid certification passes.
INNER_TIGHTEN = 2e-3
#: Tolerances of the certification: powers (fraction of S_b = V_b I_b, 0.4 kW for Table II) and
#: limits (V, A, J).
CERT_TOL_P = 1e-6
CERT_TOL_V = 1.0
CERT_TOL_A = 1e-3
CERT_TOL_J = 1.0
#: A margin counts as zero below this fraction of S_b (42 kW for Table II: far below the arm
#: losses and anything that corrects an energy offset within a fault).
MARGIN_ZERO = 1e-4
#: Polytope refinement: at most this many extra directions per subspace, stop when the inner
#: and outer margins agree to this fraction or the local solver cannot push the nearest facet.
MAX_REFINE = 10
REFINE_TOL = 1e-3
#: Constraint screening of the local solves: rows within this normalised slack of the most
#: active one enter the solve; rounds of re-checking all rows.
SCREEN = 0.15
SCREEN_ROUNDS = 5
#: Cap of the smallest slack maximised by the feasibility solve (it only has to be positive).
FEAS_CAP = 0.2

#: Orthonormal basis of the zero-sum plane of the leg powers (horizontal directions).
H_BASIS = np.array([[1.0, -1.0, 0.0], [1.0, 1.0, -2.0]]) / np.array([[math.sqrt(2.0)],
                                                                     [math.sqrt(6.0)]])
_DIRS_V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
                   + [[a, b, c] for a in (1, -1) for b in (1, -1) for c in (1, -1)], float)
_DIRS_V /= np.linalg.norm(_DIRS_V, axis=1)[:, None]
_DIRS_H = np.array([[math.cos(a), math.sin(a)] for a in np.arange(8) * math.pi / 4])

STATUS_SURVIVABLE = "survivable"
STATUS_NOT = "not survivable"
STATUS_UNDECIDED = "undecided"


@dataclass
class BalanceBound:
    """Result of :func:`balance_bound` (SI units).

    Attributes
    ----------
    status : str
        ``"survivable"`` (a certified balanced steady state and certified margins > 0 in every
        direction), ``"not survivable"`` (certified: no balanced steady state within the
        limits, or no correcting power in some direction) or ``"undecided"``.
    feasible : bool or None
        A balanced steady state within the limits exists (True: found and certified; False:
        the relaxation proves there is none; None: neither).
    margin_v, margin_h : tuple of float
        (inner, outer) bounds of the smallest vertical and horizontal correcting power
        available in every direction (W); NaN where not computed.
    state : SteadyState or None
        The certified balanced steady state (the one with the largest smallest slack).
    slack : dict
        Smallest slack of each limit at that state (``bottom_V``, ``top_V`` in V, ``peak_A``,
        ``rms_A`` in A, ``E_low_J``, ``E_high_J`` in J).
    dof : tuple of str
        Degrees of freedom used.
    info : dict
        Solver details: statuses, certificate residuals, number of solves, the weakest
        directions.
    """

    status: str
    feasible: bool | None
    margin_v: tuple = (math.nan, math.nan)
    margin_h: tuple = (math.nan, math.nan)
    state: SteadyState | None = None
    slack: dict = field(default_factory=dict)
    dof: tuple = DOF_ALL
    info: dict = field(default_factory=dict)

    @property
    def survivable(self) -> bool:
        """True where the bound certifies that the energies can be held balanced."""
        return self.status == STATUS_SURVIVABLE

    def to_dict(self) -> dict:
        """Plain description (the state as numbers)."""
        return {"status": self.status, "feasible": self.feasible,
                "margin_v_inner_W": self.margin_v[0], "margin_v_outer_W": self.margin_v[1],
                "margin_h_inner_W": self.margin_h[0], "margin_h_outer_W": self.margin_h[1],
                "state": None if self.state is None else self.state.to_dict(),
                "slack": dict(self.slack), "dof": list(self.dof), "info": dict(self.info)}


# ============================================================================ inner (local)
class _Inner:
    """Local solves of the exact (sampled) problem over the free state entries.

    SLSQP with analytic gradients on the rows of the limits that are within
    :data:`SCREEN` of active at the start; after a solve every row is checked and the violated
    or nearly active ones are added (at most :data:`SCREEN_ROUNDS` rounds), so the answer
    respects all of them.
    """

    def __init__(self, model: BalanceModel, free: list[int]) -> None:
        self.m = model
        self.free = np.array(free, dtype=int)
        idx = np.concatenate([[0], self.free])
        # equality rows that the free entries cannot change are constants (zero here)
        self.keep_v = [k for k in range(3) if np.abs(model.PV[k][np.ix_(idx, idx)]).max()
                       > 1e-12 * np.abs(model.PV).max()]
        n_rows = model.slacks(np.eye(N_STATE)[0]).size
        self.rms_rows = np.arange(n_rows - 6, n_rows)  # always in: they bound the currents
        self.box = [(-b, b) for b in _var_bounds(model)[self.free]]
        PLsum = np.sum(model.PL, axis=0)
        self.keep_sum = bool(np.abs(PLsum[np.ix_(idx, idx)]).max() > 1e-12 * np.abs(
            model.PL).max())

    def full(self, x: np.ndarray) -> np.ndarray:
        z = np.zeros(N_STATE)
        z[0] = 1.0
        z[self.free] = x
        return z

    def _pw(self, Ms, x):
        z = self.full(x)
        val = np.einsum("kij,i,j->k", Ms, z, z)
        jac = 2.0 * np.einsum("kij,j->ki", Ms, z)[:, self.free]
        return val, jac

    def solve(self, z0: np.ndarray, mode: str, d: np.ndarray | None = None,
              maxiter: int = 200) -> np.ndarray | None:
        """Local optimum from ``z0``, or None.

        ``mode``: ``"feas"`` (maximise the smallest slack, all powers zero), ``"v"`` (maximise
        d . P_v, legs zero), ``"h"`` (maximise d . H P_leg, vertical and leg sum zero).
        """
        m = self.m
        nf = self.free.size
        z = np.asarray(z0, dtype=float).copy()
        g_all = m.slacks(z)
        rows = np.flatnonzero(g_all < SCREEN + (g_all.min() if mode == "feas" else 0.0))
        rows = np.union1d(rows, self.rms_rows)
        for _ in range(SCREEN_ROUNDS):
            z_new, t = self._solve_rows(z, mode, d, rows, maxiter)
            if z_new is None:
                return None
            g_all = m.slacks(z_new)
            need = g_all - (t if mode == "feas" else INNER_TIGHTEN)
            if np.all(need >= -1e-9):
                return z_new
            rows = np.union1d(rows, np.flatnonzero(need < SCREEN))
        return None

    def _solve_rows(self, z0, mode, d, rows, maxiter):
        m = self.m
        nf = self.free.size
        x0 = z0[self.free]
        if mode == "feas":
            Meq = np.concatenate([m.PV[self.keep_v], m.PL])

            def fin(y):
                g, G = m.slacks_and_jac(self.full(y[:-1]))
                return g[rows] - y[-1], np.hstack([G[rows][:, self.free],
                                                   -np.ones((rows.size, 1))])

            def feq(y):
                v, J = self._pw(Meq, y[:-1])
                return v, np.hstack([J, np.zeros((len(v), 1))])

            e_t = np.concatenate([np.zeros(nf), [1.0]])
            g0 = m.slacks(z0)
            y0 = np.append(x0, min(float(g0[rows].min()), FEAS_CAP))
            cons = [{"type": "eq", "fun": lambda y: feq(y)[0], "jac": lambda y: feq(y)[1]},
                    {"type": "ineq", "fun": lambda y: fin(y)[0], "jac": lambda y: fin(y)[1]},
                    {"type": "ineq", "fun": lambda y: np.array([FEAS_CAP - y[-1]]),
                     "jac": lambda y: -e_t[None]}]
            res = minimize(lambda y: -y[-1], y0, jac=lambda y: -e_t, method="SLSQP",
                           bounds=self.box + [(None, None)], constraints=cons,
                           options={"maxiter": maxiter, "ftol": 1e-12})
            if not np.all(np.isfinite(res.x)):
                return None, 0.0
            return self.full(res.x[:-1]), float(res.x[-1])
        if mode == "v":
            Mobj = np.einsum("k,kij->ij", d, m.PV)[None]
            Meq = m.PL
        else:
            Mobj = np.einsum("k,kij->ij", d @ H_BASIS, m.PL)[None]
            Meq = m.PV[self.keep_v]
            if self.keep_sum:
                Meq = np.concatenate([Meq, np.sum(m.PL, axis=0)[None]])

        def fobj(x):
            v, J = self._pw(Mobj, x)
            return -v[0], -J[0]

        def fin(x):
            g, G = m.slacks_and_jac(self.full(x))
            return g[rows] - INNER_TIGHTEN, G[rows][:, self.free]

        cons = [{"type": "ineq", "fun": lambda x: fin(x)[0], "jac": lambda x: fin(x)[1]}]
        if len(Meq):
            cons.insert(0, {"type": "eq", "fun": lambda x: self._pw(Meq, x)[0],
                            "jac": lambda x: self._pw(Meq, x)[1]})
        res = minimize(lambda x: fobj(x)[0], x0, jac=lambda x: fobj(x)[1], method="SLSQP",
                       bounds=self.box, constraints=cons,
                       options={"maxiter": maxiter, "ftol": 1e-12})
        if not np.all(np.isfinite(res.x)):
            return None, 0.0
        return self.full(res.x), 0.0


def _certify(z: np.ndarray, ins: tuple, lim: ArmLimits, mode: str) -> tuple[bool, dict]:
    """Independent fine-grid evaluation of a state: limits held and the required powers zero."""
    st = state_from_z(z, lim)
    wf = steady_state_waveforms(st, *ins, lim, N_VERIFY)
    tolP = CERT_TOL_P * lim.S_b
    ok = (wf["bottom_V"] >= -CERT_TOL_V and wf["top_V"] >= -CERT_TOL_V
          and wf["peak_A"] >= -CERT_TOL_A and wf["rms_A"] >= -CERT_TOL_A
          and wf["E_low_J"] >= -CERT_TOL_J and wf["E_high_J"] >= -CERT_TOL_J)
    if mode == "feas":
        ok = ok and np.max(np.abs(wf["P_v"])) <= tolP and np.max(np.abs(wf["P_leg"])) <= tolP
    elif mode == "v":
        ok = ok and np.max(np.abs(wf["P_leg"])) <= tolP
    else:
        ok = ok and np.max(np.abs(wf["P_v"])) <= tolP and abs(np.sum(wf["P_leg"])) <= tolP
    slack = {k: wf[k] for k in ("bottom_V", "top_V", "peak_A", "rms_A", "E_low_J", "E_high_J")}
    return bool(ok), {"slack": slack, "P_v": wf["P_v"], "P_leg": wf["P_leg"], "state": st}


# ============================================================================ outer (relaxation)
_IU = [(i, j) for j in range(N_STATE) for i in range(j + 1)]  # Clarabel: upper triangle by columns
_I = np.array([i for i, _ in _IU])
_J = np.array([j for _, j in _IU])
_SC = np.where(_I == _J, 1.0, math.sqrt(2.0))
_NW = len(_IU)
_E0 = np.eye(N_STATE)[0]


def _svec(M: np.ndarray) -> np.ndarray:
    return M[..., _I, _J] * _SC


def _sym(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return 0.5 * (a[..., :, None] * b[..., None, :] + b[..., :, None] * a[..., None, :])


def _lin(v: np.ndarray) -> np.ndarray:
    """svec functional of the linear form v . z (z = first row of Z, Z_00 = 1)."""
    return _svec(_sym(np.broadcast_to(_E0, v.shape), v))


def _unsvec(w: np.ndarray) -> np.ndarray:
    Z = np.zeros((N_STATE, N_STATE))
    Z[_I, _J] = w / _SC
    Z[_J, _I] = w / _SC
    return Z


def _var_bounds(model: BalanceModel) -> np.ndarray:
    """A-priori bounds |z_j| <= b_j of every true state (scaled units, docs/theory.md)."""
    b = np.ones(N_STATE)
    b[1] = 1.0  # |U0| <= V_b: the mean of both arm voltages is >= 0
    b[2:4] = 3.0  # |U_z| <= v_max (2/pi)/sqrt2 + |U_d| + |Z| I: 3 V_b is above it for any rating
    b[4:8] = 1.0 + 0.5 * np.max(np.abs(model.Is)) / model.limits.I_b
    return b


class _Outer:
    """The lifted relaxation: data built once per sag and degree-of-freedom set.

    Lifted variable :math:`Z \succeq 0` (:math:`Z_{00} = 1`; its first row is the state), and
    every constraint that a true state :math:`Z = z z^T` satisfies:

    - the limits at the sampled instants: bottom voltage, peak current, energy band (linear in
      Z), top voltage :math:`u + m_v \le \sqrt{e_{ref} + \kappa E}` (second-order cone),
      RMS current on the first row (cone) and lifted;
    - RLT products of bounds that hold: per instant, of the arm voltage's and current's bounds;
      and all pairwise products of the *factors* — the a-priori variable bounds
      :math:`b_j \mp z_j \ge 0` and, where the leg powers are held at zero, the leg balance
      as a band: :math:`P_{leg}^k = 0` makes its linear part equal to the leg's arm losses
      :math:`\alpha(I_{dc}^2 + |I^k|^2 + |J^k|^2) \in [0, \bar q_k]`.
    """

    def __init__(self, model: BalanceModel, fixed: list[int]) -> None:
        self.m = model
        self.fixed = fixed
        self.free = [j for j in range(1, N_STATE) if j not in fixed]
        self.bounds = _var_bounds(model)
        self.trace_bound = 1.0 + float(np.sum(self.bounds[1:] ** 2))
        self.lo = -self.bounds.copy()
        self.hi = self.bounds.copy()
        self.n_tightened = 0
        self._build()

    def _build(self) -> None:
        self._base = self._inequalities()
        self._legs = self._leg_products()

    def tighten(self, eq: list[np.ndarray], which=(Z_U0, *Z_UZ)) -> None:
        """Optimisation-based bound tightening of the voltage variables (U_0, U_z).

        Their smallest and largest value over the relaxation with the leg powers at zero
        replace the a-priori bounds in the products used by the problems that hold the leg
        powers at zero (feasibility, vertical margins); the others keep the a-priori bounds.
        Two solves per variable.
        """
        for j in which:
            if j not in self.free:
                continue
            e = np.zeros(N_STATE)
            e[j] = 1.0
            for sg in (1.0, -1.0):
                r = self.solve(eq, [0.0] * len(eq), sg * _lin(e))
                self.n_tightened += 1
                if r["status"] not in ("Solved", "AlmostSolved"):
                    continue
                val = sg * r["obj"]
                pad = 1e-6 * (1.0 + abs(val))  # the solver's tolerance, outwards
                if sg > 0:
                    self.lo[j] = max(self.lo[j], val - pad)
                else:
                    self.hi[j] = min(self.hi[j], val + pad)
        self._build()

    def _factors_bounds(self, tightened: bool = False) -> list[np.ndarray]:
        lo, hi = (self.lo, self.hi) if tightened else (-self.bounds, self.bounds)
        f = []
        for j in self.free:
            v = np.zeros(N_STATE)
            v[0], v[j] = -lo[j], 1.0  # z_j - lo_j >= 0
            w = np.zeros(N_STATE)
            w[0], w[j] = hi[j], -1.0  # hi_j - z_j >= 0
            f += [v, w]
        return f

    def _factors_legs(self) -> list[np.ndarray]:
        m = self.m
        lim = m.limits
        alpha = 2.0 * lim.Z_arm.real * lim.I_b ** 2 / lim.S_b
        f = []
        for k in range(3):
            lin = 2.0 * m.PL[k][0].copy()
            lin[0] = m.PL[k][0, 0]  # P_leg = lin . z - alpha (D^2 + |I|^2 + |J|^2)
            qbar = alpha * max(1.0 - 0.25 * abs(m.Is[k] / lim.I_b) ** 2, 0.0)
            g = -lin
            g[0] += qbar
            f += [lin, g]
        return f

    def _pairs(self, fa: list, fb: list | None = None) -> np.ndarray:
        rows = []
        if fb is None:
            for i in range(len(fa)):
                for j in range(i, len(fa)):
                    rows.append(-_svec(_sym(fa[i], fa[j])))
        else:
            for a in fa:
                for b in fb:
                    rows.append(-_svec(_sym(a, b)))
        return np.array(rows)

    def _leg_products(self):
        """Products valid where the leg powers are zero: leg bands, tightened bounds."""
        fl = self._factors_legs()
        fb = self._factors_bounds(tightened=True)
        blocks = [self._pairs(fl), self._pairs(fl, fb)]
        if self.n_tightened:
            blocks.append(self._pairs(fb))
        G = np.vstack(blocks)
        return G, np.zeros(G.shape[0])

    def _inequalities(self):
        m = self.m
        lo_u = m.m_v
        hi_u = math.sqrt(m.e_ref + m.kappa * m.E_hi) - m.m_v  # u <= v_max - m_v
        G, h = [], []
        nt = m.n_theta
        for q in range(6):
            a, b, me = m.A[q], m.B[q], _svec(m.ME[q])
            G += [-_lin(a), _lin(a), _lin(b), -_lin(b), me, -me]
            h += [np.full(nt, -lo_u), np.full(nt, hi_u), np.full(nt, m.i_pk),
                  np.full(nt, m.i_pk), np.full(nt, m.E_hi), np.full(nt, -m.E_lo)]
            G.append(_svec(m.RMS[q].T @ m.RMS[q])[None])  # lifted RMS
            h.append(np.array([1.0]))
            au = a.copy()
            au[:, 0] -= lo_u
            bu = -a
            bu[:, 0] += hi_u
            bp = -b
            bp[:, 0] += m.i_pk
            bm = b.copy()
            bm[:, 0] += m.i_pk
            for x, y in ((au, bu), (bp, bm), (au, bp), (au, bm), (bu, bp), (bu, bm)):
                G.append(-_svec(_sym(x, y)))  # products of per-instant bounds (RLT)
                h.append(np.zeros(nt))
        fb = self._factors_bounds()
        G.append(self._pairs(fb))  # products of the variable bounds
        h.append(np.zeros(len(fb) * (len(fb) + 1) // 2))
        G = np.vstack(G)
        h = np.concatenate(h)
        S, sb = [], []
        for q in range(6):  # top: u + m_v <= sqrt(e_ref + kappa E) as [y + 1, 2c, y - 1] in SOC
            me = _svec(m.ME[q])
            la = _lin(m.A[q])
            for t in range(nt):
                S += [-m.kappa * me[t], -2.0 * la[t], -m.kappa * me[t]]
                sb += [m.e_ref + 1.0, 2.0 * m.m_v, m.e_ref - 1.0]
        n_top = 6 * nt
        for q in range(6):  # RMS on the first row
            S.append(np.zeros(_NW))
            sb.append(1.0)
            for r in range(5):
                S.append(-_lin(m.RMS[q, r]))
                sb.append(0.0)
        return G, h, np.array(S), np.array(sb), n_top

    def solve(self, eq: list[np.ndarray], eq_rhs: list[float], q: np.ndarray,
              legs_zero: bool = True) -> dict:
        """Minimise q . svec(Z) subject to the relaxation and ``eq`` . svec(Z) = ``eq_rhs``.

        ``legs_zero``: the leg powers are among the equalities (zero), so the leg-band
        products hold.
        """
        import clarabel
        import scipy.sparse as sp

        G, h, S, sb, n_top = self._base
        if legs_zero:
            G = np.vstack([G, self._legs[0]])
            h = np.concatenate([h, self._legs[1]])
        E = [_svec(np.outer(_E0, _E0))]
        eb = [1.0]
        for j in self.fixed:
            M = np.zeros((N_STATE, N_STATE))
            M[j, j] = 1.0
            E.append(_svec(M))
            eb.append(0.0)
        E += list(eq)
        eb += list(eq_rhs)
        E = np.array(E)
        A = sp.vstack([sp.csc_matrix(E), sp.csc_matrix(G), sp.csc_matrix(S),
                       -sp.identity(_NW, format="csc")]).tocsc()
        b = np.concatenate([eb, h, sb, np.zeros(_NW)])
        cones = ([clarabel.ZeroConeT(len(eb)), clarabel.NonnegativeConeT(len(h))]
                 + [clarabel.SecondOrderConeT(3)] * n_top + [clarabel.SecondOrderConeT(6)] * 6
                 + [clarabel.PSDTriangleConeT(N_STATE)])
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.max_threads = 1
        solver = clarabel.DefaultSolver(sp.csc_matrix((_NW, _NW)), np.asarray(q, float), A, b,
                                        cones, st)
        r = solver.solve()
        out = {"status": str(r.status), "x": np.array(r.x), "obj": float(r.obj_val),
               "iterations": int(r.iterations)}
        if "Infeasible" in out["status"] and "Dual" not in out["status"]:
            out["certificate"] = self._check_certificate(A, b, np.array(r.z), len(eb), len(h),
                                                         n_top)
        return out

    def _check_certificate(self, A, b, y, n_eq, n_nn, n_top) -> dict:
        """Check a Farkas certificate of primal infeasibility: y in K*, A^T y = r, b . y < 0.

        For a feasible x, b - A x in K gives y . b >= r . x >= -|r| |x|, and |x| = ||Z||_F <=
        tr Z <= the a-priori trace bound; so b . y + |r| bound < 0 proves infeasibility.
        """
        y = y.copy()
        o = n_eq
        y[o:o + n_nn] = np.maximum(y[o:o + n_nn], 0.0)
        o += n_nn
        for size, count in ((3, n_top), (6, 6)):
            for _ in range(count):
                t, v = y[o], y[o + 1:o + size]
                nv = np.linalg.norm(v)
                if nv > t:  # project onto the second-order cone
                    if nv <= -t:
                        y[o:o + size] = 0.0
                    else:
                        c = 0.5 * (t + nv)
                        y[o] = c
                        y[o + 1:o + size] = c * v / nv
                o += size
        W = _unsvec(y[o:o + _NW])
        ev, V = np.linalg.eigh(W)
        y[o:o + _NW] = _svec((V * np.maximum(ev, 0.0)) @ V.T)
        r = A.T @ y
        val = float(b @ y + np.linalg.norm(r) * self.trace_bound)
        scale = float(np.max(np.abs(y))) or 1.0
        return {"proven": val < 0.0, "value": val / scale, "b_y": float(b @ y) / scale,
                "residual": float(np.linalg.norm(r)) / scale}


# ============================================================================ margins
def _hull_facets(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Unit outward normals and offsets (distance of 0, negative outside) of the hull's facets."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        return None
    eq = hull.equations
    return eq[:, :-1], -eq[:, -1]


def _flat_normal(pts: np.ndarray) -> np.ndarray:
    """Unit normal of the affine hull of a degenerate point set (smallest singular direction)."""
    c = pts - pts.mean(axis=0)
    return np.linalg.svd(c)[2][-1]


def _margin(dim: int, dirs0: np.ndarray, support_inner, support_outer, n_outer: int = 3):
    """Inradius about 0 of the hull of achievable powers: (inner, outer, info)."""
    pts, used = [], []
    for d in dirs0:
        p = support_inner(d)
        used.append(d)
        if p is not None:
            pts.append(p)
    r_in, nrm = -math.inf, None
    for _ in range(MAX_REFINE):
        P = np.array(pts) if pts else np.zeros((0, dim))
        fac = _hull_facets(P) if len(P) > dim else None
        if fac is None:
            if len(P) == 0:
                break
            d = _flat_normal(P) if len(P) > 1 else -P[0] / (np.linalg.norm(P[0]) or 1.0)
            cand = [d, -d]
            r_in = 0.0
        else:
            normals, offs = fac
            i = int(np.argmin(offs))
            r_in, nrm = float(offs[i]), normals[i]
            cand = [nrm]
        grew = False
        for d in cand:
            p = support_inner(d)
            used.append(d)
            if p is not None and (fac is None or float(d @ p) > r_in + REFINE_TOL * max(
                    abs(r_in), 1e-3)):
                pts.append(p)
                grew = True
        if not grew:
            break
    P = np.array(pts) if pts else np.zeros((0, dim))
    fac = _hull_facets(P) if len(P) > dim else None
    if fac is None:
        r_in = 0.0 if len(P) else -math.inf
        outer_dirs = [_flat_normal(P)] if len(P) > 1 else list(dirs0[:2])
        outer_dirs += [-outer_dirs[0]]
    else:
        normals, offs = fac
        order = np.argsort(offs)
        r_in = float(offs[order[0]])
        outer_dirs = [normals[i] for i in order[:n_outer]]
    h_out = [support_outer(d) for d in outer_dirs]
    h_out = [h for h in h_out if h is not None]
    r_out = min(h_out) if h_out else math.nan
    wi = 0 if fac is None else int(np.argmin(fac[1]))
    weakest = outer_dirs[0] if fac is None else fac[0][wi]
    return r_in, r_out, {"points": len(pts), "directions": len(used),
                         "weakest": [float(v) for v in weakest]}


# ============================================================================ entry point
def balance_bound(Ud_p: complex, Ud_n: complex, Is_p: complex, Is_n: complex, par: np.ndarray,
                  dof: tuple = DOF_ALL, margins: bool = True, starts: int = 3,
                  seed: int = 0) -> BalanceBound:
    r"""Can the six arm energies be held balanced at this operating point, and with what margin?

    Parameters
    ----------
    Ud_p, Ud_n : complex
        Differential voltage sequence phasors (RMS, V): :math:`U_g^\pm + Z_{eq} I_s^\pm` for
        the grid current the fault-ride-through rule prescribes.
    Is_p, Is_n : complex
        Grid current sequence phasors (RMS, A), same frame.
    par : ndarray
        The controller's limiter parameters (:func:`mmcsim.refcalc.limiter.headroom_params`).
    dof : tuple of str
        Degrees of freedom (:data:`~mmcsim.refcalc.balance_model.DOF_ALL`, the physical bound;
        ``DOF_METHODS`` for those Methods 0-5 use; ``DOF_NONE`` for DC currents only). ``"Idc"``
        is always needed (it carries the legs' power).
    margins : bool
        Compute the margins (about 40 solves); False: only the balanced steady state.
    starts : int
        Starting points of the local feasibility solve.
    seed : int
        Seed of the random starting points.

    Returns
    -------
    BalanceBound

    Raises
    ------
    ValueError
        On unknown degrees of freedom, a set without ``"Idc"``, or non-finite inputs.
    """
    dof = tuple(dof)
    bad = [d for d in dof if d not in DOF_INDEX]
    if bad or "Idc" not in dof:
        raise ValueError(f"parameter 'dof' = {dof!r} is not allowed: a subset of "
                         f"{list(DOF_INDEX)} that contains 'Idc'")
    vals = [complex(v) for v in (Ud_p, Ud_n, Is_p, Is_n)]
    if not all(math.isfinite(v.real) and math.isfinite(v.imag) for v in vals):
        raise ValueError(f"phasors {vals!r} are not allowed: must be finite")
    lim = ArmLimits.from_headroom_params(par)
    free = sorted(j for d in dof for j in DOF_INDEX[d])
    fixed = [j for j in range(1, N_STATE) if j not in free]
    mi = BalanceModel(*vals, lim, N_THETA_INNER)
    inner = _Inner(mi, free)
    ins = tuple(vals)
    info: dict = {"solves_inner": 0, "solves_outer": 0}
    rng = np.random.default_rng(seed)

    # --- balanced steady state: inner
    z_start = np.zeros(N_STATE)
    z_start[0] = 1.0
    P_ac = np.real(mi.Ud * np.conj(mi.Is))  # each leg's DC current carries its AC power
    z_start[8:11] = P_ac / lim.U_dc / lim.I_b
    best, best_g = None, -math.inf
    for s in range(max(1, starts)):
        z0 = z_start.copy()
        if s > 0:
            z0[free] += 0.05 * rng.standard_normal(len(free))
        z = inner.solve(z0, "feas")
        info["solves_inner"] += 1
        if z is None:
            continue
        gmin = float(mi.slacks(z).min())
        if gmin > best_g:
            best, best_g = z, gmin
        if gmin > 10 * INNER_TIGHTEN:
            break
    feasible: bool | None = None
    state, slack = None, {}
    if best is not None:
        ok, cert = _certify(best, ins, lim, "feas")
        if ok:
            feasible, state, slack = True, cert["state"], cert["slack"]
    info["inner_min_slack"] = best_g

    outer = None
    if feasible is None:
        mo = BalanceModel(*vals, lim, N_THETA_OUTER)
        outer = _Outer(mo, fixed)
        r = outer.solve(list(_svec(mo.PV)) + list(_svec(mo.PL)), [0.0] * 6, np.zeros(_NW))
        info["solves_outer"] += 1
        info["outer_feasibility"] = r["status"]
        if "certificate" in r:
            info["certificate"] = r["certificate"]
            if r["certificate"]["proven"]:
                feasible = False
    if feasible is not True or not margins:
        status = STATUS_NOT if feasible is False else (
            STATUS_UNDECIDED if feasible is None else STATUS_SURVIVABLE)
        if feasible is True and not margins:
            status = STATUS_UNDECIDED if not margins else status
            info["note"] = "margins not computed"
        return BalanceBound(status, feasible, state=state, slack=slack, dof=dof, info=info)

    # --- margins
    if outer is None:
        mo = BalanceModel(*vals, lim, N_THETA_OUTER)
        outer = _Outer(mo, fixed)
    mo = outer.m
    outer.tighten(list(_svec(mo.PL)))
    info["solves_outer"] += outer.n_tightened
    info["bounds_U0_Uz"] = [[float(outer.lo[j]), float(outer.hi[j])] for j in (Z_U0, *Z_UZ)]
    z_bal = best
    Sb = lim.S_b
    cache: dict = {"v": [z_bal], "h": [z_bal]}

    def sup_inner(mode):
        def f(d):
            bestv, bestp = -math.inf, None
            for z0 in ([cache[mode][-1]] if len(cache[mode]) > 1 else []) + [z_bal]:
                z = inner.solve(z0, mode, np.asarray(d, float))
                info["solves_inner"] += 1
                if z is None:
                    continue
                ok, cert = _certify(z, ins, lim, mode)
                if not ok:
                    continue
                p = cert["P_v"] if mode == "v" else H_BASIS @ cert["P_leg"]
                val = float(np.asarray(d) @ p)
                if val > bestv:
                    bestv, bestp, bz = val, p / Sb, z
            if bestp is not None:
                cache[mode].append(bz)
            return bestp
        return f

    def sup_outer(mode):
        def f(d):
            d = np.asarray(d, float)
            if mode == "v":
                eq = list(_svec(mo.PL))
                qv = -(d @ _svec(mo.PV))
            else:
                eq = list(_svec(mo.PV)) + [_svec(np.sum(mo.PL, axis=0))]
                qv = -((d @ H_BASIS) @ _svec(mo.PL))
            r = outer.solve(eq, [0.0] * len(eq), qv, legs_zero=(mode == "v"))
            info["solves_outer"] += 1
            if r["status"] not in ("Solved", "AlmostSolved"):
                return None
            return -r["obj"]
        return f

    v_in, v_out, v_info = _margin(3, _DIRS_V, sup_inner("v"), sup_outer("v"))
    h_in, h_out, h_info = _margin(2, _DIRS_H, sup_inner("h"), sup_outer("h"))
    info["vertical"], info["horizontal"] = v_info, h_info
    mv = (max(v_in, 0.0) * Sb, max(v_out, 0.0) * Sb if math.isfinite(v_out) else math.nan)
    mh = (max(h_in, 0.0) * Sb, max(h_out, 0.0) * Sb if math.isfinite(h_out) else math.nan)
    zero = MARGIN_ZERO * Sb
    if mv[0] > zero and mh[0] > zero:
        status = STATUS_SURVIVABLE
    elif (math.isfinite(mv[1]) and mv[1] <= zero) or (math.isfinite(mh[1]) and mh[1] <= zero):
        status = STATUS_NOT
    else:
        status = STATUS_UNDECIDED
    return BalanceBound(status, feasible, mv, mh, state, slack, dof, info)
