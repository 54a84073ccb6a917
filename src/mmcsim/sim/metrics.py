"""Steady-state and fault metrics computed from a result dataset (one implementation each)."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr


def _window(ds: xr.Dataset, t0: float, t1: float) -> xr.Dataset:
    return ds.sel(time=slice(t0, t1))


def power_pq(ds: xr.Dataset, t0: float, t1: float, S_base: float) -> tuple[float, float]:
    """Average active and reactive power injected into the grid over ``[t0, t1)`` in pu.

    P is the period average of sum_k u_g^k i_s^k. Q uses the instantaneous reactive power of
    the three-wire system, q = ((u_b - u_c) i_a + (u_c - u_a) i_b + (u_a - u_b) i_c)/sqrt(3),
    positive when the converter injects capacitive (over-excited) reactive power.
    """
    w = _window(ds, t0, t1)
    u = w["u_g"].values
    i = w["i_s"].values
    p = np.sum(u * i, axis=1)
    q = ((u[:, 1] - u[:, 2]) * i[:, 0] + (u[:, 2] - u[:, 0]) * i[:, 1]
         + (u[:, 0] - u[:, 1]) * i[:, 2]) / math.sqrt(3.0)
    return float(p.mean() / S_base), float(q.mean() / S_base)


def harmonic_amplitudes(x: np.ndarray, dt: float, f1: float, n_harm: int = 40) -> np.ndarray:
    """Amplitudes of harmonics 0..n_harm of ``x`` over an integer number of periods."""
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
    """Total harmonic distortion of ``x`` (harmonics 2..n_harm over the fundamental)."""
    a = harmonic_amplitudes(x, dt, f1, n_harm)
    return float(np.sqrt(np.sum(a[2:] ** 2)) / a[1])


def steady_state_report(ds: xr.Dataset, params, t0: float, t1: float) -> dict:
    """Figures of the balanced steady-state check of the control issue.

    Returns a dict with P and Q (pu), the peak notch-filtered vertical and horizontal energy
    deviations relative to the nominal arm energy, the double-frequency circulating current
    amplitude relative to the DC current, and the worst grid current THD.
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
