r"""The physical balance bound: can any controller hold the six arm energies balanced in a sag.

Offline analysis (not in the control loop) of the converter's periodic steady state
(:mod:`mmcsim.refcalc.balance_model`) over every degree of freedom a half-bridge MMC has once
the grid current is fixed: AC additive currents (both sequences), per-phase DC additive
currents, :math:`U_{diff}^{0DC}`, the fundamental zero-sequence differential voltage
:math:`U_z` (isolated neutral) and second-harmonic additive currents, within the limits of the
controller's AC additive current limiter. ``docs/theory.md`` ("The physical balance bound")
states the formulation, its assumptions and why it bounds every controller.

The question has two parts, each answered with a certificate from both sides:

- **Balanced steady state**: a state whose six mean arm powers are zero and which respects every
  limit at every instant. *Inner*: a local solver (SLSQP, analytic gradients, limits screened to
  the nearly active rows) finds one that maximises the smallest normalised slack; it counts only
  after an independent evaluation on a fine time grid
  (:func:`~mmcsim.refcalc.balance_model.steady_state_waveforms`) finds every limit held and the
  powers zero. *Outer*: the convex relaxation of :mod:`mmcsim.refcalc.balance_relax` (the
  state lifted to :math:`Z \succeq 0`, RLT products, the leg-loss band, bound tightening of
  :math:`U_{diff}^{0DC}` and :math:`U_z`, branch-and-bound over them); infeasibility is
  accepted only with a checked Farkas certificate for every cell.
- **Margins**: the smallest vertical (three upper-minus-lower arm powers) and horizontal (leg
  powers, zero sum) correcting power available in every direction, i.e. the inradius about 0
  of the convex hull of the achievable powers (a controller can alternate between steady
  states, so the hull is what it can deliver on average) with the other powers held at zero.
  Inner: the hull of certified achievable points found by support problems in 14 vertical and
  6 horizontal directions, refined at the nearest facet (a lower bound). Outer: the
  relaxation's support values at the hull's nearest facet normals, the nearest by
  branch-and-bound (an upper bound: no controller within the limits has more).

Statuses (:data:`STATUSES`): ``survivable``, ``infeasible``, ``no margin``, ``undecided``.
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
    Z_UZ,
    ArmLimits,
    BalanceModel,
    SteadyState,
    state_from_z,
    steady_state_waveforms,
)
from mmcsim.refcalc.balance_relax import NW, Relaxation, svec, unsvec, var_bounds

#: Instants per period of the local (inner) solves and of the relaxation (outer): sampling is
#: itself a relaxation (fewer constraints), so the outer side stays valid at any resolution;
#: inner states are certified on :data:`N_VERIFY` instants.
N_THETA_INNER = 64
N_THETA_OUTER = 24
N_VERIFY = 2880
#: Tightening of every normalised limit in the local solves (fraction of V_b, I_b or E_ref,
#: i.e. 0.96 kV, 4.0 A, 13 kJ for Table II): it covers what the waveforms can do between the 64
#: instants (a 400 kV fundamental moves by 0.48 kV within half a step of its peak), so that the
#: fine-grid certification passes.
INNER_TIGHTEN = 3e-3
#: Tolerances of the certification: powers (fraction of S_b = V_b I_b, 0.4 kW for Table II) and
#: limits (V, A, J).
CERT_TOL_P = 1e-6
CERT_TOL_V = 1.0
CERT_TOL_A = 1e-3
CERT_TOL_J = 1.0
#: A margin counts as zero below this fraction of S_b (42 kW for Table II: far below the arm
#: losses and anything that corrects an energy offset within a fault).
MARGIN_ZERO = 1e-4
#: Polytope refinement: at most this many extra directions per subspace; it stops when the
#: local solver cannot push the nearest facet out by more than this fraction.
MAX_REFINE = 8
REFINE_TOL = 1e-3
#: Constraint screening of the local solves: rows within this normalised slack of the most
#: active one enter the solve; rounds of re-checking all rows.
SCREEN = 0.05
SCREEN_ROUNDS = 5
#: Cap of the smallest slack maximised by the feasibility solve (it only has to be positive).
FEAS_CAP = 0.2

#: Orthonormal basis of the zero-sum plane of the leg powers (horizontal directions).
H_BASIS = np.array([[1.0, -1.0, 0.0], [1.0, 1.0, -2.0]]) / np.array([[math.sqrt(2.0)],
                                                                     [math.sqrt(6.0)]])
_DIRS_V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
                   + [[a, b, c] for a in (1, -1) for b in (1, -1) for c in (1, -1)], float)
_DIRS_V /= np.linalg.norm(_DIRS_V, axis=1)[:, None]
_DIRS_H = np.array([[math.cos(a), math.sin(a)] for a in np.arange(6) * math.pi / 3])

STATUS_SURVIVABLE = "survivable"
STATUS_INFEASIBLE = "infeasible"
STATUS_NO_MARGIN = "no margin"
STATUS_UNDECIDED = "undecided"
#: The statuses: a certified balanced steady state with correcting power in every direction;
#: certified: no balanced steady state within the limits; a certified balanced steady state
#: but (certified) no correcting power in some direction; neither side certain.
STATUSES = (STATUS_SURVIVABLE, STATUS_INFEASIBLE, STATUS_NO_MARGIN, STATUS_UNDECIDED)


@dataclass
class BalanceBound:
    """Result of :func:`balance_bound` (SI units).

    Attributes
    ----------
    status : str
        ``"survivable"`` (a certified balanced steady state and certified margins > 0 in every
        direction), ``"infeasible"`` (certified: no balanced steady state within the limits),
        ``"no margin"`` (a certified balanced steady state, but certified: no correcting power
        in some direction, so an energy offset there stays) or ``"undecided"``.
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

    def __init__(self, model: BalanceModel, free: list[int],
                 uz_cap: float | None = None) -> None:
        self.m = model
        self.free = np.array(free, dtype=int)
        # |U_z| <= cap (scaled), a little inside so that the certificate's check holds
        self.disk = None
        if uz_cap is not None and all(j in free for j in Z_UZ):
            self.disk = ((uz_cap / model.limits.V_b) ** 2 * (1.0 - 1e-9),
                         [int(np.flatnonzero(self.free == j)[0]) for j in Z_UZ])
        idx = np.concatenate([[0], self.free])
        # equality rows that the free entries cannot change are constants (zero here)
        self.keep_v = [k for k in range(3) if np.abs(model.PV[k][np.ix_(idx, idx)]).max()
                       > 1e-12 * np.abs(model.PV).max()]
        n_rows = model.slacks(np.eye(N_STATE)[0]).size
        self.rms_rows = np.arange(n_rows - 6, n_rows)  # always in: they bound the currents
        self.box = [(-b, b) for b in var_bounds(model, uz_cap)[self.free]]
        PLsum = np.sum(model.PL, axis=0)
        self.keep_sum = bool(np.abs(PLsum[np.ix_(idx, idx)]).max() > 1e-12 * np.abs(
            model.PL).max())

    def _disk_cons(self, n: int) -> list[dict]:
        """The U_z cap as an SLSQP inequality on the first entries of a vector of length n."""
        if self.disk is None:
            return []
        c2, (i, j) = self.disk

        def jac(y):
            g = np.zeros((1, n))
            g[0, i], g[0, j] = -2.0 * y[i], -2.0 * y[j]
            return g

        return [{"type": "ineq", "fun": lambda y: np.array([c2 - y[i] ** 2 - y[j] ** 2]),
                 "jac": jac}]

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
                g, G = m.rows_slacks_and_jac(self.full(y[:-1]), rows)
                return g - y[-1], np.hstack([G[:, self.free], -np.ones((rows.size, 1))])

            def feq(y):
                v, J = self._pw(Meq, y[:-1])
                return v, np.hstack([J, np.zeros((len(v), 1))])

            e_t = np.concatenate([np.zeros(nf), [1.0]])
            g0 = m.slacks(z0)
            y0 = np.append(x0, min(float(g0[rows].min()), FEAS_CAP))
            cons = [{"type": "eq", "fun": lambda y: feq(y)[0], "jac": lambda y: feq(y)[1]},
                    {"type": "ineq", "fun": lambda y: fin(y)[0], "jac": lambda y: fin(y)[1]},
                    {"type": "ineq", "fun": lambda y: np.array([FEAS_CAP - y[-1]]),
                     "jac": lambda y: -e_t[None]}] + self._disk_cons(nf + 1)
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
            g, G = m.rows_slacks_and_jac(self.full(x), rows)
            return g - INNER_TIGHTEN, G[:, self.free]

        cons = [{"type": "ineq", "fun": lambda x: fin(x)[0], "jac": lambda x: fin(x)[1]}]
        cons += self._disk_cons(nf)
        if len(Meq):
            cons.insert(0, {"type": "eq", "fun": lambda x: self._pw(Meq, x)[0],
                            "jac": lambda x: self._pw(Meq, x)[1]})
        res = minimize(lambda x: fobj(x)[0], x0, jac=lambda x: fobj(x)[1], method="SLSQP",
                       bounds=self.box, constraints=cons,
                       options={"maxiter": maxiter, "ftol": 1e-12})
        if not np.all(np.isfinite(res.x)):
            return None, 0.0
        return self.full(res.x), 0.0


