"""The compiled loop of :data:`LANES` arm-averaged runs side by side (one plant step for all).

:func:`run_loop_batch` is :func:`mmcsim.sim.kernel.run_loop` for a batch of runs of the
arm-averaged model that share the plant step, the controller period, the recording step, the
grid frequency and the step they start from. The plant of every run (network RK4 step,
modulator, capacitor update, grid voltages, bound check) is kept in a structure of arrays, one
flat array ``X`` of rows of :data:`LANES` values (row ``r`` of lane ``k`` at
``X[r * LANES + k]``), and each of its operations runs over the lanes in one loop that LLVM turns
into vector instructions (8 doubles per AVX-512 register; the row offsets are multiples of the
compile-time constant :data:`LANES`, so the compiler can prove that rows do not overlap). The
controller, the measurement and the recorded rows run lane by lane with the scalar kernels of
the single loop, on the lane's own plant record, which is brought up to date from ``X`` before
each of them.

Every operation of a lane is the operation of its single run, in the same order, on the same
values (no reassociation, no contraction into fused multiply-adds), so each run gives the
same bits as :func:`~mmcsim.sim.kernel.run_loop` (``tests/test_batch.py``). A run that trips,
fails or leaves its bounds stops where its single run stops: its state is written back to its
plant record, its last row recorded, and its lane computes zeros from then on.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mmcsim._jitcache import invalidate_stale
from mmcsim.faults.schedule import grid_segment_to_cache
from mmcsim.sim.kernel import (
    BOUND_VIOLATED,
    COMPLETED,
    _record,
    _sample_and_control,
    end_chunk,
    step_rotation,
)

#: Runs per batch: the lanes of the structure of arrays (a compile-time constant; 8 doubles
#: are one AVX-512 register or two AVX2 registers).
LANES = 8

_U = np.uint64
_SQRT2 = math.sqrt(2.0)

# rows of X (each LANES values)
R_I = 0        # arm currents (6)
R_U = 6        # inserted arm voltages (6)
R_S = 12       # arm elastances m^2 / C_arm (6)
R_V = 18       # capacitor sums (6)
R_M = 24       # insertion indices (6)
R_REF = 30     # held arm voltage references (6)
R_ZI = 36      # RK4 stage currents (6)
R_ZU = 42      # RK4 stage arm voltages (6)
R_KI = 48      # RK4 stage derivatives of the currents (4 x 6)
R_KU = 72      # RK4 stage derivatives of the arm voltages (4 x 6)
R_Q = 96       # charge of the step (6)
R_G0 = 102     # grid voltages at t (3)
R_G1 = 105     # at t + dt/2 (3)
R_G2 = 108     # at t + dt (3)
R_GP = 111     # phase phasors of the active grid segment: Re/Im of a, b, c (6)
R_R = 117      # arm resistances (6)
R_RS = 123     # phase reactor resistance
R_RDC = 124    # DC pole resistance
R_UDC = 125    # DC source voltage
R_CARM = 126   # arm-equivalent capacitance
R_IAB = 127    # current bound (i_abort)
R_VAB = 128    # capacitor-sum bound (v_abort)
R_OK = 129     # 1.0 while the lane's state is within its bounds
R_SEG = 130    # lanes 0 and 1: the time segment every live lane's cached grid segment holds
R_MINV = 131   # rows 0-5, columns 0-8 of the network inverse (54)
ROWS = R_MINV + 54


@njit(cache=True, inline="always", _nrt=False, error_model="numpy")
def _x(r, k):
    """Index of row ``r``, lane ``k`` in ``X`` (unsigned: no negative-index wraparound)."""
    return _U(r * LANES + k)


@njit(cache=True, _nrt=False)
def load_lane(X, k, plant, ls, i_abort, v_abort):
    """Copy a run's plant state, constants, bounds and grid segment into lane ``k``.

    Parameters
    ----------
    X : ndarray, shape (ROWS * LANES,)
        The lanes' state (written).
    k : int
        Lane.
    plant : Plant
        The run's plant (arm-averaged).
    ls : record
        The run's :data:`~mmcsim.sim.kernel.LOOP_STATE` (its cached grid segment and held
        references).
    i_abort, v_abort : float
        The run's solver guards (A, V).
    """
    st = plant.st[0]
    net = plant.net[0]
    for j in range(6):
        X[_x(R_I + j, k)] = st.i_arm[j]
        X[_x(R_U + j, k)] = st.u_arm[j]
        X[_x(R_S + j, k)] = st.S[j]
        X[_x(R_V + j, k)] = st.v_sum[j]
        X[_x(R_M + j, k)] = st.m[j]
        X[_x(R_Q + j, k)] = st.q[j]
        X[_x(R_R + j, k)] = net.R_arm[j]
        for c in range(9):
            X[_x(R_MINV + 9 * j + c, k)] = net.Minv[j, c]
    X[_x(R_RS, k)] = net.R_s
    X[_x(R_RDC, k)] = net.R_dc
    X[_x(R_UDC, k)] = net.U_dc
    X[_x(R_CARM, k)] = st.C_arm
    X[_x(R_IAB, k)] = i_abort
    X[_x(R_VAB, k)] = v_abort
    X[_x(R_OK, k)] = 1.0
    for p in range(6):
        X[_x(R_GP + p, k)] = ls.ug_cache[2 + p]
    for j in range(6):  # the references held since the last sample (a start between samples)
        X[_x(R_REF + j, k)] = ls.held.u_ref[j]


@njit(cache=True, inline="always", _nrt=False, error_model="numpy")
def _to_plant(X, k, st):
    """Bring lane ``k``'s plant record up to date from ``X`` (the state its kernels read)."""
    for j in range(6):
        st.i_arm[j] = X[_x(R_I + j, k)]
        st.u_arm[j] = X[_x(R_U + j, k)]
        st.S[j] = X[_x(R_S + j, k)]
        st.v_sum[j] = X[_x(R_V + j, k)]
        st.m[j] = X[_x(R_M + j, k)]
        st.q[j] = X[_x(R_Q + j, k)]


