"""High-level entry point: simulate the MMC with the paper's controller."""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import replace
from typing import Any, NamedTuple

import numpy as np

from mmcsim._text import shown
from mmcsim.control.controller import ControlConfig, frt_table_array
from mmcsim.control.interface import paper_controller
from mmcsim.faults.schedule import GridSchedule
from mmcsim.methods import ReferenceMethod, resolve_method
from mmcsim.plant.model import build_plant
from mmcsim.plant.params import MMCParams, OperatingPoint
from mmcsim.plant.steady import steady_state
from mmcsim.results import Result
from mmcsim.sim.dataset import to_dataset
from mmcsim.sim.engine import SimConfig, run_engine, run_prefix
from mmcsim.sim.prefix import (
    PrefixCache,
    copy_snapshot,
    prefix_key,
    prefix_steps,
    run_setup,
)
from mmcsim.sim.signals import check_signal_names


def simulate(
    params: MMCParams | None = None,
    op: OperatingPoint | None = None,
    control: ControlConfig | None = None,
    sim: SimConfig | None = None,
    grid: GridSchedule | None = None,
    attrs: Mapping[str, Any] | None = None,
    config: Mapping[str, Any] | None = None,
    raise_on_bound: bool = True,
    progress=None,
    record_submodules: bool = False,
    prefix: PrefixCache | None = None,
    signals: Collection[str] | None = None,
) -> Result:
    """Run one closed-loop simulation from the steady state of the operating point.

    Parameters
    ----------
    params : MMCParams, optional
        Plant parameters (default: the paper's Table II).
    op : OperatingPoint, optional
        Set-points (default: P = 0.95 pu, Q = 0.31 pu, inverter).
    control : ControlConfig, optional
        Controller settings (default: Method 4).
    sim : SimConfig, optional
        Engine settings (default: arm-averaged model, 0.2 s).
    grid : GridSchedule, optional
        Grid voltage and fault schedule (default: balanced 1 pu).
    attrs : mapping, optional
        Extra run attributes stored with the result (e.g. the scenario name, fault window).
    config : mapping, optional
        Entries of the resolved configuration that the call does not know (a scenario passes
        its name, description and fault); stored with the result.
    raise_on_bound : bool
        Raise :class:`mmcsim.sim.engine.SimulationError` on a numerical blow-up (otherwise the
        result records it in its status).
    progress : callable, optional
        ``progress(t_done, t_end)``, called about 50 times during the run.
    record_submodules : bool
        Also record every submodule's insertion and capacitor voltage (variables ``inserted``
        and ``v_sm``, dimensions time, arm, submodule; per-submodule model only,
        :func:`mmcsim.sim.engine.run_engine`).
    prefix : PrefixCache, optional
        Start from the stored state of an earlier run that is the same up to this run's first
        grid event, and store this run's state there for the next (:mod:`mmcsim.sim.prefix`;
        the result is the same to the bit).
    signals : collection of str, optional
        Keep only these signals in the result (names of ``mmcsim list signals``; a sweep that
        keeps only the metrics asks for :data:`mmcsim.results.needs.METRIC_SIGNALS`);
        default: all.

    Returns
    -------
    Result
        The recorded signals (:mod:`mmcsim.io.dataset` describes the format).
    """
    start = prepare_run(params, op, control, sim, grid, attrs, config, raise_on_bound,
                        progress, record_submodules, prefix, signals)
    out = run_engine(start.params, start.sim, start.table, start.ctrl, op=start.op,
                     plant=start.plant, raise_on_bound=raise_on_bound, progress=progress,
                     record_submodules=record_submodules, state=start.state)
    return finish_run(start, out)


class RunStart(NamedTuple):
    """A run set up to enter the loop (:func:`prepare_run`).

    Its settings, its start state and what its result needs (the arguments of
    :func:`simulate`, resolved).

    Attributes
    ----------
    params : MMCParams
        Plant parameters.
    op : OperatingPoint
        Set-points.
    sim : SimConfig
        Engine settings.
    table : ndarray
        Grid voltage table.
    ctrl, plant
        Controller and plant at the start (advanced by the run).
    state : tuple or None
        Loop state and record array of a shared prefix, or None (step 0).
    resolved : dict
        The resolved configuration the result stores.
    attrs : mapping or None
        Extra result attributes.
    signals : collection of str or None
        Signals the result keeps.
    raise_on_bound : bool
        Raise on a numerical blow-up.
    """

    params: MMCParams
    op: Any  # OperatingPoint (refcalc.compare has a class of that name too)
    sim: SimConfig
    table: np.ndarray
    ctrl: Any
    plant: Any
    state: tuple | None
    resolved: dict
    attrs: Mapping[str, Any] | None
    signals: Collection[str] | None
    raise_on_bound: bool


