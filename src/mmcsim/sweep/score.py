r"""The standard bench of a reference method: ``mmcsim score METHOD``.

A method is put through the same runs as the built-in methods it is compared with (by default
Methods 4 and 5), all with the same a-priori parameters (Table II, the default controller,
the short fault timing), and one report gives:

1. **the paper's cases**: the twelve fault cases of the comparison (``mmcsim reproduce``:
   AC-grid singular sags C-G, internal singular sags C-G, internal D with the Table III
   +-5 % and +-10 % arm impedances) on the arm-averaged model: outcome (survives / drifts /
   trips, :mod:`mmcsim.results.outcomes`), peak vertical and horizontal energy deviation,
   drift at clearance, recovery time;
2. **the survival map** over U-/U+ at ``|U+| = 0.5`` pu (``mmcsim map --preset sequence``, dense
   by default: 1728 points per method) with the outcome counts, and the *do-no-harm* count
   against the same grid with the vertical energy loops off: points where the converter
   without vertical control rides through and the method trips;
3. **the cost per reference update**: the method's kernel timed on inputs the controller
   sees on the map's plane (:func:`method_cost`; machine-dependent, reported apart from the
   figures above).

Everything but the cost is reproducible to the bit: the same inputs give the same table, the
same map and the same JSON (``score.json``, which carries the configuration and version).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mmcsim import __version__
from mmcsim._machine import machine_line
from mmcsim.io._atomic import write_text_atomic
from mmcsim.methods import method_key, method_label, method_spec, resolve_method
from mmcsim.results.outcomes import OUTCOMES, SURVIVES, TRIPS

#: The files :func:`score` writes into its folder (with the folders ``cases/``, ``map/`` and
#: ``map_off/`` of its runs).
SCORE_JSON = "score.json"
COST_JSON = "cost.json"
REPORT = "report.md"
CASES_FIGURE = "cases.png"

#: The columns of the case table, with their headings.
CASE_FIGURES = (
    ("sim_outcome", "outcome"), ("peak_E_ul_rel", "peak E_u->l / E_arm,n"),
    ("peak_E_ab_rel", "peak E_a->b / E_arm,n"), ("peak_E_ac_rel", "peak E_a->c / E_arm,n"),
    ("drift_at_clear_rel", "drift at clearance / E_arm,n"),
    ("recovery_time_s", "recovery after clearance (s)"),
    ("trip_after_fault_s", "trip after inception (s)"),
)
MAP_KEYS = ["neg_ratio", "neg_angle_deg"]


def score(methods, out: str | Path, against=(4, 5), model: str = "averaged",
          resolution: str = "dense", scenarios: list[str] | None = None,
          jobs: int | None = None, backend: str = "joblib", progress: bool | None = None,
          figures: bool = True, cost_points: int = 400, scheduler: str | None = None,
          allow_large: bool = False, netcdf: bool = False) -> dict:
    """Run the bench for some methods and write the report into ``out``.

    Parameters
    ----------
    methods : sequence
        Method specs to score (:mod:`mmcsim.methods`: numbers, import paths, objects).
    out : str or Path
        Output folder (created): ``report.md``, ``score.json``, ``cases/`` (the comparison
        table and runs), ``map/`` and ``map_off/`` (the sweeps), the figures.
    against : sequence
        Methods to put beside them (default Methods 4 and 5).
    model : {"averaged", "submodule"}
        Arm model of the cases (the map is always arm-averaged).
    resolution : {"coarse", "fine", "dense"}
        Grid of the survival map.
    scenarios : list of str, optional
        A subset of the cases (default all twelve).
    jobs : int, optional
        Worker processes (default: all cores).
    backend : {"joblib", "serial", "dask"}
        Where the map runs execute.
    progress : bool, optional
        Progress bars (default: when stderr is a terminal).
    figures : bool
        Draw the map and case figures.
    cost_points : int
        Inputs of the cost measurement.
    scheduler : str, optional
        Dask scheduler address of the map runs (with ``backend="dask"``).
    allow_large : bool
        Run cases and maps above the resource limits (:mod:`mmcsim.studies.budget`).
    netcdf : bool
        Also write every map run's dataset (``map/runs/``, ``map_off/runs/``).

    Returns
    -------
    dict
        The contents of ``score.json``.
    """
    from mmcsim.sim import check_method
    from mmcsim.studies.reproduce import reproduce
    from mmcsim.studies.transients import ride_through_counts
    from mmcsim.sweep.runner import load_results, run_sweep
    from mmcsim.sweep.study import preset_study

    t0 = time.perf_counter()
    specs: list = []
    for m in (*methods, *against):
        s = method_spec(m)
        if s not in specs:
            specs.append(s)
    for s in specs:  # every method compiles and passes its probe before any run
        check_method(s)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    resumed = (out / "map" / "results.csv").exists()
    scored = [method_spec(m) for m in methods]
    # 1. the paper's cases
    rows = reproduce(out / "cases", model=model, timing="short", scenarios=scenarios,
                     methods=tuple(specs), jobs=jobs, progress=bool(progress),
                     figures=False, allow_large=allow_large)
    cases = _case_table(rows, specs)
    # 2. the survival map, and the same grid with the vertical loops off
    study = preset_study("sequence", resolution, methods=tuple(specs))
    study = replace(study, name=f"score_map_{resolution}")
    off = preset_study("sequence", resolution, methods=(4,))
    off = replace(off, name=f"score_map_{resolution}_vertical_off",
                  base=off.base.with_(control={"vertical_control": False}))
    if netcdf:
        study, off = replace(study, save_netcdf=True), replace(off, save_netcdf=True)
    kw = dict(backend=backend, n_jobs=jobs, scheduler=scheduler, progress=progress, resume=True,
              allow_large=allow_large)
    run_sweep(study, out / "map", **kw)
    run_sweep(off, out / "map_off", **kw)
    from mmcsim.sweep.maps import make_maps, normalise_methods

    runs = normalise_methods(load_results(out / "map"))
    off_df = load_results(out / "map_off")
    counts = ride_through_counts(off_df, runs, MAP_KEYS)
    outcomes = {}
    for s in specs:
        sel = runs[runs["control.method"] == s]
        vc = sel["outcome"].value_counts()
        outcomes[str(s)] = {o: int(vc.get(o, 0)) for o in OUTCOMES}
    map_figs = make_maps(out / "map") if figures else []
    # 3. the cost per update
    cost = {str(s): method_cost(s, n=cost_points) for s in specs}
    result = {
        "mmcsim_version": __version__,
        "scored": [str(s) for s in scored],
        "against": [str(s) for s in specs if s not in scored],
        "configuration": _configuration(model, resolution, scenarios, study, cost_points),
        "cases": cases,
        "map": {"points": int(counts["off"][2]), "vertical_off": {
            "ride_through": counts["off"][0], "clean": counts["off"][1]},
            "methods": {str(s): {**outcomes[str(s)], "ride_through": counts[s]["ride"],
                                 "clean": counts[s]["clean"], "harm": counts[s]["harm"]}
                        for s in specs}},
        "summary": _summary(cases, specs),
    }
    write_text_atomic(out / SCORE_JSON, json.dumps(result, indent=1, sort_keys=True) + "\n")
    timing = {"cost_ns_per_update": cost, "wall_s": time.perf_counter() - t0,
              "resumed": resumed, "machine": machine_line(),
              "note": "machine-dependent; not part of score.json"}
    write_text_atomic(out / COST_JSON, json.dumps(timing, indent=1) + "\n")
    figs = [str(p) for p in map_figs if str(p).endswith((".png", ".pdf", ".svg"))]
    if figures:
        figs.append(str(_case_figure(cases, specs, out / CASES_FIGURE)))
    write_text_atomic(out / REPORT, report_markdown(result, timing, figs, out))
    return result


def _case_table(rows: list[dict], specs: list) -> dict:
    table: dict = {}
    for r in rows:
        if r["method"] not in specs:
            continue
        cell = {}
        for key, _ in CASE_FIGURES:
            v = r.get(key)
            cell[key] = (None if isinstance(v, float) and math.isnan(v) else
                         (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool)
                          else v))
        table.setdefault(r["scenario"], {})[str(r["method"])] = cell
    return table


def _summary(cases: dict, specs: list) -> dict:
    """Per method: cases run, ridden through, without sustained drift; worst peaks."""
    out = {}
    for s in specs:
        cells = [c[str(s)] for c in cases.values() if str(s) in c]
        ride = [c for c in cells if c["sim_outcome"] != TRIPS]
        worst = {k: max((c[k] for c in ride if c[k] is not None), default=None)
                 for k in ("peak_E_ul_rel", "peak_E_ab_rel", "peak_E_ac_rel",
                           "drift_at_clear_rel", "recovery_time_s")}
        out[str(s)] = {"cases": len(cells), "ride_through": len(ride),
                       "clean": sum(c["sim_outcome"] == SURVIVES for c in cells), **{
                           f"worst_{k}": v for k, v in worst.items()}}
    return out


def _configuration(model, resolution, scenarios, study, cost_points) -> dict:
    from mmcsim.control import ControlConfig
    from mmcsim.plant.params import MMCParams, OperatingPoint
    from mmcsim.studies.paper import TIMINGS

    cc = ControlConfig()
    return {
        "params": MMCParams().to_dict(),
        "operating_point": {"P": OperatingPoint().P, "Q": OperatingPoint().Q},
        "control": {k: v for k, v in cc.__dict__.items() if k != "method"},
        "cases": {"model": model, "timing": dict(zip(("t_start", "t_clear", "t_end"),
                                                     TIMINGS["short"], strict=True)),
                  "scenarios": scenarios or "all twelve"},
        "map": {"preset": "sequence", "resolution": resolution,
                "axes": {k: (v if not isinstance(v, list) or len(v) < 8 else
                             f"{len(v)} values {v[0]:g} .. {v[-1]:g}")
                         for k, v in study.axes.items() if k != "control.method"},
                "base": {"t_end": study.base.sim.t_end, "fault": [study.base.fault.t_start,
                                                                  study.base.fault.t_clear]}},
        "cost": {"inputs": cost_points, "seed": 0},
    }


def cost_inputs(n: int = 400, seed: int = 0) -> np.ndarray:
    """Inputs a reference method sees on the sequence map's plane, for timing it.

    Sags of the ``sequence`` preset plane (``|U+| = 0.5`` pu, ``|U-|/|U+|`` in 0..1.5, any angle,
    the preset's fault-ride-through current), in steady state (U_diff = U_g + Z_eq I_s), with
    random vertical power requests up to 0.05 pu per phase and the fixed limiter's limits.

    Parameters
    ----------
    n : int
        Number of inputs.
    seed : int
        Seed of the draws.

    Returns
    -------
    ndarray
        ``n`` records of :data:`mmcsim.methods.METHOD_INPUT`.
    """
    from mmcsim.control import ControlConfig
    from mmcsim.faults import internal_singular
    from mmcsim.methods import METHOD_INPUT
    from mmcsim.plant.params import MMCParams
    from mmcsim.refcalc.conditioning import controller_current
    from mmcsim.refcalc.sequences import phase_phasor
    from mmcsim.refcalc.udiff0 import udiff0_bound
    from mmcsim.sweep.study import PRESET_POS_MAG

    rng = np.random.default_rng(seed)
    p, cc = MMCParams(), ControlConfig()
    Ub, Ib = p.U_base, p.I_base
    z_eq = p.z_s_pu + p.z_arm_pu / 2
    i_s = complex(controller_current(np.array([PRESET_POS_MAG]), 0.95, 0.31, cc.i_lim,
                                     internal_singular("C").i_s_pos)[0])
    rec = METHOD_INPUT.zeros(n)
    for i in range(n):
        up = PRESET_POS_MAG
        un = up * rng.uniform(0.0, 1.5) * np.exp(1j * rng.uniform(0.0, 2 * np.pi))
        ud_p, ud_n = up + z_eq * i_s, un
        r = rec[i]
        r["Ug_p"], r["Ug_n"] = up * Ub, un * Ub
        r["Ud_p"], r["Ud_n"] = ud_p * Ub, ud_n * Ub
        r["Is_p"] = i_s * Ib
        r["Z_arm"] = p.Z_arm
        r["P_ul"] = rng.uniform(-0.05, 0.05, 3) * Ub * Ib
        r["I_dc"] = [(phase_phasor(ud_p, ud_n, k) * np.conj(phase_phasor(i_s, 0j, k))).real
                     * Ub * Ib / p.U_dc for k in range(3)]
        r["I_max"] = cc.I_sum_max * Ib
        r["U0_max"] = udiff0_bound(p.U_dc, ud_p * Ub, ud_n * Ub, cc.U0_margin * p.U_dc / 2,
                                   p.U_dc)
        r["v_sum"] = p.U_dc
        r["U_dc"], r["omega"], r["T"] = p.U_dc, p.omega, cc.T_s
    return rec


def method_cost(spec, n: int = 400, repeats: int = 7) -> float:
    """Wall time of one call of a method's kernel, in ns (the best of ``repeats`` batches).

    Parameters
    ----------
    spec : int, str or ReferenceMethod
        The method.
    n : int
        Inputs per batch (:func:`cost_inputs`).
    repeats : int
        Batches; the fastest counts.

    Returns
    -------
    float
    """
    from mmcsim.control import ControlConfig
    from mmcsim.control.interface import method_params
    from mmcsim.methods.compiled import time_calls
    from mmcsim.plant.params import MMCParams, OperatingPoint

    m = resolve_method(spec)
    par = method_params(m, MMCParams(), OperatingPoint(), ControlConfig(method=spec))
    inputs = cost_inputs(n)
    best = math.inf
    for _ in range(repeats):
        best = min(best, time_calls(m, inputs, par))
    return best * 1e9


def _fmt(v, key: str = "") -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.3f}" if key.endswith("_s") else f"{v:.3g}"
    return str(v)


def report_markdown(result: dict, timing: dict, figs: list[str], out: Path) -> str:
    """The report as Markdown (``report.md``).

    Parameters
    ----------
    result : dict
        The contents of ``score.json``.
    timing : dict
        The contents of ``cost.json``.
    figs : list of str
        Figure files (linked by name).
    out : Path
        The report's folder.

    Returns
    -------
    str
    """
    specs = sorted({*result["scored"], *result["against"]}, key=method_key)
    specs = [s for s in result["scored"]] + [s for s in specs if s not in result["scored"]]
    title = ", ".join(f"`{s}`" if not s.isdigit() else f"Method {s}" for s in result["scored"])
    head = "| | " + " | ".join(_col(s) for s in specs) + " |"
    sep = "|---|" + "---|" * len(specs)
    lines = [f"# Scorecard: {title}", "",
             f"mmcsim {result['mmcsim_version']}; beside "
             + ", ".join(_col(s) for s in result["against"]) + ". Parameters fixed a priori "
             "(Table II, the default controller, short timing); the full configuration is in "
             "`score.json`.", "", "## Summary", "", head, sep]
    summ, mp = result["summary"], result["map"]
    n_pts = mp["points"]
    rows = [("paper cases ridden through", lambda s: f"{summ[s]['ride_through']} / "
             f"{summ[s]['cases']}"),
            ("paper cases without sustained drift", lambda s: f"{summ[s]['clean']} / "
             f"{summ[s]['cases']}"),
            ("worst peak E_u->l (E_arm,n)", lambda s: _fmt(summ[s]["worst_peak_E_ul_rel"])),
            ("worst peak E_a->b (E_arm,n)", lambda s: _fmt(summ[s]["worst_peak_E_ab_rel"])),
            ("worst drift at clearance (E_arm,n)",
             lambda s: _fmt(summ[s]["worst_drift_at_clear_rel"])),
            ("longest recovery (s)", lambda s: _fmt(summ[s]["worst_recovery_time_s"], "_s")),
            (f"map: ridden through (of {n_pts})", lambda s: str(mp["methods"][s][
                "ride_through"])),
            ("map: without sustained drift", lambda s: str(mp["methods"][s]["clean"])),
            ("map: harm (vertical off rides through, method trips)",
             lambda s: str(mp["methods"][s]["harm"])),
            ("cost per update (ns, this machine)",
             lambda s: f"{timing['cost_ns_per_update'][s]:.0f}")]
    for name, f in rows:
        lines.append(f"| {name} | " + " | ".join(f(s) for s in specs) + " |")
    lines += ["", f"With the vertical energy loops off, {mp['vertical_off']['ride_through']} of "
              f"{n_pts} map points ride through and {mp['vertical_off']['clean']} end without "
              "sustained drift.", "", "## The paper's cases", ""]
    for key, name in CASE_FIGURES:
        lines += [f"### {name}", "", "| case | " + " | ".join(_col(s) for s in specs) + " |",
                  "|---|" + "---|" * len(specs)]
        for case, cells in result["cases"].items():
            lines.append(f"| {case} | " + " | ".join(
                _fmt(cells[s][key], key) if s in cells else "" for s in specs) + " |")
        lines.append("")
    lines += ["## Figures", ""]
    for f in figs:
        rel = Path(f).relative_to(out) if Path(f).is_relative_to(out) else Path(f).name
        lines += [f"![{Path(f).stem}]({rel.as_posix()})", ""]
    lines += ["## How to run it again", "",
              "```bash", "mmcsim score " + " ".join(result["scored"]) + " --against "
              + ",".join(result["against"]) + f" --resolution "
              f"{result['configuration']['map']['resolution']}", "```", "",
              f"Wall time {timing['wall_s']:.0f} s on {timing.get('machine', 'this machine')}"
              + (" (resumed: the runs already on disk were not repeated)."
                 if timing.get("resumed") else "."), ""]
    return "\n".join(lines)


def _col(spec: str) -> str:
    return f"M{spec}" if spec.isdigit() else f"`{method_label(spec)}`"


def _case_figure(cases: dict, specs: list, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    names = list(cases)
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.6), sharey=True)
    keys = (("peak_E_ul_rel", "peak E_u->l"), ("peak_E_ab_rel", "peak E_a->b"),
            ("drift_at_clear_rel", "drift at clearance"))
    w = 0.8 / max(len(specs), 1)
    y = np.arange(len(names))
    for ax, (key, ttl) in zip(axes, keys, strict=True):
        for i, s in enumerate(specs):
            vals = [cases[c].get(str(s), {}).get(key) for c in names]
            tripped = [cases[c].get(str(s), {}).get("sim_outcome") == TRIPS for c in names]
            v = np.array([np.nan if x is None else x for x in vals])
            bars = ax.barh(y + (i - (len(specs) - 1) / 2) * w, v, height=w,
                           label=_col(str(s)).strip("`"))
            for b, t in zip(bars, tripped, strict=True):
                if t:
                    b.set_hatch("//")
        ax.set_title(f"{ttl} (E_arm,n)", fontsize=9)
        ax.grid(axis="x", alpha=0.3)
    axes[0].set_yticks(y, names, fontsize=8)
    axes[0].invert_yaxis()
    axes[-1].legend(fontsize=8, loc="lower right")
    fig.suptitle("The paper's cases (hatched: tripped)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
