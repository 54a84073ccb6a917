"""Figures of simulation results in one house style.

Every ``plot_*`` function draws into an optional ``ax`` (a new figure otherwise), never calls
``plt.show()``, shades the fault window, marks a trip, labels per-unit axes with their base and
returns a :class:`PlotHandles` (figure, axes, the lines by label, the fault patch). Inputs are a
result dataset or a :class:`mmcsim.results.Result` (duck-typed: this module never imports the
results package, whose ``Result.plot`` delegates here through :func:`plot_result`).

Per-unit bases (``docs/user-guide.md``): grid voltages in pu of the peak phase voltage
sqrt(2) U_n/sqrt(3); grid and arm currents in pu of the rated peak current sqrt(2) I_base; arm
voltages in pu of U_dc; submodule voltages in pu of U_dc/N; energies in pu of the nominal arm
energy E_arm,n = 1/2 (C_SM/N) U_dc^2; U_diff^0DC in kV.
"""

from __future__ import annotations

import contextlib
import math
import textwrap
from collections.abc import Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import xarray as xr

from mmcsim.io.dataset import as_dataset, config_of, fault_window, method_title, params_of

if TYPE_CHECKING:  # pragma: no cover
    from mmcsim.results import Result

#: House style (matplotlib rcParams), applied by :func:`house_style`.
STYLE: dict[str, Any] = {
    "figure.dpi": 110,
    "savefig.dpi": 150,
    "savefig.bbox": "tight",
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.titleweight": "bold",
    "axes.titlelocation": "left",
    "axes.labelsize": 9,
    "axes.grid": True,
    "grid.alpha": 0.35,
    "grid.linewidth": 0.6,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "lines.linewidth": 1.2,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
}
#: Colours of phases a, b, c (upper arms solid, lower arms dashed).
PHASE_COLORS = {"a": "#d62728", "b": "#2a9d3f", "c": "#1f5fb4"}
#: Colours of compared methods 0-5 and of extra series.
SERIES_COLORS = ("#6c6c6c", "#e07b00", "#7b3fb5", "#1f9eb4", "#111111", "#c2185b", "#b5651d")
FAULT_COLOR = "#f2b880"
TRIP_COLOR = "#b00020"


class PlotHandles(NamedTuple):
    """What a plot function drew.

    Attributes
    ----------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes
    lines : dict of str to matplotlib.lines.Line2D
        The data lines by legend label.
    fault : matplotlib.patches.Patch or None
        The shaded fault window (None without a fault in the plotted range).
    """

    fig: Any
    ax: Any
    lines: dict
    fault: Any


@contextlib.contextmanager
def house_style() -> Iterator[None]:
    """Context manager applying :data:`STYLE`."""
    import matplotlib.pyplot as plt

    with plt.rc_context(STYLE):
        yield


_ds = as_dataset


def _axes(ax, figsize=(6.4, 3.2)):
    import matplotlib.pyplot as plt

    if ax is not None:
        return ax.figure, ax
    with house_style():
        fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    return fig, ax


def _style_axes(ax) -> None:
    """Apply the house style to axes created outside :func:`house_style`."""
    from matplotlib.ticker import MaxNLocator

    ax.grid(True, alpha=STYLE["grid.alpha"], linewidth=STYLE["grid.linewidth"])
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    # at most ~7 time ticks: labels such as 0.165 never run into each other on narrow panels
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6, steps=[1, 2, 2.5, 5, 10]))


def shade_fault(ax, ds: xr.Dataset | Result, label: str = "fault", mark_trip: bool = True):
    """Shade the fault window of a result on ``ax``; mark a trip with a vertical line.

    Parameters
    ----------
    ax : Axes
        Axes with time in s on the x axis.
    ds : Dataset or Result
        The run.
    label : str
        Legend label of the shaded window.
    mark_trip : bool
        Draw a vertical line at the trip time of a tripped run.

    Returns
    -------
    matplotlib.patches.Patch or None
        The fault patch.
    """
    ds = _ds(ds)
    win = _shown_window(ds)
    patch = None
    if win is not None:
        patch = ax.axvspan(win[0], win[1], color=FAULT_COLOR, alpha=0.28, lw=0, zorder=0,
                           label=label)
    if mark_trip and int(ds.attrs.get("tripped", 0)):
        import textwrap

        t = float(ds.attrs.get("stop_time_s", np.nan))
        cause = str(ds.attrs.get("trip_cause", "")).strip()
        ax.axvline(t, color=TRIP_COLOR, ls=":", lw=1.2, zorder=3,
                   label=textwrap.fill(f"trip: {cause}" if cause else "trip", 20))
    return patch


