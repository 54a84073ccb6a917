r"""Fault-survival maps of a sweep, with the analytic conditioning of each method beside them.

Two kinds of map, chosen from the sweep's axes:

- ``"sequence"`` (axes ``neg_ratio`` and ``neg_angle_deg``): a polar map in the plane of
  :math:`U^-/U^+` (radius :math:`|U^-|/|U^+|`, angle of :math:`U^-` relative to :math:`U^+`);
- ``"vphase"`` (axis ``fault.V``, optionally ``fault.phase`` and ``fault.sag_type``): retained
  voltage against the symmetric (faulted) phase, one figure per sag type.

Each cell is coloured by the run's outcome: *survives* (green), *drifts* (sustained vertical
energy drift at clearance, amber), *trips* (red shades by the trip time after inception),
*blow-up* (numerical bound, purple) or *error* (grey). Beside every map the reciprocal condition
number :math:`\sigma_{min}/\sigma_{max}` of that method's matrix (``mmcsim.refcalc``), evaluated
on the same axes from the grid-voltage phasors in the PLL frame (:math:`U_g^+` real), the grid
current the controller would inject (the prescribed FRT current, else the P/Q references
limited to ``i_lim``) and :math:`U_{diff} = U_g + Z_{eq} I_s`, :math:`I_s^- = 0`; the outline
of the tripped cells is drawn over it. The paper's singular points are marked on both panels:
the AC-grid singular sags (Bollen C-G at V = 0) and, where the map's :math:`|U^+|` and FRT
current match theirs, the internal singular sags (eq. int_sing).
"""

from __future__ import annotations

import cmath
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mmcsim.faults import BollenSag, internal_singular
from mmcsim.io.dataset import method_title
from mmcsim.methods import method_key, resolve_method
from mmcsim.refcalc.conditioning import controller_current
from mmcsim.results.outcomes import BLOW_UP, DRIFTS, ERROR, OUTCOMES, SURVIVES, TRIPS

_OUT_COLORS = {SURVIVES: "#4daf4a", DRIFTS: "#ffbf00", BLOW_UP: "#984ea3", ERROR: "#bdbdbd"}
#: Colour code of a trip (drawn apart, shaded by its trip time).
_TRIP_CODE = OUTCOMES.index(TRIPS)
RCOND_FLOOR = 1e-8
#: Lower end of the conditioning colour scale (log10): the distance to a singular set enters
#: sigma_min linearly, so a few 1e-3 already means "on the singular set" at map resolution.
RCOND_VMIN = -3.0
MAX_FIGURES = 24


# ----------------------------------------------------------------------------- singular sags
def singular_points(u_pos: float | None = None, i_s: complex | None = None,
                    tol: float = 1e-3) -> dict[str, list[tuple[float, float, str]]]:
    """List the paper's singular sags as ``(|U-|/|U+|, angle of U- to U+ in deg, label)``.

    Parameters
    ----------
    u_pos : float, optional
        :math:`|U^+|` of the map; internal singular sags are listed only if theirs matches.
    i_s : complex, optional
        FRT current of the map; internal singular sags are listed only if theirs matches.
    tol : float
        Matching tolerance (pu).

    Returns
    -------
    dict
        ``"ac"`` and ``"internal"`` lists.
    """
    ac, internal = [], []
    for typ, ph in itertools.product("CDEFG", "abc"):
        up, un, _ = BollenSag(typ, 0.0, ph).sequence_pu()
        ac.append((abs(un) / abs(up), math.degrees(cmath.phase(un / up)) % 360.0,
                   f"{typ}{ph}"))
        s = internal_singular(typ, ph)
        a, b, _ = s.sequence_pu()
        if u_pos is not None and abs(abs(a) - u_pos) > tol:
            continue
        if i_s is None or abs(complex(i_s) - s.i_s_pos) > tol:
            continue
        internal.append((abs(b) / abs(a), math.degrees(cmath.phase(b / a)) % 360.0,
                         f"{typ}{ph}"))

    def dedup(pts):
        seen, out = {}, []
        for r, ang, lab in pts:
            key = (round(r, 6), round(ang, 3) % 360.0)
            if key in seen:
                seen[key][2].append(lab)
            else:
                seen[key] = [r, ang, [lab]]
                out.append(seen[key])
        return [(r, ang, "/".join(labs)) for r, ang, labs in out]

    return {"ac": dedup(ac), "internal": dedup(internal)}


