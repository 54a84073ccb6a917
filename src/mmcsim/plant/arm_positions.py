"""The per-submodule arm's positions: the inserted run, its running sums and the rebase.

The bookkeeping behind the per-submodule arm model of :mod:`mmcsim.plant.arms` (its module
docstring describes the scheme): each arm keeps its submodules in *positions* (ascending
voltage at the last balancing instant), the inserted ones as a run ``lo .. hi-1`` that store
:math:`w = v - Q S`, and the sums over the inserted run and over the bypassed positions. Here:
positions leaving and joining the inserted run (O(changed positions)), the re-insertion of arms
that insert from empty, the recorded edges of the run, and the rebase that writes the inserted
voltages back (fast, or exact with a re-sum), which also finds the ascending runs for the sort
(:mod:`mmcsim.plant.merge_sort`). Compiled with ``_nrt=False``, as the whole plant.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Capacity of the list of insertion edges kept between two balancing instants (about two per
#: step; beyond it the extremes come from a scan).
MAX_BREAKS = 32

# The helpers of the per-step path are inlined into their callers (``inline="always"``) and
# index the (6, N) arrays directly. Indices are cast to unsigned (``_U``) where they are used:
# numba then omits its negative-index fix-up, which otherwise costs several instructions per
# access and keeps the copy loops from vectorising.
_U = np.uint64


@njit(cache=True, inline="always", _nrt=False)
def _leave(st, x, od, S, C, j, a, b):
    """Positions a..b-1 of arm j leave the inserted run: their voltages are written back."""
    ju = _U(j)
    Q = st.Q[j]
    dw = 0.0
    dS = 0.0
    dEw = 0.0
    dv = 0.0
    dE = 0.0
    for p in range(a, b):
        pu = _U(p)
        i = _U(od[ju, pu])
        w = x[ju, pu]
        s = S[ju, i]
        c = C[ju, i]
        v = w + Q * s
        x[ju, pu] = v
        dw += w
        dS += s
        dEw += 0.5 * c * w * w
        dv += v
        dE += 0.5 * c * v * v
    st.w_ins[j] -= dw
    st.S[j] -= dS
    st.Ew_ins[j] -= dEw
    st.v_byp[j] += dv
    st.E_byp[j] += dE


@njit(cache=True, inline="always", _nrt=False)
def _fresh_sums(x, od, S, C, ju, p, dS, dv, dE):
    """The sums of :func:`_enter` plus position p of arm ju when Q = 0 (w = v, nothing written)."""
    pu = _U(p)
    i = _U(od[ju, pu])
    v = x[ju, pu]
    return dS + S[ju, i], dv + v, dE + 0.5 * C[ju, i] * v * v


@njit(cache=True, inline="always", _nrt=False)
def _fresh_sums_uniform(x, ju, p, h0, dv, dE):
    """:func:`_fresh_sums` for an arm of equal capacitances (h0 = 0.5 C[ju, 0]), without dS.

    The same values as the gathered form (0.5 C is the product it computes first), without
    the gathers through ``order``; the elastance sum is read from ``Submodules.S_sum``.
    """
    v = x[ju, _U(p)]
    return dv + v, dE + h0 * v * v


@njit(cache=True, inline="always", _nrt=False)
def _enter(st, x, od, S, C, Ss, j, a, b):
    """Positions a..b-1 of arm j join the inserted run: their charge stamp is taken.

    ``Ss``: ``Submodules.S_sum``, the elastance sum of an arm of equal capacitances.
    """
    ju = _U(j)
    Q = st.Q[j]
    dw = 0.0
    dS = 0.0
    dEw = 0.0
    dv = 0.0
    dE = 0.0
    if Q == 0.0:  # just after a rebase: w = v, nothing to write
        if st.uniform[j] != 0:
            dS = Ss[ju, _U(b - a)]
            h0 = 0.5 * C[ju, 0]
            for p in range(a, b):
                dv, dE = _fresh_sums_uniform(x, ju, p, h0, dv, dE)
        else:
            for p in range(a, b):
                dS, dv, dE = _fresh_sums(x, od, S, C, ju, p, dS, dv, dE)
        dw = dv
        dEw = dE
    else:
        for p in range(a, b):
            pu = _U(p)
            i = _U(od[ju, pu])
            v = x[ju, pu]
            s = S[ju, i]
            c = C[ju, i]
            w = v - Q * s
            x[ju, pu] = w
            dw += w
            dS += s
            dEw += 0.5 * c * w * w
            dv += v
            dE += 0.5 * c * v * v
    _enter_sums(st, j, dw, dS, dEw, dv, dE)


@njit(cache=True, inline="always", _nrt=False)
def _enter_sums(st, j, dw, dS, dEw, dv, dE):
    """Sums of positions that joined the inserted run of arm j, moved from bypassed to inserted."""
    st.w_ins[j] += dw
    st.S[j] += dS
    st.Ew_ins[j] += dEw
    st.v_byp[j] -= dv
    st.E_byp[j] -= dE


@njit(cache=True, inline="always", _nrt=False)
def _fresh(st, j, a, b):
    """Whether inserting a..b-1 into arm j is one :func:`_enter` with Q = 0 (nothing inserted).

    The case of every arm just after a balancing instant that moved its positions; such arms
    are inserted three at a time (:func:`_insert_fresh`).
    """
    lo = st.lo[j]
    return lo == st.hi[j] and st.Q[j] == 0.0 and a < b and not (a < lo < b)


@njit(cache=True, inline="always", _nrt=False)
def _insert_fresh(st, x, od, S, C, Ss, j1, a1, l1, j2, a2, l2, j3, a3, l3):
    """:func:`_set_inserted` of l_k positions from a_k into arm j_k, k = 1..3, all :func:`_fresh`.

    The lengths ascend (l1 <= l2 <= l3); a member of length 0 is absent (its j is any arm).
    The same sums in the same order per arm as :func:`_enter` (so the same bits), with the
    arms' positions interleaved so that their chains of dependent additions overlap: three
    arms while all three have positions left, then two, then one. For arms of equal
    capacitances there are no gathers of S and C, and the elastance sum is read from
    ``Ss`` (``Submodules.S_sum``) instead of being a third chain. Measured at N = 433
    (``docs/benchmarks.md``).
    """
    u1 = _U(j1)
    u2 = _U(j2)
    u3 = _U(j3)
    v1 = E1 = v2 = E2 = v3 = E3 = 0.0
    if st.uniform[j1] != 0 and st.uniform[j2] != 0 and st.uniform[j3] != 0:
        # equal capacitances: C is that of position 0 (no gathers)
        h1 = 0.5 * C[u1, 0]
        h2 = 0.5 * C[u2, 0]
        h3 = 0.5 * C[u3, 0]
        for t in range(l1):
            v1, E1 = _fresh_sums_uniform(x, u1, a1 + t, h1, v1, E1)
            v2, E2 = _fresh_sums_uniform(x, u2, a2 + t, h2, v2, E2)
            v3, E3 = _fresh_sums_uniform(x, u3, a3 + t, h3, v3, E3)
        for t in range(l1, l2):
            v2, E2 = _fresh_sums_uniform(x, u2, a2 + t, h2, v2, E2)
            v3, E3 = _fresh_sums_uniform(x, u3, a3 + t, h3, v3, E3)
        for t in range(l2, l3):
            v3, E3 = _fresh_sums_uniform(x, u3, a3 + t, h3, v3, E3)
        S1 = Ss[u1, _U(l1)]
        S2 = Ss[u2, _U(l2)]
        S3 = Ss[u3, _U(l3)]
    else:
        S1 = S2 = S3 = 0.0
        for t in range(l1):
            S1, v1, E1 = _fresh_sums(x, od, S, C, u1, a1 + t, S1, v1, E1)
            S2, v2, E2 = _fresh_sums(x, od, S, C, u2, a2 + t, S2, v2, E2)
            S3, v3, E3 = _fresh_sums(x, od, S, C, u3, a3 + t, S3, v3, E3)
        for t in range(l1, l2):
            S2, v2, E2 = _fresh_sums(x, od, S, C, u2, a2 + t, S2, v2, E2)
            S3, v3, E3 = _fresh_sums(x, od, S, C, u3, a3 + t, S3, v3, E3)
        for t in range(l2, l3):
            S3, v3, E3 = _fresh_sums(x, od, S, C, u3, a3 + t, S3, v3, E3)
    if l1 > 0:
        _fresh_done(st, j1, a1, a1 + l1, S1, v1, E1)
    if l2 > 0:
        _fresh_done(st, j2, a2, a2 + l2, S2, v2, E2)
    _fresh_done(st, j3, a3, a3 + l3, S3, v3, E3)


@njit(cache=True, inline="always", _nrt=False)
def _fresh_done(st, j, a, b, dS, dv, dE):
    """The bookkeeping of :func:`_set_inserted` after a fresh insertion of a..b-1 into arm j."""
    _record_edge(st, j, a)
    _record_edge(st, j, b)
    _enter_sums(st, j, dv, dS, dE, dv, dE)
    st.lo[j] = a
    st.hi[j] = b
    st.u_arm[j] = st.w_ins[j] + st.Q[j] * st.S[j]


@njit(cache=True, inline="always", _nrt=False)
def _record_edge(st, j, e):
    """Record an edge of the inserted run: it splits the positions' insertion histories."""
    nb = st.n_brk[j]
    if nb < 0 or e <= 0 or e >= st.N:
        return
    if nb == MAX_BREAKS:
        st.n_brk[j] = -1
    else:
        st.brk[j, nb] = e
        st.n_brk[j] = nb + 1