def _finish(fig, ax, ds, lines, title, ylabel, tlim, legend=True, ncol=1,
            inside=False, mark_trip=True) -> PlotHandles:
    patch = shade_fault(ax, ds, mark_trip=mark_trip)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, loc="left", fontsize=STYLE["axes.titlesize"],
                     fontweight=STYLE["axes.titleweight"])
    t = ds["time"].values
    if tlim is not None:
        ax.set_xlim(*tlim)
    elif t.size > 1:
        ax.set_xlim(float(t[0]), float(t[-1]))
    _style_axes(ax)
    if legend and lines and inside:
        ax.legend(loc="best", ncol=ncol, fontsize=STYLE["legend.fontsize"], frameon=True,
                  framealpha=0.85, edgecolor="none")
    elif legend and lines:
        _legend(ax, ncol)
    return PlotHandles(fig, ax, lines, patch)


def _legend(ax, ncol: int = 1):
    """Legend outside the axes on the right, top-aligned.

    It never covers the title (top left) or the data; a constrained-layout figure reserves
    its width. ``ncol`` columns (2 for the six arms: upper arms, then lower arms).
    """
    h, lab = ax.get_legend_handles_labels()
    ncol = max(1, min(ncol, len(h)))
    if ncol == 2:
        # column-major fill: data lines split in halves (ua ub uc | la lb lc), the extras
        # (fault, trip) below them, so each column keeps its own kind of entry
        n_data = len([x for x in lab if x != "fault" and not x.startswith("trip")])
        half = (n_data + 1) // 2
        pairs = list(zip(h, lab, strict=True))
        data, extra = pairs[:n_data], pairs[n_data:]
        order = data[:half] + extra[0::2] + data[half:] + extra[1::2]
        h, lab = [x[0] for x in order], [x[1] for x in order]
    return ax.legend(h, lab, loc="upper left", bbox_to_anchor=(1.01, 1.0), ncol=ncol,
                     fontsize=STYLE["legend.fontsize"] - 0.5, frameon=False, borderaxespad=0.0,
                     handlelength=1.6, columnspacing=0.9, handletextpad=0.4, labelspacing=0.35)


def _auto_tlim(ds: xr.Dataset, tlim):
    """Resolve a ``tlim`` argument into None or ``(t0, t1)``.

    ``"auto"``: waveforms around the fault or trip (:func:`_zoom`); ``"run"``: the whole run,
    but a tripped run from shortly before inception to the trip (:func:`_run_window`); None:
    the whole run; ``(t0, t1)`` as given.
    """
    if isinstance(tlim, str):
        if tlim == "auto":
            return _zoom(ds)
        if tlim == "run":
            return _run_window(ds)
        raise ValueError(f"parameter 'tlim' = {tlim!r} is not allowed: must be 'auto', 'run', "
                         "None (the whole run) or (t0, t1) in s")
    return tlim


def _run_window(ds: xr.Dataset):
    """Time window of the slow signals (energies, U_diff^0DC, submodule voltages).

    The whole run; for a run that tripped during a fault, the window from ``d`` before the
    inception (at least 0.1 s) to ``d/4`` after the trip (at least 20 ms), with ``d`` the
    time from inception to trip, so that the interval that decides the verdict fills about
    two thirds of the width however long the run was.
    """
    t = ds["time"].values
    if t.size < 2:
        return None
    win = fault_window(ds)
    if win is None or not int(ds.attrs.get("tripped", 0)):
        return None
    t0, t1 = float(t[0]), float(t[-1])
    ts = float(ds.attrs.get("stop_time_s", t1))
    d = ts - win[0]
    if d <= 0:
        return None
    return (max(t0, win[0] - max(0.1, d)), min(t1, ts + max(0.02, 0.25 * d)))


def _shown_window(ds: xr.Dataset) -> tuple[float, float] | None:
    """The fault window within the recorded time (None if it lies outside).

    A fault cleared after the run, even at ``t_clear = 1e308`` s, is shaded up to the last
    sample.
    """
    win = fault_window(ds)
    t = ds["time"].values
    if win is None or t.size == 0:
        return win
    t0, t1 = float(t[0]), float(t[-1])
    lo, hi = max(win[0], t0), min(win[1], t1)
    return (lo, hi) if hi > lo else None


def _mask(t: np.ndarray, tlim) -> np.ndarray:
    if tlim is None:
        return np.ones(t.size, dtype=bool)
    lo, hi = tlim
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return (t >= lo - dt) & (t <= hi + dt)