@njit(cache=True, inline="always", _nrt=False, error_model="numpy")
def _retire(X, k):
    """Zero lane ``k``'s state and sources: a stopped lane computes exact zeros."""
    for r in range(R_I, R_GP + 6):
        X[_x(r, k)] = 0.0
    X[_x(R_UDC, k)] = 0.0
    X[_x(R_CARM, k)] = 1.0


@njit(cache=True, _nrt=False)
def _refresh(X, scheds, lss, t, live):
    """Refresh the cached grid segment of every live lane that does not hold ``t``.

    The cache is ``ls.ug_cache`` of :func:`mmcsim.faults.schedule.grid_voltage_abc_cached`
    (the same values); row ``R_SEG`` gets the time segment all the lanes' segments hold.
    """
    lo = -math.inf
    hi = math.inf
    for k in range(LANES):
        if (live >> k) & 1 == 0:
            continue
        cache = lss[k].ug_cache
        if not (cache[0] <= t < cache[1]):
            grid_segment_to_cache(scheds[k], t, cache)
            for q in range(6):
                X[_x(R_GP + q, k)] = cache[2 + q]
        lo = max(lo, cache[0])
        hi = min(hi, cache[1])
    X[_x(R_SEG, 0)] = lo
    X[_x(R_SEG, 1)] = hi


@njit(cache=True, inline="always", _nrt=False, error_model="numpy")
def _grid(X, row, scheds, lss, t, c, s, live):
    """Grid voltages of every lane at ``t`` into rows ``row .. row+2``.

    The lanes' cached segments are refreshed (:func:`_refresh`) only when ``t`` leaves the
    segment they all hold; the voltages are evaluated for all lanes at once, with the formula
    of :func:`mmcsim.refcalc.sequences.phasor_to_inst_rot`.
    """
    if not (X[_x(R_SEG, 0)] <= t < X[_x(R_SEG, 1)]):
        _refresh(X, scheds, lss, t, live)
    for p in range(3):
        for k in range(LANES):
            X[_x(row + p, k)] = _SQRT2 * (X[_x(R_GP + 2 * p, k)] * c
                                         - X[_x(R_GP + 2 * p + 1, k)] * s)