def _certify(z: np.ndarray, ins: tuple, lim: ArmLimits, mode: str,
             uz_cap: float | None = None) -> tuple[bool, dict]:
    """Independent fine-grid evaluation of a state: limits held, the required powers zero.

    With ``uz_cap`` the state's |U_z| must also be within the cap.
    """
    st = state_from_z(z, lim)
    wf = steady_state_waveforms(st, *ins, lim, N_VERIFY)
    tolP = CERT_TOL_P * lim.S_b
    ok = (wf["bottom_V"] >= -CERT_TOL_V and wf["top_V"] >= -CERT_TOL_V
          and wf["peak_A"] >= -CERT_TOL_A and wf["rms_A"] >= -CERT_TOL_A
          and wf["E_low_J"] >= -CERT_TOL_J and wf["E_high_J"] >= -CERT_TOL_J)
    if uz_cap is not None:
        ok = ok and abs(st.U_z) <= uz_cap * (1.0 + 1e-9)
    if mode == "feas":
        ok = ok and np.max(np.abs(wf["P_v"])) <= tolP and np.max(np.abs(wf["P_leg"])) <= tolP
    elif mode == "v":
        ok = ok and np.max(np.abs(wf["P_leg"])) <= tolP
    else:
        ok = ok and np.max(np.abs(wf["P_v"])) <= tolP and abs(np.sum(wf["P_leg"])) <= tolP
    slack = {k: wf[k] for k in ("bottom_V", "top_V", "peak_A", "rms_A", "E_low_J", "E_high_J")}
    return bool(ok), {"slack": slack, "P_v": wf["P_v"], "P_leg": wf["P_leg"], "state": st}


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