def _phase_lines(ax, ds, name, scale, tlim, label_fmt="{}") -> dict:
    t = ds["time"].values
    m = _mask(t, tlim)
    da = ds[name].transpose("time", "phase")
    lines = {}
    for k, ph in enumerate(ds["phase"].values):
        ph = str(ph)
        (ln,) = ax.plot(t[m], da.values[m, k] / scale, color=PHASE_COLORS.get(ph),
                        label=label_fmt.format(ph))
        lines[label_fmt.format(ph)] = ln
    return lines


def _arm_lines(ax, ds, name, scale, tlim) -> dict:
    t = ds["time"].values
    m = _mask(t, tlim)
    da = ds[name].transpose("time", "arm")
    lines = {}
    for k, arm in enumerate(ds["arm"].values):
        arm = str(arm)
        (ln,) = ax.plot(t[m], da.values[m, k] / scale, color=PHASE_COLORS.get(arm[1]),
                        ls="-" if arm[0] == "u" else "--", label=arm)
        lines[arm] = ln
    return lines


def plot_grid_voltage(ds: xr.Dataset | Result, ax=None, tlim="auto") -> PlotHandles:
    """Grid phase voltages u_g in pu of the peak rated phase voltage.

    Parameters
    ----------
    ds : Dataset or Result
        The run.
    ax : Axes, optional
        Axes to draw into (default: a new figure).
    tlim : "auto", None or (float, float)
        Time window: ``"auto"`` (default: a window around the fault inception, or the trip;
        these 50 Hz waveforms are unreadable over seconds), None (the whole run) or
        (t0, t1) in s.

    Returns
    -------
    PlotHandles
    """
    ds = _ds(ds)
    tlim = _auto_tlim(ds, tlim)
    p = params_of(ds)
    fig, ax = _axes(ax)
    base = math.sqrt(2.0) * p.U_base
    lines = _phase_lines(ax, ds, "u_g", base, tlim, "$u_{{g,{}}}$")
    return _finish(fig, ax, ds, lines, "Grid voltage",
                   f"$u_g$ [pu of {base / 1e3:.0f} kV]", tlim)


def plot_grid_current(ds: xr.Dataset | Result, ax=None, tlim="auto") -> PlotHandles:
    """Grid currents i_s in pu of the rated peak current.

    Parameters
    ----------
    ds : Dataset or Result
        The run.
    ax : Axes, optional
        Axes to draw into (default: a new figure).
    tlim : "auto", None or (float, float)
        Time window, as in :func:`plot_grid_voltage`.

    Returns
    -------
    PlotHandles
    """
    ds = _ds(ds)
    tlim = _auto_tlim(ds, tlim)
    p = params_of(ds)
    fig, ax = _axes(ax)
    base = math.sqrt(2.0) * p.I_base
    lines = _phase_lines(ax, ds, "i_s", base, tlim, "$i_{{s,{}}}$")
    return _finish(fig, ax, ds, lines, "Grid current",
                   f"$i_s$ [pu of {base / 1e3:.2f} kA]", tlim)


def plot_arm_currents(ds: xr.Dataset | Result, ax=None, tlim="auto") -> PlotHandles:
    """Arm currents (upper solid, lower dashed) in pu of the rated peak grid current.

    Parameters
    ----------
    ds : Dataset or Result
        The run.
    ax : Axes, optional
        Axes to draw into (default: a new figure).
    tlim : "auto", None or (float, float)
        Time window, as in :func:`plot_grid_voltage` (default: zoomed around the fault or
        trip).

    Returns
    -------
    PlotHandles
    """
    ds = _ds(ds)
    tlim = _auto_tlim(ds, tlim)
    p = params_of(ds)
    fig, ax = _axes(ax)
    base = math.sqrt(2.0) * p.I_base
    lines = _arm_lines(ax, ds, "i_arm", base, tlim)
    return _finish(fig, ax, ds, lines, "Arm currents",
                   f"$i_{{arm}}$ [pu of {base / 1e3:.2f} kA]", tlim, ncol=2)


def plot_arm_voltages(ds: xr.Dataset | Result, ax=None, tlim="auto",
                      which: str = "u_arm") -> PlotHandles:
    """Plot inserted arm voltages (``which="u_arm"``) or capacitor sums (``"v_sum"``), pu U_dc.

    Parameters
    ----------
    ds : Dataset or Result
        The run.
    ax : Axes, optional
        Axes to draw into (default: a new figure).
    tlim : "auto", None or (float, float)
        Time window, as in :func:`plot_grid_voltage` (default: zoomed around the fault or
        trip).
    which : {"u_arm", "v_sum"}
        Inserted arm voltages or arm capacitor voltage sums.

    Returns
    -------
    PlotHandles
    """
    ds = _ds(ds)
    tlim = _auto_tlim(ds, tlim)
    if which not in ("u_arm", "v_sum"):
        raise ValueError(f"parameter 'which' = {which!r} is not allowed: must be 'u_arm' or "
                         "'v_sum'")
    p = params_of(ds)
    fig, ax = _axes(ax)
    lines = _arm_lines(ax, ds, which, p.U_dc, tlim)
    title = "Inserted arm voltages" if which == "u_arm" else "Arm capacitor voltage sums"
    sym = "$u_{arm}$" if which == "u_arm" else r"$v_{C\Sigma}$"
    return _finish(fig, ax, ds, lines, title, f"{sym} [pu of {p.U_dc / 1e3:.0f} kV]", tlim,
                   ncol=2)


