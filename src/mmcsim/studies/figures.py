"""Figures of the paper's comparison, named after their LaTeX labels.

Each function reads the stored runs (netCDF) and returns a matplotlib figure; nothing here calls
``plt.show()``. :func:`draw_all` writes every figure into the output folder, reading each stored
run once (:class:`StoredRuns`).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from mmcsim.io._atomic import atomic_path
from mmcsim.io.dataset import params_of
from mmcsim.io.netcdf import load_result
from mmcsim.plots import PHASE_COLORS as _PHASE
from mmcsim.studies.paper import SAG_LETTERS, TIMINGS

#: Phase colours (a, b, c): the house style's (:data:`mmcsim.plots.PHASE_COLORS`).
PHASE_COLORS = (_PHASE["a"], _PHASE["b"], _PHASE["c"])


class StoredRuns:
    """The rows of the comparison and their stored runs, each netCDF file read at most once.

    Parameters
    ----------
    rows : list of dict
        Rows of the comparison (``mmcsim reproduce``): ``scenario``, ``method`` and, for a run
        that was saved, ``file`` (its netCDF result).
    """

    def __init__(self, rows: list[dict]) -> None:
        self.rows = list(rows)
        self._loaded: dict[str, xr.Dataset] = {}

    def row(self, scenario: str, method: int | str) -> dict | None:
        """The row of one cell, None if it was not run.

        Parameters
        ----------
        scenario : str
            Scenario name.
        method : int or str
            Method spec.

        Returns
        -------
        dict or None
        """
        return next((r for r in self.rows if r["scenario"] == scenario and r["method"] == method),
                    None)

    def dataset(self, scenario: str, method: int | str) -> xr.Dataset | None:
        """The stored run of one cell (read on first use, then kept), None if none was saved.

        Parameters
        ----------
        scenario : str
            Scenario name.
        method : int or str
            Method spec.

        Returns
        -------
        xarray.Dataset or None
        """
        r = self.row(scenario, method)
        if r is None or "file" not in r:
            return None
        path = str(r["file"])
        if path not in self._loaded:
            self._loaded[path] = load_result(path)
        return self._loaded[path]


def _stored(rows: list[dict] | StoredRuns) -> StoredRuns:
    return rows if isinstance(rows, StoredRuns) else StoredRuns(rows)


def _pu(ds: xr.Dataset) -> dict:
    p = params_of(ds)
    return {"U": p.U_base, "I": p.I_base, "E": p.E_arm_nom, "S": p.S_n, "Udc": p.U_dc,
            "N": p.N}


def _shade(ax, ts: float, tc: float) -> None:
    ax.axvspan(ts, tc, color="0.9", zorder=0, lw=0)


def energy_figure(rows: list[dict], scenario: str, timing: str, title: str) -> plt.Figure:
    """E_{u->l}^k (notch-filtered) per method, one panel per method (paper Figs. 4, 7, 9-16).

    Parameters
    ----------
    rows : list of dict or StoredRuns
        Rows of the comparison (``mmcsim reproduce``): ``scenario``, ``method`` and, for a run
        that was saved, ``file`` (its netCDF result); or :class:`StoredRuns` over them, whose
        runs are read once for all the figures drawn from it.
    scenario : str
        Scenario name of the runs to draw.
    timing : {"short", "paper"}
        Fault timing of the runs (sets the time axis).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    runs = _stored(rows)
    ts, tc, te = TIMINGS[timing]
    methods = sorted({r["method"] for r in runs.rows if r["scenario"] == scenario})
    fig, axes = plt.subplots(len(methods), 1, figsize=(7.5, 1.6 * len(methods) + 0.6),
                             sharex=True, squeeze=False)
    for ax, m in zip(axes[:, 0], methods, strict=True):
        ds = runs.dataset(scenario, m)
        _shade(ax, ts, tc)
        if ds is None:
            continue
        b = _pu(ds)
        for k in range(3):
            ax.plot(ds.time, ds["E_ul_f"].values[:, k] / b["E"], color=PHASE_COLORS[k], lw=1,
                    label=f"$E_{{u\\to l}}^{'abc'[k]}$")
        r = runs.row(scenario, m)
        txt = f"Method {m}: {r['sim_outcome']}"
        if r["tripped"]:
            ax.axvline(r["trip_time_s"], color="k", ls="--", lw=0.8)
            txt += (f" at {r['trip_time_s']:.3f} s, {r['trip_after_fault_s']:.3f} s after "
                    f"inception ({r['trip_cause']})")
        ax.set_title(txt, fontsize=8, loc="left")
        ax.set_ylabel("pu of $E_{arm,n}$", fontsize=8)
        ax.grid(alpha=0.3)
        ax.set_xlim(0, te)
    axes[0, 0].legend(fontsize=7, ncol=3, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def u0_figure(rows: list[dict], scenario: str, timing: str, title: str) -> plt.Figure:
    """U_diff^0DC and its bound per method (paper Figs. 5 and 8).

    Parameters
    ----------
    rows : list of dict or StoredRuns
        Rows of the comparison (``mmcsim reproduce``): ``scenario``, ``method`` and, for a run
        that was saved, ``file`` (its netCDF result); or :class:`StoredRuns` over them, whose
        runs are read once for all the figures drawn from it.
    scenario : str
        Scenario name of the runs to draw.
    timing : {"short", "paper"}
        Fault timing of the runs (sets the time axis).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    runs = _stored(rows)
    ts, tc, te = TIMINGS[timing]
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    _shade(ax, ts, tc)
    for m in (1, 2, 3, 4):
        ds = runs.dataset(scenario, m)
        if ds is None:
            continue
        ax.plot(ds.time, ds["U0dc"].values / 1e3, lw=1, label=f"Method {m}")
        ax.plot(ds.time, ds["U0dc_max"].values / 1e3, lw=0.6, ls=":", color="0.4")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("$U_{diff}^{0DC}$ (kV)")
    ax.set_xlim(0, te)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title + " (dotted: saturation bound)", fontsize=9)
    fig.tight_layout()
    return fig


def power_balance_figure(rows: list[dict], scenario: str, method: int, timing: str
                         ) -> plt.Figure:
    """Vertical power decomposition (paper Fig. 6): U_diff^0DC part, AC part, total.

    Parameters
    ----------
    rows : list of dict or StoredRuns
        Rows of the comparison (``mmcsim reproduce``): ``scenario``, ``method`` and, for a run
        that was saved, ``file`` (its netCDF result); or :class:`StoredRuns` over them, whose
        runs are read once for all the figures drawn from it.
    scenario : str
        Scenario name of the run to draw.
    method : int
        Reference method of the run to draw.
    timing : {"short", "paper"}
        Fault timing of the runs (sets the time axis).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from mmcsim.refcalc.vertical import delivered_power

    ts, tc, te = TIMINGS[timing]
    ds = _stored(rows).dataset(scenario, method)
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 6), sharex=True)
    if ds is None:
        return fig
    b = _pu(ds)
    Z_arm = params_of(ds).Z_arm
    n = ds.time.size

    def c(name):
        return ds[name + "_re"].values + 1j * ds[name + "_im"].values

    Ud_p, Ud_n, Is_p, Is_n = c("U_diff_pos"), c("U_diff_neg"), c("I_s_pos"), c("I_s_neg")
    Ip, In = c("I_sum_pos"), c("I_sum_neg")
    Ug_p, Ug_n = c("U_g_pos"), c("U_g_neg")
    idc = ds["I_dc_ref"].values
    u0 = ds["U0dc"].values
    p_ac = np.zeros((n, 3))
    for i in range(n):
        # AC part as the identity gives it (Method 4's voltages, which are the physical ones)
        p_ac[i] = delivered_power(4, Ug_p[i], Ug_n[i], Ud_p[i], Ud_n[i], Is_p[i], Is_n[i],
                                  Z_arm, Ip[i], In[i], None, 0.0)
    p_u0 = -2.0 * u0[:, None] * idc
    for k, ax in enumerate(axes):
        _shade(ax, ts, tc)
        ax.plot(ds.time, (p_ac[:, k] + p_u0[:, k]) / b["S"], color="tab:blue", lw=1,
                label="total")
        ax.plot(ds.time, p_ac[:, k] / b["S"], color="tab:red", lw=0.8, label="AC part")
        ax.plot(ds.time, p_u0[:, k] / b["S"], color="tab:green", lw=0.8,
                label="$-2U_{diff}^{0DC}I_{sum}^{kDC}$")
        ax.set_ylabel(f"$P_{{u\\to l}}^{'abc'[k]}$ (pu of $S_n$)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"Vertical power transfer, {scenario}, Method {method}", fontsize=9)
    fig.tight_layout()
    return fig


def waveform_figure(rows: list[dict], scenario: str, method: int, timing: str, title: str
                    ) -> plt.Figure:
    """Converter waveforms at fault inception (a) and clearance (b) (paper Figs. 17, 18, 20).

    Parameters
    ----------
    rows : list of dict or StoredRuns
        Rows of the comparison (``mmcsim reproduce``): ``scenario``, ``method`` and, for a run
        that was saved, ``file`` (its netCDF result); or :class:`StoredRuns` over them, whose
        runs are read once for all the figures drawn from it.
    scenario : str
        Scenario name of the run to draw.
    method : int
        Reference method of the run to draw.
    timing : {"short", "paper"}
        Fault timing of the runs (sets the time axis).
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ts, tc, te = TIMINGS[timing]
    ds = _stored(rows).dataset(scenario, method)
    fig, axes = plt.subplots(5, 2, figsize=(10, 9), sharex="col")
    if ds is None:
        return fig
    b = _pu(ds)
    for col, t0 in enumerate((ts, tc)):
        w = ds.sel(time=slice(t0 - 0.04, t0 + 0.1))
        t = w.time.values
        ax = axes[:, col]
        ug = ax[0].plot(t, w["u_g"].values / (np.sqrt(2) * b["U"]))
        ax[0].set_ylabel("$u_g$ (pu of $\\sqrt{2}U_{base}$)")
        ax[1].plot(t, w["i_s"].values / (np.sqrt(2) * b["I"]))
        ax[1].set_ylabel("$i_s$ (pu of $\\sqrt{2}I_{base}$)")
        ua = ax[2].plot(t, w["u_arm"].values / 1e3, lw=0.7)
        ax[2].set_ylabel("$u_{u,l}$ (kV)")
        ax[3].plot(t, w["i_arm"].values / (np.sqrt(2) * b["I"]), lw=0.7)
        ax[3].set_ylabel("$i_{u,l}$ (pu of $\\sqrt{2}I_{base}$)")
        p = np.sum(w["u_g"].values * w["i_s"].values, axis=1) / b["S"]
        ax[4].plot(t, p, label="$p_{ac}$ (pu of $S_n$)")
        ax[4].plot(t, w["i_dc"].values / (b["S"] / b["Udc"]), label="$i_{dc}$ (pu of $S_n/U_{dc}$)")
        ax[4].legend(fontsize=7, loc="upper right")
        ax[4].set_xlabel("time (s)")
        if col == 1:
            ax[0].legend(ug, ["a", "b", "c"], fontsize=7, ncol=3, loc="upper right")
            ax[2].legend(ua, ["ua", "ub", "uc", "la", "lb", "lc"], fontsize=6, ncol=6,
                         loc="upper right")
        for a in ax:
            a.axvline(t0, color="k", lw=0.6, ls="--")
            a.grid(alpha=0.3)
        ax[0].set_title("(a) fault inception" if col == 0 else "(b) fault clearance",
                        fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def draw_all(rows: list[dict], out: Path, timing: str) -> dict[str, str]:
    """Draw every figure that the runs in ``rows`` allow.

    Parameters
    ----------
    rows : list of dict
        Rows of the comparison (``mmcsim reproduce``): ``scenario``, ``method`` and, for a run
        that was saved, ``file`` (its netCDF result).
    out : Path
        Output folder; each figure is written as ``<label>.png`` (``:`` replaced by ``_``).
    timing : {"short", "paper"}
        Fault timing of the runs (sets the time axis).

    Returns
    -------
    dict
        Figure label (``"fig:energy_ACsing"``, ...) -> file path.
    """
    out = Path(out)
    have = {r["scenario"] for r in rows}
    figs: dict[str, str] = {}

    def save(label: str, fig: plt.Figure) -> None:
        path = out / (label.replace(":", "_") + ".png")
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
        plt.close(fig)
        figs[label] = str(path)

    def stored(scenario: str) -> StoredRuns:
        # one scenario's runs, read once for all its figures and let go after them
        return StoredRuns([r for r in rows if r["scenario"] == scenario])

    if "ac_C" in have:
        runs = stored("ac_C")
        save("fig:energy_ACsing", energy_figure(runs, "ac_C", timing,
                                                "Energy mismatch, AC-grid singular sag C"))
        save("fig:Udiff_0DC_ACsing", u0_figure(runs, "ac_C", timing,
                                               "U_diff^0DC, AC-grid singular sag C"))
        save("fig:power_balance", power_balance_figure(runs, "ac_C", 4, timing))
    if "internal_C" in have:
        runs = stored("internal_C")
        save("fig:energy_internal", energy_figure(runs, "internal_C", timing,
                                                  "Energy mismatch, internal singular sag C"))
        save("fig:Udiff_0_INTsing", u0_figure(runs, "internal_C", timing,
                                              "U_diff^0DC, internal singular sag C"))
        save("fig:internal_waveforms", waveform_figure(
            runs, "internal_C", 4, timing, "Internal singular sag C, Method 4"))
    for x in SAG_LETTERS[1:]:
        if f"ac_{x}" in have:
            save(f"fig:energy_AC_{x}", energy_figure(
                rows, f"ac_{x}", timing, f"Energy mismatch, AC-grid singular sag {x}"))
    for x in SAG_LETTERS[1:]:
        if f"internal_{x}" in have:
            save(f"fig:energy_internal_{x}", energy_figure(
                rows, f"internal_{x}", timing, f"Energy mismatch, internal singular sag {x}"))
    for dev, lab in (("dev5", "5"), ("dev10", "10")):
        name = f"internal_D_{dev}"
        if name in have:
            runs = stored(name)
            save(f"fig:internal_waveforms_error{lab}", waveform_figure(
                runs, name, 4, timing, f"Internal singular D, +-{lab} % arm impedances, M4"))
            save(f"fig:energy_{lab}e", energy_figure(
                runs, name, timing, f"Energy mismatch, +-{lab} % arm impedances"))
    return figs
