"""Conversion of the engine's record array into a result dataset, through the signal table.

Each field of :data:`mmcsim.sim.signals.RECORD_ROW` becomes one variable (the controller's
signals are the fields of its nested ``ctrl`` record), with the unit and description of its
declaration; the derived energies (:data:`mmcsim.sim.signals.DERIVED`) are added from the arm
energies:

- E_t = sum_k (E_u^k + E_l^k)
- leg energy E^k = E_u^k + E_l^k; horizontal E_{a->b} = E^a - E^b, E_{a->c} = E^a - E^c
- vertical E_{u->l}^k = E_u^k - E_l^k
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any

import numpy as np
import xarray as xr

from mmcsim.io.dataset import new_dataset
from mmcsim.plant.signals import SUBMODULE_SIGNALS
from mmcsim.records import Var
from mmcsim.sim.engine import RunOutput
from mmcsim.sim.signals import DERIVED, RECORD_ROW


def _var(v: Var, values: np.ndarray) -> tuple:
    return (tuple(v.dims or ()), values, v.unit, v.description)


def to_dataset(out: RunOutput, N: int, config: Mapping[str, Any] | None = None,
               attrs: Mapping[str, Any] | None = None,
               signals: Collection[str] | None = None) -> xr.Dataset:
    """Build the result dataset of a run.

    Parameters
    ----------
    out : RunOutput
        Raw engine output.
    N : int
        Submodules per arm (for the mean submodule voltage).
    config : mapping, optional
        The resolved configuration of the run (stored as ``config_json``); default: the
        engine's own record of parameters and settings (``out.attrs``).
    attrs : mapping, optional
        Further run attributes (e.g. ``scenario``, the fault window).
    signals : collection of str, optional
        Build only these variables (names of the signal table; a sweep that keeps only the
        metrics asks for :data:`mmcsim.results.needs.METRIC_SIGNALS`); default: all.

    Returns
    -------
    xarray.Dataset
        Dimensions ``time``, ``phase`` (a, b, c) and ``arm`` (ua ... lc), and ``submodule``
        for the per-submodule recording (:data:`mmcsim.plant.signals.SUBMODULE_SIGNALS`, when
        the run has one); attributes as in :data:`mmcsim.io.dataset.RUN_ATTRS`.
    """
    rec = out.rec
    t = np.array(rec["t"], dtype=np.float64)
    variables: dict[str, tuple] = {}

    def wanted(name):
        return signals is None or name in signals

    for v in RECORD_ROW:
        if v.name == "t":
            continue
        if v.record is not None:
            if out.has_controller_signals:
                sub = rec[v.name]
                for c in v.record:
                    if wanted(c.name):
                        variables[c.name] = _var(c, np.array(sub[c.name]))
            continue
        if wanted(v.name):
            variables[v.name] = _var(v, np.array(rec[v.name]))
    E = np.array(rec["E_arm"])
    leg = E[:, 0:3] + E[:, 3:6]
    derived = {
        "v_mean": lambda: np.array(rec["v_sum"]) / N,
        "E_t": lambda: E.sum(axis=1),
        "E_ab": lambda: leg[:, 0] - leg[:, 1],
        "E_ac": lambda: leg[:, 0] - leg[:, 2],
        "E_ul": lambda: E[:, 0:3] - E[:, 3:6],
    }
    for v in DERIVED:
        if wanted(v.name):
            variables[v.name] = _var(v, derived[v.name]())
    if out.submodules is not None:
        for v in SUBMODULE_SIGNALS:
            variables[v.name] = (("arm", "submodule"), np.array(out.submodules[v.name]),
                                 v.unit, v.description)
    ext = out.attrs.get("extremes", {})
    run_attrs = {
        "mmcsim_version": out.attrs.get("mmcsim_version", ""),
        "status": out.status_text,
        "tripped": int(out.status == 2),
        "stop_time_s": out.stop_time,
        "trip_cause": out.trip_cause,
        "wall_time_s": out.wall_time,
        # extremes accumulated at every controller sample (not limited by the recording rate)
        "v_sm_max_V": ext.get("v_sm_max_V", float("nan")),
        "v_sm_min_V": ext.get("v_sm_min_V", float("nan")),
        "i_arm_max_A": ext.get("i_arm_max_A", float("nan")),
        "bound_violation": out.attrs.get("bound_violation", ""),
        "last_state": [float(x) for x in out.last_state],
        **(attrs or {}),
    }
    if config is None:
        config = {"params": out.attrs.get("params", {}), "sim": out.attrs.get("sim_config", {}),
                  "op": out.attrs.get("operating_point", {})}
    return new_dataset(t, variables, run_attrs, config)