def plot_energies(ds: xr.Dataset | Result, ax=None, kind: str = "vertical",
                  filtered: bool = True, tlim="run") -> PlotHandles:
    """Energy imbalances in pu of the nominal arm energy.

    Parameters
    ----------
    ds : Dataset or Result
    ax : Axes, optional
    kind : {"vertical", "horizontal", "all"}
        E_u->l^k per phase; E_a->b and E_a->c; or both.
    filtered : bool
        Use the controller's notch-filtered energies (``*_f``, the 50/100 Hz ripple removed)
        when recorded; otherwise the instantaneous ones.
    tlim : "run", None or (float, float)
        Time window: ``"run"`` (default: the whole run, a tripped run zoomed from before
        the inception to the trip), None (the whole run) or (t0, t1) in s.
    """
    ds = _ds(ds)
    tlim = _auto_tlim(ds, tlim)
    if kind not in ("vertical", "horizontal", "all"):
        raise ValueError(f"parameter 'kind' = {kind!r} is not allowed: must be 'vertical', "
                         "'horizontal' or 'all'")
    p = params_of(ds)
    fig, ax = _axes(ax)
    En = p.E_arm_nom
    suf = "_f" if filtered and "E_ul_f" in ds else ""
    t = ds["time"].values
    m = _mask(t, tlim)
    lines: dict = {}
    if kind in ("vertical", "all"):
        lines.update(_phase_lines(ax, ds, "E_ul" + suf, En, tlim, r"$E_{{u\to l}}^{}$"))
    if kind in ("horizontal", "all"):
        for name, lab, ls in (("E_ab", r"$E_{a\to b}$", "-"), ("E_ac", r"$E_{a\to c}$", "--")):
            col = "#444444" if kind == "horizontal" else "#777777"
            (ln,) = ax.plot(t[m], ds[name + suf].values[m] / En, color=col, ls=ls, label=lab)
            lines[lab] = ln
    title = {"vertical": "Vertical energies", "horizontal": "Horizontal energies",
             "all": "Energy imbalances"}[kind]
    return _finish(fig, ax, ds, lines, title,
                   f"energy [pu of $E_{{arm,n}}$ = {En / 1e6:.2f} MJ]", tlim)


def plot_udiff0(ds: xr.Dataset | Result, ax=None, tlim="run") -> PlotHandles:
    """U_diff^0DC applied by the controller and its saturation bound, in kV.

    Parameters
    ----------
    ds : Dataset or Result
        The run.
    ax : Axes, optional
        Axes to draw into (default: a new figure).
    tlim : "run", None or (float, float)
        Time window: ``"run"`` (default: the whole run, a tripped run zoomed from before the
        inception to the trip), None (the whole run) or (t0, t1) in s.

    Returns
    -------
    PlotHandles
    """
    ds = _ds(ds)
    tlim = _auto_tlim(ds, tlim)
    fig, ax = _axes(ax)
    t = ds["time"].values
    m = _mask(t, tlim)
    lines = {}
    if "U0dc_max" in ds and np.nanmax(np.abs(ds["U0dc_max"].values)) > 0:
        ub = np.abs(ds["U0dc_max"].values[m]) / 1e3
        ax.fill_between(t[m], -ub, ub, color="#9aa5b1", alpha=0.22, lw=0, zorder=1,
                        label="bound")
        env = _cycle_min(t[m], ub, 1.0 / params_of(ds).f_n)
        (lb,) = ax.plot(t[m], env, color="#56606b", ls="--", lw=1.0,
                        label="bound, cycle min.")
        ax.plot(t[m], -env, color="#56606b", ls="--", lw=1.0)
        lines["bound, cycle min."] = lb
    (ln,) = ax.plot(t[m], ds["U0dc"].values[m] / 1e3, color="#111111", zorder=4,
                    label=r"$U_{diff}^{0DC}$")
    lines[r"$U_{diff}^{0DC}$"] = ln
    return _finish(fig, ax, ds, lines, r"$U_{diff}^{0DC}$", r"$U_{diff}^{0DC}$ [kV]", tlim)


