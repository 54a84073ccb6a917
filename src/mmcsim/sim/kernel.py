"""The compiled fixed-step loop: sample, control, hold, modulate, record, integrate.

One pass of :func:`run_loop` per plant step ``dt`` reads like the block diagram of a sampled
converter control:

1. **sample and control** (every ``T_s``): the plant is measured
   (:func:`mmcsim.plant.model.plant_measure`), the controller computes its output
   (:func:`mmcsim.control.interface.control_step`), and the output is **held** (zero-order
   hold, optionally after a one-sample computation **delay**);
2. **balance** (every balancing period): the per-submodule arms re-sort their capacitors;
3. **modulate**: the held arm voltage references become the insertion held over the step
   (:func:`mmcsim.plant.model.plant_insert`);
4. **record** (every ``rec_dt``, and once more at the stop): the plant's state at the start of
   the step and the held controller output are written into one row of the record array
   (:data:`mmcsim.sim.signals.RECORD_ROW`); ``v_max``/``v_min`` hold the extremes of every
   controller sample since the previous row; a run that asks for it also records every
   submodule's insertion and voltage (:func:`mmcsim.plant.model.plant_record`);
5. **integrate**: the network advances one step with the insertion held and the charge of the
   step goes to the capacitors (:func:`mmcsim.plant.model.plant_step`, ``docs/theory.md``,
   "Integration"); a state outside the numerical bounds stops the run.

The loop's configuration and its carried state (ZOH, delay buffer, counters, extremes) are
records (:data:`LOOP_CONFIG`, :data:`LOOP_STATE`), so a run can be continued in chunks (for a
progress bar) with bit-identical results.
"""

from __future__ import annotations

import math

from numba import njit

from mmcsim._jitcache import invalidate_stale
from mmcsim.control.interface import control_step
from mmcsim.control.signals import CONTROL_OUTPUT
from mmcsim.faults.schedule import GRID_CACHE_SIZE, grid_voltage_abc_cached, grid_voltage_abc_rot
from mmcsim.plant.model import (
    plant_balance,
    plant_insert,
    plant_measure,
    plant_neutral,
    plant_record,
    plant_step,
)
from mmcsim.plant.signals import MEASUREMENTS
from mmcsim.records import Record, Var, copy_record

#: Engine status codes (``LOOP_STATE.code``).
COMPLETED = 0
TRIPPED = 2
BOUND_VIOLATED = 3
METHOD_FAILED = 4
STATUS = {COMPLETED: "completed", TRIPPED: "tripped",
          BOUND_VIOLATED: "numerical or physical bound violated",
          METHOD_FAILED: "reference method returned a non-finite output"}

LOOP_CONFIG = Record("loop configuration", [
    Var("n_steps", "", "plant steps of the whole run", dtype="i8"),
    Var("dt", "s", "plant step"),
    Var("t0", "s", "time of step 0"),
    Var("ctrl_every", "", "plant steps per controller sample", dtype="i8"),
    Var("bal_every", "", "plant steps per balancing instant", dtype="i8"),
    Var("rec_every", "", "plant steps per recorded row", dtype="i8"),
    Var("delay", "", "computation delay in controller samples (0 or 1)", dtype="i8"),
    Var("omega", "rad/s", "grid angular frequency (rotation of the grid phasors)"),
    Var("i_abort", "A", "arm current beyond which the run stops (solver guard)"),
    Var("v_abort", "V", "capacitor sum beyond which the run stops (solver guard)"),
], doc="constants of one run of the compiled loop")

LOOP_STATE = Record("loop state", [
    Var("step", "", "next plant step to run", dtype="i8"),
    Var("ir", "", "next record row to write", dtype="i8"),
    Var("code", "", "status: 0 completed/running, 2 tripped, 3 bound violated, 4 reference "
        "method failed", dtype="i8"),
    Var("cause", "", "trip cause code of the controller", dtype="i8"),
    Var("started", "", "1 once the controller has run (the ZOH holds a value)", dtype="i8"),
    Var("t_stop", "s", "time at which the run stopped"),
    Var("v_sm_max", "V", "highest submodule voltage seen at a controller sample"),
    Var("v_sm_min", "V", "lowest submodule voltage seen at a controller sample"),
    Var("i_arm_max", "A", "largest |arm current| seen at a controller sample"),
    Var("v_max_hold", "V", "highest submodule voltage of each arm since the last record row",
        (6,)),
    Var("v_min_hold", "V", "lowest submodule voltage of each arm since the last record row",
        (6,)),
    Var("held", record=CONTROL_OUTPUT),
    Var("pending", record=CONTROL_OUTPUT),
    Var("out", record=CONTROL_OUTPUT),
    Var("meas", record=MEASUREMENTS),
    Var("ug0", "V", "scratch: grid voltages at t", (3,)),
    Var("ug1", "V", "scratch: grid voltages at t + dt/2", (3,)),
    Var("ug2", "V", "scratch: grid voltages at t + dt", (3,)),
    Var("rot", "", "cos and sin of omega t at the next step, rotated from the last "
        "controller sample's exact values (continues a chunk between samples)", (2,)),
    Var("ug_cache", "", "the active grid segment's phase phasors and time span "
        "(faults.schedule.grid_voltage_abc_cached; zeros: empty)", (GRID_CACHE_SIZE,)),
], doc="state the compiled loop carries from one step (and chunk) to the next")