@njit(cache=True, inline="always", _nrt=False)
def _set_inserted(st, x, od, S, C, Ss, j, a, b):
    """Make positions a..b-1 the inserted run of arm j: O(positions that change)."""
    lo = st.lo[j]
    hi = st.hi[j]
    if a == lo and b == hi:
        return
    _record_edge(st, j, a)
    _record_edge(st, j, b)
    # leaving: [lo, hi) minus [a, b); entering: [a, b) minus [lo, hi)
    e = min(hi, a)
    if lo < e:
        _leave(st, x, od, S, C, j, lo, e)
    s = max(lo, b)
    if s < hi:
        _leave(st, x, od, S, C, j, s, hi)
    e = min(b, lo)
    if a < e:
        _enter(st, x, od, S, C, Ss, j, a, e)
    s = max(a, hi)
    if s < b:
        _enter(st, x, od, S, C, Ss, j, s, b)
    st.lo[j] = a
    st.hi[j] = b
    if a == b:  # nothing inserted: no round-off residue in the inserted sums
        st.w_ins[j] = 0.0
        st.S[j] = 0.0
        st.Ew_ins[j] = 0.0


@njit(cache=True, _nrt=False)
def _rebase_fast(st, sm, j):
    r"""Write the inserted voltages of arm j back (Q = 0), O(inserted).

    The sums follow from their formulas: the inserted positions now store
    :math:`v = w + Q S`, so :math:`\sum w \to \sum w + Q \sum S` and
    :math:`\sum C w^2/2 \to E_{ins}`; the bypassed sums do not change.
    """
    ju = _U(j)
    x, od, S = sm.x, sm.order, sm.S
    Q = st.Q[j]
    if Q != 0.0:
        if st.uniform[j] != 0:  # every S[j, i] is S[j, 0]: no gather, and the loop vectorises
            dq = Q * S[ju, 0]
            for p in range(st.lo[j], st.hi[j]):
                x[ju, _U(p)] += dq
        else:
            for p in range(st.lo[j], st.hi[j]):
                pu = _U(p)
                x[ju, pu] += Q * S[ju, _U(od[ju, pu])]
    w = st.w_ins[j]
    el = st.S[j]
    st.Ew_ins[j] = st.Ew_ins[j] + Q * w + 0.5 * Q * Q * el
    st.w_ins[j] = w + Q * el
    st.Q[j] = 0.0
    st.v_sum[j] = st.v_byp[j] + st.w_ins[j]