def _cycle_min(t: np.ndarray, y: np.ndarray, period: float) -> np.ndarray:
    """Return the running minimum of y over one period (centred), NaN-safe."""
    if t.size < 2:
        return y
    w = max(1, int(round(period / float(np.median(np.diff(t))))))
    from scipy.ndimage import minimum_filter1d

    yy = np.where(np.isfinite(y), y, np.inf)
    out = minimum_filter1d(yy, size=w, mode="nearest")
    return np.where(np.isfinite(out), out, np.nan)


def plot_sm_spread(ds: xr.Dataset | Result, ax=None, tlim="run",
                   per_arm: bool = False) -> PlotHandles:
    """Submodule voltages in pu of U_dc/N, with the trip levels.

    Parameters
    ----------
    ds : Dataset or Result
    ax : Axes, optional
    tlim : "run", None or (float, float)
        Time window, as in :func:`plot_energies`.
    per_arm : bool
        False (default): the highest and lowest submodule voltage of the converter and the
        mean over all arms. True: per arm, the mean line and the min-max band of its
        submodules (with the arm-averaged model the band collapses onto the mean).
    """
    ds = _ds(ds)
    tlim = _auto_tlim(ds, tlim)
    p = params_of(ds)
    fig, ax = _axes(ax)
    base = p.U_dc / p.N
    t = ds["time"].values
    m = _mask(t, tlim)
    lines = {}
    ctrl = _control(ds)
    if not per_arm:
        hi = np.max(ds["v_max"].transpose("time", "arm").values[m], axis=1) / base
        lo = np.min(ds["v_min"].transpose("time", "arm").values[m], axis=1) / base
        mean = np.mean(ds["v_mean"].transpose("time", "arm").values[m], axis=1) / base
        period = 1.0 / p.f_n
        if t[m].size > 1 and t[m][-1] - t[m][0] > 10 * period:
            # long windows: the ripple would paint a solid band; draw cycle envelopes
            hi = -_cycle_min(t[m], -hi, period)
            lo = _cycle_min(t[m], lo, period)
        ax.fill_between(t[m], lo, hi, color="#9aa5b1", alpha=0.3, lw=0, zorder=1)
        for y, lab, col in ((hi, "highest", "#b5651d"), (mean, "mean", "#111111"),
                            (lo, "lowest", "#1f5fb4")):
            (ln,) = ax.plot(t[m], y, color=col, lw=1.0, label=lab)
            lines[lab] = ln
        for key, txt in (("v_sm_max", "over-voltage trip"), ("v_arm_min", "under-voltage trip")):
            if ctrl.get(key) is not None:
                lvl = float(ctrl[key])
                ax.axhline(lvl, color=TRIP_COLOR, lw=0.8, ls="-.", alpha=0.8)
                ax.annotate(f"{txt} {lvl:g} pu", (0.005, lvl), xycoords=("axes fraction", "data"),
                            xytext=(0, 2),
                            textcoords="offset points", fontsize=7, color=TRIP_COLOR)
        return _finish(fig, ax, ds, lines, "Submodule voltages",
                       f"$v_{{SM}}$ [pu of $U_{{dc}}/N$ = {base / 1e3:.2f} kV]", tlim)
    for k, arm in enumerate(ds["arm"].values):
        arm = str(arm)
        col = PHASE_COLORS.get(arm[1])
        lo = ds["v_min"].transpose("time", "arm").values[m, k] / base
        hi = ds["v_max"].transpose("time", "arm").values[m, k] / base
        ax.fill_between(t[m], lo, hi, color=col, alpha=0.18, lw=0)
        (ln,) = ax.plot(t[m], ds["v_mean"].transpose("time", "arm").values[m, k] / base,
                        color=col, ls="-" if arm[0] == "u" else "--", label=arm)
        lines[arm] = ln
    for key in ("v_sm_max", "v_arm_min"):
        if ctrl.get(key) is not None:
            ax.axhline(float(ctrl[key]), color=TRIP_COLOR, lw=0.8, ls="-.", alpha=0.7)
    return _finish(fig, ax, ds, lines, "Submodule voltages per arm",
                   f"$v_{{SM}}$ [pu of $U_{{dc}}/N$ = {base / 1e3:.2f} kV]", tlim, ncol=2)


def _control(ds: xr.Dataset) -> dict:
    return dict(config_of(ds).get("control", {}))


def _run_label(ds: xr.Dataset) -> tuple:
    cfg = config_of(ds)
    return (cfg.get("control", {}).get("method", "?"), str(cfg.get("name", "") or
                                                          ds.attrs.get("scenario", "")),
            str(cfg.get("sim", {}).get("model", "")))


