"""The result format: what a result dataset holds and the one place that reads its attributes.

A result is an :class:`xarray.Dataset` with the dimension ``time`` (s), ``phase`` (a, b, c)
and ``arm`` (ua ... lc). Every variable carries ``units`` and ``long_name`` attributes, stamped
from the signal table when the dataset is made (:func:`new_dataset`). The dataset attributes
are listed in :data:`RUN_ATTRS`; the resolved configuration that produced the run is one JSON
attribute, ``config_json``, read back only through :func:`config_of`.

:class:`mmcsim.results.Result` is the public face of this format; the plots, exports and
metrics read a dataset through the functions here, never by parsing attributes themselves.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import xarray as xr

from mmcsim.plant.params import MMCParams
from mmcsim.plant.signals import ARM_NAMES, PHASE_NAMES

#: The dataset attributes of a result: name -> meaning.
RUN_ATTRS: dict[str, str] = {
    "mmcsim_version": "package version that produced the run",
    "scenario": "scenario name ('' for a direct simulate() call)",
    "status": "'completed', 'tripped' or 'numerical or physical bound violated'",
    "tripped": "1 if the protection tripped the converter, else 0",
    "stop_time_s": "simulated time at which the run ended, s",
    "trip_cause": "the protection's trip cause ('' if none)",
    "wall_time_s": "wall-clock time of the compiled loop, s",
    "v_sm_max_V": "highest submodule voltage at any controller sample, V",
    "v_sm_min_V": "lowest submodule voltage at any controller sample, V",
    "i_arm_max_A": "largest |arm current| at any controller sample, A",
    "bound_violation": "message of a numerical/physical bound violation ('' if none)",
    "last_state": "[t, i_arm (6), v_sum (6)] at the stop",
    "fault_t_start_s": "fault inception, s (-1: no fault)",
    "fault_t_clear_s": "fault clearance, s (-1: no fault)",
    "config_json": "the resolved configuration (JSON): name, description, params, op, "
                   "control, sim, fault or grid",
}

#: Attribute holding the resolved configuration.
CONFIG_ATTR = "config_json"
#: Older attribute names of the configuration, read by :func:`config_of` only.
_LEGACY_CONFIG_ATTRS = ("resolved_config_json", "scenario_json")


def as_dataset(obj: Any) -> xr.Dataset:
    """The dataset of a result: ``obj`` itself, or ``obj.to_xarray()`` for a ``Result``.

    Duck-typed, so that the formats and plots accept both without importing the results
    package (which sits above them).

    Parameters
    ----------
    obj : xarray.Dataset or Result
        A result.

    Returns
    -------
    xarray.Dataset
    """
    ds = obj.to_xarray() if hasattr(obj, "to_xarray") else obj
    if not isinstance(ds, xr.Dataset):
        raise TypeError(f"expected a Result or an xarray.Dataset, got {type(obj).__name__}")
    return ds


def new_dataset(time: np.ndarray, variables: Mapping[str, tuple], attrs: Mapping[str, Any],
                config: Mapping[str, Any]) -> xr.Dataset:
    """Make a result dataset.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Sample times in s.
    variables : mapping
        ``name -> (dims, values, unit, long_name)``; dims after ``time`` are ``phase`` (3) or
        ``arm`` (6) or any other name.
    attrs : mapping
        Run attributes (keys of :data:`RUN_ATTRS` except ``config_json``).
    config : mapping
        The resolved configuration (stored as JSON in ``config_json``).

    Returns
    -------
    xarray.Dataset
    """
    data = {}
    for name, (dims, values, unit, long_name) in variables.items():
        data[name] = xr.Variable(("time", *dims), values,
                                 attrs={"units": unit, "long_name": long_name})
    ds = xr.Dataset(data, coords={"time": time, "phase": list(PHASE_NAMES),
                                  "arm": list(ARM_NAMES)})
    ds["time"].attrs["units"] = "s"
    ds.attrs.update(attrs)
    ds.attrs[CONFIG_ATTR] = json.dumps(dict(config), default=str)
    return ds


def _normalise_legacy(cfg: dict) -> dict:
    # results written before the one-attribute format stored the engine's configuration
    # with 'sim_config' and 'operating_point' keys
    if "sim_config" in cfg and "sim" not in cfg:
        cfg["sim"] = cfg.pop("sim_config")
    if "operating_point" in cfg and "op" not in cfg:
        cfg["op"] = cfg.pop("operating_point")
    return cfg


def config_of(ds: xr.Dataset) -> dict:
    """The resolved configuration of a result ({} if it carries none).

    Parameters
    ----------
    ds : xarray.Dataset
        A result dataset.

    Returns
    -------
    dict
        Keys ``name``, ``description``, ``params``, ``op``, ``control``, ``sim`` and ``fault``
        (scenario runs) or ``grid`` (direct :func:`mmcsim.simulate` calls).
    """
    for key in _LEGACY_CONFIG_ATTRS + (CONFIG_ATTR,):
        # a legacy scenario configuration is complete; prefer it over a legacy engine one
        src = ds.attrs.get(key)
        if src:
            try:
                cfg = json.loads(src)
            except (TypeError, ValueError):
                continue
            if isinstance(cfg, dict):
                return _normalise_legacy(cfg)
    return {}


def check_time(t: np.ndarray, source: str) -> None:
    """Refuse a time axis that does not run forwards: every sample finite, strictly increasing.

    Exports and figures assume it (a COMTRADE sample rate, a resampling, a time axis): a
    result whose time runs backwards or repeats is a damaged or foreign file, not a result.

    Parameters
    ----------
    t : ndarray
        The sample times, s.
    source : str
        The file (or ``"the result"``), for the message.

    Raises
    ------
    ValueError
        Naming the first sample that breaks the rule.
    """
    t = np.asarray(t)
    if t.ndim != 1 or t.dtype.kind not in "fiu":
        raise ValueError(f"{source}: its 'time' is not a list of numbers (shape {t.shape}, "
                         f"type {t.dtype}): not an mmcsim result")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ValueError(f"{source}: time sample {int(bad[0])} is {t[bad[0]]}: every sample "
                         "time must be a finite number (a damaged file)")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0])
        raise ValueError(f"{source}: time sample {i + 1} ({t[i + 1]:.9g} s) does not follow "
                         f"sample {i} ({t[i]:.9g} s): the times must increase strictly (a "
                         "damaged file)")


def check_result(ds: xr.Dataset, source: str) -> None:
    """Check the layout of a result read from a file, before anything uses it.

    The dimensions ``phase`` and ``arm`` have their 3 and 6 labels (:data:`PHASE_NAMES`,
    :data:`ARM_NAMES`), the time axis runs forwards (:func:`check_time`) and the
    configuration attribute, if there is one, is a JSON object.

    Parameters
    ----------
    ds : xarray.Dataset
        The dataset as read.
    source : str
        The file, for the messages.

    Raises
    ------
    ValueError
        One line naming the file and what is wrong.
    """
    for dim, labels in (("phase", PHASE_NAMES), ("arm", ARM_NAMES)):
        if dim in ds.dims:
            have = [str(x) for x in ds[dim].values] if dim in ds.coords else None
            if ds.sizes[dim] != len(labels) or (have is not None and have != list(labels)):
                raise ValueError(f"{source}: its dimension {dim!r} is {have or ds.sizes[dim]}, "
                                 f"a result's is {list(labels)}: not an mmcsim result")
    check_time(ds["time"].values, source)
    for key in (CONFIG_ATTR, *_LEGACY_CONFIG_ATTRS):
        src = ds.attrs.get(key)
        if src is None or src == "":
            continue
        try:
            cfg = json.loads(src)
        except (TypeError, ValueError, RecursionError) as exc:
            why = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)[:80]
            raise ValueError(f"{source}: its attribute {key!r} (the resolved configuration) "
                             f"is not valid JSON ({why}): a damaged file") from None
        if not isinstance(cfg, dict):
            raise ValueError(f"{source}: its attribute {key!r} (the resolved configuration) "
                             f"is a JSON {type(cfg).__name__}, not an object: a damaged "
                             "file") from None


def params_of(ds: xr.Dataset) -> MMCParams:
    """The plant parameters a result was computed with (the defaults if it carries none).

    Parameters
    ----------
    ds : xarray.Dataset
        A result dataset.

    Returns
    -------
    MMCParams
    """
    cfg = config_of(ds)
    return MMCParams.from_dict(cfg["params"]) if "params" in cfg else MMCParams()


def fault_window(ds: xr.Dataset) -> tuple[float, float] | None:
    """(t_start, t_clear) of the result's fault in s, or None without a fault.

    Parameters
    ----------
    ds : xarray.Dataset
        A result dataset.

    Returns
    -------
    tuple of float or None
    """
    t0 = float(ds.attrs.get("fault_t_start_s", -1.0))
    t1 = float(ds.attrs.get("fault_t_clear_s", -1.0))
    return (t0, t1) if t0 >= 0 and t1 > t0 else None


def set_config(ds: xr.Dataset, config: Mapping[str, Any]) -> None:
    """Replace the resolved configuration of a result (in place).

    Parameters
    ----------
    ds : xarray.Dataset
        A result dataset.
    config : mapping
        The configuration.
    """
    for key in _LEGACY_CONFIG_ATTRS:
        ds.attrs.pop(key, None)
    ds.attrs[CONFIG_ATTR] = json.dumps(dict(config), default=str)


def method_title(spec) -> str:
    """How a stored method spec reads in a title or legend: ``Method 4``, or the import path.

    Parameters
    ----------
    spec : int or str
        ``control.method`` of a configuration (:mod:`mmcsim.methods`).

    Returns
    -------
    str
    """
    text = str(spec)
    return f"Method {text}" if text.isdigit() else text