@njit(cache=True, _nrt=False)
def _runs_at_edges(st, sm, j):
    """Ascending runs of arm j (into ``sm.runs``) when they can only start at recorded edges.

    Equal capacitances, sorted at the last balancing instant: between two edges of the
    inserted run the positions shared one insertion history and are still ascending, so a
    run starts only at an edge e with x[e] < x[e - 1]: O(edges) instead of a pass.
    """
    ju = _U(j)
    x = sm.x
    b = st.brk
    nb = st.n_brk[j]
    for k in range(1, nb):  # insertion sort of the few edges
        e = b[j, k]
        m = k - 1
        while m >= 0 and b[j, m] > e:
            b[j, m + 1] = b[j, m]
            m -= 1
        b[j, m + 1] = e
    runs = sm.runs
    runs[0] = 0
    nr = 0
    last = 0
    for k in range(nb):
        e = b[j, k]
        if e != last and x[ju, _U(e)] < x[ju, _U(e - 1)]:
            nr += 1
            runs[_U(nr)] = e
        last = e
    nr += 1
    runs[_U(nr)] = x.shape[1]
    return nr


@njit(cache=True, _nrt=False)
def _find_runs(sm, j):
    """Ascending runs of arm j (into ``sm.runs``) by one pass; returns their number."""
    ju = _U(j)
    x = sm.x
    runs = sm.runs
    n = x.shape[1]
    runs[0] = 0
    nr = 0
    for a in range(1, n):
        if x[ju, _U(a)] < x[ju, _U(a - 1)]:
            nr += 1
            runs[_U(nr)] = a
    nr += 1
    runs[_U(nr)] = n
    return nr