@njit(cache=True, inline="always", _nrt=False)
def _sample_and_control(ls, plant, ctrl, t, ug, delay):
    meas = ls.meas
    plant_measure(plant, t, ug, meas)
    for j in range(6):
        if meas.v_max[j] > ls.v_sm_max:
            ls.v_sm_max = meas.v_max[j]
        if meas.v_min[j] < ls.v_sm_min:
            ls.v_sm_min = meas.v_min[j]
        if abs(meas.i_arm[j]) > ls.i_arm_max:
            ls.i_arm_max = abs(meas.i_arm[j])
        if meas.v_max[j] > ls.v_max_hold[j]:
            ls.v_max_hold[j] = meas.v_max[j]
        if meas.v_min[j] < ls.v_min_hold[j]:
            ls.v_min_hold[j] = meas.v_min[j]
    control_step(ctrl, meas, t, ls.out)
    # zero-order hold, optionally after a one-sample computation delay
    if ls.started == 0 or delay == 0:
        copy_record(ls.held, ls.out)
        copy_record(ls.pending, ls.out)
        ls.started = 1
    else:
        copy_record(ls.held, ls.pending)
        copy_record(ls.pending, ls.out)
    if ls.out.error > 0.5:
        ls.code = METHOD_FAILED
    elif ls.out.trip > 0.5:
        ls.code = TRIPPED
        ls.cause = int(ls.out.cause)


@njit(cache=True, inline="always", _nrt=False)
def step_rotation(exact, wt, c, s, ch, sh):
    """e^{j omega t} at t, t + dt/2 and t + dt of a step, as (cos, sin) pairs.

    At t: exact (``cos(wt)``, ``sin(wt)``) when ``exact`` (a controller sample), else the
    rotation ``(c, s)`` carried from the last step; then rotated by omega dt/2 twice
    (``ch``, ``sh`` = cos and sin of omega dt/2).

    Parameters
    ----------
    exact : bool
        Compute the rotation at t exactly.
    wt : float
        omega t in rad.
    c, s : float
        The rotation carried to t.
    ch, sh : float
        cos and sin of omega dt / 2.

    Returns
    -------
    tuple of 6 float
        ``c0, s0`` at t, ``c1, s1`` at t + dt/2, ``c2, s2`` at t + dt.
    """
    if exact:
        c0 = math.cos(wt)
        s0 = math.sin(wt)
    else:
        c0 = c
        s0 = s
    c1 = c0 * ch - s0 * sh  # e^{j omega (t + dt/2)}
    s1 = s0 * ch + c0 * sh
    c2 = c1 * ch - s1 * sh  # e^{j omega (t + dt)}
    s2 = s1 * ch + c1 * sh
    return c0, s0, c1, s1, c2, s2


@njit(cache=True, _nrt=False)
def _record(row, ls, plant, t, ug, measured):
    # v_max, v_min: the extremes since the previous row (held from every controller sample),
    # so that the record shows the extremes the metrics report whatever rec_dt is
    st = plant.st[0]
    meas = ls.meas
    v_n = plant_neutral(plant, ug)
    if not measured:
        plant_measure(plant, t, ug, meas)
    row.t = t
    for k in range(3):
        row.u_g[k] = ug[k]
        row.i_s[k] = st.i_arm[k] - st.i_arm[3 + k]
    for j in range(6):
        row.i_arm[j] = st.i_arm[j]
        row.u_arm[j] = st.u_arm[j]
        row.v_sum[j] = meas.v_sum[j]
        row.v_max[j] = max(meas.v_max[j], ls.v_max_hold[j])
        row.v_min[j] = min(meas.v_min[j], ls.v_min_hold[j])
        ls.v_max_hold[j] = -math.inf
        ls.v_min_hold[j] = math.inf
        row.E_arm[j] = meas.E_arm[j]
        row.u_ref[j] = ls.held.u_ref[j]
    row.v_n = v_n
    row.i_dc = meas.i_dc
    copy_record(row.ctrl, ls.held.sig)
    plant_record(plant, ls.ir)