@njit(cache=True, _nrt=False, error_model="numpy")
def _insert(X):
    """The modulator of every lane (:func:`mmcsim.plant.arms.arms_insert`, averaged)."""
    for k in range(LANES):
        for j in range(6):
            vs = X[_x(R_V + j, k)]
            # arms_insert's values: m = u_ref / v_sum clipped to [0, 1] (numba's max and min
            # keep -0.0 and NaN as the branches do), 0 without a positive v_sum; as selects,
            # which vectorise (the lane loop outside: LLVM vectorises that nesting)
            m = min(max(X[_x(R_REF + j, k)] / vs, 0.0), 1.0)
            m = m if vs > 0.0 else 0.0
            X[_x(R_M + j, k)] = m
            X[_x(R_U + j, k)] = m * vs
            X[_x(R_S + j, k)] = m * m / X[_x(R_CARM, k)]


@njit(cache=True, inline="always", _nrt=False, error_model="numpy")
def _derivs(X, zi, zu, g, stage):
    """One RK4 stage of every lane (:func:`mmcsim.plant.circuit._derivs`, same operations)."""
    for k in range(LANES):
        i0 = X[_x(zi, k)]
        i1 = X[_x(zi + 1, k)]
        i2 = X[_x(zi + 2, k)]
        i3 = X[_x(zi + 3, k)]
        i4 = X[_x(zi + 4, k)]
        i5 = X[_x(zi + 5, k)]
        ip = i0 + i1 + i2
        im = i3 + i4 + i5
        hu = 0.5 * X[_x(R_UDC, k)]
        rdc = X[_x(R_RDC, k)]
        rs = X[_x(R_RS, k)]
        b0 = hu - X[_x(zu, k)] - X[_x(R_R, k)] * i0 - rdc * ip
        b1 = hu - X[_x(zu + 1, k)] - X[_x(R_R + 1, k)] * i1 - rdc * ip
        b2 = hu - X[_x(zu + 2, k)] - X[_x(R_R + 2, k)] * i2 - rdc * ip
        b3 = hu - X[_x(zu + 3, k)] - X[_x(R_R + 3, k)] * i3 - rdc * im
        b4 = hu - X[_x(zu + 4, k)] - X[_x(R_R + 4, k)] * i4 - rdc * im
        b5 = hu - X[_x(zu + 5, k)] - X[_x(R_R + 5, k)] * i5 - rdc * im
        b6 = -rs * (i0 - i3) - X[_x(g, k)]
        b7 = -rs * (i1 - i4) - X[_x(g + 1, k)]
        b8 = -rs * (i2 - i5) - X[_x(g + 2, k)]
        for j in range(6):
            m = R_MINV + 9 * j
            X[_x(R_KI + 6 * stage + j, k)] = (
                ((((((((0.0 + X[_x(m, k)] * b0) + X[_x(m + 1, k)] * b1)
                       + X[_x(m + 2, k)] * b2) + X[_x(m + 3, k)] * b3)
                     + X[_x(m + 4, k)] * b4) + X[_x(m + 5, k)] * b5)
                   + X[_x(m + 6, k)] * b6) + X[_x(m + 7, k)] * b7)
                 + X[_x(m + 8, k)] * b8)
            X[_x(R_KU + 6 * stage + j, k)] = X[_x(R_S + j, k)] * X[_x(zi + j, k)]


@njit(cache=True, inline="always", _nrt=False, error_model="numpy")
def _stage_point(X, stage, h):
    """RK4 stage point of every lane: z = x + h k_stage."""
    for k in range(LANES):
        for j in range(6):
            X[_x(R_ZI + j, k)] = X[_x(R_I + j, k)] + h * X[_x(R_KI + 6 * stage + j, k)]
            X[_x(R_ZU + j, k)] = X[_x(R_U + j, k)] + h * X[_x(R_KU + 6 * stage + j, k)]


