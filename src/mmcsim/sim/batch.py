"""Many runs in one compiled loop: the batched engine (Python front end).

:func:`run_batch` takes runs set up by :func:`mmcsim.sim.simulate.prepare_run` and runs those
that can share a loop :data:`~mmcsim.sim.batch_kernel.LANES` at a time in
:func:`mmcsim.sim.batch_kernel.run_loop_batch`: the arm-averaged model, without a progress
callback or a per-submodule recording, with equal engine settings (:class:`SimConfig`), grid
frequency and start step (:func:`batch_key`). The others run alone
(:func:`mmcsim.sim.engine.run_engine`). Every run's output is the same to the bit as its run
alone; only ``wall_time`` differs: a lane's share of its batch's loop time.
"""

from __future__ import annotations

import time
from dataclasses import astuple, replace

import numpy as np

from mmcsim.sim.batch_kernel import LANES, ROWS, load_lane, run_loop_batch
from mmcsim.sim.engine import RunOutput, loop_records, run_engine, run_output
from mmcsim.sim.kernel import LOOP_STATE


class BatchFailure(RuntimeError):
    """An error stopped a batch's loop (a run's controller raised): none of its runs is done.

    The runs of the batch are advanced part of the way; :func:`mmcsim.sim.simulate.simulate_batch`
    runs each of them again alone, where the error belongs to its own run.
    """


def batch_key(start) -> tuple | None:
    """What runs of one batch have in common, or None for a run that runs alone.

    Parameters
    ----------
    start : RunStart
        A run from :func:`mmcsim.sim.simulate.prepare_run` (no progress callback, no
        per-submodule recording: those run alone by construction of the callers).

    Returns
    -------
    tuple or None
        The shared engine settings (:func:`shared_settings`), the grid frequency and the
        start step; None unless the model is the arm-averaged one.
    """
    if start.sim.model != "averaged":
        return None
    step = 0 if start.state is None else int(start.state[0][0]["step"])
    return (shared_settings(start.sim), float(start.params.omega), step)


def shared_settings(sim) -> tuple:
    """The engine settings the lanes of a batch share.

    All of :class:`~mmcsim.sim.engine.SimConfig` but the solver guards ``i_abort`` and
    ``v_abort_factor``: each lane has its own bounds.

    Parameters
    ----------
    sim : SimConfig
        A run's engine settings.

    Returns
    -------
    tuple
    """
    return astuple(replace(sim, i_abort=None, v_abort_factor=3.0))


def run_batch(starts: list, raise_on_bound: bool | None = None) -> list:
    """Run prepared runs, those with one :func:`batch_key` side by side in one loop.

    Parameters
    ----------
    starts : list of RunStart
        Runs from :func:`mmcsim.sim.simulate.prepare_run` (advanced in place).
    raise_on_bound : bool, optional
        Override of each run's own ``raise_on_bound``.

    Returns
    -------
    list
        Per run, in order, its :class:`~mmcsim.sim.engine.RunOutput`, or the exception its
        output raised (:class:`~mmcsim.sim.engine.SimulationError`,
        :class:`~mmcsim.sim.engine.MethodFailure`), or :class:`BatchFailure` for every run
        of a batch whose loop raised.
    """
    outs: list = [None] * len(starts)
    groups: dict[tuple, list[int]] = {}
    for i, s in enumerate(starts):
        key = batch_key(s)
        if key is None:
            outs[i] = _alone(s, raise_on_bound)
        else:
            groups.setdefault(key, []).append(i)
    for idx in groups.values():
        for a in range(0, len(idx), LANES):
            chunk = idx[a:a + LANES]
            if len(chunk) == 1:  # alone, the single loop is the faster
                outs[chunk[0]] = _alone(starts[chunk[0]], raise_on_bound)
                continue
            try:
                lanes = _run_lanes([starts[i] for i in chunk], raise_on_bound)
            except Exception as exc:  # noqa: BLE001 - the batch's runs are not done
                lanes = [BatchFailure(f"the batch stopped: {type(exc).__name__}: {exc}")] \
                    * len(chunk)
            for i, out in zip(chunk, lanes, strict=True):
                outs[i] = out
    return outs


def _alone(s, raise_on_bound):
    try:
        return run_engine(s.params, s.sim, s.table, s.ctrl, op=s.op, plant=s.plant,
                          raise_on_bound=s.raise_on_bound if raise_on_bound is None
                          else raise_on_bound, state=s.state)
    except Exception as exc:  # noqa: BLE001 - returned per run, as the batch's are
        return exc


def _run_lanes(starts: list, raise_on_bound: bool | None) -> list:
    """Run up to LANES runs of one batch key in one loop."""
    n = len(starts)
    lcs, lss, recs, scheds = [], [], [], []
    for s in starts:
        lc, ls, rec = loop_records(s.params, s.sim)
        if s.state is not None:
            ls, rec = s.state
        lcs.append(lc)
        lss.append(ls)
        recs.append(rec)
        scheds.append(np.ascontiguousarray(s.table, dtype=np.float64))
    LS = LOOP_STATE.zeros(LANES)
    for k in range(n):
        LS[k] = lss[k][0]
    X = np.zeros(ROWS * LANES)
    for k, s in enumerate(starts):
        load_lane(X, k, s.plant, LS[k], float(lcs[k][0]["i_abort"]),
                  float(lcs[k][0]["v_abort"]))
    pad = LANES - n  # padding lanes: lane 0's objects, never run
    plants = tuple([s.plant for s in starts] + [starts[0].plant] * pad)
    ctrls = tuple([s.ctrl for s in starts] + [starts[0].ctrl] * pad)
    t0 = time.perf_counter()
    run_loop_batch(lcs[0][0], plants, ctrls, tuple(scheds + [scheds[0]] * pad),
                   tuple(recs + [recs[0]] * pad), LS, X, n, int(lcs[0][0]["n_steps"]))
    wall = (time.perf_counter() - t0) / n
    outs: list[RunOutput | Exception] = []
    for k, s in enumerate(starts):
        lss[k][0] = LS[k]
        rob = s.raise_on_bound if raise_on_bound is None else raise_on_bound
        try:
            outs.append(run_output(s.params, s.sim, s.op, s.plant, s.ctrl, lss[k][0],
                                   recs[k], wall, None, rob))
        except Exception as exc:  # noqa: BLE001 - returned per run
            outs.append(exc)
    return outs
