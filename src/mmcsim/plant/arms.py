r"""The six arms: insertion (modulator), capacitor update, balancing and measurement.

Two arm models share one interface (``docs/theory.md``, "Integration"):

- **arm-averaged** (``model = 0``): one equivalent capacitor :math:`C_{arm} = C_{SM}/N` per arm,
  insertion index :math:`m = u^*/v_{C\Sigma}` clipped to [0, 1], inserted voltage
  :math:`m v_{C\Sigma}`, elastance :math:`m^2/C_{arm}`;
- **per-submodule** (``model = 1``): N capacitors per arm, nearest level control
  :math:`n = \mathrm{round}(u^*/\bar v_C)` clipped to 0..N, and the classic sorting balancer: a
  charging arm (:math:`i \ge 0`) inserts its n lowest-voltage submodules, a discharging one its
  n highest. The inserted voltage is :math:`\sum_{ins} v_i`, the elastance
  :math:`\sum_{ins} 1/C_i`.

Within a plant step the insertion is held, so an arm behaves as a capacitor of elastance S and
the network integrator (:func:`mmcsim.plant.circuit.network_step`) returns the charge
:math:`q = \int i\,dt` of the step; :func:`arms_charge` then applies it (:math:`m q/C_{arm}` to
the averaged arm, :math:`q/C_i` to each inserted submodule), which conserves charge exactly.

**The per-submodule arm without O(N) work per step.** All inserted submodules of an arm carry
the arm current, so between two changes of the insertion they all gain the same charge. Each
arm keeps an accumulator ``Q`` (the charge through the arm since its last *rebase*) and its
submodules in *positions*: the order of ascending voltage found at the last balancing
instant. The inserted submodules are always a run of positions ``lo .. hi-1`` (the first n
for a charging arm, the last n for a discharging one). A bypassed position stores its
voltage; an inserted one stores :math:`w_p = v_p - Q S_p` (:math:`S_p = 1/C_p`), so its voltage
is :math:`v_p = w_p + Q S_p`: the stamp is taken when it enters, the voltage is written back
when it leaves. Per arm the sums over the inserted run (:math:`\sum w`, :math:`\sum S`,
:math:`\sum C w^2/2`) and over the bypassed positions (:math:`\sum v`, :math:`\sum C v^2/2`)
are kept, so that

- the inserted voltage :math:`\sum w + Q \sum S`, the elastance :math:`\sum S`, the capacitor
  sum and the arm energy
  :math:`E = E_{byp} + \sum C w^2/2 + Q \sum w + Q^2 \sum S / 2` are O(1) per step;
- a change of the insertion (NLC level, or the current's sign) costs O(changed positions);
- a balancing instant (once per balancing period, T_s by default) writes the inserted
  voltages back (``Q`` is folded in and reset: the rebase, O(n)), re-sorts by a stable
  natural merge sort (the old order is a few ascending runs: every run of positions that
  shared an insertion history gained the same voltage; with equal capacitances the runs can
  only start at the recorded edges of the inserted run) and inserts the new run, O(N) in all;
  every :data:`RESUM_EVERY`-th instant also re-sums the arm exactly;
- a controller sample finds the highest and lowest voltage at the ends of the pieces between
  the recorded edges (equal capacitances, sorted at the last balancing instant: each piece
  shared one insertion history and is still ascending), O(edges), or by one scan, O(N).

Every submodule's charge and voltage are those of the straightforward per-step update
(:math:`v_i \mathrel{+}= q/C_i` for every inserted submodule, every step): the same charge
enters each inserted capacitor, and :math:`\Delta v_i = \Delta Q / C_i` with its own
capacitance, so capacitance tolerances stay exact; only the rounding differs (one product
per insertion span instead of one per step). The on-state resistance is in the arm
resistance (:meth:`mmcsim.plant.params.MMCParams.arm_RL`), not here. ``tests/test_arms.py``
checks the arm step by step against an independent straightforward implementation.

The per-arm state is one record (:data:`ARM_STATE`, part of
:data:`mmcsim.plant.model.PLANT_STATE`); the per-submodule arrays travel in
:class:`Submodules`.

Every kernel of the plant (this module, :mod:`~mmcsim.plant.circuit`,
:mod:`~mmcsim.plant.model`) is compiled with ``_nrt=False``: numba's runtime otherwise keeps
an atomic reference count of every array a function receives or takes out of a tuple (about
fourteen locked increments and decrements per call of an arm function with the
:class:`Submodules`), which cost more than the arithmetic of a plant step (the per-submodule
loop ran 1.5x, the arm-averaged one 1.3x faster without them, ``docs/benchmarks.md``). The
plant never allocates, returns or stores an array, so it needs none of that; an allocation in
these kernels is a compile error.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mmcsim.records import Var

AVERAGED = 0
SUBMODULE = 1
#: Arm model names, by code.
MODELS = ("averaged", "submodule")

#: Capacity of the list of insertion edges kept between two balancing instants (about two per
#: step; beyond it the extremes come from a scan).
MAX_BREAKS = 32

#: Every this many balancing instants the arms are re-summed exactly (one pass over all
#: positions); in between the sums are carried by exact updates of their formulas, whose
#: round-off (~1e-16 of the arm sum per update) cannot accumulate beyond that many updates.
RESUM_EVERY = 64

#: Per-arm state of the arm models (fields of the plant state record).
ARM_STATE = (
    Var("model", "", "arm model: 0 arm-averaged, 1 per-submodule", dtype="i8"),
    Var("N", "", "submodules per arm", dtype="i8"),
    Var("C_arm", "F", "arm-equivalent capacitance C_SM/N (arm-averaged model)"),
    Var("sorting", "", "capacitor-voltage sorting on (1) or off (0)", dtype="i8"),
    Var("v_sum", "V", "capacitor voltage sum of each arm", (6,)),
    Var("m", "1", "insertion index held over the step (arm-averaged model)", (6,)),
    Var("n_ins", "", "inserted submodules held over the step (per-submodule)", (6,), dtype="i8"),
    Var("charging", "", "1 if the arm current was >= 0 at insertion: the lowest-voltage "
        "submodules are inserted (per-submodule)", (6,), dtype="i8"),
    Var("u_arm", "V", "inserted arm voltage at the start of the step", (6,)),
    Var("S", "1/F", "arm elastance over the step: m^2/C_arm, or the sum of 1/C_i inserted",
        (6,)),
    # per-submodule bookkeeping (module docstring)
    Var("lo", "", "first inserted position (positions: ascending voltage at the last "
        "balancing)", (6,), dtype="i8"),
    Var("hi", "", "one past the last inserted position", (6,), dtype="i8"),
    Var("Q", "C", "charge through the arm since its last rebase: an inserted submodule's "
        "voltage is w + Q/C_i", (6,)),
    Var("w_ins", "V", "sum of w = v - Q/C_i over the inserted submodules", (6,)),
    Var("Ew_ins", "J", "sum of C_i w^2 / 2 over the inserted submodules", (6,)),
    Var("v_byp", "V", "sum of the bypassed submodules' voltages", (6,)),
    Var("E_byp", "J", "energy of the bypassed submodules", (6,)),
    Var("uniform", "", "1 if every submodule of the arm has the same capacitance", (6,),
        dtype="i8"),
    Var("n_bal", "", "balancing instants so far (every RESUM_EVERY-th re-sums the arms)",
        dtype="i8"),
    Var("n_brk", "", "edges of the inserted run recorded since the last balancing (-1: not "
        "sorted by voltage, or too many: the extremes need a scan)", (6,), dtype="i8"),
    Var("brk", "", "those edges (positions): between two of them the positions shared one "
        "insertion history", (6, MAX_BREAKS), dims=("arm", "edge"), dtype="i8"),
)


class Submodules(NamedTuple):
    """Per-submodule arrays of the six arms (shape (6, 1) placeholders for the averaged model).

    Attributes
    ----------
    x : ndarray, shape (6, N)
        Stored value of each *position* (ascending voltage at the last balancing): the
        capacitor voltage of a bypassed submodule, ``v - Q S`` of an inserted one (V).
    order : ndarray of int64, shape (6, N)
        Submodule index at each position.
    C : ndarray, shape (6, N)
        Capacitances in F, by submodule index (with the tolerance spread, if any).
    S : ndarray, shape (6, N)
        Elastances 1/C in 1/F, by submodule index.
    tx : ndarray, shape (N,)
        Scratch of the merge sort (values).
    ti : ndarray of int64, shape (N,)
        Scratch of the merge sort (indices).
    runs : ndarray of int64, shape (N + 2,)
        Scratch of the merge sort (run boundaries).
    S_sum : ndarray, shape (6, N + 1)
        ``S_sum[j, k]``: ``S[j, 0]`` added k times to 0.0, in order. For an arm of equal
        capacitances it is the elastance of k inserted submodules as the sum over them rounds
        it (positions that join an inserted run with no charge yet, Q = 0, as after a
        balancing instant, read it instead of summing: the same bits).
    """

    x: np.ndarray
    order: np.ndarray
    C: np.ndarray
    S: np.ndarray
    tx: np.ndarray
    ti: np.ndarray
    runs: np.ndarray
    S_sum: np.ndarray


def make_submodules(v: np.ndarray, C: np.ndarray) -> Submodules:
    """Bundle the per-submodule arrays (copies), the elastances and the sorting scratch.

    Every submodule starts bypassed, at position = its index. The per-arm sums that go with
    them are set by :func:`arms_reset`.

    Parameters
    ----------
    v : ndarray, shape (6, N)
        Initial capacitor voltages in V, by submodule index.
    C : ndarray, shape (6, N)
        Capacitances in F.

    Returns
    -------
    Submodules
    """
    x = np.array(v, dtype=np.float64, copy=True)
    C = np.array(C, dtype=np.float64, copy=True)
    n = x.shape[1]
    order = np.tile(np.arange(n, dtype=np.int64), (6, 1))
    S = 1.0 / C
    S_sum = np.zeros((6, n + 1))
    for k in range(n):  # serially, as a sum over the inserted submodules rounds it
        S_sum[:, k + 1] = S_sum[:, k] + S[:, 0]
    return Submodules(x, order, C, S, np.zeros(n), np.zeros(n, np.int64),
                      np.zeros(n + 2, np.int64), S_sum)


def submodule_voltages(st: np.void, sm: Submodules) -> np.ndarray:
    """Capacitor voltage of every submodule, by submodule index (Python side, a copy).

    Parameters
    ----------
    st : numpy.void
        Plant state record (``plant.st[0]``).
    sm : Submodules
        Per-submodule arrays.

    Returns
    -------
    ndarray, shape (6, N)
    """
    out = np.empty_like(sm.x)
    for j in range(6):
        val = sm.x[j].copy()
        lo, hi = int(st["lo"][j]), int(st["hi"][j])
        val[lo:hi] += st["Q"][j] * sm.S[j, sm.order[j, lo:hi]]
        out[j, sm.order[j]] = val
    return out


# ------------------------------------------------------------------------------------------
# per-submodule bookkeeping
# ------------------------------------------------------------------------------------------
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


@njit(cache=True, _nrt=False)
def arms_reset(st, sm):
    """Start the per-submodule bookkeeping from the stored voltages (nothing inserted).

    Parameters
    ----------
    st : record
        Plant state (fields of :data:`ARM_STATE`), modified in place.
    sm : Submodules
        Per-submodule arrays: ``x`` holds every position's voltage.
    """
    if st.model != SUBMODULE:
        return
    st.n_bal = 0
    for j in range(6):
        st.lo[j] = 0
        st.hi[j] = 0
        st.Q[j] = 0.0
        u = 1
        for i in range(1, st.N):
            if sm.C[j, i] != sm.C[j, 0]:
                u = 0
        st.uniform[j] = u
        st.n_brk[j] = -1  # the positions are not known to be sorted before a balancing
        _rebase_exact(st, sm, j)


# ------------------------------------------------------------------------------------------
# balancing
# ------------------------------------------------------------------------------------------
@njit(cache=True, inline="always", _nrt=False)
def _bisect(x, lo, hi, key, strict):
    """Smallest t in [lo, hi] with x[t] >= key (``strict``) or x[t] > key; x ascending.

    Every t < lo is below the key, and x[hi] is not (or hi is the end); x[hi] is not read.
    Each step is arithmetic on the comparison's 0 or 1, not a branch: the compiler makes it a
    conditional update, and the search mispredicts nothing but its loop exit.
    """
    n = hi - lo
    while n > 0:
        half = n >> 1
        xm = x[_U(lo + half)]
        c = int((xm < key) if strict else (xm <= key))
        lo += c * (half + 1)
        n = half - c * (2 * half + 1 - n)
    return lo


@njit(cache=True, inline="always", _nrt=False)
def _first_not_below(x, a, b, key, strict):
    """Smallest t in [a, b] with x[t] >= key (``strict``) or x[t] > key, x ascending on [a, b).

    An exponential search from a (probes a, a+1, a+3, a+7, ...: one mispredicted exit), then
    :func:`_bisect` of the bracket; b if every value is below.
    """
    lo = a  # every t < lo has x[t] below the key
    d = 1
    hi = b
    while True:
        p = lo + d - 1
        if p >= b:
            break
        xp = x[_U(p)]
        if (xp < key) if strict else (xp <= key):
            lo = p + 1
            d <<= 1
        else:
            hi = p
            break
    return _bisect(x, lo, hi, key, strict)


@njit(cache=True, inline="always", _nrt=False)
def _move(dx, dix, o, sx, six, s, n):
    """Copy n (value, index) pairs from (sx, six)[s:] to (dx, dix)[o:].

    In ascending order, so a move to the left within one array is safe.
    """
    for k in range(n):
        dx[_U(o + k)] = sx[_U(s + k)]
        dix[_U(o + k)] = six[_U(s + k)]


@njit(cache=True, _nrt=False)
def _merge(x, ix, lo, mid, hi, tx, ti):
    """Stable in-place merge of the ascending runs [lo, mid) and [mid, hi) of (x, ix).

    The head of the left run that is <= the right run's first value and the tail of the right
    run that is >= the left run's last value are already in place (binary searches); of the
    rest, the left run is copied to the scratch and merged back (ties: left first) by blocks:
    submodules that shared an insertion history have gained the same voltage, so the merged
    order alternates between the runs a few times only (about 6 times per arm at N = 433);
    each block's end is found by :func:`_first_not_below` and the block copied whole. (An
    element-wise merge compares and branches per element; an earlier block merge whose binary
    searches branched mispredicted twice as many branches and was slower,
    ``docs/benchmarks.md``.) The result is the element-wise stable merge's, which is unique.
    """
    # the trims search long ranges, where a branch's speculation beats the dependent chain of
    # conditional updates (measured): plain binary searches
    xm = x[_U(mid)]
    a = lo
    b = mid
    while a < b:  # first left value > x[mid]
        c = (a + b) >> 1
        if x[_U(c)] <= xm:
            a = c + 1
        else:
            b = c
    lo = a
    if lo == mid:
        return
    xl = x[_U(mid - 1)]
    a = mid
    b = hi
    while a < b:  # first right value >= x[mid - 1]
        c = (a + b) >> 1
        if x[_U(c)] < xl:
            a = c + 1
        else:
            b = c
    hi = a
    nl = mid - lo
    _move(tx, ti, 0, x, ix, lo, nl)
    i = 0
    r = mid
    o = lo  # o + (nl - i) == r throughout: the left values still to place fill the gap
    while True:
        # the right values below the next left value go first (ties: left first)
        # (each block is non-empty by the trims; max() keeps the loop finite should a NaN
        # make the comparisons inconsistent)
        e = max(_first_not_below(x, r, hi, tx[_U(i)], True), r + 1)
        _move(x, ix, o, x, ix, r, e - r)
        o += e - r
        r = e
        if r == hi:
            break
        # then the left values up to the next right value
        e = max(_first_not_below(tx, i, nl, x[_U(r)], False), i + 1)
        _move(x, ix, o, tx, ti, i, e - i)
        o += e - i
        i = e
        if i == nl:  # the rest of the right run is in place
            break
    _move(x, ix, o, tx, ti, i, nl - i)


@njit(cache=True, _nrt=False)
def _merge_runs(x, ix, tx, ti, runs, nr):
    """Merge the ``nr`` ascending runs ``runs[0] .. runs[nr]`` of (x, ix), pairwise, stably."""
    n = x.shape[0]
    while nr > 1:
        w = 0
        r = 0
        while r < nr:
            lo = runs[_U(r)]
            if r + 1 < nr:
                _merge(x, ix, lo, runs[_U(r + 1)], runs[_U(r + 2)], tx, ti)
                r += 2
            else:
                r += 1
            runs[w] = lo
            w += 1
        runs[w] = n
        nr = w


@njit(cache=True, _nrt=False)
def natural_merge_sort(x, ix, tx, ti, runs):
    """Stable sort of the positions (x, ix) by x, merging the ascending runs already present.

    Between two balancing instants every run of positions that shared an insertion history
    gained the same voltage (equal capacitances), so the previous order splits into a few
    ascending runs and the sort costs about N log2(runs) instead of N log2(N). A stable sort
    is unique: ties keep their previous order. (:func:`arms_balance` finds the runs in the
    pass of its rebase and calls :func:`_merge_runs` directly.)

    Parameters
    ----------
    x : ndarray, shape (N,)
        Sort keys (the voltages of one arm by position), permuted in place.
    ix : ndarray of int64, shape (N,)
        Submodule index of each position, permuted with ``x``.
    tx, ti : ndarray, shape (N,)
        Scratch.
    runs : ndarray of int64, shape (N + 2,)
        Scratch.
    """
    n = x.shape[0]
    nr = 0
    runs[0] = 0
    for a in range(1, n):
        if x[_U(a)] < x[_U(a - 1)]:
            nr += 1
            runs[_U(nr)] = a
    nr += 1
    runs[_U(nr)] = n
    _merge_runs(x, ix, tx, ti, runs, nr)


@njit(cache=True, _nrt=False)
def arms_balance(st, sm):
    """Balancing instant: rebase every arm and re-sort it by voltage.

    Does nothing for the arm-averaged model. The rebase writes the inserted voltages back,
    O(n); every :data:`RESUM_EVERY`-th instant it is one pass over the arm that also re-sums
    it exactly. The ascending runs for the merge sort are found at the recorded edges (equal
    capacitances, O(edges)) or by a pass. If the sort moves positions, the inserted run is
    emptied (the next :func:`arms_insert` inserts the new run, O(n)); an arm already in order
    keeps it. With sorting off the positions keep their order.

    Parameters
    ----------
    st : record
        Plant state (fields of :data:`ARM_STATE`), modified in place.
    sm : Submodules
        Per-submodule arrays.
    """
    if st.model != SUBMODULE:
        return
    exact = st.n_bal % RESUM_EVERY == 0
    st.n_bal += 1
    for j in range(6):
        if exact:
            nr = _rebase_exact(st, sm, j)
        else:
            _rebase_fast(st, sm, j)
            if st.sorting == 0:
                nr = 1
            elif st.uniform[j] != 0 and st.n_brk[j] >= 0:
                nr = _runs_at_edges(st, sm, j)
            else:
                nr = _find_runs(sm, j)
        if st.sorting == 0:
            st.n_brk[j] = -1
            continue
        if nr > 1:
            _merge_runs(sm.x[j], sm.order[j], sm.tx, sm.ti, sm.runs, nr)
            # the positions moved: nothing is inserted in the new order
            st.v_byp[j] += st.w_ins[j]
            st.E_byp[j] += st.Ew_ins[j]
            st.w_ins[j] = 0.0
            st.S[j] = 0.0
            st.Ew_ins[j] = 0.0
            st.lo[j] = 0
            st.hi[j] = 0
        st.n_brk[j] = 0
        _record_edge(st, j, st.lo[j])  # an arm in order keeps its inserted run
        _record_edge(st, j, st.hi[j])


# ------------------------------------------------------------------------------------------
# modulator
# ------------------------------------------------------------------------------------------
@njit(cache=True, _nrt=False)
def arms_insert(st, sm, u_ref, i_arm):
    """Insertion held over the next plant step, from the arm voltage references.

    Sets ``st.u_arm`` (inserted voltage) and ``st.S`` (elastance), and the model's held
    insertion (``st.m``, or ``st.n_ins``, ``st.charging`` and the inserted run of positions).

    Parameters
    ----------
    st : record
        Plant state (fields of :data:`ARM_STATE`), modified in place.
    sm : Submodules
        Per-submodule arrays (the positions that change are updated).
    u_ref : ndarray, shape (6,)
        Arm voltage references in V (held controller output).
    i_arm : ndarray, shape (6,)
        Arm currents in A at the start of the step (choose charging or discharging).
    """
    if st.model == AVERAGED:
        C_arm = st.C_arm
        for j in range(6):
            vs = st.v_sum[j]
            m = u_ref[j] / vs if vs > 0.0 else 0.0
            if m < 0.0:
                m = 0.0
            elif m > 1.0:
                m = 1.0
            st.m[j] = m
            st.u_arm[j] = m * vs
            st.S[j] = m * m / C_arm
        return
    N = st.N
    # once: each access of a member costs refcounts
    x, od, S, C, Ss = sm.x, sm.order, sm.S, sm.C, sm.S_sum
    fresh = 0  # bit j: arm j inserts from empty (after a balancing instant), see below
    for j in range(6):
        uref = u_ref[j]
        vbar = st.v_sum[j] / N
        n = int(math.floor(uref / vbar + 0.5)) if vbar > 0.0 else 0
        if n < 0:
            n = 0
        elif n > N:
            n = N
        st.n_ins[j] = n
        chg = i_arm[j] >= 0.0
        st.charging[j] = 1 if chg else 0
        a = 0 if chg else N - n
        if _fresh(st, j, a, a + n):
            fresh |= 1 << j
        else:
            _set_inserted(st, x, od, S, C, Ss, j, a, a + n)
            st.u_arm[j] = st.w_ins[j] + st.Q[j] * st.S[j]
    if fresh != 0:
        _insert_fresh_arms(st, x, od, S, C, Ss, fresh, N)


@njit(cache=True, inline="always", _nrt=False)
def _insert_fresh_arms(st, x, od, S, C, Ss, fresh, N):
    """Insert the fresh arms (bit j of ``fresh``: arm j) three at a time, by ascending length.

    Sorted by length, each group of :func:`_insert_fresh` has its arms' positions to
    interleave for as long as possible; the longest arms go together, and a group of fewer
    than three holds the shortest. The ranks are counted without branches (a search for the
    shortest arm mispredicted about a dozen branches per balancing instant).
    """
    perm = 0  # arm of rank r in bits 3r .. 3r+2
    nf = 0
    for j in range(6):
        if fresh & (1 << j):
            nj = st.n_ins[j]
            r = 0
            for k in range(6):  # fresh arms shorter than j, or as long and before it
                nk = st.n_ins[k]
                r += ((fresh >> k) & 1) & (int(nk < nj) | (int(nk == nj) & int(k < j)))
            perm |= j << (3 * r)
            nf += 1
    top = nf
    while top > 0:
        j3 = (perm >> (3 * (top - 1))) & 7
        j2 = (perm >> (3 * (top - 2))) & 7 if top >= 2 else j3
        j1 = (perm >> (3 * (top - 3))) & 7 if top >= 3 else j3
        l3 = st.n_ins[j3]
        l2 = st.n_ins[j2] if top >= 2 else 0
        l1 = st.n_ins[j1] if top >= 3 else 0
        _insert_fresh(st, x, od, S, C, Ss, j1, _start(st, j1, N), l1, j2, _start(st, j2, N),
                      l2, j3, _start(st, j3, N), l3)
        top -= 3


@njit(cache=True, inline="always", _nrt=False)
def _start(st, j, N):
    """First inserted position of arm j from its held insertion."""
    return 0 if st.charging[j] != 0 else N - st.n_ins[j]


# ------------------------------------------------------------------------------------------
# capacitors
# ------------------------------------------------------------------------------------------
@njit(cache=True, inline="always", _nrt=False)
def arms_charge(st, sm, q):
    r"""Apply the charge of the step to the inserted capacitors.

    Averaged: :math:`v_{C\Sigma} \mathrel{+}= m q / C_{arm}`. Per submodule: the charge goes to
    the arm's accumulator (every inserted capacitor gains q, i.e. :math:`q/C_i` in voltage),
    O(1).

    Parameters
    ----------
    st : record
        Plant state (fields of :data:`ARM_STATE`), modified in place.
    sm : Submodules
        Per-submodule arrays (not touched).
    q : ndarray, shape (6,)
        Charge :math:`\int i\,dt` of each arm over the step in C.
    """
    if st.model == AVERAGED:
        C_arm = st.C_arm
        for j in range(6):
            st.v_sum[j] += st.m[j] * q[j] / C_arm
        return
    for j in range(6):
        Q = st.Q[j] + q[j]
        st.Q[j] = Q
        st.v_sum[j] = st.v_byp[j] + (st.w_ins[j] + Q * st.S[j])


# ------------------------------------------------------------------------------------------
# measurement
# ------------------------------------------------------------------------------------------
@njit(cache=True, inline="always", _nrt=False)
def _value_at(x, od, S, j, Q, lo, hi, p):
    """Capacitor voltage at position p of arm j."""
    ju = _U(j)
    pu = _U(p)
    if lo <= p < hi:
        return x[ju, pu] + Q * S[ju, _U(od[ju, pu])]
    return x[ju, pu]


@njit(cache=True, _nrt=False)
def arms_measure(st, sm, v_sum, v_max, v_min, E_arm):
    """Capacitor-voltage sum, highest and lowest submodule voltage and energy of each arm.

    The arm-averaged model has equal submodules by construction: v_max = v_min = v_sum/N and
    E = C_arm v_sum^2 / 2. The per-submodule model takes the sum and the energy
    (E = sum C_i v_i^2 / 2) from its running sums, O(1), and the extremes from one scan of
    the arm, O(N) (the inserted voltages are w + Q/C_i).

    Parameters
    ----------
    st : record
        Plant state (fields of :data:`ARM_STATE`).
    sm : Submodules
        Per-submodule arrays.
    v_sum, v_max, v_min, E_arm : ndarray, shape (6,)
        Outputs in V, V, V and J.
    """
    N = st.N
    if st.model == AVERAGED:
        for j in range(6):
            vs = st.v_sum[j]
            v_sum[j] = vs
            v_max[j] = vs / N
            v_min[j] = vs / N
            E_arm[j] = 0.5 * st.C_arm * vs * vs
        return
    x, od, S = sm.x, sm.order, sm.S
    for j in range(6):
        Q = st.Q[j]
        w = st.w_ins[j]
        v_sum[j] = st.v_sum[j]
        E_arm[j] = st.E_byp[j] + (st.Ew_ins[j] + Q * w + 0.5 * Q * Q * st.S[j])
        lo = st.lo[j]
        hi = st.hi[j]
        nb = st.n_brk[j]
        if st.uniform[j] != 0 and nb >= 0:
            # sorted at the last balancing, equal capacitances: between two recorded edges
            # the positions shared one insertion history and gained the same voltage, so
            # each such piece is still ascending; its ends are the candidates
            vmx = _value_at(x, od, S, j, Q, lo, hi, N - 1)
            vmn = _value_at(x, od, S, j, Q, lo, hi, 0)
            for k in range(nb):
                e = st.brk[j, k]
                vmx = max(vmx, _value_at(x, od, S, j, Q, lo, hi, e - 1))
                vmn = min(vmn, _value_at(x, od, S, j, Q, lo, hi, e))
        else:
            vmx = -math.inf
            vmn = math.inf
            ju = _U(j)
            for p in range(lo):
                v = x[ju, _U(p)]
                vmx = max(vmx, v)
                vmn = min(vmn, v)
            for p in range(lo, hi):
                pu = _U(p)
                v = x[ju, pu] + Q * S[ju, _U(od[ju, pu])]
                vmx = max(vmx, v)
                vmn = min(vmn, v)
            for p in range(hi, N):
                v = x[ju, _U(p)]
                vmx = max(vmx, v)
                vmn = min(vmn, v)
        v_max[j] = vmx
        v_min[j] = vmn