def prepare_run(params=None, op=None, control=None, sim=None, grid=None, attrs=None,
                config=None, raise_on_bound=True, progress=None, record_submodules=False,
                prefix=None, signals=None) -> RunStart:
    """Check the arguments of :func:`simulate` and build the run's start state.

    The start is step 0 (the steady state of the operating point), or the stored state at
    the end of the shared prefix when ``prefix`` holds it (the first run of a group runs the
    prefix and stores it).

    Parameters
    ----------
    params, op, control, sim, grid, attrs, config
        As for :func:`simulate`.
    raise_on_bound, progress, record_submodules, prefix, signals
        As for :func:`simulate`.

    Returns
    -------
    RunStart
    """
    params = params or MMCParams()
    op = op or OperatingPoint()
    control = control or ControlConfig()
    sim = sim or SimConfig(T_s=control.T_s)
    if abs(sim.T_s - control.T_s) > 1e-12:
        raise ValueError(
            f"parameter 'T_s' = {shown(sim.T_s)} of SimConfig differs from ControlConfig.T_s = "
            f"{shown(control.T_s)}: they must be equal"
        )
    if signals is not None:
        check_signal_names(signals, "parameter 'signals'")
    grid = grid or GridSchedule((), u_base_phase=params.U_base)
    table = grid.voltage_table()
    frt = frt_table_array(grid.frt_table())
    setup = run_setup(params, op, control, sim)
    key = None
    if prefix is not None and not record_submodules and progress is None:
        n0 = prefix_steps(sim.dt, sim.T_s, table)
        key = prefix_key(setup, table, frt, n0)
    snap = None
    if key is not None:
        stored = prefix.get(key)
        if stored is not None:
            snap = copy_snapshot(stored, frt)
        else:
            # the first run of its group runs its prefix and stores a copy (None: it stopped)
            snap = run_prefix(params, sim, table, *_start(params, op, control, sim, frt), n0)
            if snap is not None:
                prefix.put(key, snap, resolve_method(control.method))
    if snap is not None:
        ctrl, plant, state = snap.ctrl, snap.plant, (snap.ls, snap.rec)
    else:
        ctrl, plant = _start(params, op, control, sim, frt)
        state = None
    resolved = {**setup, "grid": repr(grid), **(config or {})}
    return RunStart(params, op, sim, table, ctrl, plant, state, resolved, attrs, signals,
                    raise_on_bound)


def finish_run(start: RunStart, out) -> Result:
    """The result of a run prepared by :func:`prepare_run` from its loop's output.

    Parameters
    ----------
    start : RunStart
        The run.
    out : RunOutput
        Its loop's output.

    Returns
    -------
    Result
    """
    return Result(to_dataset(out, start.params.N, start.resolved, start.attrs, start.signals))


def _start(params, op, control, sim, frt) -> tuple:
    """Controller and plant of a run at step 0 (the steady state of the operating point)."""
    ss = steady_state(params, op)
    return (paper_controller(params, op, control, ss, frt, sim.delay_samples),
            build_plant(params, sim.model, sim.sorting, ss=ss))


def check_method(method, params: MMCParams | None = None, op: OperatingPoint | None = None,
                 control: ControlConfig | None = None) -> ReferenceMethod:
    """Resolve, compile and probe a reference method before any run.

    The controller of the operating point's steady state is built with the method, which
    compiles the method (or loads it from the cache) and calls it twice at that point
    (:func:`mmcsim.control.interface.probe_method`).

    Parameters
    ----------
    method : int, str, ReferenceMethod or callable
        The method (:mod:`mmcsim.methods`).
    params : MMCParams, optional
        Plant parameters (default: Table II).
    op : OperatingPoint, optional
        Set-points (default: the rated point).
    control : ControlConfig, optional
        Controller settings (default: the defaults); its method is replaced by ``method``.

    Returns
    -------
    ReferenceMethod

    Raises
    ------
    ValueError
        The spec names no method, or the method cannot be used
        (:class:`mmcsim.methods.MethodError`).
    """
    params = params or MMCParams()
    op = op or OperatingPoint()
    control = replace(control or ControlConfig(), method=method)
    paper_controller(params, op, control, steady_state(params, op))
    return resolve_method(control.method)


def simulate_batch(calls: list[Mapping[str, Any]]) -> list:
    """Run several simulations, those that can share a compiled loop side by side.

    Each call is the keyword arguments of :func:`simulate`. Runs of the arm-averaged model with
    equal engine settings, grid frequency and start step run up to
    :data:`~mmcsim.sim.batch_kernel.LANES` at a time in one loop (:mod:`mmcsim.sim.batch`);
    every result is the same to the bit as its :func:`simulate` (its ``wall_time_s`` is its
    share of the batch's loop). The runs of a batch whose loop raised (an error in one run's
    controller) run again alone, so that each error stays with its own run.

    Parameters
    ----------
    calls : list of mapping
        Keyword arguments of :func:`simulate`, one mapping per run.

    Returns
    -------
    list
        Per call, in order, its :class:`~mmcsim.results.Result` or the exception the call
        raised (bad input, a numerical blow-up with ``raise_on_bound``, a method failure).
    """
    from mmcsim.sim.batch import BatchFailure, run_batch

    out: list = [None] * len(calls)
    starts, where = [], []
    for i, kw in enumerate(calls):
        if kw.get("progress") is not None or kw.get("record_submodules"):
            try:
                out[i] = simulate(**kw)
            except Exception as exc:  # noqa: BLE001 - returned per run
                out[i] = exc
            continue
        try:
            starts.append(prepare_run(**kw))
            where.append(i)
        except Exception as exc:  # noqa: BLE001 - returned per run
            out[i] = exc
    for i, s, o in zip(where, starts, run_batch(starts), strict=True):
        try:
            if isinstance(o, BatchFailure):  # its batch stopped: the run alone, from its start
                out[i] = simulate(**calls[i])
            else:
                out[i] = o if isinstance(o, Exception) else finish_run(s, o)
        except Exception as exc:  # noqa: BLE001 - returned per run
            out[i] = exc
    return out
