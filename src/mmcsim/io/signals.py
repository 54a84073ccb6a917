"""Signal catalogue and channel selection shared by the exports, plots and results object.

A *signal* is one variable of a result dataset (``i_s``, ``E_ul_f``, ``U0dc``); a *channel* is
one component of it (``i_s:a``, ``i_arm:ua``, ``i_dc``). Signal specifications accepted
everywhere (CLI ``--signals``, :func:`select_channels`):

- ``"i_s"``: every component of the signal (phases a, b, c or arms ua ... lc);
- ``"i_arm:ua"`` or ``"i_arm[ua]"``: one component;
- ``"i_s:a,b"``: a subset of components.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr

from mmcsim._text import shown, shown_names
from mmcsim.io._chunks import check_rate, n_resampled
from mmcsim.io.dataset import as_dataset

#: Signals exported when none are chosen (grid voltages and currents, arm currents, DC current).
DEFAULT_EXPORT_SIGNALS = ("u_g", "i_s", "i_arm", "i_dc")


@dataclass(frozen=True)
class Channel:
    """One exported channel: a component of a signal.

    Attributes
    ----------
    name : str
        Channel identifier, ``signal`` or ``signal_component`` (e.g. ``i_arm_ua``).
    signal : str
        Dataset variable.
    component : str
        Phase (``a``), arm (``ua``) or ``""`` for scalar signals.
    unit : str
        SI unit.
    description : str
        Human-readable description.
    values : ndarray
        Samples at the dataset's time points.
    """

    name: str
    signal: str
    component: str
    unit: str
    description: str
    values: np.ndarray


def signal_unit(ds: xr.Dataset, name: str) -> str:
    """SI unit of a signal: its ``units`` attribute (stamped from the signal table).

    Parameters
    ----------
    ds : xarray.Dataset
        A result dataset.
    name : str
        Variable name.

    Returns
    -------
    str
        The unit, "" if the variable carries none.
    """
    if name in ds and "units" in ds[name].attrs:
        return str(ds[name].attrs["units"])
    return ""


def signal_description(ds: xr.Dataset, name: str) -> str:
    """Human-readable description of a signal: its ``long_name`` attribute, else its name.

    Parameters
    ----------
    ds : xarray.Dataset
        A result dataset.
    name : str
        Variable name.

    Returns
    -------
    str
    """
    if name in ds and "long_name" in ds[name].attrs:
        return str(ds[name].attrs["long_name"])
    return name


def parse_signal_specs(specs: str | Iterable[str] | None) -> list[str]:
    """Split a comma/space separated spec string such as ``"u_g, i_arm:ua,lb"``.

    Components after a colon may themselves be comma separated (``i_s:a,b``).

    Parameters
    ----------
    specs : str, iterable of str or None
        Specifications (None: none).

    Returns
    -------
    list of str
    """
    if specs is None:
        return []
    if isinstance(specs, str):
        out: list[str] = []
        for tok in re.split(r"[\s,]+", specs.strip()):
            if not tok:
                continue
            if ":" not in tok and "[" not in tok and out and ":" in out[-1] and \
                    re.fullmatch(r"[a-z]{1,2}", tok):
                out[-1] += "," + tok  # "i_s:a,b" -> component list continues
            else:
                out.append(tok)
        return out
    return [s for spec in specs for s in parse_signal_specs(spec)]


def select_channels(ds: xr.Dataset, signals: str | Sequence[str] | None = None) -> list[Channel]:
    """Expand signal specifications into channels of a dataset.

    Parameters
    ----------
    ds : Result or xarray.Dataset
        A result (dims ``time`` and optionally ``phase``/``arm``).
    signals : str or sequence of str, optional
        Specifications (see the module docstring); default :data:`DEFAULT_EXPORT_SIGNALS`.

    Returns
    -------
    list of Channel

    Raises
    ------
    ValueError
        Unknown signal or component (the message lists what is available).
    """
    ds = as_dataset(ds)
    specs = parse_signal_specs(signals) if signals is not None else list(DEFAULT_EXPORT_SIGNALS)
    if not specs:
        raise ValueError("no signals chosen")
    chans: list[Channel] = []
    for spec in specs:
        m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*)(?:[:\[]([A-Za-z0-9_,]+)\]?)?", spec)
        if not m:
            raise ValueError(f"signal {shown(spec)} is not a valid specification: use 'name', "
                             "'name:component' or 'name[component]'")
        name, comps = m.group(1), m.group(2)
        if name not in ds.data_vars:
            avail = sorted(v for v in ds.data_vars if "time" in ds[v].dims)
            raise ValueError(f"signal {shown(name)} is not in the result: available are "
                             f"{shown_names(avail)}")
        da = ds[name]
        if "time" not in da.dims or da.ndim > 2:
            raise ValueError(f"signal {shown(name)} is not a time series of scalars or components")
        unit, descr = signal_unit(ds, name), signal_description(ds, name)
        if da.ndim == 1:
            if comps:
                raise ValueError(f"signal {shown(name)} has no components, got {shown(comps)}")
            chans.append(Channel(name, name, "", unit, descr, np.asarray(da.values, float)))
            continue
        dim = next(d for d in da.dims if d != "time")
        labels = [str(x) for x in (ds[dim].values if dim in ds.coords
                                   else range(da.sizes[dim]))]
        want = labels if not comps else comps.split(",")
        for c in want:
            if c not in labels:
                raise ValueError(f"component {shown(c)} of signal {shown(name)} is not allowed: "
                                 f"must be one of {labels}")
            vals = np.asarray(da.transpose("time", dim).values[:, labels.index(c)], float)
            chans.append(Channel(f"{name}_{c}", name, c, unit, descr, vals))
    return chans


def valid_length(ds: xr.Dataset, channels: Sequence[Channel]) -> int:
    """Count the leading time samples where every channel is finite.

    Parameters
    ----------
    ds : xarray.Dataset
        A result dataset.
    channels : sequence of Channel
        Channels of ``ds`` (:func:`select_channels`).

    Returns
    -------
    int
    """
    n = ds.sizes["time"]
    if not channels:
        return n
    ok = np.all(np.isfinite(np.vstack([c.values for c in channels])), axis=0)
    bad = np.nonzero(~ok)[0]
    return int(bad[0]) if bad.size else n


def resample(
    t: np.ndarray, values: np.ndarray, rate: float | None
) -> tuple[np.ndarray, np.ndarray]:
    """Resample channels to a uniform rate by linear interpolation.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times in s (uniform or not).
    values : ndarray, shape (n_channels, n)
        Samples.
    rate : float or None
        Target rate in Hz; None keeps the recorded samples.

    Returns
    -------
    t_new, values_new : ndarray
        The new time base from ``t[0]`` to at most ``t[-1]`` and the interpolated samples.
        Downsampling applies no anti-alias filter: choose a rate well above the highest
        frequency of interest.
    """
    t = np.asarray(t, float)
    values = np.atleast_2d(np.asarray(values, float))
    check_rate(rate)
    if rate is None or t.size < 2:
        return t, values
    n = n_resampled(t, rate)  # the one sample count, shared with the streamed exports
    tn = t[0] + np.arange(n) / rate
    return tn, np.vstack([np.interp(tn, t, v) for v in values])