def plot_method_comparison(
    results: Mapping[str, xr.Dataset | Result] | Sequence[xr.Dataset | Result],
    ax=None,
    quantity: str = "vertical",
    tlim="run",
) -> PlotHandles:
    """Compare runs (e.g. Methods 0-4 on one scenario) on one energy figure.

    Parameters
    ----------
    results : mapping of label to result, or sequence of results
        A sequence is labelled ``Method <k>`` from each run's configuration, with the
        scenario and model added when the runs differ in them.
    ax : Axes, optional
    quantity : {"vertical", "horizontal", "udiff0"}
        ``max_k |E_u->l^k|``, ``max(|E_a->b|, |E_a->c|)`` (filtered, pu of E_arm,n) or
        U_diff^0DC (kV).
    tlim : "run", None or (float, float)
        Time window: ``"run"`` (default: the whole runs; if every run tripped in its fault,
        from before the inception to the last trip), None (the whole runs) or (t0, t1) in s.

    Returns
    -------
    PlotHandles
        Every distinct fault window is shaded; a trip is marked by a cross on its line.
    """
    if not isinstance(results, Mapping):
        seq = list(results)
        keys = [_run_label(_ds(r)) for r in seq]
        vary_sc = len({k[1] for k in keys}) > 1
        vary_model = len({k[2] for k in keys}) > 1
        lab: dict = {}
        for r, (meth, name, model) in zip(seq, keys, strict=True):
            extra = [x for x, vary in ((name, vary_sc), (model, vary_model)) if vary and x]
            label = f"Method {meth}" + (f" ({', '.join(extra)})" if extra else "")
            while label in lab:
                label += "'"
            lab[label] = r
        results = lab
    if not results:
        raise ValueError("no results to compare")
    if quantity not in ("vertical", "horizontal", "udiff0"):
        raise ValueError(f"parameter 'quantity' = {quantity!r} is not allowed: must be "
                         "'vertical', 'horizontal' or 'udiff0'")
    dss = {label: _ds(r) for label, r in results.items()}
    if isinstance(tlim, str) and tlim == "run":
        wins = [_run_window(d) for d in dss.values()]
        tlim = None if any(w is None for w in wins) else (min(w[0] for w in wins),
                                                          max(w[1] for w in wins))
    fig, ax = _axes(ax)
    lines = {}
    for i, (label, d) in enumerate(dss.items()):
        En = params_of(d).E_arm_nom
        t = d["time"].values
        m = _mask(t, tlim)
        suf = "_f" if "E_ul_f" in d else ""
        if quantity == "vertical":
            y = np.max(np.abs(d["E_ul" + suf].values), axis=1) / En
        elif quantity == "horizontal":
            y = np.maximum(np.abs(d["E_ab" + suf].values), np.abs(d["E_ac" + suf].values)) / En
        else:
            y = d["U0dc"].values / 1e3
        col = SERIES_COLORS[i % len(SERIES_COLORS)]
        (ln,) = ax.plot(t[m], y[m], color=col, label=label)
        lines[label] = ln
        if int(d.attrs.get("tripped", 0)):
            ts = float(d.attrs.get("stop_time_s", np.nan))
            ax.plot([ts], [y[np.isfinite(y)][-1] if np.isfinite(y).any() else 0.0], "x",
                    color=col, ms=7, mew=2)
    ylabel = {"vertical": r"max$_k\,|E_{u\to l}^k|$ [pu of $E_{arm,n}$]",
              "horizontal": r"max $|E_{a\to b}|, |E_{a\to c}|$ [pu of $E_{arm,n}$]",
              "udiff0": r"$U_{diff}^{0DC}$ [kV]"}[quantity]
    what = {"vertical": "Vertical energy imbalance", "horizontal": "Horizontal energy imbalance",
            "udiff0": r"$U_{diff}^{0DC}$"}[quantity]
    keys = [_run_label(d) for d in dss.values()]
    names = sorted({k[1] for k in keys if k[1]})
    models = sorted({k[2] for k in keys if k[2]})
    where = ", ".join(names) + (f" ({', '.join(models)} model)" if models else "")
    title = f"{what} by method" + (f": {where}" if where else "")
    if any(int(d.attrs.get("tripped", 0)) for d in dss.values()):
        ax.plot([], [], "x", color="#444444", ms=7, mew=2, label="trip")
    first = next(iter(dss.values()))
    h = _finish(fig, ax, first, lines, textwrap.fill(title, 70), ylabel, tlim, ncol=1,
                mark_trip=False)
    # the other runs' fault windows, if they differ from the first one's
    seen = {_shown_window(first)}
    for d in list(dss.values())[1:]:
        w = _shown_window(d)
        if w is not None and w not in seen:
            seen.add(w)
            ax.axvspan(w[0], w[1], color=FAULT_COLOR, alpha=0.18, lw=0, zorder=0)
    if tlim is None:
        t_lo = min(float(d["time"].values[0]) for d in dss.values())
        t_hi = max(float(d["time"].values[-1]) for d in dss.values())
        ax.set_xlim(t_lo, t_hi)
    return h