def _margin_inner(dim: int, dirs0: np.ndarray, support,
                  refine: int = MAX_REFINE) -> tuple[float, list, dict]:
    """Inradius about 0 of the hull of certified achievable powers, refined at the nearest facet.

    Returns
    -------
    (float, list of ndarray, dict)
        The inner margin (scaled; 0 for a flat hull, -inf without points), the outward
        normals of the nearest facets (nearest first: the directions where the outer bound is
        evaluated) and counts.
    """
    pts, n_dirs = [], 0
    for d in dirs0:
        p = support(d)
        n_dirs += 1
        if p is not None:
            pts.append(p)
    for _ in range(refine):
        P = np.array(pts) if pts else np.zeros((0, dim))
        fac = _hull_facets(P) if len(P) > dim else None
        if fac is None:
            if len(P) == 0:
                break
            d = _flat_normal(P) if len(P) > 1 else -P[0] / (np.linalg.norm(P[0]) or 1.0)
            cand, r_in = [d, -d], 0.0
        else:
            i = int(np.argmin(fac[1]))
            cand, r_in = [fac[0][i]], float(fac[1][i])
        grew = False
        for d in cand:
            p = support(d)
            n_dirs += 1
            if p is not None and (fac is None or float(d @ p) > r_in + REFINE_TOL * max(
                    abs(r_in), 1e-3)):
                pts.append(p)
                grew = True
        if not grew:
            break
    P = np.array(pts) if pts else np.zeros((0, dim))
    fac = _hull_facets(P) if len(P) > dim else None
    if fac is None:
        if len(P) == 0:
            return -math.inf, [dirs0[0]], {"points": 0, "directions": n_dirs}
        d = _flat_normal(P) if len(P) > 1 else dirs0[0]
        return 0.0, [d, -d], {"points": len(P), "directions": n_dirs}
    order = np.argsort(fac[1])
    return float(fac[1][order[0]]), [fac[0][i] for i in order], {
        "points": len(P), "directions": n_dirs}