@njit(cache=True, _nrt=False, error_model="numpy")
def _plant_step(X, dt):
    """:func:`mmcsim.plant.model.plant_step` of every lane (averaged arms).

    The RK4 step, the capacitors and the bound check (row ``R_OK``: 1.0 within the bounds).
    """
    _derivs(X, R_I, R_U, R_G0, 0)
    _stage_point(X, 0, 0.5 * dt)
    _derivs(X, R_ZI, R_ZU, R_G1, 1)
    _stage_point(X, 1, 0.5 * dt)
    _derivs(X, R_ZI, R_ZU, R_G1, 2)
    _stage_point(X, 2, dt)
    _derivs(X, R_ZI, R_ZU, R_G2, 3)
    for k in range(LANES):
        for j in range(6):
            k0 = X[_x(R_KI + j, k)]
            k1 = X[_x(R_KI + 6 + j, k)]
            k2 = X[_x(R_KI + 12 + j, k)]
            k3 = X[_x(R_KI + 18 + j, k)]
            i = X[_x(R_I + j, k)]
            q = dt * (i + dt * (k0 + k1 + k2) / 6.0)
            X[_x(R_Q + j, k)] = q
            i = i + dt * (k0 + 2.0 * k1 + 2.0 * k2 + k3) / 6.0
            X[_x(R_I + j, k)] = i
            v = X[_x(R_V + j, k)] + X[_x(R_M + j, k)] * q / X[_x(R_CARM, k)]
            X[_x(R_V + j, k)] = v
            # plant_step's bound check without branches (its comparisons, negated: the same
            # answer for every value, NaN included); x - x == 0 exactly when x is finite
            vab = X[_x(R_VAB, k)]
            ok = ((i - i == 0.0) & (v - v == 0.0) & (not abs(i) > X[_x(R_IAB, k)])
                  & (not v > vab) & (not v < -1e-3 * vab))
            X[_x(R_OK, k)] = min(X[_x(R_OK, k)], 1.0 if ok else 0.0)


@njit(cache=True, _nrt=False, error_model="numpy")
def _integrate(X, scheds, lss, t, dt, c1, s1, c2, s2, live):
    """The grid at t + dt/2 and t + dt and the plant step of every lane."""
    _grid(X, R_G1, scheds, lss, t + 0.5 * dt, c1, s1, live)
    _grid(X, R_G2, scheds, lss, t + dt, c2, s2, live)
    _plant_step(X, dt)


@njit(cache=True, _nrt=False)
def _sample_lane(X, k, ls, plant, ctrl, t, delay):
    """Lane ``k``'s controller sample, and its held references into ``X``.

    :func:`mmcsim.sim.kernel._sample_and_control` on the lane's plant record.

    Compiled apart with the single loop's error model: a division by zero raises, as it does
    there (the vector code of the batch uses numpy's, which differs only where a divisor is 0).
    """
    _to_plant(X, k, plant.st[0])
    for p in range(3):
        ls.ug0[p] = X[_x(R_G0 + p, k)]
    _sample_and_control(ls, plant, ctrl, t, ls.ug0, delay)
    for j in range(6):
        X[_x(R_REF + j, k)] = ls.held.u_ref[j]


@njit(cache=True, _nrt=False)
def _finish(cfg, plant, sched, rec, ls, X, k, step, c2, s2):
    """Close lane ``k`` at ``step``.

    Its state goes into its plant record, its loop state is left as
    :func:`~mmcsim.sim.kernel.run_loop` leaves it, a run that ends records its last row, and
    the lane computes zeros from then on (:func:`_retire`).
    """
    _to_plant(X, k, plant.st[0])
    end_chunk(cfg, plant, sched, rec, ls, step, c2, s2)
    _retire(X, k)


