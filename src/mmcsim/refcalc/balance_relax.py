r"""Outer side of the balance bound: a convex relaxation, its certificates and branch-and-bound.

The steady-state problem of :mod:`mmcsim.refcalc.balance_model` is non-convex: the mean arm
powers and the arm energies are quadratic in the state ``z`` (the voltage unknowns
:math:`U_{diff}^{0DC}` and :math:`U_z` multiply the currents; the arm-impedance drops multiply
them too). :class:`Relaxation` lifts the state to :math:`Z \succeq 0` with :math:`Z_{00} = 1`
(Shor) and keeps every constraint that a true state :math:`Z = z z^T` satisfies:

- the limits at the sampled instants (bottom voltage, peak current, energy band: linear in
  :math:`Z`; top voltage :math:`u + m_v \le \sqrt{e_{ref} + \kappa E}` as a second-order cone;
  the RMS current as a cone on the first row and lifted);
- RLT products of bounds that hold: per instant, of the arm voltage's and current's bounds;
  all pairwise products of the variable bounds of a *box* (a-priori, tightened, or a cell of
  the branch-and-bound); where the leg powers are held at zero, the leg balance as a band —
  :math:`P_{leg}^k = 0` makes its linear part equal to the leg's arm losses
  :math:`\alpha(I_{dc}^2 + |I^k|^2 + |J^k|^2) \in [0, \bar q_k]` — times itself and the box.

Sampling the instants is itself a relaxation (fewer constraints), so every value here bounds
the continuous problem. Infeasibility is accepted only with Clarabel's Farkas certificate
checked here (:meth:`Relaxation.certificate`). Values are padded outwards by the solver's
tolerance. :meth:`Relaxation.bnb_max` and :meth:`Relaxation.bnb_infeasible` partition the
box of the three voltage unknowns (the low-dimensional non-convex variable) into cells, each
solved as a relaxation: the largest cell value is a valid upper bound, and it converges to the
problem's value as the cells shrink.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from mmcsim.refcalc.balance_model import N_STATE, Z_U0, Z_UZ, BalanceModel

_IU = [(i, j) for j in range(N_STATE) for i in range(j + 1)]  # Clarabel: upper triangle by columns
_I = np.array([i for i, _ in _IU])
_J = np.array([j for _, j in _IU])
_SC = np.where(_I == _J, 1.0, math.sqrt(2.0))
#: Length of the lifted variable svec(Z).
NW = len(_IU)
_E0 = np.eye(N_STATE)[0]
#: The voltage unknowns the branch-and-bound partitions.
SPLIT = (Z_U0, *Z_UZ)
#: Relative padding of a relaxation value (the interior-point solver's tolerance, outwards).
PAD = 1e-6


def svec(M: np.ndarray) -> np.ndarray:
    """Scaled upper triangle of symmetric matrices (Clarabel's PSD-triangle order).

    Parameters
    ----------
    M : ndarray, shape (..., N_STATE, N_STATE)
        Symmetric matrices.

    Returns
    -------
    ndarray, shape (..., NW)
        Upper triangle by columns, off-diagonal entries times sqrt 2 (so that the inner
        product of two svecs is the trace inner product of the matrices).
    """
    return M[..., _I, _J] * _SC


def unsvec(w: np.ndarray) -> np.ndarray:
    """Symmetric matrix of :func:`svec` coordinates.

    Parameters
    ----------
    w : ndarray, shape (NW,)
        :func:`svec` coordinates.

    Returns
    -------
    ndarray, shape (N_STATE, N_STATE)
    """
    Z = np.zeros((N_STATE, N_STATE))
    Z[_I, _J] = w / _SC
    Z[_J, _I] = w / _SC
    return Z


def _sym(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return 0.5 * (a[..., :, None] * b[..., None, :] + b[..., :, None] * a[..., None, :])


def lin(v: np.ndarray) -> np.ndarray:
    """:func:`svec` functional of the linear form v . z (z is Z's first row, Z_00 = 1).

    Parameters
    ----------
    v : ndarray, shape (..., N_STATE)
        Coefficients of the linear forms (``v[0]`` multiplies the constant 1).

    Returns
    -------
    ndarray, shape (..., NW)
    """
    return svec(_sym(np.broadcast_to(_E0, v.shape), v))


def var_bounds(model: BalanceModel, uz_cap: float | None = None) -> np.ndarray:
    r"""A-priori bounds :math:`|z_j| \le b_j` that every true state satisfies (scaled units).

    - :math:`|U_0| \le V_b`: the mean arm voltage :math:`V_b - R I_{dc} \mp U_0` of both arms
      is >= 0;
    - :math:`|U_z| \le 3 V_b`: an arm voltage inside :math:`[0, v_{max}]` has a fundamental
      of at most :math:`(2/\pi) v_{max}` peak, so :math:`|U_d^k + U_z + Z I^k| \le
      \sqrt2\,v_{max}/\pi`, below 1.2 V_b for the energy band's :math:`v_{max} = 1.3 U_{dc}`;
      with :math:`|U_d^k| \le 1.2 V_b` (a point beyond has no state) and the arm drop, 3 V_b
      is above it;
    - currents: the RMS rating (I_dc, J <= I_rms), and :math:`|I^k| \le I_{rms} + |I_s^k|/2`.

    With ``uz_cap`` the real and imaginary parts of :math:`U_z` are held within it as well (the
    box around the disk :math:`|U_z| \le` ``uz_cap``, a limit of the controller, not of the
    converter: :func:`balance_bound`'s ``uz_cap``; the disk itself is a constraint of
    :class:`Relaxation` and of the inner solves).

    Parameters
    ----------
    model : BalanceModel
        Gives the grid current and the scales.
    uz_cap : float, optional
        Cap (V, RMS) of :math:`|U_z|`; None: 3 V_b only.

    Returns
    -------
    ndarray, shape (N_STATE,)
    """
    b = np.ones(N_STATE)
    b[1] = 1.0
    b[2:4] = 3.0 if uz_cap is None else min(3.0, uz_cap / model.limits.V_b)
    b[4:8] = 1.0 + 0.5 * np.max(np.abs(model.Is)) / model.limits.I_b
    return b


class Relaxation:
    r"""The lifted relaxation of one operating point and degree-of-freedom set.

    Parameters
    ----------
    model : BalanceModel
        The sampled model (its instants are the relaxation's).
    fixed : list of int
        State entries held at zero (degrees of freedom not used).
    uz_cap : float, optional
        Cap of :math:`|U_z|` (V, RMS): its box (:func:`var_bounds`) and the lifted disk
        :math:`Z_{U_z^{re}U_z^{re}} + Z_{U_z^{im}U_z^{im}} \le` ``uz_cap``:math:`^2`, which every
        true state satisfies and which, with :math:`Z \succeq 0`, implies the disk on the first
        row.
    """

    def __init__(self, model: BalanceModel, fixed: list[int],
                 uz_cap: float | None = None) -> None:
        self.m = model
        self.fixed = list(fixed)
        self.free = [j for j in range(1, N_STATE) if j not in self.fixed]
        b = var_bounds(model, uz_cap)
        self.disk = None if uz_cap is None else (uz_cap / model.limits.V_b) ** 2
        self.box0 = (-b, b.copy())
        self.trace_bound = 1.0 + float(np.sum(b[1:] ** 2))
        self.solves = 0
        self._static = self._static_blocks()
        self._legs = self._leg_factors()

    # ---------------------------------------------------------------- blocks
    def _static_blocks(self):
        m = self.m
        lo_u = m.m_v
        hi_u = math.sqrt(m.e_ref + m.kappa * m.E_hi) - m.m_v  # u <= v_max - m_v
        G, h = [], []
        nt = m.n_theta
        for q in range(6):
            a, b, me = m.A[q], m.B[q], svec(m.ME[q])
            G += [-lin(a), lin(a), lin(b), -lin(b), me, -me]
            h += [np.full(nt, -lo_u), np.full(nt, hi_u), np.full(nt, m.i_pk),
                  np.full(nt, m.i_pk), np.full(nt, m.E_hi), np.full(nt, -m.E_lo)]
            G.append(svec(m.RMS[q].T @ m.RMS[q])[None])  # lifted RMS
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
                G.append(-svec(_sym(x, y)))  # products of per-instant bounds (RLT)
                h.append(np.zeros(nt))
        S, sb = [], []
        for q in range(6):  # top: u + m_v <= sqrt(e_ref + kappa E) as [y + 1, 2c, y - 1] in SOC
            me = svec(m.ME[q])
            la = lin(m.A[q])
            for t in range(nt):
                S += [-m.kappa * me[t], -2.0 * la[t], -m.kappa * me[t]]
                sb += [m.e_ref + 1.0, 2.0 * m.m_v, m.e_ref - 1.0]
        for q in range(6):  # RMS on the first row
            S.append(np.zeros(NW))
            sb.append(1.0)
            for r in range(5):
                S.append(-lin(m.RMS[q, r]))
                sb.append(0.0)
        return np.vstack(G), np.concatenate(h), np.array(S), np.array(sb), 6 * nt

    def _leg_factors(self) -> list[np.ndarray]:
        m = self.m
        lim = m.limits
        alpha = 2.0 * lim.Z_arm.real * lim.I_b ** 2 / lim.S_b
        f = []
        for k in range(3):
            lin_k = 2.0 * m.PL[k][0].copy()
            lin_k[0] = m.PL[k][0, 0]  # P_leg = lin . z - alpha (D^2 + |I|^2 + |J|^2)
            # both arms' RMS limits average to D^2 + |I|^2 + |J|^2 + |I_s|^2/4 <= I_rms^2
            qbar = alpha * max(1.0 - 0.25 * abs(m.Is[k] / lim.I_b) ** 2, 0.0)
            g = -lin_k
            g[0] += qbar
            f += [lin_k, g]
        return f

    def _box_factors(self, box) -> list[np.ndarray]:
        lo, hi = box
        f = []
        for j in self.free:
            v = np.zeros(N_STATE)
            v[0], v[j] = -lo[j], 1.0  # z_j - lo_j >= 0
            w = np.zeros(N_STATE)
            w[0], w[j] = hi[j], -1.0  # hi_j - z_j >= 0
            f += [v, w]
        return f

    @staticmethod
    def _pairs(fa: list, fb: list | None = None) -> np.ndarray:
        if fb is None:
            rows = [-svec(_sym(fa[i], fa[j])) for i in range(len(fa)) for j in range(i, len(fa))]
        else:
            rows = [-svec(_sym(a, b)) for a in fa for b in fb]
        return np.array(rows)

    # ---------------------------------------------------------------- solve
    def assemble(self, eq: list[np.ndarray], box=None, legs_zero: bool = False,
                 eq_rhs: list[float] | None = None) -> dict:
        """Conic data ``A x + s = b``, ``s`` in the cones, of the relaxation (see :meth:`solve`).

        Parameters
        ----------
        eq, box, legs_zero, eq_rhs
            As in :meth:`solve`.

        Returns
        -------
        dict
            ``A`` (sparse), ``b``, ``n_eq``, ``n_nn``, ``n_top`` (block sizes).
        """
        import scipy.sparse as sp

        box = self.box0 if box is None else box
        G0, h0, S, sb, n_top = self._static
        fb = self._box_factors(box)
        blocks = [G0, self._pairs(fb)]
        if legs_zero:
            blocks += [self._pairs(self._legs), self._pairs(self._legs, fb)]
        rhs = [h0, np.zeros(sum(len(x) for x in blocks[1:]))]
        if self.disk is not None:  # |U_z|^2 <= cap^2, lifted
            M = np.zeros((N_STATE, N_STATE))
            M[Z_UZ[0], Z_UZ[0]] = M[Z_UZ[1], Z_UZ[1]] = 1.0
            blocks.append(svec(M)[None])
            rhs.append(np.array([self.disk]))
        G = np.vstack(blocks)
        h = np.concatenate(rhs)
        E = [svec(np.outer(_E0, _E0))]
        eb = [1.0]
        for j in self.fixed:
            M = np.zeros((N_STATE, N_STATE))
            M[j, j] = 1.0
            E.append(svec(M))
            eb.append(0.0)
        E += list(eq)
        eb += list(eq_rhs) if eq_rhs is not None else [0.0] * len(eq)
        A = sp.vstack([sp.csc_matrix(np.array(E)), sp.csc_matrix(G), sp.csc_matrix(S),
                       -sp.identity(NW, format="csc")]).tocsc()
        b = np.concatenate([eb, h, sb, np.zeros(NW)])
        return {"A": A, "b": b, "n_eq": len(eb), "n_nn": len(h), "n_top": n_top}

    def solve(self, eq: list[np.ndarray], q: np.ndarray, box=None, legs_zero: bool = False,
              eq_rhs: list[float] | None = None) -> dict:
        """Minimise q . svec(Z) over the relaxation with ``eq`` . svec(Z) = ``eq_rhs`` (zeros).

        Parameters
        ----------
        eq : list of ndarray
            Equality functionals (svec coordinates).
        q : ndarray
            Objective (svec coordinates); zeros for a feasibility problem.
        box : tuple of ndarray, optional
            Variable bounds (lo, hi) valid for this problem (default a-priori).
        legs_zero : bool
            The leg powers are among the equalities (zero): the leg-band products hold.
        eq_rhs : list of float, optional
            Right-hand sides (default zeros).

        Returns
        -------
        dict
            ``status``, ``obj``, ``x`` (svec Z), ``certificate`` (if reported infeasible).
        """
        import scipy.sparse as sp

        try:
            import clarabel
        except ImportError:  # pragma: no cover - the test extra installs it
            raise ImportError("the balance bound's relaxation needs Clarabel: pip install "
                              "\"mmcsim[bound]\" (or clarabel)") from None
        d = self.assemble(eq, box, legs_zero, eq_rhs)
        cones = ([clarabel.ZeroConeT(d["n_eq"]), clarabel.NonnegativeConeT(d["n_nn"])]
                 + [clarabel.SecondOrderConeT(3)] * d["n_top"]
                 + [clarabel.SecondOrderConeT(6)] * 6 + [clarabel.PSDTriangleConeT(N_STATE)])
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.max_threads = 1
        solver = clarabel.DefaultSolver(sp.csc_matrix((NW, NW)), np.asarray(q, float), d["A"],
                                        d["b"], cones, st)
        r = solver.solve()
        self.solves += 1
        out = {"status": str(r.status), "x": np.array(r.x), "obj": float(r.obj_val),
               "y": np.array(r.z)}
        if "Infeasible" in out["status"] and "Dual" not in out["status"]:
            out["certificate"] = self.certificate(d["A"], d["b"], out["y"], d["n_eq"],
                                                  d["n_nn"], d["n_top"])
        return out

    def certificate(self, A, b, y, n_eq, n_nn, n_top) -> dict:
        r"""Check a Farkas certificate of primal infeasibility.

        ``y`` is projected onto the dual cone K* (free, non-negative, second-order cones, PSD
        cone: exactly in K* up to rounding); with :math:`r = A^T y`, a feasible x would give
        :math:`b \cdot y \ge r \cdot x \ge -\lVert r\rVert \lVert x\rVert`, and
        :math:`\lVert x\rVert = \lVert Z\rVert_F \le \operatorname{tr} Z \le` the a-priori trace
        bound. So :math:`b \cdot y + \lVert r\rVert \cdot \text{bound} < 0` proves that no state
        satisfies the relaxation.

        Parameters
        ----------
        A : scipy.sparse matrix
            Constraint matrix (:meth:`assemble`).
        b : ndarray
            Right-hand side.
        y : ndarray
            Clarabel's dual vector of an infeasible problem (the candidate certificate).
        n_eq, n_nn, n_top : int
            Sizes of the zero, non-negative and top-voltage cone blocks.

        Returns
        -------
        dict
            ``proven`` (bool), ``value`` (b . y + norm(r) bound, scaled), ``residual``.
        """
        y = y.copy()
        o = n_eq
        y[o:o + n_nn] = np.maximum(y[o:o + n_nn], 0.0)
        o += n_nn
        for size, count in ((3, n_top), (6, 6)):
            for _ in range(count):
                t, v = y[o], y[o + 1:o + size]
                nv = float(np.linalg.norm(v))
                if nv > t:
                    if nv <= -t:
                        y[o:o + size] = 0.0
                    else:
                        c = 0.5 * (t + nv)
                        y[o] = c
                        y[o + 1:o + size] = c * v / nv
                o += size
        ev, V = np.linalg.eigh(unsvec(y[o:o + NW]))
        y[o:o + NW] = svec((V * np.maximum(ev, 0.0)) @ V.T)
        r = A.T @ y
        val = float(b @ y + np.linalg.norm(r) * self.trace_bound)
        scale = float(np.max(np.abs(y))) or 1.0
        return {"proven": val < 0.0, "value": val / scale, "residual": float(
            np.linalg.norm(r)) / scale}

    # ---------------------------------------------------------------- bounds and branching
    def tighten(self, eq: list[np.ndarray], box=None, legs_zero: bool = False):
        """Optimisation-based bound tightening of the free voltage unknowns (U_0, U_z).

        Their smallest and largest values over the relaxation (with ``eq``) replace the box's
        bounds, padded outwards; valid for every problem with at least these equalities.

        Parameters
        ----------
        eq : list of ndarray
            Equalities of the problems the box is for.
        box : tuple of ndarray, optional
            Starting box (default a-priori).
        legs_zero : bool
            The leg powers are among ``eq`` (zero).

        Returns
        -------
        tuple of ndarray
            The tightened box.
        """
        lo, hi = (a.copy() for a in (self.box0 if box is None else box))
        for j in SPLIT:
            if j not in self.free:
                continue
            e = np.zeros(N_STATE)
            e[j] = 1.0
            for sg in (1.0, -1.0):
                r = self.solve(eq, sg * lin(e), (lo, hi), legs_zero)
                if r["status"] not in ("Solved", "AlmostSolved"):
                    continue
                val = sg * r["obj"]
                pad = PAD * (1.0 + abs(val))
                if sg > 0:
                    lo[j] = max(lo[j], val - pad)
                else:
                    hi[j] = min(hi[j], val + pad)
        return lo, hi

    def _split(self, box):
        lo, hi = box
        js = [j for j in SPLIT if j in self.free]
        if not js:
            return None
        j = max(js, key=lambda i: hi[i] - lo[i])
        mid = 0.5 * (lo[j] + hi[j])
        a = (lo.copy(), hi.copy())
        b = (lo.copy(), hi.copy())
        a[1][j] = mid
        b[0][j] = mid
        return a, b

    def _cell_max(self, eq, q, box, legs_zero, parent):
        r = self.solve(eq, q, box, legs_zero)
        if r["status"] in ("Solved", "AlmostSolved"):
            v = -r["obj"]
            return v + PAD * (1.0 + abs(v)), True
        if r.get("certificate", {}).get("proven"):
            return -math.inf, True
        return parent, False  # not solved: the parent's value still bounds the cell

    def bnb_max(self, eq: list[np.ndarray], q: np.ndarray, box=None, legs_zero: bool = False,
                budget: int = 12, target: float | None = None) -> tuple[float, dict]:
        """Upper bound of max(-q . svec Z) over the box by branch-and-bound on (U_0, U_z).

        Parameters
        ----------
        eq, q, box, legs_zero
            As in :meth:`solve` (the problem maximises ``-q . svec(Z)``).
        budget : int
            Relaxations solved at most.
        target : float, optional
            Stop when the bound is within 1 % of this value (an achieved one).

        Returns
        -------
        (float, dict)
            The bound (may be -inf: no state) and ``{"solves", "cells"}``.
        """
        box = self.box0 if box is None else box
        v, ok = self._cell_max(eq, q, box, legs_zero, math.inf)
        n = 1
        heap = [(-v, 0, box, ok)]
        cnt = 1
        while heap and n + 2 <= budget:
            negv, _, cell, ok = heap[0]
            if not math.isfinite(negv) or not ok:
                break
            if target is not None and -negv <= target + 0.01 * abs(target):
                break
            parts = self._split(cell)
            if parts is None:
                break
            heapq.heappop(heap)
            for part in parts:
                pv, pok = self._cell_max(eq, q, part, legs_zero, -negv)
                n += 1
                if pv > -math.inf:
                    heapq.heappush(heap, (-pv, cnt, part, pok))
                    cnt += 1
        ub = -heap[0][0] if heap else -math.inf
        return ub, {"solves": n, "cells": len(heap)}

    def bnb_infeasible(self, eq: list[np.ndarray], box=None, legs_zero: bool = False,
                       budget: int = 16) -> tuple[bool, dict]:
        """Prove that no state satisfies the relaxation, by splitting (U_0, U_z) if needed.

        Parameters
        ----------
        eq, box, legs_zero
            As in :meth:`solve`.
        budget : int
            Relaxations solved at most.

        Returns
        -------
        (bool, dict)
            True when every cell has a checked certificate; ``{"solves", "open"}``.
        """
        box = self.box0 if box is None else box
        todo = [box]
        n = 0
        q = np.zeros(NW)
        while todo and n < budget:
            cell = todo.pop()
            r = self.solve(eq, q, cell, legs_zero)
            n += 1
            if r.get("certificate", {}).get("proven"):
                continue
            parts = self._split(cell)
            if parts is None:
                return False, {"solves": n, "open": len(todo) + 1}
            todo += list(parts)
        return not todo, {"solves": n, "open": len(todo)}