# ============================================================================ entry point
def balance_bound(Ud_p: complex, Ud_n: complex, Is_p: complex, Is_n: complex, par: np.ndarray,
                  dof: tuple = DOF_ALL, margins: bool = True, outer_budget: int = 8,
                  refine: int = MAX_REFINE, starts: int = 3, seed: int = 0,
                  feas_budget: int = 16, uz_cap: float | None = None) -> BalanceBound:
    r"""Whether the six arm energies can be held balanced at an operating point, with margins.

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
        Compute the margins (about 40 local solves and the outer bounds); False: only the
        balanced steady state (the status is then "survivable" only if a certified state
        exists and some degree of freedom moves every vertical power, see the notes).
    outer_budget : int
        Relaxations per margin for the outer bound's branch-and-bound (in addition to the
        bound tightening); 0: the outer margins are not computed.
    refine : int
        Directions added to the inner polytope at its nearest facet (per subspace); 0: the
        inner margin of the initial 14 vertical and 6 horizontal directions.
    starts : int
        Starting points of the local feasibility solve.
    seed : int
        Seed of the random starting points.
    feas_budget : int
        Relaxations of the branch-and-bound that tries to prove that no balanced steady state
        exists (where the local solves found none and the first relaxation is feasible).
    uz_cap : float, optional
        Hold :math:`|U_z|` within this (V, RMS phasor): the bound of a controller whose
        :math:`|U_z|` is capped (a disk, in the inner solves, the certificate and the
        relaxation). None: the converter's own limits only.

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
    vals = tuple(complex(v) for v in (Ud_p, Ud_n, Is_p, Is_n))
    if not all(math.isfinite(v.real) and math.isfinite(v.imag) for v in vals):
        raise ValueError(f"phasors {vals!r} are not allowed: must be finite")
    lim = ArmLimits.from_headroom_params(par)
    free = sorted(j for d in dof for j in DOF_INDEX[d])
    fixed = [j for j in range(1, N_STATE) if j not in free]
    mi = BalanceModel(*vals, lim, N_THETA_INNER)
    if uz_cap is not None and (isinstance(uz_cap, bool) or not (
            uz_cap >= 0 and math.isfinite(uz_cap))):
        raise ValueError(f"parameter 'uz_cap' = {uz_cap!r} is not allowed: must be a finite "
                         "number >= 0 (V)")
    inner = _Inner(mi, free, uz_cap)
    info: dict = {"solves_inner": 0}
    rng = np.random.default_rng(seed)
    relax: Relaxation | None = None

    def get_relax() -> Relaxation:
        nonlocal relax
        if relax is None:
            relax = Relaxation(BalanceModel(*vals, lim, N_THETA_OUTER), fixed, uz_cap)
        return relax

    # --- balanced steady state: inner, then outer
    z_start = np.zeros(N_STATE)
    z_start[0] = 1.0
    z_start[8:11] = np.real(mi.Ud * np.conj(mi.Is)) / lim.U_dc / lim.I_b  # legs' AC power
    starts_z = [z_start] + [z_start + np.where(np.isin(np.arange(N_STATE), free), 0.05, 0.0)
                            * rng.standard_normal(N_STATE) for _ in range(max(starts, 1) - 1)]
    feasible, state, slack, best, best_g = None, None, {}, None, -math.inf

    def try_inner(z0s) -> None:
        nonlocal feasible, state, slack, best, best_g
        for z0 in z0s:
            z = inner.solve(z0, "feas")
            info["solves_inner"] += 1
            if z is None:
                continue
            g = float(mi.slacks(z).min())
            info["inner_min_slack"] = max(info.get("inner_min_slack", -math.inf), g)
            ok, cert = _certify(z, vals, lim, "feas", uz_cap)
            if ok and (feasible is None or g > best_g):
                feasible, state, slack, best, best_g = True, cert["state"], cert["slack"], z, g
            if feasible and g > 10 * INNER_TIGHTEN:
                return

    try_inner(starts_z)
    if feasible is None:
        rx = get_relax()
        mo = rx.m
        eq_all = list(svec(mo.PV)) + list(svec(mo.PL))
        r = rx.solve(eq_all, np.zeros(NW), legs_zero=True)
        info["outer_feasibility"] = r["status"]
        if r.get("certificate", {}).get("proven"):
            feasible = False
        else:
            box = rx.tighten(eq_all, legs_zero=True)
            proven, bi = rx.bnb_infeasible(eq_all, box, legs_zero=True, budget=feas_budget)
            info["outer_bnb"] = bi
            if proven:
                feasible = False
            elif r["status"] in ("Solved", "AlmostSolved"):
                z0 = unsvec(r["x"])[0].copy()
                z0[fixed] = 0.0
                try_inner([z0])
    if relax is not None:
        info["solves_outer"] = relax.solves
    no_vertical = not any(d in dof for d in ("I", "U0", "Uz"))  # P_v identically zero
    if feasible is not True or not margins:
        status = STATUS_INFEASIBLE if feasible is False else STATUS_UNDECIDED
        mv = (math.nan, math.nan)
        if feasible is True and no_vertical:
            status, mv = STATUS_NO_MARGIN, (0.0, 0.0)
        elif feasible is True:
            info["note"] = "margins not computed"
        return BalanceBound(status, feasible, margin_v=mv, state=state, slack=slack, dof=dof,
                            info=info)

    # --- margins: inner polytope, outer at its nearest facets
    Sb = lim.S_b
    z_bal = best
    cache: dict = {"v": [], "h": []}  # (direction, certified state) of earlier solves

    def support(mode):
        def f(d):
            d = np.asarray(d, float)
            near = max(cache[mode], key=lambda c: float(c[0] @ d), default=None)
            tried = ([near[1]] if near is not None else []) + [z_bal]
            for z0 in tried:
                z = inner.solve(z0, mode, d)
                info["solves_inner"] += 1
                if z is None:
                    continue
                ok, cert = _certify(z, vals, lim, mode, uz_cap)
                if ok:
                    cache[mode].append((d, z))
                    p = cert["P_v"] if mode == "v" else H_BASIS @ cert["P_leg"]
                    return p / Sb
            return None
        return f

    if not no_vertical:
        v_in, v_dirs, v_info = _margin_inner(3, _DIRS_V, support("v"), refine)
    else:  # nothing moves a vertical power: P_v is identically zero
        v_in, v_dirs, v_info = 0.0, [], {"points": 0, "directions": 0, "zero": True}
    h_in, h_dirs, h_info = _margin_inner(2, _DIRS_H, support("h"), refine)
    v_out = h_out = math.nan
    if outer_budget > 0:
        rx = get_relax()
        mo = rx.m
        eq_v = list(svec(mo.PL))
        eq_h = list(svec(mo.PV)) + [svec(np.sum(mo.PL, axis=0))]
        box_v = rx.tighten(eq_v, legs_zero=True) if v_dirs else None
        box_h = rx.tighten(eq_h)
        v_out = (0.0 if not v_dirs else _outer_margin(
            rx, eq_v, lambda d: -(d @ svec(mo.PV)), v_dirs, box_v, True, outer_budget, v_in))
        h_out = _outer_margin(rx, eq_h, lambda d: -((d @ H_BASIS) @ svec(mo.PL)), h_dirs,
                              box_h, False, outer_budget, h_in)
        info["solves_outer"] = rx.solves
    info["vertical"] = {**v_info, "weakest": [float(x) for x in v_dirs[0]] if v_dirs else []}
    info["horizontal"] = {**h_info, "weakest": [float(x) for x in h_dirs[0]]}
    mv = (max(v_in, 0.0) * Sb, max(v_out, 0.0) * Sb if math.isfinite(v_out) else math.nan)
    mh = (max(h_in, 0.0) * Sb, max(h_out, 0.0) * Sb if math.isfinite(h_out) else math.nan)
    zero = MARGIN_ZERO * Sb
    if mv[0] > zero and mh[0] > zero:
        status = STATUS_SURVIVABLE
    elif (math.isfinite(mv[1]) and mv[1] <= zero) or (math.isfinite(mh[1]) and mh[1] <= zero):
        status = STATUS_NO_MARGIN
    else:
        status = STATUS_UNDECIDED
    return BalanceBound(status, feasible, mv, mh, state, slack, dof, info)


def _outer_margin(rx: Relaxation, eq, qfun, dirs, box, legs_zero, budget, r_in) -> float:
    """Smallest outer support value over the inner hull's nearest facet normals.

    The nearest one gets the branch-and-bound budget, the next two one relaxation each; any
    direction's support value bounds the inradius, so their minimum does.
    """
    vals = []
    for i, d in enumerate(dirs[:3]):
        d = np.asarray(d, float)
        if i == 0:
            ub, _ = rx.bnb_max(eq, qfun(d), box, legs_zero, budget, target=r_in)
        else:
            ub, _ = rx.bnb_max(eq, qfun(d), box, legs_zero, 1)
        vals.append(ub)
    return float(min(vals)) if vals else math.nan
