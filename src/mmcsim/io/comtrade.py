"""COMTRADE export (IEEE Std C37.111-1999 and C37.111-2013 / IEC 60255-24:2013).

:func:`write_comtrade` writes the chosen analog channels of a result, resampled to a chosen
rate, as a ``.cfg``/``.dat`` pair (plus a free-text ``.hdr``), so the waveforms open in the
COMTRADE viewers and relay test sets that power-system engineers use.

What the files contain
----------------------
- ``.cfg`` (ASCII for 1999, UTF-8 for 2013; CR/LF line ends): station name, recording device
  id and revision year; the channel count line ``TT,##A,0D``; one line per analog channel
  ``n,ch_id,ph,ccbm,uu,a,b,skew,min,max,primary,secondary,PS``; the nominal line frequency; one
  sample-rate segment ``samp,endsamp``; the time of the first sample and of the trigger (the
  fault inception, or the first sample without a fault) as ``dd/mm/yyyy,hh:mm:ss.ssssss``; the
  file type; the time multiplier; for 2013 also ``time_code,local_code`` (``0,0``: UTC) and
  ``tmq_code,leapsec`` (``0,0``).
- ``.dat``: per sample the sample number (1-based), the time stamp in microseconds (times the
  multiplier) and one integer per channel. A channel's value in primary units (V, A, ...) is
  ``a * x + b``. ``a`` and ``b`` are chosen per channel so that the channel's range fills the
  integer range of the file type: +-99998 for ASCII (99999 marks missing data), +-32767 for
  ``BINARY`` (16 bit, -32768 marks missing data), +-2147483647 for ``BINARY32`` (2013 only).
  The quantisation step of a channel is its ``a``.

Values are primary quantities (``PS = P``, primary = secondary = 1): a simulation has no
instrument transformers. The start time is synthetic (default: the result's creation time).
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from mmcsim import __version__
from mmcsim._text import shown
from mmcsim.io._atomic import atomic_path, write_text_atomic
from mmcsim.io._chunks import resampled_chunks
from mmcsim.io.dataset import CONFIG_ATTR, config_of
from mmcsim.io.export import Export, as_export
from mmcsim.io.signals import Channel

REVISIONS = (1999, 2013)
DATA_FORMATS = ("ASCII", "BINARY", "BINARY32")
#: Largest magnitude of the integer samples per file type.
INT_RANGE = {"ASCII": 99998, "BINARY": 32767, "BINARY32": 2147483647}
_CCBM = {"u_g": "grid", "i_s": "grid", "i_dc": "DC", "v_n": "neutral"}


def _fmt(x: float) -> str:
    s = format(float(x), ".10g")
    return "0" if s in ("-0", "0") else s


def _scaling(v: np.ndarray, imax: int) -> tuple[float, float]:
    """Gain a and offset b (as written, i.e. after formatting) for samples v."""
    lo, hi = float(np.min(v)), float(np.max(v))
    b = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    if half <= 1e-12 * max(abs(b), 1.0):
        a = max(abs(b), 1.0) / imax
    else:
        a = half / imax * (1.0 + 1e-9)
        if abs(b) < 1e-6 * half:
            b = 0.0
    a_s, b_s = _fmt(a), _fmt(b)
    return float(a_s), float(b_s)


def _timestamp(t: _dt.datetime) -> str:
    return t.strftime("%d/%m/%Y,%H:%M:%S.") + f"{t.microsecond:06d}"


def _start_time(ds: xr.Dataset, start: _dt.datetime | None) -> _dt.datetime:
    if start is not None:
        return start
    created = ds.attrs.get("created_utc")
    if created:
        try:
            return _dt.datetime.fromisoformat(str(created)).replace(tzinfo=None)
        except ValueError:
            pass
    return _dt.datetime.now(_dt.UTC).replace(tzinfo=None, microsecond=0)


def _nominal_frequency(ds: xr.Dataset) -> float:
    try:
        return float(config_of(ds)["params"]["f_n"])
    except (KeyError, ValueError, TypeError):
        return 50.0


def _phase_letter(ch: Channel) -> str:
    c = ch.component
    if len(c) == 1:
        return c.upper()
    if len(c) == 2 and c[0] in "ul":
        return c[1].upper()
    return ""


def _ccbm(ch: Channel) -> str:
    if ch.component and len(ch.component) == 2 and ch.component[0] in "ul":
        return ("upper" if ch.component[0] == "u" else "lower") + " arm " + ch.component[1]
    return _CCBM.get(ch.signal, "MMC")


def comtrade_paths(path: str | os.PathLike) -> tuple[Path, Path, Path]:
    """Return the ``.cfg``, ``.dat`` and ``.hdr`` paths for a stem or a ``.cfg``/``.dat`` name.

    Parameters
    ----------
    path : path-like
        A file stem (``out/case``) or one of the three file names.

    Returns
    -------
    tuple of pathlib.Path
        ``(cfg, dat, hdr)``.
    """
    p = Path(path)
    if p.suffix.lower() in (".cfg", ".dat", ".hdr"):
        p = p.with_suffix("")
    return p.with_name(p.name + ".cfg"), p.with_name(p.name + ".dat"), p.with_name(p.name + ".hdr")


def write_comtrade(
    ds: xr.Dataset | Export,
    path: str | os.PathLike,
    signals: str | Sequence[str] | None = None,
    rate: float | None = None,
    rev: int = 2013,
    data_format: str = "ASCII",
    station: str = "mmcsim",
    device: str | None = None,
    start: _dt.datetime | None = None,
    allow_large: bool = False,
    limits: dict | None = None,
    lift: str = "pass allow_large=True",
) -> tuple[Path, Path]:
    """Write analog channels of a result as a COMTRADE record.

    Parameters
    ----------
    ds : Result, xarray.Dataset or Export
        A result (a :class:`~mmcsim.results.Result` or a loaded ``result.nc``), or an export
        of one already prepared and checked (:func:`mmcsim.io.export.prepare_export` with
        ``fmt=data_format``; it carries its signals and rate, and the size check is not
        repeated).
    path : path-like
        File stem (``out/case``) or ``.cfg`` name; ``.cfg``, ``.dat`` and ``.hdr`` are written
        next to each other, atomically.
    signals : str or sequence of str, optional
        Channels, e.g. ``"u_g,i_s,i_arm:ua"`` (see :mod:`mmcsim.io.signals`); default grid
        voltages and currents, arm currents and the DC current.
    rate : float, optional
        Sample rate in Hz (linear interpolation of the recorded samples; no anti-alias filter).
        Default: the recording rate.
    rev : {1999, 2013}
        Revision of C37.111.
    data_format : {"ASCII", "BINARY", "BINARY32"}
        ``.dat`` file type; ``BINARY32`` needs ``rev = 2013``.
    station, device : str
        Station name and recording device id of the ``.cfg`` first line (device default:
        ``mmcsim-<version>``).
    start : datetime.datetime, optional
        Time of the first sample (default: the result's ``created_utc`` or now, UTC).
    allow_large : bool
        Skip the size check of :mod:`mmcsim.io.budget` (the ``.dat`` file is written in
        blocks, so memory stays small at any size).
    limits : dict, optional
        Overrides of :data:`mmcsim.io.budget.LIMITS`.
    lift : str
        How the user lifts the limits, for the message.

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        The ``.cfg`` and ``.dat`` paths.

    Raises
    ------
    ValueError
        Unknown revision, file type or signals; a record without finite samples; a size
        above the limits (:class:`mmcsim.io.budget.BudgetError`), checked before
        anything is computed or written; ``signals`` or ``rate`` given with a prepared
        export, or one prepared for another file type.
    """
    rev = int(rev)
    if rev not in REVISIONS:
        raise ValueError(f"parameter 'rev' = {shown(rev)} is not allowed: must be one of "
                         f"{REVISIONS}")
    data_format = str(data_format).upper()
    if data_format not in DATA_FORMATS:
        raise ValueError(f"parameter 'data_format' = {shown(data_format)} is not allowed: must be "
                         f"one of {DATA_FORMATS}")
    if data_format == "BINARY32" and rev != 2013:
        raise ValueError("parameter 'data_format' = 'BINARY32' is not allowed with rev = 1999: "
                         "32-bit binary files exist from the 2013 revision on")
    ex = as_export(ds, signals, rate, data_format, allow_large, limits, lift)
    ds, chans, rate, n = ex.ds, ex.channels, ex.rate, ex.n_samples
    if ex.n_recorded < 1:
        raise ValueError("the result has no finite samples to export")
    t, raw = ex.samples()
    t_rec = t - t[0]
    if data_format != "ASCII" and n > 2**32 - 1:
        raise ValueError(f"{n} samples do not fit a COMTRADE {data_format} file (32-bit "
                         "sample numbers): lower the rate")
    if rate is None:
        dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
        rate = 1.0 / dt
        resample_rate = None
    else:
        resample_rate = rate
    imax = INT_RANGE[data_format]
    lo = np.full(len(chans), np.inf)
    hi = np.full(len(chans), -np.inf)
    t_last = 0.0
    for _, tt, vv in resampled_chunks(t_rec, raw, resample_rate):
        lo = np.minimum(lo, vv.min(axis=1))
        hi = np.maximum(hi, vv.max(axis=1))
        t_last = float(tt[-1])
    scales = [_scaling(np.array([lo[i], hi[i]]), imax) for i in range(len(chans))]

    # time stamps in microseconds x timemult must fit an unsigned 32-bit integer
    timemult = 1.0
    if t_last * 1e6 > 2**32 - 2:
        timemult = float(math.ceil(t_last * 1e6 / (2**32 - 2)))

    def dat_blocks():
        for i0, tt, vv in resampled_chunks(t_rec, raw, resample_rate):
            m = tt.size
            ints = np.empty(vv.shape, dtype=np.int64)
            for i, (a, b) in enumerate(scales):
                ints[i] = np.clip(np.rint((vv[i] - b) / a), -imax, imax).astype(np.int64)
            stamps = np.rint(tt * 1e6 / timemult).astype(np.int64)
            if data_format == "ASCII":
                cols = np.vstack([np.arange(i0 + 1, i0 + m + 1), stamps, ints]).T
                yield ("\r\n".join(",".join(map(str, row)) for row in cols.tolist())
                       + "\r\n").encode("ascii")
            else:
                adt = "<i2" if data_format == "BINARY" else "<i4"
                rec = np.zeros(m, dtype=[("n", "<u4"), ("t", "<u4"),
                                         ("x", adt, (len(chans),))])
                rec["n"] = np.arange(i0 + 1, i0 + m + 1)
                rec["t"] = stamps
                rec["x"] = ints.T
                yield rec.tobytes()

    t0 = _start_time(ds, start) + _dt.timedelta(seconds=float(t[0]))
    t_fault = float(ds.attrs.get("fault_t_start_s", -1.0))
    t_trig = t0 + _dt.timedelta(seconds=t_fault - float(t[0])) if t_fault >= t[0] else t0
    device = device or f"mmcsim-{__version__}"
    clean = [s.replace(",", " ") for s in (station, device)]
    lines = [f"{clean[0]},{clean[1]},{rev}", f"{len(chans)},{len(chans)}A,0D"]
    for i, (ch, (a, b)) in enumerate(zip(chans, scales, strict=True), start=1):
        lines.append(",".join([
            str(i), ch.name, _phase_letter(ch), _ccbm(ch), ch.unit or "-", _fmt(a), _fmt(b),
            "0", str(-imax), str(imax), "1", "1", "P",
        ]))
    lines += [
        _fmt(_nominal_frequency(ds)),
        "1",
        f"{_fmt(rate)},{n}",
        _timestamp(t0),
        _timestamp(t_trig),
        data_format,
        _fmt(timemult),
    ]
    if rev == 2013:
        lines += ["0,0", "0,0"]
    cfg_text = "\r\n".join(lines) + "\r\n"

    hdr = [f"mmcsim {__version__} COMTRADE export (IEEE C37.111-{rev}, {data_format})",
           f"scenario: {ds.attrs.get('scenario', '')}",
           f"status: {ds.attrs.get('status', '')} {ds.attrs.get('trip_cause', '')}".rstrip(),
           f"samples: {n} at {_fmt(rate)} Hz; values are primary quantities in SI units",
           "channels:"]
    hdr += [f"  {c.name}: {c.description} [{c.unit}]" for c in chans]
    if ds.attrs.get(CONFIG_ATTR):
        hdr += ["resolved configuration (JSON):", str(ds.attrs[CONFIG_ATTR])]

    cfg_p, dat_p, hdr_p = comtrade_paths(path)
    enc = "ascii" if rev == 1999 else "utf-8"
    with atomic_path(dat_p) as tmp, open(tmp, "wb") as fh:
        for block in dat_blocks():
            fh.write(block)
    write_text_atomic(hdr_p, "\r\n".join(hdr) + "\r\n", encoding=enc, newline="")
    write_text_atomic(cfg_p, cfg_text, encoding=enc, newline="")
    return cfg_p, dat_p


def quantisation_steps(cfg_path: str | os.PathLike) -> dict[str, float]:
    """Per-channel gain ``a`` (the quantisation step) read from a ``.cfg`` file.

    Parameters
    ----------
    cfg_path : path-like
        A ``.cfg`` file written by :func:`write_comtrade`.

    Returns
    -------
    dict
        Channel id -> gain.
    """
    lines = Path(cfg_path).read_text(encoding="utf-8").splitlines()
    n_a = int(lines[1].split(",")[1].rstrip("Aa"))
    out = {}
    for line in lines[2:2 + n_a]:
        f = line.split(",")
        out[f[1]] = float(f[5])
    return out