# ----------------------------------------------------------------------------- helpers
def _edges(v: np.ndarray, periodic: float | None = None) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if v.size == 1:
        h = 0.5 * (abs(v[0]) * 0.1 or 0.05)
        return np.array([v[0] - h, v[0] + h])
    mid = 0.5 * (v[1:] + v[:-1])
    first = v[0] - (mid[0] - v[0])
    last = v[-1] + (v[-1] - mid[-1])
    if periodic is not None:
        gap = (v[0] + periodic - v[-1]) / 2
        first, last = v[0] - gap, v[-1] + gap
    return np.concatenate([[first], mid, [last]])


def _fill_grid(df, xkey: str, ykey: str, xs: list, ys: list) -> tuple[np.ndarray, np.ndarray]:
    code = np.full((len(ys), len(xs)), -1, dtype=int)
    delay = np.full((len(ys), len(xs)), np.nan)
    xi = {x: i for i, x in enumerate(xs)}
    yi = {y: i for i, y in enumerate(ys)}
    for _, r in df.iterrows():
        i, j = yi.get(r[ykey]), xi.get(r[xkey])
        if i is None or j is None:
            continue
        code[i, j] = OUTCOMES.index(r["outcome"] if r["outcome"] in OUTCOMES else ERROR)
        delay[i, j] = r["trip_delay_s"] if r["outcome"] == TRIPS else np.nan
    return code, delay


def _draw_outcomes(ax, X, Y, code, delay, vmax):
    from matplotlib.colors import ListedColormap

    cat = np.ma.masked_where((code < 0) | (code == _TRIP_CODE), code)
    cmap = ListedColormap([_OUT_COLORS.get(o, "white") for o in OUTCOMES])
    ax.pcolormesh(X, Y, cat, cmap=cmap, vmin=-0.5, vmax=len(OUTCOMES) - 0.5, shading="flat",
                  edgecolors="face", linewidth=0)
    trip = np.ma.masked_where(code != _TRIP_CODE, delay)
    return ax.pcolormesh(X, Y, trip, cmap=_trip_cmap(), vmin=0.0, vmax=vmax, shading="flat")


def _trip_cmap():
    """Dark red (early trip) to salmon (late trip): never close to white or to the greens."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap

    return ListedColormap(colormaps["Reds_r"](np.linspace(0.0, 0.62, 256)), name="trips")


def _legend_handles(bound: bool = False):
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    h = [Patch(color=_OUT_COLORS[SURVIVES], label=SURVIVES),
         Patch(color=_OUT_COLORS[DRIFTS], label=f"{DRIFTS} (sustained vertical drift)"),
         Patch(color="#cb181d", label=f"{TRIPS} (shade: trip time)"),
         Patch(color=_OUT_COLORS[BLOW_UP], label="numerical blow-up"),
         Patch(color=_OUT_COLORS[ERROR], label="run failed")]
    h += [Line2D([], [], ls="none", marker="X", ms=8, mfc="white", mec="black",
                 label="AC-grid singular sag (Bollen C-G, V = 0)"),
          Line2D([], [], ls="none", marker="D", ms=6, mfc="cyan", mec="black",
                 label="internal singular sag (eq. int_sing)"),
          Line2D([], [], color="red", lw=1.2, label="outline of tripped runs (conditioning)")]
    if bound:
        h += [Line2D([], [], color="black", lw=2.0, label="physical bound: survivable "
                     "inside (all degrees of freedom)"),
              Line2D([], [], color="black", lw=1.4, ls="--", label="bound with Methods 0-5's "
                     "degrees of freedom (I+-, I_dc, U_diff^0DC)")]
    return h


def _bound_grid(df, xkey: str, ykey: str, xs: list, ys: list, dof: str) -> np.ndarray | None:
    """1 where the bound over ``dof`` certifies a point not survivable, 0 survivable, else NaN.

    Not survivable: no balanced steady state within the limits (``infeasible``) or no
    correcting power in some direction (``no margin``).
    """
    col = f"{dof}_status"
    if df is None or col not in df:
        return None
    g = np.full((len(ys), len(xs)), np.nan)
    xi = {x: i for i, x in enumerate(xs)}
    yi = {y: i for i, y in enumerate(ys)}
    for _, r in df.iterrows():
        i, j = yi.get(r[ykey]), xi.get(r[xkey])
        if i is None or j is None or not isinstance(r[col], str):
            continue
        g[i, j] = {"survivable": 0.0, "infeasible": 1.0, "no margin": 1.0}.get(r[col], np.nan)
    return g


def _bound_text(df) -> str:
    """Title line: survivable points of the physical bound and of the Methods' DOF bound."""
    if df is None or "all_status" not in df:
        return ""
    one = df.drop_duplicates("index") if "control.method" not in df else df[
        df["control.method"] == df["control.method"].iloc[0]]
    n = len(one)
    parts = []
    for dof, label in (("all", "physical bound"), ("methods", "Methods 0-5's DOF")):
        col = f"{dof}_status"
        if col in one:
            parts.append(f"{label}: {int((one[col] == 'survivable').sum())} of {n} points "
                         "survivable")
    return "\n" + "; ".join(parts)