@njit(cache=True, _nrt=False, error_model="numpy")
def run_loop_batch(cfg, plants, ctrls, scheds, recs, lss, X, n_lanes, stop):
    """Run plant steps ``lss[0].step`` to ``stop - 1`` of every lane (module docstring).

    One pass per plant step, the steps of :func:`mmcsim.sim.kernel.run_loop` in its order:
    the grid at t (all lanes); sample and control (lane by lane); modulate (all lanes);
    record, and close the lanes whose controller stopped (lane by lane); the grid at
    t + dt/2 and t + dt and the plant step (all lanes); close the lanes outside their bounds.

    Parameters
    ----------
    cfg : record
        :data:`~mmcsim.sim.kernel.LOOP_CONFIG` of the lanes (equal but for ``i_abort`` and
        ``v_abort``, which are rows of ``X``).
    plants, ctrls, scheds, recs : tuple of LANES
        Each lane's plant, controller, grid schedule and record array (lanes from
        ``n_lanes`` on are padding and never run).
    lss : ndarray of LOOP_STATE, shape (LANES,)
        Each lane's loop state, all at the same step and not stopped.
    X : ndarray, shape (ROWS * LANES,)
        The lanes' plant state and constants (:func:`load_lane`); on return every lane's
        state is in its plant record.
    n_lanes : int
        Lanes in use (1 to LANES).
    stop : int
        Step at which the batch ends (``cfg.n_steps`` for the whole runs).
    """
    dt = cfg.dt
    ch = math.cos(0.5 * cfg.omega * dt)
    sh = math.sin(0.5 * cfg.omega * dt)
    step = lss[0].step
    ctrl_every = cfg.ctrl_every
    rec_every = cfg.rec_every
    n_ctrl = step % ctrl_every
    n_rec_ph = step % rec_every
    c2 = lss[0].rot[0]
    s2 = lss[0].rot[1]
    live = (1 << n_lanes) - 1  # bit k: lane k runs
    for k in range(n_lanes, LANES):
        _retire(X, k)
    X[_x(R_SEG, 0)] = math.inf  # empty: the first grid evaluation checks every lane
    X[_x(R_SEG, 1)] = -math.inf
    while step < stop and live != 0:
        t = cfg.t0 + step * dt
        c0, s0, c1, s1, c2, s2 = step_rotation(n_ctrl == 0, cfg.omega * t, c2, s2, ch, sh)
        _grid(X, R_G0, scheds, lss, t, c0, s0, live)
        sampled = n_ctrl == 0
        # 1. sample, control, hold (lane by lane, the scalar kernels)
        if sampled:
            for k in range(n_lanes):
                if (live >> k) & 1 == 1:
                    _sample_lane(X, k, lss[k], plants[k], ctrls[k], t, cfg.delay)
        # 3. modulate (all lanes; the averaged arms have no balancing instant)
        _insert(X)
        # 4. record; a lane whose controller stopped ends here (the single loop's break)
        recording = n_rec_ph == 0
        if recording or sampled:
            for k in range(n_lanes):
                if (live >> k) & 1 == 0:
                    continue
                ls = lss[k]
                if recording:
                    rec = recs[k]
                    if ls.ir < rec.shape[0]:
                        plant = plants[k]
                        _to_plant(X, k, plant.st[0])
                        for p in range(3):
                            ls.ug0[p] = X[_x(R_G0 + p, k)]
                        _record(rec[ls.ir], ls, plant, t, ls.ug0, sampled)
                        ls.ir += 1
                if ls.code != COMPLETED:
                    _finish(cfg, plants[k], scheds[k], recs[k], ls, X, k, step, c2, s2)
                    live &= ~(1 << k)
            if live == 0:
                break
        # 5. integrate (all lanes)
        _integrate(X, scheds, lss, t, dt, c1, s1, c2, s2, live)
        step += 1
        n_ctrl += 1
        if n_ctrl == ctrl_every:
            n_ctrl = 0
        n_rec_ph += 1
        if n_rec_ph == rec_every:
            n_rec_ph = 0
        for k in range(n_lanes):
            if (live >> k) & 1 == 1 and X[_x(R_OK, k)] == 0.0:
                ls = lss[k]
                ls.code = BOUND_VIOLATED  # the state that broke is the one at t + dt
                _finish(cfg, plants[k], scheds[k], recs[k], ls, X, k, step, c2, s2)
                live &= ~(1 << k)
    for k in range(n_lanes):
        if (live >> k) & 1 == 1:
            _finish(cfg, plants[k], scheds[k], recs[k], lss[k], X, k, step, c2, s2)


# the loop inlines functions of other modules, whose edits numba's per-file cache key misses
invalidate_stale(run_loop_batch)
