"""The fault-inception transient: signals that show which block of the controller trips a run.

:func:`mechanism_signals` derives, from one run (recorded at the controller rate or finer), the
quantities of the mechanism study (``docs/transients.md``): extracted sequences, the conditioning
of the method's matrix (recomputed from the recorded phasors with
:func:`mmcsim.refcalc.power_identity.method_matrix`), the AC additive current references per phase
against their limit, the vertical power references, the arm-voltage headroom
``min(v_Csum - u*, u*)`` of every arm, and the horizontal and vertical energies (notch-filtered,
as the controller sees them, and as one-cycle moving averages of the raw energies).
:func:`mechanism_figure` draws two runs side by side (e.g. the fixed limiter and the headroom
limiter of the same case).
"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from mmcsim.refcalc.sequences import phase_phasor
from mmcsim.refcalc.vertical import method_matrix
from mmcsim.results.outcomes import RIDES_THROUGH, SURVIVES

PHASE_COLORS = ("tab:blue", "tab:orange", "tab:green")
ARM_STYLES = ("-", "-", "-", "--", "--", "--")


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Trailing moving average over n samples (NaN for the first n - 1)."""
    out = np.full(x.shape, np.nan)
    if n <= 1 or x.shape[0] < n:
        return x.astype(float).copy() if n <= 1 else out
    c = np.cumsum(np.insert(x.astype(float), 0, 0.0, axis=0), axis=0)
    out[n - 1:] = (c[n:] - c[:-n]) / n
    return out


def _cycle_min(x: np.ndarray, n: int) -> np.ndarray:
    """Trailing minimum over n samples (one cycle)."""
    from numpy.lib.stride_tricks import sliding_window_view

    out = np.full(x.shape, np.nan)
    if x.shape[0] >= n:
        out[n - 1:] = sliding_window_view(x, n, axis=0).min(axis=-1)
    return out


def mechanism_signals(ds: xr.Dataset, decimate_sigma: int = 10) -> dict:
    """Mechanism quantities of one run, in per unit, keyed by name (arrays over ``t``).

    Parameters
    ----------
    ds : xarray.Dataset
        A run recorded with ``rec_dt`` equal to (or a divisor of a cycle at) the controller rate.
    decimate_sigma : int
        The method matrix is rebuilt every ``decimate_sigma`` samples (SVD per sample).

    Returns
    -------
    dict
        ``t`` (s after inception), sequence magnitudes ``Ug_p, Ug_n, Ud_p, Ud_n, Is_p`` (pu),
        ``rcond`` (sigma_min/sigma_max of the method's matrix) and ``t_rcond``, ``I_ph`` (3,
        pu: ``|I_sum^k|`` of the references), ``I_max`` (3, pu), ``limited``, ``P_ul`` (3, MW),
        ``U0`` and ``U0max`` (kV), ``head`` (6, pu of U_dc: one-cycle minimum of
        min(v_Csum - u*, u*)), ``E_ul_f`` (3), ``E_ab_f``, ``E_ac_f`` (pu of E_arm,n, filtered),
        ``E_ul_ma`` (3), ``E_ab_ma``, ``E_ac_ma`` (one-cycle moving averages of the raw
        energies), ``v_arm`` (6: v_Csum/N in pu), ``v_arm_min`` and ``v_sm_max`` (trip levels),
        the run's ``method``, ``status``, ``trip_time`` (s after inception or NaN) and
        ``trip_cause``.
    """
    from mmcsim.results import params_of

    p = params_of(ds)
    cfg = json.loads(ds.attrs["config_json"])["control"]
    method = int(cfg["method"])
    t0 = float(ds.attrs.get("fault_t_start_s", 0.0))
    t = ds.time.values
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-4
    n_cyc = max(int(round(1.0 / (p.f_n * dt))), 1)
    Ub, Ib, En, Udc = p.U_base, p.I_base, p.E_arm_nom, p.U_dc

    def cx(name):
        return ds[f"{name}_re"].values + 1j * ds[f"{name}_im"].values

    Ug_p, Ug_n = cx("U_g_pos"), cx("U_g_neg")
    Ud_p, Ud_n = cx("U_diff_pos"), cx("U_diff_neg")
    Is_p, Is_n = cx("I_s_pos"), cx("I_s_neg")
    Isum_p, Isum_n = cx("I_sum_pos"), cx("I_sum_neg")
    out: dict = {"t": t - t0, "method": method, "status": ds.attrs.get("status", ""),
                 "trip_cause": ds.attrs.get("trip_cause", ""),
                 "limiter": cfg.get("limiter", "fixed"), "limit_rule": cfg.get("limit_rule", "")}
    out["trip_time"] = (float(ds.attrs["stop_time_s"]) - t0) if ds.attrs.get("tripped") else \
        float("nan")
    for name, z in (("Ug_p", Ug_p), ("Ug_n", Ug_n), ("Ud_p", Ud_p), ("Ud_n", Ud_n),
                    ("Is_p", Is_p)):
        out[name] = np.abs(z) / (Ib if name.startswith("Is") else Ub)
    idx = np.arange(0, t.size, max(decimate_sigma, 1))
    rc = np.empty(idx.size)
    for j, i in enumerate(idx):
        M = method_matrix(method, Ug_p[i], Ug_n[i], Ud_p[i], Ud_n[i], Is_p[i], Is_n[i],
                          p.Z_arm)
        sv = np.linalg.svd(M, compute_uv=False)
        rc[j] = sv[-1] / sv[0] if sv[0] > 0 else 0.0
    out["t_rcond"] = t[idx] - t0
    out["rcond"] = rc
    out["I_ph"] = np.stack([np.abs(phase_phasor(Isum_p, Isum_n, k)) for k in range(3)], 1) / Ib
    out["I_max"] = (ds["I_max"].values / Ib if "I_max" in ds else
                    np.full((t.size, 3), float(cfg["I_sum_max"])))
    out["limited"] = ds["refcalc_limited"].values
    out["P_ul"] = ds["P_ul_ref"].values / 1e6
    out["U0"] = ds["U0dc"].values / 1e3
    out["U0max"] = ds["U0dc_max"].values / 1e3
    vs = ds["v_sum"].values
    ur = ds["u_ref"].values
    out["head"] = _cycle_min(np.minimum(vs - ur, ur), n_cyc) / Udc
    out["E_ul_f"] = ds["E_ul_f"].values / En
    out["E_ab_f"] = ds["E_ab_f"].values / En
    out["E_ac_f"] = ds["E_ac_f"].values / En
    out["E_ul_ma"] = _moving_average(ds["E_ul"].values, n_cyc) / En
    out["E_ab_ma"] = _moving_average(ds["E_ab"].values, n_cyc) / En
    out["E_ac_ma"] = _moving_average(ds["E_ac"].values, n_cyc) / En
    out["v_arm"] = vs / Udc
    out["v_arm_min"] = float(cfg["v_arm_min"])
    out["v_sm_max"] = float(cfg["v_sm_max"])
    return out


