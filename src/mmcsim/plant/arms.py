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
:class:`Submodules`. The bookkeeping of the positions (the inserted run, its sums, the rebase)
is in :mod:`mmcsim.plant.arm_positions`, the sort of a balancing instant in
:mod:`mmcsim.plant.merge_sort`; this module holds the calls the plant makes.

Every kernel of the plant (this module, :mod:`~mmcsim.plant.arm_positions`,
:mod:`~mmcsim.plant.merge_sort`, :mod:`~mmcsim.plant.circuit`, :mod:`~mmcsim.plant.model`) is
compiled with ``_nrt=False``: numba's runtime otherwise keeps an atomic reference count of
every array a function receives or takes out of a tuple (about fourteen locked increments and
decrements per call of an arm function with the :class:`Submodules`), which cost more than the
arithmetic of a plant step (the per-submodule loop ran 1.5x, the arm-averaged one 1.3x faster
without them, ``docs/benchmarks.md``). The plant never allocates, returns or stores an array,
so it needs none of that; an allocation in these kernels is a compile error.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from mmcsim.plant.arm_positions import (
    _U,
    MAX_BREAKS,
    _find_runs,
    _fresh,
    _insert_fresh,
    _rebase_exact,
    _rebase_fast,
    _record_edge,
    _runs_at_edges,
    _set_inserted,
)
from mmcsim.plant.merge_sort import _merge_runs
from mmcsim.plant.merge_sort import natural_merge_sort as natural_merge_sort
from mmcsim.records import Var

AVERAGED = 0
SUBMODULE = 1
#: Arm model names, by code.
MODELS = ("averaged", "submodule")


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
    """Per-submodule arrays of the six arms (none for the arm-averaged plant: ``Plant.sm is None``).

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
    sm : Submodules or None
        Per-submodule arrays (None for the arm-averaged model).
    """
    if sm is None or st.model != SUBMODULE:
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
    sm : Submodules or None
        Per-submodule arrays (the positions that change are updated); None for the
        arm-averaged model.
    u_ref : ndarray, shape (6,)
        Arm voltage references in V (held controller output).
    i_arm : ndarray, shape (6,)
        Arm currents in A at the start of the step (choose charging or discharging).
    """
    if sm is None or st.model == AVERAGED:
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
    sm : Submodules or None
        Per-submodule arrays (not touched; None for the arm-averaged model).
    q : ndarray, shape (6,)
        Charge :math:`\int i\,dt` of each arm over the step in C.
    """
    if sm is None or st.model == AVERAGED:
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
    sm : Submodules or None
        Per-submodule arrays (None for the arm-averaged model).
    v_sum, v_max, v_min, E_arm : ndarray, shape (6,)
        Outputs in V, V, V and J.
    """
    N = st.N
    if sm is None or st.model == AVERAGED:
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
