"""Runs that differ only after their first grid event share the simulation up to it.

Most runs of a sweep are the same converter, controller and settings under different faults:
every run of a survival map is the steady state of the same operating point until the fault
starts (0.5 s of a 1.5 s run). The loop is deterministic and carries all of its state in the
plant, controller and loop records (:mod:`mmcsim.sim.kernel`), so the steps before the first
change of the grid schedule give the same bits in every such run. A :class:`PrefixCache`
runs them once, keeps a copy of the whole state at the last controller sample at least one
controller period before the change (a :class:`Snapshot`), and starts each later run of the
group from a copy of it. The result of a run is the same to the bit as its run from step 0
(tested on mixed groups: a tripping run, a drifting run, different sags, both arm models);
only the loop's wall time (``wall_time_s``) counts the steps the run itself executed.

What must be equal for two runs to share a prefix is the key of :func:`prefix_key`: the
plant parameters, operating point, controller settings (and the method object they
name), engine settings, the grid schedule and FRT table up to the first change, and
the step where the prefix ends. A run with a per-submodule recording, a progress callback or
no grid event shares nothing and runs from step 0.
"""

from __future__ import annotations

import json
import math
import threading
from collections import OrderedDict
from dataclasses import asdict
from typing import Any, NamedTuple

import numpy as np

from mmcsim.control.interface import Controller
from mmcsim.plant.model import Plant


class Snapshot(NamedTuple):
    """The whole state of a run at a plant step (every array a private copy).

    Attributes
    ----------
    plant : Plant
        The plant (:class:`mmcsim.plant.model.Plant`) at the step.
    ctrl : Controller
        The controller (:class:`mmcsim.control.interface.Controller`) at the step.
    ls : ndarray
        One-element :data:`mmcsim.sim.kernel.LOOP_STATE` record (``ls["step"]`` is the step).
    rec : ndarray
        The record array of the run with its first ``ls["ir"]`` rows written.
    """

    plant: Plant
    ctrl: Controller
    ls: np.ndarray
    rec: np.ndarray


def _copied(x: Any) -> Any:
    """A deep copy of the arrays of nested named tuples (other fields shared)."""
    if isinstance(x, np.ndarray):
        return x.copy()
    if isinstance(x, tuple) and hasattr(x, "_fields"):
        return type(x)(*(_copied(f) for f in x))
    return x


def _nbytes(x: Any) -> int:
    """Bytes of the arrays of nested named tuples."""
    if isinstance(x, np.ndarray):
        return x.nbytes
    if isinstance(x, tuple):
        return sum(_nbytes(f) for f in x)
    return 0


def copy_snapshot(s: Snapshot, frt: np.ndarray | None = None) -> Snapshot:
    """A copy of a snapshot to run on, optionally with another FRT table.

    Parameters
    ----------
    s : Snapshot
        The stored snapshot (left unchanged).
    frt : ndarray, optional
        FRT current table of the run that continues (its rows before the prefix's end equal
        the snapshot's, which :func:`prefix_key` guarantees).

    Returns
    -------
    Snapshot
    """
    ctrl = _copied(s.ctrl)
    if frt is not None:
        ctrl = ctrl._replace(frt=frt)
    # the rows written so far; the rest zeros, as loop_records makes them (np.zeros is lazy)
    rec = np.zeros(s.rec.shape, s.rec.dtype)
    ir = int(s.ls[0]["ir"])
    rec[:ir] = s.rec[:ir]
    return Snapshot(_copied(s.plant), ctrl, s.ls.copy(), rec)


def prefix_steps(dt: float, T_s: float, table: np.ndarray) -> int:
    """The plant step where a shared prefix ends (0: nothing to share).

    The prefix ends on a controller sample at least one controller period before the first
    change of the grid schedule, so that every grid voltage, FRT set-point and cached grid
    segment of its steps is the schedule's first row (the loop evaluates the grid up to
    ``t + dt`` of a step; the margin keeps rounding of ``n * dt`` away from the change).

    Parameters
    ----------
    dt, T_s : float
        Plant step and controller period in s.
    table : ndarray, shape (n, 7)
        Grid voltage table (:meth:`mmcsim.faults.schedule.GridSchedule.voltage_table`).

    Returns
    -------
    int
        A multiple of the plant steps per controller period, or 0.
    """
    if table.shape[0] < 2 or not math.isfinite(table[1, 0]):
        return 0
    every = int(round(T_s / dt))
    periods = math.floor(table[1, 0] / (every * dt)) - 1
    return max(periods, 0) * every


