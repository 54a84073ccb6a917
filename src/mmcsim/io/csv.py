"""CSV export of signals and of metric tables (comma separated, header row, UTF-8)."""

from __future__ import annotations

import csv as _csv
import io
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from mmcsim.io._atomic import atomic_path, write_text_atomic
from mmcsim.io._chunks import resampled_chunks
from mmcsim.io.export import Export, as_export


def write_signals_csv(
    ds: xr.Dataset | Export,
    path: str | os.PathLike,
    signals: str | Sequence[str] | None = None,
    rate: float | None = None,
    float_format: str = ".9g",
    allow_large: bool = False,
    limits: dict | None = None,
    lift: str = "pass allow_large=True",
) -> Path:
    """Write chosen signals as columns ``time [s], <channel> [<unit>], ...``.

    Parameters
    ----------
    ds : Result, xarray.Dataset or Export
        A result, or an export of one already prepared and checked
        (:func:`mmcsim.io.export.prepare_export` with ``fmt="CSV"``; it carries its signals
        and rate, and the size check is not repeated).
    path : path-like
        Target ``.csv`` file (written atomically).
    signals : str or sequence of str, optional
        Channel specifications (see :mod:`mmcsim.io.signals`); default grid voltages and
        currents, arm currents and the DC current.
    rate : float, optional
        Resample to this rate in Hz (linear interpolation); default the recorded samples.
    float_format : str
        Format of the numbers (9 significant digits by default).
    allow_large : bool
        Skip the size check of :mod:`mmcsim.io.budget` (the file is written in blocks,
        so memory stays small at any size).
    limits : dict, optional
        Overrides of :data:`mmcsim.io.budget.LIMITS`.
    lift : str
        How the user lifts the limits, for the message.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        Unknown signals, a bad rate, or a size above the limits (checked before writing);
        ``signals`` or ``rate`` given with a prepared export.
    """
    ex = as_export(ds, signals, rate, "CSV", allow_large, limits, lift)
    t, raw = ex.samples()
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        w = _csv.writer(fh, lineterminator="\n")
        w.writerow(["time [s]"] + [f"{c.name} [{c.unit}]" for c in ex.channels])
        for _, tt, vals in resampled_chunks(t, raw, ex.rate):
            w.writerows([format(tt[i], float_format)] + [format(v, float_format)
                                                         for v in vals[:, i]]
                        for i in range(tt.size))
    return Path(path)


def _cell(v) -> str:
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, float | np.floating):
        return "" if math.isnan(v) else format(float(v), ".6g")
    return str(v)


def write_metrics_csv(
    rows: Mapping | Iterable[Mapping],
    path: str | os.PathLike,
    columns: Sequence[str] | None = None,
) -> Path:
    """Write a metric table (one row per run) as CSV.

    Parameters
    ----------
    rows : dict or iterable of dict
        One metrics dictionary (``run_metrics``) or several, e.g. with extra identifying keys
        such as ``scenario`` and ``method``.
    path : path-like
        Target file (written atomically).
    columns : sequence of str, optional
        Column order; default: the keys in the order they first appear (callers put the
        identifying keys before the metrics, whose dict follows
        :data:`mmcsim.results.metrics.METRIC_COLUMNS`).

    Returns
    -------
    pathlib.Path
        NaN is written as an empty cell, booleans as ``true``/``false``.
    """
    rows = [dict(rows)] if isinstance(rows, Mapping) else [dict(r) for r in rows]
    if columns is None:
        columns = []
        for r in rows:
            columns += [k for k in r if k not in columns]
    buf = io.StringIO()
    w = _csv.writer(buf, lineterminator="\n")
    w.writerow(list(columns))
    for r in rows:
        w.writerow([_cell(r.get(c, "")) for c in columns])
    return write_text_atomic(path, buf.getvalue())