def _zoom(ds: xr.Dataset, before: float = 0.04, after: float = 0.1):
    """Time window for 50 Hz waveforms: around the fault inception, or the trip.

    ``before`` s before and ``after`` s after the inception; a trip later than that window is
    shown instead in the ``before + after`` s up to it (plus 20 ms). Without a fault: the
    first ``after`` s.
    """
    win = fault_window(ds)
    t = ds["time"].values
    if t.size < 2:
        return None
    t0, t1 = float(t[0]), float(t[-1])
    if int(ds.attrs.get("tripped", 0)):
        ts = float(ds.attrs.get("stop_time_s", t1))
        if win is None or ts > win[0] + after:
            return (max(t0, ts - before - after), min(t1, ts + 0.02))
    if win is None:
        return (t0, min(t1, t0 + after))
    return (max(t0, win[0] - before), min(t1, win[0] + after))


def summary_figure(ds: xr.Dataset | Result, title: str | None = None):
    """Draw the seven-panel overview of a run.

    Grid voltage and current and (full width) the arm currents around the fault inception or
    the trip; vertical and horizontal energies, U_diff^0DC and submodule voltages over the
    whole run.

    Parameters
    ----------
    ds : Dataset or Result
        The run.
    title : str, optional
        Figure title (default: scenario, method, model and outcome of the run).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    ds = _ds(ds)
    with house_style():
        fig = plt.figure(figsize=(11, 11.5), layout="constrained")
        gs = fig.add_gridspec(4, 2)
        axs = [fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1]),
               fig.add_subplot(gs[1, :]),
               fig.add_subplot(gs[2, 0]), fig.add_subplot(gs[2, 1]),
               fig.add_subplot(gs[3, 0]), fig.add_subplot(gs[3, 1])]
    z = _zoom(ds)
    plot_grid_voltage(ds, ax=axs[0], tlim=z)
    plot_grid_current(ds, ax=axs[1], tlim=z)
    plot_arm_currents(ds, ax=axs[2], tlim=z)
    plot_energies(ds, ax=axs[3], kind="vertical")
    plot_energies(ds, ax=axs[4], kind="horizontal")
    plot_udiff0(ds, ax=axs[5])
    plot_sm_spread(ds, ax=axs[6])
    _suptitle(fig, title or _title(ds))
    return fig


def energies_figure(ds: xr.Dataset | Result, title: str | None = None):
    """Two panels: vertical and horizontal energy imbalances (filtered).

    Parameters
    ----------
    ds : Dataset or Result
        The run.
    title : str, optional
        Figure title (default: scenario, method, model and outcome of the run).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    ds = _ds(ds)
    with house_style():
        fig, axs = plt.subplots(2, 1, figsize=(7, 5.6), sharex=True, layout="constrained")
    plot_energies(ds, ax=axs[0], kind="vertical")
    plot_energies(ds, ax=axs[1], kind="horizontal")
    axs[0].set_xlabel("")
    _suptitle(fig, title or _title(ds))
    return fig


def _suptitle(fig, text: str, fontsize: float = 11):
    """Left-aligned bold figure title, wrapped to the figure width (never wider than it)."""
    import textwrap

    width_pt = fig.get_figwidth() * 72.0
    per_line = max(20, int(width_pt / (0.6 * fontsize)))  # ~0.6 em per bold character
    lines = []
    for part in text.split("\n"):
        cur = ""
        for tok in part.split(" - "):  # break preferably between " - " separated parts
            cand = f"{cur} - {tok}" if cur else tok
            if len(cand) <= per_line or not cur:
                cur = cand
            else:
                lines.append(cur + " -")
                cur = tok
        lines += textwrap.wrap(cur, per_line) or [""]
    return fig.suptitle("\n".join(lines), fontsize=fontsize, fontweight="bold", x=0.01,
                        ha="left")


def _fmt_c(v) -> str:
    z = complex(*v) if isinstance(v, (list, tuple)) else complex(v)
    return f"{abs(z):.3g}∠{math.degrees(math.atan2(z.imag, z.real)):.0f}°"


