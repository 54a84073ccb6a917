"""Metrics of a run: the fault figures of the comparison table and the steady-state figures.

One implementation of each, used by the results object, ``mmcsim reproduce``, the sweeps and
the tests. Every function takes a result dataset (or a :class:`mmcsim.results.Result`).

Fault metrics (:func:`run_metrics`).

All energy figures are relative to the nominal arm energy ``E_arm,n = 1/2 (C_SM/N) U_dc^2`` and
use the controller's notch-filtered energies (the 50/100 Hz ripple removed), so they measure
imbalance, not ripple. Column names (stable, documented in ``docs/reproduction.md``):

- ``tripped`` (bool), ``trip_time_s`` (absolute time, NaN if none), ``trip_cause`` (str),
  ``status`` (completed / tripped / numerical or physical bound violated);
- ``peak_E_ul_rel``: max over phases and time of ``|E_{u->l}^k|`` from fault inception to the end;
- ``peak_E_ab_rel``, ``peak_E_ac_rel``: same for the horizontal energies;
- ``drift_at_clear_rel``: max over phases of the mean ``|E_{u->l}^k|`` over the last
  ``drift_window`` seconds before clearance; ``sustained_drift``: that value above
  ``drift_threshold``;
- ``U0_saturated_s``: time during which ``|U_diff^0DC|`` sits at its bound (bound > 0);
- ``recovery_time_s``: time after clearance until every filtered energy deviation stays below
  ``recovery_threshold`` until the end (NaN if never, or if the run tripped);
- ``v_sm_max_pu``, ``v_sm_min_pu``: extreme submodule voltages in pu of U_dc/N (the engine
  tracks them at every controller sample, so they do not depend on the recording rate);
- ``i_arm_max_pu``: peak arm current in pu of sqrt(2) I_base (same);
- ``I_sum_ac_limited_s``: time the AC additive current references spent at their limit (the
  controller cumulates it, like ``U0_saturated_s``).

The energy peaks are taken from the recorded (notch-filtered, hence smooth) energies; at the
default 1 ms recording they are within about 2 % of the 0.1 ms values.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from mmcsim.io.dataset import as_dataset, params_of
from mmcsim.results.needs import CUMULATED_TIMES, check_signals

METRIC_COLUMNS = (
    "status", "tripped", "trip_time_s", "trip_cause", "peak_E_ul_rel", "peak_E_ab_rel",
    "peak_E_ac_rel", "drift_at_clear_rel", "sustained_drift", "U0_saturated_s",
    "recovery_time_s", "v_sm_max_pu", "v_sm_min_pu", "i_arm_max_pu", "I_sum_ac_limited_s",
)
#: The metrics that are flags (``true``/``false`` in a sweep table); the others are numbers,
#: except ``status`` and ``trip_cause`` (text).
FLAG_COLUMNS = ("tripped", "sustained_drift")


def run_metrics(
    ds: xr.Dataset,
    t_start: float | None = None,
    t_clear: float | None = None,
    drift_window: float = 0.2,
    drift_threshold: float = 0.05,
    recovery_threshold: float = 0.02,
) -> dict:
    """Compute the comparison-table metrics of one run.

    Parameters
    ----------
    ds : xarray.Dataset or Result
        A result (of :func:`mmcsim.simulate` or ``Scenario.run``).
    t_start, t_clear : float, optional
        Fault inception and clearance (default: from the dataset attributes).
    drift_window : float
        Window before clearance for the drift figure, s.
    drift_threshold : float
        Drift above this (relative) counts as sustained.
    recovery_threshold : float
        Relative energy deviation defining recovery.

    Returns
    -------
    dict
        Keys :data:`METRIC_COLUMNS`.
    """
    ds = as_dataset(ds)
    check_signals(ds.data_vars, "metrics", "the result")
    p = params_of(ds)
    En = p.E_arm_nom
    t = ds.time.values
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if t_start is None:
        t_start = float(ds.attrs.get("fault_t_start_s", -1.0))
    if t_clear is None:
        t_clear = float(ds.attrs.get("fault_t_clear_s", -1.0))
    if t_start < 0:
        t_start = float(t[0]) if t.size else 0.0
    tripped = bool(int(ds.attrs.get("tripped", 0)))
    status = str(ds.attrs.get("status", ""))
    stop = float(ds.attrs.get("stop_time_s", t[-1] if t.size else 0.0))
    after = t >= t_start
    Eul = np.abs(ds["E_ul_f"].values) / En
    Eab = np.abs(ds["E_ab_f"].values) / En
    Eac = np.abs(ds["E_ac_f"].values) / En

    def peak(x):
        sel = x[after]
        return float(np.nanmax(sel)) if sel.size else math.nan

    win = (t >= t_clear - drift_window) & (t < t_clear) if t_clear > 0 else np.zeros_like(after)
    if win.any() and stop >= t_clear:
        drift = float(np.max(np.mean(Eul[win], axis=0)))
    else:
        drift = math.nan
    # time at the bound / at the limit: cumulated by the controller at every sample (the last
    # record misses at most one recording interval); older results: counted on the records
    if all(k in ds for k in CUMULATED_TIMES) and t.size:
        u0_sat_s = float(ds["U0_saturated_time"].values[-1])
        lim_s = float(ds["refcalc_limited_time"].values[-1])
    else:
        u0 = np.abs(ds["U0dc"].values)
        u0max = ds["U0dc_max"].values
        u0_sat_s = float(np.sum((u0max > 0) & (u0 >= 0.99 * u0max)) * dt)
        lim_s = float(np.sum(ds["refcalc_limited"].values > 0.5) * dt)
    rec = math.nan
    if not tripped and t_clear > 0 and stop > t_clear:
        dev = np.maximum(np.max(Eul, axis=1), np.maximum(Eab, Eac))
        post = t >= t_clear
        bad = np.nonzero(post & (dev > recovery_threshold))[0]
        if bad.size == 0:
            rec = 0.0
        elif bad[-1] < t.size - 1:
            rec = float(t[bad[-1] + 1] - t_clear)
    vsm_n = p.U_dc / p.N
    # extremes: accumulated by the engine at every controller sample when available
    vmax = float(ds.attrs.get("v_sm_max_V", np.nan))
    vmin = float(ds.attrs.get("v_sm_min_V", np.nan))
    imax = float(ds.attrs.get("i_arm_max_A", np.nan))
    # (a result that lacks both the attribute and the signal: the metric is not known, NaN)
    if not np.isfinite(vmax) and "v_max" in ds:
        vmax = float(np.nanmax(ds["v_max"].values))
    if not np.isfinite(vmin) and "v_min" in ds:
        vmin = float(np.nanmin(ds["v_min"].values))
    if not np.isfinite(imax) and "i_arm" in ds:
        imax = float(np.nanmax(np.abs(ds["i_arm"].values)))
    return {
        "status": status,
        "tripped": tripped,
        "trip_time_s": stop if tripped else math.nan,
        "trip_cause": str(ds.attrs.get("trip_cause", "")),
        "peak_E_ul_rel": peak(np.max(Eul, axis=1)),
        "peak_E_ab_rel": peak(Eab),
        "peak_E_ac_rel": peak(Eac),
        "drift_at_clear_rel": drift,
        "sustained_drift": bool(drift > drift_threshold) if math.isfinite(drift) else False,
        "U0_saturated_s": u0_sat_s,
        "recovery_time_s": rec,
        "v_sm_max_pu": vmax / vsm_n,
        "v_sm_min_pu": vmin / vsm_n,
        "i_arm_max_pu": imax / (math.sqrt(2) * p.I_base),
        "I_sum_ac_limited_s": lim_s,
    }


# ------------------------------------------------------------------------------------------
# steady-state figures
# ------------------------------------------------------------------------------------------
def _window(ds: xr.Dataset, t0: float, t1: float) -> xr.Dataset:
    return as_dataset(ds).sel(time=slice(t0, t1))


def power_pq(ds: xr.Dataset, t0: float, t1: float, S_base: float) -> tuple[float, float]:
    """Average active and reactive power injected into the grid over ``[t0, t1)`` in pu.

    P is the period average of sum_k u_g^k i_s^k. Q uses the instantaneous reactive power of
    the three-wire system, q = ((u_b - u_c) i_a + (u_c - u_a) i_b + (u_a - u_b) i_c)/sqrt(3),
    positive when the converter injects capacitive (over-excited) reactive power.

    Parameters
    ----------
    ds : Dataset
        Result dataset with ``u_g`` and ``i_s``.
    t0, t1 : float
        Averaging window in s (an integer number of periods gives the period average).
    S_base : float
        Base power in VA.

    Returns
    -------
    (P, Q) : tuple of float
        Active and reactive power in pu of ``S_base``.
    """
    w = _window(ds, t0, t1)
    u = w["u_g"].values
    i = w["i_s"].values
    p = np.sum(u * i, axis=1)
    q = ((u[:, 1] - u[:, 2]) * i[:, 0] + (u[:, 2] - u[:, 0]) * i[:, 1]
         + (u[:, 0] - u[:, 1]) * i[:, 2]) / math.sqrt(3.0)
    return float(p.mean() / S_base), float(q.mean() / S_base)


def harmonic_amplitudes(x: np.ndarray, dt: float, f1: float, n_harm: int = 40) -> np.ndarray:
    """Amplitudes of harmonics 0..n_harm of ``x`` over an integer number of periods.

    Parameters
    ----------
    x : ndarray
        Uniformly sampled signal; its last whole number of fundamental periods is used.
    dt : float
        Sampling interval in s.
    f1 : float
        Fundamental frequency in Hz.
    n_harm : int
        Highest harmonic order.

    Returns
    -------
    ndarray
        ``n_harm + 1`` amplitudes (peak values; entry 0 is the mean).
    """
    n_per = int(round(1.0 / (f1 * dt)))
    n = (len(x) // n_per) * n_per
    if n == 0:
        raise ValueError("need at least one fundamental period of samples")
    X = np.fft.rfft(x[-n:]) / n
    cycles = n // n_per
    amps = np.abs(X[: (n_harm + 1) * cycles : cycles]) * 2.0
    amps[0] /= 2.0
    return amps


def thd(x: np.ndarray, dt: float, f1: float, n_harm: int = 40) -> float:
    """Total harmonic distortion of ``x`` (harmonics 2..n_harm over the fundamental).

    Parameters
    ----------
    x : ndarray
        Uniformly sampled signal (see :func:`harmonic_amplitudes`).
    dt : float
        Sampling interval in s.
    f1 : float
        Fundamental frequency in Hz.
    n_harm : int
        Highest harmonic order included.

    Returns
    -------
    float
        Root of the summed squared amplitudes of harmonics 2..n_harm, over the amplitude of
        the fundamental.
    """
    a = harmonic_amplitudes(x, dt, f1, n_harm)
    return float(np.sqrt(np.sum(a[2:] ** 2)) / a[1])


def steady_state_report(ds: xr.Dataset, params, t0: float, t1: float) -> dict:
    """Figures of the balanced steady-state check of the closed loop (docs/control.md 4.4).

    Parameters
    ----------
    ds : Dataset
        Result dataset of a balanced run.
    params : MMCParams
        Circuit parameters of the run (bases, nominal arm energy).
    t0, t1 : float
        Evaluation window in s.

    Returns
    -------
    dict
        P and Q (pu), the peak notch-filtered vertical and horizontal energy deviations
        relative to the nominal arm energy, the double-frequency circulating current amplitude
        relative to the DC current, and the worst grid current THD.
    """
    w = _window(ds, t0, t1)
    dt = float(np.median(np.diff(w.time.values)))
    f1 = params.f_n
    P, Q = power_pq(ds, t0, t1, params.S_n)
    En = params.E_arm_nom
    vert = float(np.max(np.abs(w["E_ul_f"].values))) / En if "E_ul_f" in w else math.nan
    hor = max(float(np.max(np.abs(w["E_ab_f"].values))),
              float(np.max(np.abs(w["E_ac_f"].values)))) / En if "E_ab_f" in w else math.nan
    i = w["i_arm"].values
    isum = 0.5 * (i[:, 0:3] + i[:, 3:6])
    ratios = []
    for k in range(3):
        a = harmonic_amplitudes(isum[:, k], dt, f1, 4)
        ratios.append(a[2] / abs(a[0]))
    thds = [thd(w["i_s"].values[:, k], dt, f1) for k in range(3)]
    return {"P_pu": P, "Q_pu": Q, "E_vertical_rel": vert, "E_horizontal_rel": hor,
            "i_circ_2f_rel": float(max(ratios)), "thd_i_s": float(max(thds))}