@njit(cache=True, _nrt=False)
def run_loop(cfg, plant, ctrl, sched, rec, ls, stop):
    """Run plant steps ``ls.step`` to ``stop - 1`` (see the module docstring for one step).

    Parameters
    ----------
    cfg : record
        :data:`LOOP_CONFIG`.
    plant : Plant
        :class:`mmcsim.plant.model.Plant`, advanced in place.
    ctrl : Controller
        :class:`mmcsim.control.interface.Controller`, advanced in place.
    sched : ndarray, shape (n, 7)
        Grid voltage schedule (:mod:`mmcsim.faults.schedule`).
    rec : ndarray
        Record array of dtype :data:`mmcsim.sim.signals.RECORD_ROW`; rows ``ls.ir ..`` are
        written.
    ls : record
        :data:`LOOP_STATE`, carried between chunks; on return ``ls.step`` is the first step
        not run, ``ls.code`` the status and ``ls.t_stop`` the time reached (after a bound
        violation: the end of the step whose state broke). When the run ends, a last row
        is recorded at ``ls.t_stop`` unless the last row is already there.
    stop : int
        Step at which this chunk ends (``cfg.n_steps`` for the whole run).
    """
    dt = cfg.dt
    ch = math.cos(0.5 * cfg.omega * dt)
    sh = math.sin(0.5 * cfg.omega * dt)
    n_rec = rec.shape[0]
    step = ls.step
    # phases of the three periodic events, counted down instead of three integer divisions
    # per step (step % every == 0 exactly when the counter is 0)
    ctrl_every = cfg.ctrl_every
    bal_every = cfg.bal_every
    rec_every = cfg.rec_every
    n_ctrl = step % ctrl_every
    n_bal = step % bal_every
    n_rec_ph = step % rec_every
    # e^{j omega t} at the next step: exact (cos, sin) at every controller sample, rotated by
    # omega dt/2 twice in between (a few ulp from the exact values, re-anchored every T_s)
    c2 = ls.rot[0]
    s2 = ls.rot[1]
    while step < stop:
        t = cfg.t0 + step * dt
        c0, s0, c1, s1, c2, s2 = step_rotation(n_ctrl == 0, cfg.omega * t, c2, s2, ch, sh)
        grid_voltage_abc_cached(sched, t, c0, s0, ls.ug_cache, ls.ug0)
        sampled = n_ctrl == 0
        # 1. sample, control, hold
        if sampled:
            _sample_and_control(ls, plant, ctrl, t, ls.ug0, cfg.delay)
        # 2. balance
        if n_bal == 0:
            plant_balance(plant)
        # 3. modulate
        plant_insert(plant, ls.held.u_ref)
        # 4. record
        if n_rec_ph == 0 and ls.ir < n_rec:
            _record(rec[ls.ir], ls, plant, t, ls.ug0, sampled)
            ls.ir += 1
        if ls.code != COMPLETED:
            break
        # 5. integrate
        grid_voltage_abc_cached(sched, t + 0.5 * dt, c1, s1, ls.ug_cache, ls.ug1)
        grid_voltage_abc_cached(sched, t + dt, c2, s2, ls.ug_cache, ls.ug2)
        ok = plant_step(plant, ls.ug0, ls.ug1, ls.ug2, dt, cfg.i_abort, cfg.v_abort)
        step += 1
        n_ctrl += 1
        if n_ctrl == ctrl_every:
            n_ctrl = 0
        n_bal += 1
        if n_bal == bal_every:
            n_bal = 0
        n_rec_ph += 1
        if n_rec_ph == rec_every:
            n_rec_ph = 0
        if not ok:
            ls.code = BOUND_VIOLATED  # the state that broke is the one at t + dt
            break
    end_chunk(cfg, plant, sched, rec, ls, step, c2, s2)


@njit(cache=True, _nrt=False)
def end_chunk(cfg, plant, sched, rec, ls, step, c2, s2):
    """Leave the loop state at ``step``; when the run ends, record its last row.

    ``ls.step``, the rotation ``(c2, s2)`` of the next step and ``ls.t_stop``; the last row is
    the state at the stop (trip, bound violation or t_end), unless the last row is already
    there. Called by :func:`run_loop` and by the batched loop for each of its runs
    (:mod:`mmcsim.sim.batch_kernel`).

    Parameters
    ----------
    cfg, plant, sched, rec, ls
        As for :func:`run_loop` (the plant's record up to date).
    step : int
        The first step not run.
    c2, s2 : float
        cos and sin of omega t at ``step``, as the loop rotated them.
    """
    ls.step = step
    ls.rot[0] = c2
    ls.rot[1] = s2
    ls.t_stop = cfg.t0 + step * cfg.dt
    if (ls.code != COMPLETED or step == cfg.n_steps) and ls.ir < rec.shape[0] and (
            ls.ir == 0 or rec[ls.ir - 1].t < ls.t_stop):
        c0 = math.cos(cfg.omega * ls.t_stop)
        s0 = math.sin(cfg.omega * ls.t_stop)
        grid_voltage_abc_rot(sched, ls.t_stop, c0, s0, ls.ug0)
        plant_insert(plant, ls.held.u_ref)
        _record(rec[ls.ir], ls, plant, ls.t_stop, ls.ug0, False)
        ls.ir += 1


# the loop inlines functions of other modules, whose edits numba's per-file cache key misses
invalidate_stale(run_loop)