def fault_text(fault: Mapping[str, Any] | None) -> str:
    """One line describing a run's fault from its configuration (``config["fault"]``).

    Parameters
    ----------
    fault : mapping or None
        The ``fault`` section of a resolved configuration.

    Returns
    -------
    str
        E.g. ``"Bollen sag C, V = 0 pu, phase a, 0.5-2 s"``; ``"no fault"``.
    """
    if not fault or fault.get("kind", "none") == "none":
        return "no fault"
    kind = fault["kind"]
    when = f"{float(fault.get('t_start', 0)):g}-{float(fault.get('t_clear', 0)):g} s"
    if kind == "bollen":
        what = (f"Bollen sag {fault.get('sag_type', '?')}, V = {float(fault.get('V', 0)):g} pu,"
                f" phase {fault.get('phase', 'a')}")
    elif kind == "internal_singular":
        what = (f"internal singular sag {fault.get('sag_type', '?')}, "
                f"phase {fault.get('phase', 'a')}")
    else:
        what = (f"sequence sag U+ = {_fmt_c(fault.get('u_pos', 1.0))}, "
                f"U- = {_fmt_c(fault.get('u_neg', 0.0))}")
        if fault.get("u_zero") and complex(*fault["u_zero"]) != 0:
            what += f", U0 = {_fmt_c(fault['u_zero'])}"
        if fault.get("i_s_pos") is not None:
            what += f", I_s+ = {_fmt_c(fault['i_s_pos'])}"
    return f"{what}, {when}"


def _title(ds: xr.Dataset) -> str:
    """Figure title: scenario, its fault, method, model; a trip on its own line.

    The fault is described from the resolved configuration, not from the base scenario's
    description (which a scenario file may have changed).
    """
    cfg = config_of(ds)
    try:
        fault = fault_text(cfg["fault"]) if "fault" in cfg else cfg.get("description", "")
        head = (f"{cfg.get('name', '')}: {fault} - {method_title(cfg['control']['method'])}, "
                f"{cfg['sim']['model']} model")
    except (KeyError, TypeError):
        head = str(ds.attrs.get("scenario", "mmcsim result"))
    if int(ds.attrs.get("tripped", 0)):
        head += (f"\nTRIPPED at {float(ds.attrs.get('stop_time_s', 0)):.3f} s "
                 f"({ds.attrs.get('trip_cause', '')})")
    return head


def save_figure(fig, path) -> None:
    """Save a figure atomically (format from the extension) and close it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or Path
        File to write; its suffix gives the format (default ``png``).
    """
    import os
    from pathlib import Path

    import matplotlib.pyplot as plt

    from mmcsim.io._atomic import atomic_path

    path = Path(path)
    fmt = path.suffix.lstrip(".") or "png"
    with atomic_path(path) as tmp, house_style():
        fig.savefig(tmp, format=fmt)
    plt.close(fig)
    os.utime(path)


#: Plot kinds of :func:`plot_result` (and ``Result.plot``).
RESULT_PLOT_KINDS = ("summary", "energies", "vertical", "horizontal", "udiff0", "grid_voltage",
                     "grid_current", "arm_currents", "arm_voltages", "spread")


def plot_result(res: xr.Dataset | Result, kind: str = "summary", ax=None, **kw: Any):
    """Draw one of the standard figures of a run (the body of ``Result.plot``).

    Parameters
    ----------
    res : Result or xarray.Dataset
        The run.
    kind : str
        One of :data:`RESULT_PLOT_KINDS`.
    ax : matplotlib.axes.Axes, optional
        Draw into this axes (single-panel kinds only).
    **kw
        Passed to the plot function.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if kind in ("summary", "energies"):
        if ax is not None:
            raise ValueError(f"plot kind {kind!r} draws its own figure: do not pass ax")
        return (summary_figure if kind == "summary" else energies_figure)(res, **kw)
    funcs = {
        "vertical": lambda a: plot_energies(res, ax=a, kind="vertical", **kw),
        "horizontal": lambda a: plot_energies(res, ax=a, kind="horizontal", **kw),
        "udiff0": lambda a: plot_udiff0(res, ax=a, **kw),
        "grid_voltage": lambda a: plot_grid_voltage(res, ax=a, **kw),
        "grid_current": lambda a: plot_grid_current(res, ax=a, **kw),
        "arm_currents": lambda a: plot_arm_currents(res, ax=a, **kw),
        "arm_voltages": lambda a: plot_arm_voltages(res, ax=a, **kw),
        "spread": lambda a: plot_sm_spread(res, ax=a, **kw),
    }
    if kind not in funcs:
        raise ValueError(f"parameter 'kind' = {kind!r} is not allowed: must be one of "
                         f"{list(RESULT_PLOT_KINDS)}")
    fig = funcs[kind](ax).fig
    if ax is None:  # a figure of its own says which run it shows
        _suptitle(fig, _title(_ds(res)), fontsize=9)
    return fig