@njit(cache=True, _nrt=False)
def _rebase_exact(st, sm, j):
    """Write the inserted voltages of arm j back (Q = 0) and re-sum the arm exactly.

    One pass over the positions; the inserted run is kept (at Q = 0 an inserted position
    stores its voltage). Also finds the ascending runs of the positions (``sm.runs``, the
    input of :func:`_merge_runs`) and returns their number.
    """
    ju = _U(j)
    x, od, S, C = sm.x, sm.order, sm.S, sm.C
    Q = st.Q[j]
    lo = st.lo[j]
    hi = st.hi[j]
    n = x.shape[1]
    runs = sm.runs
    runs[0] = 0
    nr = 0
    prev = -math.inf
    sv = 0.0
    se = 0.0
    for p in range(lo):
        pu = _U(p)
        v = x[ju, pu]
        if v < prev:
            nr += 1
            runs[_U(nr)] = p
        prev = v
        sv += v
        se += 0.5 * C[ju, _U(od[ju, pu])] * v * v
    sw = 0.0
    ss = 0.0
    sew = 0.0
    for p in range(lo, hi):
        pu = _U(p)
        i = _U(od[ju, pu])
        s = S[ju, i]
        v = x[ju, pu] + Q * s
        x[ju, pu] = v
        if v < prev:
            nr += 1
            runs[_U(nr)] = p
        prev = v
        sw += v
        ss += s
        sew += 0.5 * C[ju, i] * v * v
    for p in range(hi, n):
        pu = _U(p)
        v = x[ju, pu]
        if v < prev:
            nr += 1
            runs[_U(nr)] = p
        prev = v
        sv += v
        se += 0.5 * C[ju, _U(od[ju, pu])] * v * v
    nr += 1
    runs[_U(nr)] = n
    st.Q[j] = 0.0
    st.v_byp[j] = sv
    st.E_byp[j] = se
    st.w_ins[j] = sw
    st.S[j] = ss
    st.Ew_ins[j] = sew
    st.v_sum[j] = sv + sw
    return nr
