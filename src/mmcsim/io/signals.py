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

#: Description and SI unit of the signals of a result (anything missing gets its name).
SIGNAL_INFO: dict[str, tuple[str, str]] = {
    "u_g": ("grid phase voltage", "V"),
    "i_s": ("grid current", "A"),
    "i_arm": ("arm current", "A"),
    "u_arm": ("inserted arm voltage", "V"),
    "u_ref": ("arm voltage reference", "V"),
    "v_sum": ("arm capacitor voltage sum", "V"),
    "v_max": ("highest submodule voltage", "V"),
    "v_min": ("lowest submodule voltage", "V"),
    "v_mean": ("mean submodule voltage", "V"),
    "E_arm": ("arm energy", "J"),
    "E_t": ("total energy", "J"),
    "E_ab": ("horizontal energy E_a->b", "J"),
    "E_ac": ("horizontal energy E_a->c", "J"),
    "E_ul": ("vertical energy E_u->l", "J"),
    "E_t_f": ("total energy, filtered", "J"),
    "E_ab_f": ("horizontal energy E_a->b, filtered", "J"),
    "E_ac_f": ("horizontal energy E_a->c, filtered", "J"),
    "E_ul_f": ("vertical energy E_u->l, filtered", "J"),
    "v_n": ("AC neutral potential", "V"),
    "i_dc": ("DC current", "A"),
    "theta": ("PLL angle", "rad"),
    "omega_pll": ("PLL frequency", "rad/s"),
    "U0dc": ("U_diff^0DC", "V"),
    "U0dc_max": ("U_diff^0DC bound", "V"),
    "P_t_ref": ("total power reference", "W"),
    "P_ab_ref": ("horizontal power reference a->b", "W"),
    "P_ac_ref": ("horizontal power reference a->c", "W"),
    "P_ul_ref": ("vertical power reference", "W"),
    "P_ac_f": ("AC power, filtered", "W"),
    "I_dc_ref": ("DC additive current reference", "A"),
    "i_sum_ref": ("additive current reference", "A"),
    "u_diff_ref": ("differential voltage reference", "V"),
    "refcalc_limited": ("AC additive references limited", "1"),
    "refcalc_singular": ("reference matrix singular", "1"),
    "refcalc_sigma_min": ("smallest singular value of the method matrix", "V"),
    "refcalc_undelivered": ("undelivered vertical power", "W"),
    "om_timer": ("over-modulation timer", "s"),
}
for _q, _u in (("U_g", "V"), ("I_s", "A"), ("U_diff", "V"), ("I_sum", "A")):
    for _seq in ("pos", "neg", "zero"):
        for _part in ("re", "im"):
            _sym = "+-0"[("pos", "neg", "zero").index(_seq)]
            SIGNAL_INFO[f"{_q}_{_seq}_{_part}"] = (f"{_q}{_sym} phasor, {_part}", _u)
SIGNAL_INFO["I_s_ref_re"] = ("I_s+ reference, re", "A")
SIGNAL_INFO["I_s_ref_im"] = ("I_s+ reference, im", "A")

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
    """SI unit of a signal (the variable's ``units`` attribute, else the catalogue)."""
    if name in ds and "units" in ds[name].attrs:
        return str(ds[name].attrs["units"])
    return SIGNAL_INFO.get(name, (name, ""))[1]


def signal_description(name: str) -> str:
    """Human-readable description of a signal (its name if unknown)."""
    return SIGNAL_INFO.get(name, (name, ""))[0]


def parse_signal_specs(specs: str | Iterable[str] | None) -> list[str]:
    """Split a comma/space separated spec string such as ``"u_g, i_arm:ua,lb"``.

    Components after a colon may themselves be comma separated (``i_s:a,b``).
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
    ds : xarray.Dataset
        A result dataset (dims ``time`` and optionally ``phase``/``arm``).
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
    specs = parse_signal_specs(signals) if signals is not None else list(DEFAULT_EXPORT_SIGNALS)
    if not specs:
        raise ValueError("no signals chosen")
    chans: list[Channel] = []
    for spec in specs:
        m = re.fullmatch(r"([A-Za-z_][A-Za-z0-9_]*)(?:[:\[]([A-Za-z0-9_,]+)\]?)?", spec)
        if not m:
            raise ValueError(f"signal {spec!r} is not a valid specification: use 'name', "
                             "'name:component' or 'name[component]'")
        name, comps = m.group(1), m.group(2)
        if name not in ds.data_vars:
            avail = sorted(v for v in ds.data_vars if "time" in ds[v].dims)
            raise ValueError(f"signal {name!r} is not in the result: available are {avail}")
        da = ds[name]
        if "time" not in da.dims or da.ndim > 2:
            raise ValueError(f"signal {name!r} is not a time series of scalars or components")
        unit, descr = signal_unit(ds, name), signal_description(name)
        if da.ndim == 1:
            if comps:
                raise ValueError(f"signal {name!r} has no components, got {comps!r}")
            chans.append(Channel(name, name, "", unit, descr, np.asarray(da.values, float)))
            continue
        dim = next(d for d in da.dims if d != "time")
        labels = [str(x) for x in (ds[dim].values if dim in ds.coords
                                   else range(da.sizes[dim]))]
        want = labels if not comps else comps.split(",")
        for c in want:
            if c not in labels:
                raise ValueError(f"component {c!r} of signal {name!r} is not allowed: must be "
                                 f"one of {labels}")
            vals = np.asarray(da.transpose("time", dim).values[:, labels.index(c)], float)
            chans.append(Channel(f"{name}_{c}", name, c, unit, descr, vals))
    return chans


def valid_length(ds: xr.Dataset, channels: Sequence[Channel]) -> int:
    """Count the leading time samples where every channel is finite (a trip stops recording)."""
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
    if rate is None:
        return t, values
    if not (np.isfinite(rate) and rate > 0):
        raise ValueError(f"parameter 'rate' = {rate!r} is not allowed: must be a number > 0 Hz")
    if t.size < 2:
        return t, values
    n = int(np.floor((t[-1] - t[0]) * rate * (1 + 1e-12))) + 1
    tn = t[0] + np.arange(n) / rate
    return tn, np.vstack([np.interp(tn, t, v) for v in values])