def _label(sig: dict) -> str:
    lim = sig["limiter"]
    rule = sig["limit_rule"]
    txt = f"Method {sig['method']}, limiter {lim}" + (f"/{rule}" if rule not in ("", "auto")
                                                       else "")
    if np.isfinite(sig["trip_time"]):
        txt += f"\ntrip {1e3 * sig['trip_time']:.1f} ms: {sig['trip_cause']}"
    else:
        txt += f"\n{sig['status']}"
    return txt


def mechanism_figure(sigs: list[dict], title: str, tlim: tuple[float, float] = (-0.02, 0.2)):
    """One column per run (e.g. fixed and headroom limiter), seven panels of the mechanism.

    Rows: sequences; conditioning; AC additive currents per phase with their limit; vertical
    power references; arm-voltage headroom; energies (filtered solid, one-cycle mean dotted);
    arm capacitor voltages with the trip levels.

    Parameters
    ----------
    sigs : list of dict
        One :func:`mechanism_signals` result per column.
    title : str
        Figure title.
    tlim : (float, float)
        Time window relative to the fault inception, s.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    ncol = len(sigs)
    fig, axes = plt.subplots(7, ncol, figsize=(5.2 * ncol + 1.8, 14.5), sharex=True,
                             squeeze=False)
    for c, s in enumerate(sigs):
        t = s["t"]
        m = (t >= tlim[0]) & (t <= tlim[1])
        ax = axes[0, c]
        for name, st, lab in (("Ug_p", "-", "$|U_g^+|$"), ("Ug_n", "--", "$|U_g^-|$"),
                              ("Ud_p", "-", "$|U_{diff}^+|$"), ("Ud_n", "--", "$|U_{diff}^-|$"),
                              ("Is_p", ":", "$|I_s^+|$")):
            col = "k" if name.startswith("Ug") else ("tab:red" if name.startswith("Ud") else
                                                     "tab:purple")
            ax.plot(t[m], s[name][m], st, color=col, lw=1, label=lab)
        ax.set_ylabel("sequences (pu)")
        ax.set_title(_label(s), fontsize=8, loc="left")
        ax = axes[1, c]
        mr = (s["t_rcond"] >= tlim[0]) & (s["t_rcond"] <= tlim[1])
        ax.semilogy(s["t_rcond"][mr], np.maximum(s["rcond"][mr], 1e-6), color="k", lw=1,
                    label=r"$\sigma_{min}/\sigma_{max}$")
        ax.axhline(0.1, color="0.5", lw=0.6, ls=":")
        ax.set_ylabel("conditioning")
        ax.set_ylim(1e-5, 1.5)
        ax = axes[2, c]
        for k in range(3):
            ax.plot(t[m], s["I_ph"][m, k], color=PHASE_COLORS[k], lw=1,
                    label=f"$|I_{{sum}}^{'abc'[k]}|$")
            ax.plot(t[m], s["I_max"][m, k], color=PHASE_COLORS[k], lw=0.8, ls="--",
                    label=f"$I_{{max}}^{'abc'[k]}$")
        ax.fill_between(t[m], 0, s["limited"][m] * 0.04, color="tab:red", alpha=0.4, lw=0,
                        label="limited")
        ax.set_ylabel("AC additive (pu)")
        ax = axes[3, c]
        for k in range(3):
            ax.plot(t[m], s["P_ul"][m, k], color=PHASE_COLORS[k], lw=1,
                    label=f"$P_{{u\\to l}}^{{{'abc'[k]}*}}$")
        ax.set_ylabel("vertical ref. (MW)")
        ax = axes[4, c]
        for j in range(6):
            ax.plot(t[m], s["head"][m, j], color=PHASE_COLORS[j % 3], ls=ARM_STYLES[j], lw=1,
                    label=("u" if j < 3 else "l") + "abc"[j % 3])
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel("arm headroom\n(pu of $U_{dc}$)")
        ax = axes[5, c]
        for k in range(3):
            ax.plot(t[m], s["E_ul_f"][m, k], color=PHASE_COLORS[k], lw=1,
                    label=f"$E_{{u\\to l}}^{'abc'[k]}$")
            ax.plot(t[m], s["E_ul_ma"][m, k], color=PHASE_COLORS[k], lw=0.8, ls=":")
        ax.plot(t[m], s["E_ab_f"][m], color="k", lw=1, label=r"$E_{a\to b}$")
        ax.plot(t[m], s["E_ab_ma"][m], color="k", lw=0.8, ls=":")
        ax.plot(t[m], s["E_ac_f"][m], color="0.5", lw=1, label=r"$E_{a\to c}$")
        ax.set_ylabel("energies\n(pu of $E_{arm,n}$)")
        ax = axes[6, c]
        for j in range(6):
            ax.plot(t[m], s["v_arm"][m, j], color=PHASE_COLORS[j % 3], ls=ARM_STYLES[j],
                    lw=0.8, label=("u" if j < 3 else "l") + "abc"[j % 3])
        ax.axhline(s["v_arm_min"], color="tab:red", lw=0.8, ls=":")
        ax.axhline(s["v_sm_max"], color="tab:red", lw=0.8, ls=":")
        ax.set_ylabel(r"$v_{C\Sigma}/U_{dc}$")
        ax.set_xlabel("time after inception (s)")
        for r in range(7):
            a = axes[r, c]
            a.grid(alpha=0.3)
            a.axvline(0.0, color="0.4", lw=0.6)
            if np.isfinite(s["trip_time"]):
                a.axvline(s["trip_time"], color="k", ls="--", lw=0.8)
            a.set_xlim(*tlim)
    for r in range(7):
        axes[r, -1].legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                           borderaxespad=0.0)
    # share y limits across columns row by row
    for r in range(7):
        lo = min(a.get_ylim()[0] for a in axes[r])
        hi = max(a.get_ylim()[1] for a in axes[r])
        for a in axes[r]:
            a.set_ylim(lo, hi)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------------------------------
# acceptance counts (docs/transients.md, section 5)
# ------------------------------------------------------------------------------------------
def trip_clusters(trips: dict, methods=(0, 1, 2, 4), window: float = 0.005,
                  n_min: int = 3) -> list:
    """Scenarios where ``n_min`` or more of ``methods`` trip within ``window`` of each other.

    Parameters
    ----------
    trips : dict
        ``{scenario: {method: trip time after inception (s) or NaN}}``.
    methods : tuple of int
        The methods compared.
    window : float
        Width of a cluster, s.
    n_min : int
        Methods a cluster needs.

    Returns
    -------
    list of (scenario, sorted trip times of the cluster)
    """
    out = []
    for sc, row in trips.items():
        t = sorted(v for m, v in row.items() if m in methods and np.isfinite(v))
        for i in range(len(t)):
            c = [x for x in t if t[i] <= x <= t[i] + window]
            if len(c) >= n_min:
                out.append((sc, c))
                break
    return out


def ride_through_counts(off, runs, keys: list[str]) -> dict:
    """Do-no-harm counts of a sweep against the same grid with the vertical loops off.

    Parameters
    ----------
    off, runs : pandas.DataFrame
        Sweep tables (:func:`mmcsim.sweep.load_results`); ``off`` one row per grid point,
        ``runs`` one row per point and method (column ``control.method``).
    keys : list of str
        The columns that identify a grid point (e.g. ``["neg_ratio", "neg_angle_deg"]``).

    Returns
    -------
    dict
        ``off``: (ride-through, without drift, points); per method: ``ride`` (no trip),
        ``clean`` (no trip and no sustained drift), ``harm`` (points where the run with the
        vertical loops off rides through and the method trips).
    """
    o = off.set_index(keys)
    ride_off = o["outcome"].isin(RIDES_THROUGH)
    res = {"off": (int(ride_off.sum()), int((o["outcome"] == SURVIVES).sum()), len(o))}
    for m, d in runs.groupby(runs["control.method"].astype(str), sort=False):
        d = d.set_index(keys).reindex(o.index)
        ride = d["outcome"].isin(RIDES_THROUGH)
        res[int(m) if m.isdigit() else m] = {
            "ride": int(ride.sum()), "clean": int((d["outcome"] == SURVIVES).sum()),
            "harm": int((ride_off & ~ride).sum())}
    return res