def _outline_polar(ax, grid, angles, ratios, **kw) -> None:
    if grid is None:
        return
    g = np.nan_to_num(grid, nan=0.0)
    if not g.any() or g.all() or len(ratios) < 2 or len(angles) < 2:
        return
    tc = np.radians(np.array(list(angles) + [angles[0] + 360.0]))
    gg = np.concatenate([g, g[:, :1]], axis=1)
    TC, RC = np.meshgrid(tc, np.array(ratios))
    ax.contour(TC, RC, gg, levels=[0.5], colors="black", **kw)


def map_kind(axes: list[str]) -> str:
    """``"sequence"`` or ``"vphase"`` from the axis names of a sweep.

    Parameters
    ----------
    axes : list of str
        The sweep's axis names.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        If the sweep has neither pair of map axes.
    """
    if "neg_ratio" in axes and "neg_angle_deg" in axes:
        return "sequence"
    if "fault.V" in axes:
        return "vphase"
    raise ValueError(f"no map axes in {axes}: a survival map needs 'neg_ratio' and "
                     "'neg_angle_deg', or 'fault.V' (with optional 'fault.phase', "
                     "'fault.sag_type')")


# ----------------------------------------------------------------------------- figures
def _panel_grid(n_methods: int, polar: bool, wide: bool):
    import matplotlib.pyplot as plt

    pairs = 1 if n_methods == 1 else 2
    rows = math.ceil(n_methods / pairs)
    if polar:
        h = 3.6
    else:
        h = 1.9 if wide else 3.0
    w = 6.8 * pairs + (1.5 if pairs == 1 else 0.0)
    fig = plt.figure(figsize=(w, h * rows + 2.4), layout="constrained")
    top, bottom = fig.subfigures(2, 1, height_ratios=[h * rows + 0.4, 1.6])
    sub = top.subplots(rows, 2 * pairs, squeeze=False,
                       subplot_kw={"projection": "polar"} if polar else None)
    return fig, (top, bottom), sub, pairs


def _mark_polar(ax, pts, rmax):
    for r, ang, _ in pts["ac"]:
        if r <= rmax:
            ax.plot(math.radians(ang), r, "X", ms=8, mfc="white", mec="black", zorder=5)
    for r, ang, _ in pts["internal"]:
        if r <= rmax:
            ax.plot(math.radians(ang), r, "D", ms=6, mfc="cyan", mec="black", zorder=5)