def run_setup(params, op, control, sim) -> dict:
    """The settings of a run as plain data: what its result stores and its prefix key reads.

    Parameters
    ----------
    params, op, control, sim
        :class:`~mmcsim.plant.params.MMCParams`, :class:`~mmcsim.plant.params.OperatingPoint`,
        :class:`~mmcsim.control.controller.ControlConfig` and
        :class:`~mmcsim.sim.engine.SimConfig` of the run.

    Returns
    -------
    dict
        ``params``, ``op``, ``control``, ``sim``.
    """
    return {"params": params.to_dict(),
            "op": {"P": op.P, "Q": op.Q, "U_g": [complex(op.U_g).real, complex(op.U_g).imag]},
            "control": asdict(control),
            "sim": asdict(sim)}


def prefix_key(setup: dict, table: np.ndarray, frt: np.ndarray, n0: int) -> str | None:
    """The text that two runs sharing a prefix of ``n0`` steps have in common.

    Parameters
    ----------
    setup : dict
        :func:`run_setup` of the run.
    table, frt : ndarray
        Its grid voltage table and FRT current table.
    n0 : int
        :func:`prefix_steps` of the run.

    Returns
    -------
    str or None
        None when ``n0`` is 0 (the run shares nothing).
    """
    if n0 <= 0:
        return None
    from mmcsim.methods import resolve_method

    # the method object by identity: an import path can be registered again in a process
    # with another kernel (the cache holds the object, so its id is not reused meanwhile)
    method = id(resolve_method(setup["control"]["method"]))
    # row 0 and the first change time: the schedule every step of the prefix sees
    grid = [table[0].tolist(), float(table[1, 0]), frt[0].tolist(),
            float(frt[1, 0]) if frt.shape[0] > 1 else None]
    return json.dumps([setup, method, grid, n0], sort_keys=True, default=repr)


class PrefixCache:
    """Snapshots of shared prefixes, the most recently used first.

    Parameters
    ----------
    size : int
        Snapshots kept at most.
    max_bytes : int
        Memory the snapshots may hold together (the least recently used go first; one larger
        snapshot is kept alone). A snapshot holds the record rows of its prefix, 928 bytes
        each: 0.5 s is 0.46 MB at the maps' 1 ms recording step, 4.6 MB at 0.1 ms, 18.6 MB for
        the paper's 2 s pre-fault time at 0.1 ms; the per-submodule arrays add about 0.2 MB at
        N = 433. The default, 256 MB, is a sixteenth of the memory limit of one run
        (:data:`mmcsim.io.budget.LIMITS`), per worker process.

    Notes
    -----
    One cache may serve several threads (a Dask worker runs tasks in threads): lookups and
    stores hold a lock; the snapshots themselves are never written after they are stored.
    """

    def __init__(self, size: int = 16, max_bytes: int = 256 * 2**20) -> None:
        self.size = size
        self.max_bytes = max_bytes
        self._store: OrderedDict[str, tuple[Snapshot, Any, int]] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: str) -> Snapshot | None:
        """The stored snapshot of a key.

        Parameters
        ----------
        key : str
            :func:`prefix_key` of the run.

        Returns
        -------
        Snapshot or None
            None if there is none (the run computes its prefix).
        """
        with self._lock:
            entry = self._store.get(key)
            if entry is None:
                self.misses += 1
                return None
            self._store.move_to_end(key)
            self.hits += 1
            return entry[0]

    def put(self, key: str, s: Snapshot, method: Any = None) -> None:
        """Store a snapshot (a private copy), dropping the least recently used.

        Parameters
        ----------
        key : str
            :func:`prefix_key` of the run.
        s : Snapshot
            Its state at the end of the prefix.
        method : ReferenceMethod, optional
            The run's method, held with the snapshot (its identity is part of the key).
        """
        copy = copy_snapshot(s)
        entry = (copy, method, _nbytes(copy))
        with self._lock:
            self._store[key] = entry
            self._store.move_to_end(key)
            while len(self._store) > 1 and (len(self._store) > self.size or sum(
                    e[2] for e in self._store.values()) > self.max_bytes):
                self._store.popitem(last=False)

    def clear(self) -> None:
        """Drop every snapshot."""
        with self._lock:
            self._store.clear()

    def __len__(self) -> int:
        return len(self._store)


#: The cache of this process, used by the sweep and comparison workers
#: (:func:`mmcsim.sweep.runner.run_point`, ``mmcsim reproduce``).
PROCESS = PrefixCache()
