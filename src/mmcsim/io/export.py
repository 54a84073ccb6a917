"""What one signal export writes, chosen and checked once for the CSV and COMTRADE writers.

:func:`prepare_export` expands the signal specifications into channels, cuts the record at its
first non-finite sample, counts the samples the export writes and checks its size against the
limits of :mod:`mmcsim.io.budget`. The writers (:func:`mmcsim.io.csv.write_signals_csv`,
:func:`mmcsim.io.comtrade.write_comtrade`) take its :class:`Export` as they take a result, so a
command that checks several exports before writing the first one (``mmcsim export``) prepares
each once and hands it on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr

from mmcsim._text import shown
from mmcsim.io._chunks import n_resampled
from mmcsim.io.budget import check, estimate_export
from mmcsim.io.dataset import as_dataset
from mmcsim.io.signals import Channel, select_channels, valid_length

#: The file types an export is prepared for: COMTRADE's ``.dat`` types and CSV.
EXPORT_FORMATS = ("ASCII", "BINARY", "BINARY32", "CSV")


@dataclass(frozen=True)
class Export:
    """The channels of one export, the recorded samples it reads and the samples it writes.

    Attributes
    ----------
    ds : xarray.Dataset
        The result.
    channels : tuple of Channel
        The chosen channels (:func:`mmcsim.io.signals.select_channels`).
    n_recorded : int
        Leading recorded samples where every channel is finite (the export ends there).
    rate : float or None
        Resampling rate in Hz (None: the recorded samples).
    n_samples : int
        Samples the export writes.
    fmt : str
        The file type it was checked for (:data:`EXPORT_FORMATS`).
    """

    ds: xr.Dataset
    channels: tuple[Channel, ...]
    n_recorded: int
    rate: float | None
    n_samples: int
    fmt: str

    def samples(self) -> tuple[np.ndarray, np.ndarray]:
        """The recorded times and samples the export reads.

        Returns
        -------
        (ndarray, ndarray)
            Times ``(n_recorded,)`` in s and values ``(n_channels, n_recorded)``.
        """
        n = self.n_recorded
        t = np.asarray(self.ds["time"].values[:n], float)
        return t, np.vstack([c.values[:n] for c in self.channels])


def prepare_export(
    ds: xr.Dataset,
    signals: str | Sequence[str] | None = None,
    rate: float | None = None,
    fmt: str = "CSV",
    allow_large: bool = False,
    limits: dict | None = None,
    lift: str = "pass allow_large=True",
) -> Export:
    """Choose the channels of an export and check its size: the one place both happen.

    Parameters
    ----------
    ds : Result or xarray.Dataset
        A result.
    signals : str or sequence of str, optional
        Channel specifications (see :mod:`mmcsim.io.signals`); default grid voltages and
        currents, arm currents and the DC current.
    rate : float, optional
        Resample to this rate in Hz; default the recorded samples.
    fmt : {"ASCII", "BINARY", "BINARY32", "CSV"}
        The file type (its size per sample enters the estimate).
    allow_large : bool
        Skip the size check.
    limits : dict, optional
        Overrides of :data:`mmcsim.io.budget.LIMITS`.
    lift : str
        How the user lifts the limits, for the message.

    Returns
    -------
    Export

    Raises
    ------
    ValueError
        Unknown signals, a bad rate, a time axis that does not run forwards, or a size above
        the limits (:class:`mmcsim.io.budget.BudgetError`).
    """
    if fmt not in EXPORT_FORMATS:
        raise ValueError(f"parameter 'fmt' = {shown(fmt)} is not allowed: must be one of "
                         f"{EXPORT_FORMATS}")
    ds = as_dataset(ds)
    chans = tuple(select_channels(ds, signals))
    n = valid_length(ds, chans)
    ns = n_resampled(np.asarray(ds["time"].values[:n], float), rate)
    check(estimate_export(ns, len(chans), fmt), limits, allow_large, lift)
    return Export(ds, chans, n, rate, ns, fmt)


def as_export(source: xr.Dataset | Export, signals: str | Sequence[str] | None,
              rate: float | None, fmt: str, allow_large: bool, limits: dict | None,
              lift: str) -> Export:
    """A writer's input as an :class:`Export`: prepared here, or already prepared by the caller.

    Parameters
    ----------
    source : Result, xarray.Dataset or Export
        What the writer was given.
    signals, rate, fmt, allow_large, limits, lift
        As for :func:`prepare_export`.

    Returns
    -------
    Export

    Raises
    ------
    ValueError
        An :class:`Export` given with its own ``signals`` or ``rate`` (they are the export's),
        or prepared for another file type; else as :func:`prepare_export`.
    """
    if not isinstance(source, Export):
        return prepare_export(source, signals, rate, fmt, allow_large, limits, lift)
    if signals is not None or rate is not None:
        raise ValueError("a prepared export carries its own signals and rate: give them to "
                         "prepare_export")
    if source.fmt != fmt:
        raise ValueError(f"the export was prepared for {source.fmt}, not {fmt}")
    return source