def sequence_figure(df, info: dict, title_extra: str, path: Path, i_s: complex | None,
                    n_fine: int = 121, bound=None) -> Path:
    """Polar survival maps over (``|U-|/|U+|``, angle of U- to U+), conditioning beside.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of one slice of the sweep (all methods, the two map axes).
    info : dict
        ``study.json`` contents.
    title_extra : str
        Values of the remaining axes, for the title.
    path : Path
        Figure file.
    i_s : complex or None
        The slice's prescribed FRT current.
    n_fine : int
        Resolution of the conditioning grid per axis.
    bound : pandas.DataFrame, optional
        The slice's rows with the bound columns (:func:`mmcsim.sweep.bound.bound_rows`): its
        boundaries are drawn on every panel and its counts added to the title.

    Returns
    -------
    Path
    """
    import matplotlib.pyplot as plt

    base = info["base"]
    df, methods = _methods_of(df, base)
    ratios = sorted(df["neg_ratio"].unique())
    angles = sorted(df["neg_angle_deg"].unique())
    u_pos = abs(complex(*base["fault"]["u_pos"])) if "pos_mag" not in df else float(
        df["pos_mag"].iloc[0])
    if base["fault"]["kind"] != "sequence" and "pos_mag" not in df:
        u_pos = abs(_base_sag_upos(base))
    fault = base["fault"]
    dur = base["sim"]["t_end"] - fault["t_start"]
    clear = fault["t_clear"] - fault["t_start"]
    z_s, z_arm = complex(*base["params"]["z_s_pu"]), complex(*base["params"]["z_arm_pu"])
    P, Q, i_lim = base["op"]["P"], base["op"]["Q"], base["control"]["i_lim"]
    rmax = _edges(np.array(ratios))[-1]
    th_e = np.radians(_edges(np.array(angles), periodic=360.0))
    r_e = np.maximum(_edges(np.array(ratios)), 0.0)
    TH, R = np.meshgrid(th_e, r_e)
    # conditioning on a finer grid
    rf = np.linspace(max(r_e[0], 0.0), rmax, n_fine)
    af = np.linspace(0.0, 2 * np.pi, 2 * n_fine + 1)
    AF, RF = np.meshgrid(af, rf)
    Ug_p = np.full(RF.shape, u_pos, dtype=complex)
    Ug_n = u_pos * RF * np.exp(1j * AF)
    Is = controller_current(np.abs(Ug_p), P, Q, i_lim, i_s)
    pts = singular_points(u_pos, i_s)
    bsel = None if bound is None else (bound[bound["control.method"] == methods[0]]
                                       if "control.method" in bound else bound)
    b_all = _bound_grid(bsel, "neg_angle_deg", "neg_ratio", angles, ratios, "all")
    b_met = _bound_grid(bsel, "neg_angle_deg", "neg_ratio", angles, ratios, "methods")
    fig, figs, axes, pairs = _panel_grid(len(methods), polar=True, wide=False)
    mesh = cmesh = None
    for k, m in enumerate(methods):
        axm, axc = axes[k // pairs, 2 * (k % pairs)], axes[k // pairs, 2 * (k % pairs) + 1]
        sel = df[df["control.method"] == m] if "control.method" in df else df
        code, delay = _fill_grid(sel, "neg_angle_deg", "neg_ratio", angles, ratios)
        mesh = _draw_outcomes(axm, TH, R, code, delay, dur)
        rc = np.maximum(_conditioning(m, Ug_p, Ug_n, Is, z_s, z_arm), RCOND_FLOOR)
        cmesh = axc.pcolormesh(AF, RF, np.log10(rc), cmap="viridis", vmin=RCOND_VMIN, vmax=0,
                               shading="nearest")
        trip = (code == 2).astype(float)
        if trip.any() and not trip.all() and len(ratios) > 1 and len(angles) > 1:
            tc = np.radians(np.array(angles + [angles[0] + 360.0]))
            tt = np.concatenate([trip, trip[:, :1]], axis=1)
            TC, RC = np.meshgrid(tc, np.array(ratios))
            axc.contour(TC, RC, tt, levels=[0.5], colors="red", linewidths=1.2)
        for ax in (axm, axc):
            _outline_polar(ax, b_all, angles, ratios, linewidths=2.0)
            _outline_polar(ax, b_met, angles, ratios, linewidths=1.4, linestyles="--")
        for ax, ttl in ((axm, f"{method_title(m)}: outcome"),
                        (axc, f"{method_title(m)}: conditioning")):
            _mark_polar(ax, pts, rmax)
            ax.set_ylim(0, rmax)
            ax.set_title(ttl, fontsize=10, pad=8)
            ax.tick_params(labelsize=7)
            ax.set_rlabel_position(100)
    for k in range(len(methods), axes.shape[0] * pairs):
        for j in (0, 1):
            axes[k // pairs, 2 * (k % pairs) + j].set_axis_off()
    i_txt = "P/Q references" if i_s is None else f"{_fmt_c(complex(i_s))} pu (prescribed)"
    _finish(figs, mesh, cmesh, info,
            f"survival map over U-/U+ (radius |U-|/|U+|, angle of U- relative to U+)\n"
            f"|U+| = {u_pos:.3g} pu, fault-ride-through current I_s+ = {i_txt}{title_extra}"
            f"{_bound_text(bsel)}", clear, bound=bsel is not None)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def normalise_methods(df):
    """The table with its ``control.method`` column as specs (ints for the built-ins).

    A results table read back from CSV holds the column as numbers, or as text where an
    import path shares it with numbers.

    Parameters
    ----------
    df : pandas.DataFrame
        A sweep table.

    Returns
    -------
    pandas.DataFrame
    """
    if "control.method" not in df:
        return df
    col = df["control.method"].map(lambda v: int(str(v)) if str(v).isdigit() else str(v))
    return df.assign(**{"control.method": col.astype(object)})


def _methods_of(df, base: dict) -> tuple:
    if "control.method" not in df:
        return df, [base["control"]["method"]]
    df = normalise_methods(df)
    return df, sorted(df["control.method"].unique(), key=method_key)


def _conditioning(spec, Ug_p, Ug_n, Is, z_s, z_arm) -> np.ndarray:
    """sigma_min/sigma_max of a method over the grid, NaN where it declares none."""
    cond = resolve_method(spec).conditioning
    if cond is None:
        return np.full(np.shape(Ug_p), np.nan)
    return cond(Ug_p, Ug_n, Is, z_s, z_arm)


def _base_sag_upos(base: dict) -> complex:
    from mmcsim.studies.scenario import scenario_from_dict

    sag = scenario_from_dict({"fault": base["fault"]}).fault.sag()
    return sag.sequence_pu()[0] if sag is not None else 1 + 0j


def _finish(figs, mesh, cmesh, info, title, clear: float, bound: bool = False) -> None:
    top, bottom = figs
    slots = bottom.subplots(1, 3, gridspec_kw={"width_ratios": [1.0, 1.25, 1.0]})
    for ax in slots:
        ax.set_axis_off()
    cax1 = slots[0].inset_axes([0.05, 0.62, 0.9, 0.16])
    cax2 = slots[2].inset_axes([0.05, 0.62, 0.9, 0.16])
    cb = bottom.colorbar(mesh, cax=cax1, orientation="horizontal")
    cb.set_label("trip time after fault inception (s); | = clearance", fontsize=9)
    cb.ax.axvline(clear, color="black", lw=1.5)
    cb2 = bottom.colorbar(cmesh, cax=cax2, orientation="horizontal", extend="min")
    cb2.set_label("log10(sigma_min / sigma_max) of the method's matrix (dark: near-singular)",
                  fontsize=9)
    slots[1].legend(handles=_legend_handles(bound), loc="center", ncol=2, fontsize=8,
                    frameon=False)
    top.suptitle(f"{info['name']}: {title}", fontsize=10)


def vphase_figure(df, info: dict, sag_type: str, title_extra: str, path: Path,
                  n_fine: int = 201, bound=None) -> Path:
    """Survival maps over (retained voltage V, symmetric phase) for one Bollen sag type.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of one slice (all methods, one sag type).
    info : dict
        ``study.json`` contents.
    sag_type : str
        Bollen type of the slice.
    title_extra : str
        Values of the remaining axes.
    path : Path
        Figure file.
    n_fine : int
        Resolution of the conditioning grid in V.
    bound : pandas.DataFrame, optional
        The slice's rows with the bound columns: cells the bound certifies not survivable
        (infeasible or no margin) are outlined in black (solid: all degrees of freedom;
        dashed: Methods 0-5's).

    Returns
    -------
    Path
    """
    import matplotlib.pyplot as plt

    base = info["base"]
    df, methods = _methods_of(df, base)
    Vs = sorted(df["fault.V"].unique())
    phases = sorted(df["fault.phase"].unique()) if "fault.phase" in df else [
        base["fault"]["phase"]]
    fault = base["fault"]
    dur = base["sim"]["t_end"] - fault["t_start"]
    clear = fault["t_clear"] - fault["t_start"]
    z_s, z_arm = complex(*base["params"]["z_s_pu"]), complex(*base["params"]["z_arm_pu"])
    P, Q, i_lim = base["op"]["P"], base["op"]["Q"], base["control"]["i_lim"]
    v_e = np.clip(_edges(np.array(Vs)), 0.0, 1.0)
    y_e = np.arange(len(phases) + 1) - 0.5
    X, Y = np.meshgrid(v_e, y_e)
    vf = np.linspace(max(v_e[0], 0.0), min(v_e[-1], 1.0), n_fine)
    up = np.empty((len(phases), vf.size), complex)
    un = np.empty_like(up)
    for i, ph in enumerate(phases):
        for j, v in enumerate(vf):
            up[i, j], un[i, j], _ = BollenSag(sag_type, float(v), ph).sequence_pu()
    Is = controller_current(np.abs(up), P, Q, i_lim)
    bsel = None if bound is None else (bound[bound["control.method"] == methods[0]]
                                       if "control.method" in bound else bound)
    if bsel is not None and "fault.phase" not in bsel:
        bsel = bsel.assign(**{"fault.phase": phases[0]})
    b_all = _bound_grid(bsel, "fault.V", "fault.phase", Vs, phases, "all")
    b_met = _bound_grid(bsel, "fault.V", "fault.phase", Vs, phases, "methods")
    fig, figs, axes, pairs = _panel_grid(len(methods), polar=False, wide=len(phases) <= 3)
    mesh = cmesh = None
    singular = sag_type in "CDEFG"
    for k, m in enumerate(methods):
        axm, axc = axes[k // pairs, 2 * (k % pairs)], axes[k // pairs, 2 * (k % pairs) + 1]
        sel = df[df["control.method"] == m] if "control.method" in df else df
        if "fault.phase" in sel:
            code, delay = _fill_grid(sel, "fault.V", "fault.phase", Vs, phases)
        else:
            code, delay = _fill_grid(sel.assign(_ph=phases[0]), "fault.V", "_ph", Vs, phases)
        mesh = _draw_outcomes(axm, X, Y, code, delay, dur)
        rc = np.maximum(_conditioning(m, up, un, Is, z_s, z_arm), RCOND_FLOOR)
        cmesh = axc.pcolormesh(_edges(vf), y_e, np.log10(rc), cmap="viridis", vmin=RCOND_VMIN,
                               vmax=0, shading="flat")
        trip = (code == 2).astype(float)
        if trip.any() and not trip.all() and len(Vs) > 1:
            for i in range(len(phases)):  # outline of tripped V intervals per phase
                row = trip[i]
                for j in range(len(Vs)):
                    if row[j]:
                        axc.add_patch(_rect(v_e[j], i - 0.5, v_e[j + 1] - v_e[j], 1.0))
        for grid, ls, lw in ((b_all, "-", 2.0), (b_met, "--", 1.4)):
            if grid is None:
                continue
            for i in range(len(phases)):
                for j in range(len(Vs)):
                    if grid[i, j] == 1.0:
                        for ax in (axm, axc):
                            ax.add_patch(_rect(v_e[j], i - 0.5, v_e[j + 1] - v_e[j], 1.0,
                                               color="black", ls=ls, lw=lw))
        for ax, ttl in ((axm, f"{method_title(m)}: outcome"),
                        (axc, f"{method_title(m)}: conditioning")):
            if singular:
                ax.plot(np.zeros(len(phases)), np.arange(len(phases)), "X", ms=9, mfc="white",
                        mec="black", zorder=5, clip_on=False)
            ax.set_yticks(np.arange(len(phases)), [f"phase {p}" for p in phases], fontsize=8)
            ax.set_xlim(v_e[0], v_e[-1])
            ax.set_ylim(-0.5, len(phases) - 0.5)
            ax.set_title(ttl, fontsize=10)
            ax.tick_params(labelsize=8)
        for ax in (axm, axc):
            ax.set_xlabel("retained voltage V (pu)", fontsize=8)
    for k in range(len(methods), axes.shape[0] * pairs):
        for j in (0, 1):
            axes[k // pairs, 2 * (k % pairs) + j].set_axis_off()
    _finish(figs, mesh, cmesh, info,
            f"survival map, Bollen type {sag_type} sags over (V, symmetric phase)\n"
            f"I_s+ from the P/Q references{title_extra}{_bound_text(bsel)}", clear,
            bound=bsel is not None)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _fmt_c(z: complex) -> str:
    return f"{z.real:.4g}" if abs(z.imag) < 1e-3 * abs(z) else f"{z.real:.4g}{z.imag:+.4g}j"


def _rect(x, y, w, h, color="red", ls="-", lw=1.0):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, fill=False, ec=color, ls=ls, lw=lw)


def _parse_complex(v: Any) -> complex | None:
    if isinstance(v, str):
        if v.lower() == "none" or v == "":
            return None
        s = v.strip()
        if s.startswith("["):
            a = json.loads(s)
            return complex(a[0], a[1])
        return complex(s)
    if isinstance(v, (int, float)):
        return complex(v)
    return None


def make_maps(out_dir: str | Path, fig_dir: str | Path | None = None,
              fmt: str = "png", bound: str = "auto", n_jobs: int = 1) -> list[Path]:
    """Draw the survival maps of a finished (or partial) sweep.

    Parameters
    ----------
    out_dir : str or Path
        The sweep's output folder (``results.csv``, ``study.json``).
    fig_dir : str or Path, optional
        Where figures go (default ``out_dir``).
    fmt : str
        Figure format (``png``, ``pdf``, ``svg``).
    bound : {"auto", "yes", "no"}
        The physical balance bound (:mod:`mmcsim.sweep.bound`): ``"auto"`` draws it when the
        folder has its table (``bound.csv``), ``"yes"`` computes the missing rows first (about
        10-20 s per distinct sag), ``"no"`` leaves it out.
    n_jobs : int
        Workers for computing the bound table.

    Returns
    -------
    list of Path
        The figures, then ``map_summary.csv`` (outcome counts per method and slice; with the
        bound also the survivable points and each method's share of them).

    Raises
    ------
    ValueError
        A damaged folder (:func:`mmcsim.sweep.runner.check_sweep_folder`: every row of the
        table is checked against the study's grid) or a table without a finished run.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from mmcsim.sweep.runner import check_sweep_folder, format_value, load_results

    out_dir = Path(out_dir)
    fig_dir = Path(fig_dir) if fig_dir is not None else out_dir
    if bound not in ("auto", "yes", "no"):
        raise ValueError(f"parameter 'bound' = {bound!r} is not allowed: must be 'auto', "
                         "'yes' or 'no'")
    info, table = check_sweep_folder(out_dir)
    df = load_results(table)
    if df.empty:
        raise ValueError(f"{table}: no finished run yet (the table has only its header): "
                         "nothing to map; run or resume the sweep first")
    df = normalise_methods(df)
    bdf = None
    if bound != "no":
        from mmcsim.sweep.bound import bound_rows

        bdf = bound_rows(out_dir, compute=(bound == "yes"), n_jobs=n_jobs)
        bdf = None if bdf is None else normalise_methods(bdf)
    axes = list(info["axes"])
    kind = map_kind(axes)
    map_axes = {"sequence": ["neg_ratio", "neg_angle_deg"],
                "vphase": ["fault.V", "fault.phase", "fault.sag_type"]}[kind]
    rest = [a for a in axes if a not in map_axes and a != "control.method"
            and len(info["axes"][a]) > 1]
    fixed = {a: v[0] for a, v in info["axes"].items() if a not in map_axes
             and a != "control.method" and len(v) == 1}
    for frame in (df, bdf):
        if frame is None:
            continue
        if "fault.sag_type" in frame:
            frame["fault.sag_type"] = frame["fault.sag_type"].astype(str)
        if "fault.phase" in frame:
            frame["fault.phase"] = frame["fault.phase"].astype(str)
    groups = [((), df)] if not rest else list(df.groupby(rest, sort=False))
    if len(groups) > MAX_FIGURES:
        raise ValueError(f"{len(groups)} slices of the axes {rest} would give more than "
                         f"{MAX_FIGURES} figures: sweep fewer values of them")
    written: list[Path] = []
    summary = []
    for key, sub in groups:
        key = key if isinstance(key, tuple) else (key,)
        vals = dict(zip(rest, key, strict=True))
        extra = "".join(f", {a} = {v}" for a, v in vals.items() if a not in (
            "frt_current", "pos_mag"))
        vals_all = {**{a: format_value(v) for a, v in fixed.items()}, **vals}
        tag = "".join(f"_{a.split('.')[-1]}{v}" for a, v in vals.items())
        tag = "".join(c if c.isalnum() or c in "._-" else "-" for c in tag)
        if kind == "sequence":
            i_s = _parse_complex(vals_all["frt_current"]) if "frt_current" in vals_all else (
                complex(*info["base"]["fault"]["i_s_pos"])
                if "i_s_pos" in info["base"]["fault"] else None)
            bsub = None if bdf is None else bdf[bdf["index"].isin(sub["index"])]
            written.append(sequence_figure(sub, info, extra, fig_dir / f"map_sequence{tag}."
                                           f"{fmt}", i_s, bound=bsub))
        else:
            types = sorted(sub["fault.sag_type"].unique()) if "fault.sag_type" in sub else [
                info["base"]["fault"]["sag_type"]]
            for t in types:
                s = sub[sub["fault.sag_type"] == t] if "fault.sag_type" in sub else sub
                bsub = None if bdf is None else bdf[bdf["index"].isin(s["index"])]
                written.append(vphase_figure(s, info, t, extra,
                                             fig_dir / f"map_V_phase_{t}{tag}.{fmt}",
                                             bound=bsub))
        meth = sub["control.method"] if "control.method" in sub else None
        bsub = None if bdf is None else bdf[bdf["index"].isin(sub["index"])]
        fr = {}
        if bsub is not None:
            from mmcsim.sweep.bound import method_fractions

            fr = {d["method"]: d for d in method_fractions(bsub)}
        parts = ([(info["base"]["control"]["method"], sub)] if meth is None else
                 sorted(sub.groupby(meth, sort=False), key=lambda g: method_key(g[0])))
        for m, s in parts:
            cnt = s["outcome"].value_counts()
            row = {**vals, "method": m, "runs": len(s),
                   **{o: int(cnt.get(o, 0)) for o in OUTCOMES},
                   "median_trip_delay_s": float(np.nanmedian(s["trip_delay_s"]))
                   if (s["outcome"] == TRIPS).any() else math.nan}
            f = fr.get(m, fr.get("", {}))
            for b in ("all", "methods"):
                if f"{b}_survivable" in f:
                    row[f"bound_{b}_survivable"] = f[f"{b}_survivable"]
                    row[f"bound_{b}_clean"] = f[f"{b}_clean_of_survivable"]
                    row[f"bound_{b}_fraction"] = f[f"{b}_fraction"]
                    row[f"bound_{b}_infeasible"] = f[f"{b}_infeasible"]
                    row[f"bound_{b}_no_margin"] = f[f"{b}_no_margin"]
                    row[f"bound_{b}_undecided"] = f[f"{b}_undecided"]
                    row[f"bound_{b}_clean_where_infeasible"] = f[
                        f"{b}_clean_where_infeasible"]
            summary.append(row)
    import pandas as pd

    sp = fig_dir / "map_summary.csv"
    pd.DataFrame(summary).to_csv(sp, index=False)
    written.append(sp)
    return written
