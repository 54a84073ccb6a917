"""The physical balance bound of every grid point of a sweep, and its checks against the runs.

:func:`bound_table` evaluates :func:`mmcsim.studies.bound.physical_bound` once per distinct sag
of a sweep folder (the methods of a map share their sags; sags that differ by a relabelling of
the phases share a bound, :func:`mmcsim.studies.bound.canonical_sequence`), for three
degree-of-freedom sets, and keeps the table in ``<folder>/bound.csv`` (resumable: rows already
there are reused when their configuration matches). :func:`bound_rows` joins it to the sweep's
rows; :func:`consistency_report` counts each method's outcomes against it.

Columns of ``bound.csv`` (one row per distinct sag): ``key`` (the sag and configuration hash),
``u_pos``, ``u_neg``, ``angle_deg`` (canonical, PLL frame), ``i_s_re``, ``i_s_im`` (pu), then
for each set ``s`` in :data:`BOUND_SETS`: ``s_status`` (survivable / infeasible / no margin /
undecided, :data:`mmcsim.refcalc.balance_bound.STATUSES`), ``s_feasible`` (true / false /
empty), ``s_mv_in_MW``, ``s_mv_out_MW``, ``s_mh_in_MW``, ``s_mh_out_MW`` (inner and outer
margins, empty where not computed), ``s_Uz_kV``, ``s_U0_kV``, ``s_J_A`` (the certified
balanced state's magnitude of U_z, U_diff^0DC and largest second-harmonic current),
``s_top_slack_kV``
(its smallest top-voltage slack).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np

from mmcsim.results.outcomes import SURVIVES

#: Degree-of-freedom sets evaluated per sag: the physical bound, Methods 0-5's, DC currents only.
BOUND_SETS = ("all", "methods", "none")
#: Settings of the map tables (per set): the inner margins of the initial directions (14
#: vertical, 6 horizontal; a certified lower bound, enough for the status), no outer
#: branch-and-bound (``docs/theory.md`` reports refined and outer margins on a subset); the
#: DC-currents-only set needs no margin (no vertical unknown: it is zero).
MAP_SETTINGS = {"all": {"refine": 0, "outer_budget": 0},
                "methods": {"refine": 0, "outer_budget": 0},
                "none": {"margins": False}}
#: Second pass, for the rows a first pass left undecided: the inner polytope refined, the outer
#: margins by branch-and-bound, more starting points, a larger infeasibility budget.
HARD_SETTINGS = {"refine": 6, "outer_budget": 8, "starts": 8, "feas_budget": 64}
BOUND_FILE = "bound.csv"
_KEY_DIGITS = 9


def _study(info: dict):
    from mmcsim.sweep.study import study_from_dict

    d = {"study": {"name": info["name"], "description": info.get("description", ""),
                   "metrics": list(info.get("metrics", []))},
         "base": info["base"], "axes": info["axes"]}
    if info.get("sets"):
        from mmcsim.sweep.study import Study

        base = study_from_dict(d, allow_large=True)
        return Study(name=base.name, axes=base.axes, base=base.base, metrics=base.metrics,
                     description=base.description, sets=info["sets"])
    return study_from_dict(d, allow_large=True)


def config_hash(sc) -> str:
    """Hash of what the bound depends on besides the sag: plant, set-points, limits.

    Parameters
    ----------
    sc : Scenario
        A resolved scenario.

    Returns
    -------
    str
    """
    c = sc.control
    d = {"params": sc.params.to_dict(), "P": sc.op.P, "Q": sc.op.Q,
         "control": {k: getattr(c, k) for k in (
             "i_lim", "arm_overload", "limit_energy_margin", "limit_volt_margin",
             "limit_peak_frac", "v_sm_max", "v_arm_min", "i_arm_max")}}
    s = json.dumps(d, sort_keys=True, default=str)
    return hashlib.sha256(s.encode()).hexdigest()[:12]


def sag_key(sc) -> tuple[str, dict]:
    """Key of a scenario's bound (its canonical sag and configuration) and the sag's numbers.

    Parameters
    ----------
    sc : Scenario
        A resolved scenario.

    Returns
    -------
    (str, dict)
    """
    from mmcsim.refcalc.conditioning import U_MIN_PU, grid_current_reference
    from mmcsim.studies.bound import canonical_sequence, sag_sequences

    s = sc.fault.sag()
    up, un, u0, frt = sag_sequences(s) if s is not None else (1 + 0j, 0j, 0j, None)
    a, b, ang = canonical_sequence(up, un)
    f = complex(math.nan, math.nan) if frt is None else complex(frt)
    i_s = complex(grid_current_reference(float(sc.op.P), float(sc.op.Q), a, U_MIN_PU,
                                         float(sc.control.i_lim), 1.0, f))
    nums = {"u_pos": round(a, _KEY_DIGITS), "u_neg": round(b, _KEY_DIGITS),
            "angle_deg": round(ang, 6) % 120.0, "i_s_re": round(i_s.real, _KEY_DIGITS),
            "i_s_im": round(i_s.imag, _KEY_DIGITS)}
    if sc.params.neutral == "earthed":
        nums["u_zero"] = [round(complex(u0).real, _KEY_DIGITS), round(complex(u0).imag,
                                                                      _KEY_DIGITS)]
    key = hashlib.sha256(json.dumps([nums, config_hash(sc)], sort_keys=True).encode()
                         ).hexdigest()[:16]
    return key, nums


def _one(key: str, nums: dict, sc_dict: dict, sets: tuple, hard: bool = False) -> dict:
    """Bound row of one distinct sag (run in a worker); ``hard``: :data:`HARD_SETTINGS`."""
    from mmcsim.studies.bound import physical_bound
    from mmcsim.studies.scenario import scenario_from_dict

    sc = scenario_from_dict(sc_dict)
    row: dict = {"key": key, **{k: v for k, v in nums.items() if k != "u_zero"}}
    for s in sets:
        kw = dict(MAP_SETTINGS[s])
        if hard:
            kw.update(HARD_SETTINGS)
            if s == "none":
                kw.update(margins=False)
        try:
            r = physical_bound(sc, dof=s, **kw)
        except Exception as exc:  # a failed solve is a row that says so, the table goes on
            row[f"{s}_status"] = "error"
            row[f"{s}_error"] = f"{type(exc).__name__}: {exc}"
            continue
        st = r.state
        row[f"{s}_status"] = r.status
        row[f"{s}_feasible"] = "" if r.feasible is None else ("true" if r.feasible else "false")
        row[f"{s}_mv_in_MW"] = r.margin_v[0] / 1e6
        row[f"{s}_mv_out_MW"] = r.margin_v[1] / 1e6
        row[f"{s}_mh_in_MW"] = r.margin_h[0] / 1e6
        row[f"{s}_mh_out_MW"] = r.margin_h[1] / 1e6
        row[f"{s}_Uz_kV"] = abs(st.U_z) / 1e3 if st is not None else math.nan
        row[f"{s}_U0_kV"] = st.U0 / 1e3 if st is not None else math.nan
        row[f"{s}_J_A"] = float(np.max(np.abs(st.J))) if st is not None else math.nan
        row[f"{s}_top_slack_kV"] = r.slack.get("top_V", math.nan) / 1e3
        row[f"{s}_error"] = ""
        row[f"{s}_pass"] = 2 if hard else 1
    return row


def bound_table(out_dir: str | Path, n_jobs: int = 1, progress: bool | None = None,
                sets: tuple = BOUND_SETS, second_pass: bool = True):
    """Compute (or complete) ``bound.csv`` of a sweep folder and return it with the row map.

    Parameters
    ----------
    out_dir : str or Path
        The sweep folder (``study.json``; the grid is rebuilt from it, so the table can be
        made before, during or after the runs).
    n_jobs : int
        Worker processes (joblib); 1: in this process.
    progress : bool, optional
        Print a line per finished sag (default: when stderr is a terminal).
    sets : tuple of str
        Degree-of-freedom sets (:data:`BOUND_SETS`).
    second_pass : bool
        Recompute undecided entries with :data:`HARD_SETTINGS` (in this process).

    Returns
    -------
    (pandas.DataFrame, dict)
        The table (one row per distinct sag) and ``grid index -> key``.
    """
    import sys

    import pandas as pd

    from mmcsim.studies.scenario import scenario_from_dict
    from mmcsim.sweep.runner import check_sweep_folder

    out = Path(out_dir)
    info = json.loads((out / "study.json").read_text(encoding="utf-8"))
    if (out / "results.csv").is_file():
        check_sweep_folder(out)
    study = _study(info)
    index_key: dict[int, str] = {}
    todo: dict[str, tuple] = {}
    for p in study.iter_points():
        if p.scenario is None:
            continue
        sc = scenario_from_dict(p.scenario)
        key, nums = sag_key(sc)
        index_key[p.index] = key
        todo.setdefault(key, (nums, p.scenario))
    path = out / BOUND_FILE
    done = pd.read_csv(path, dtype={"key": str}) if path.is_file() else pd.DataFrame()
    have = set(done["key"]) if len(done) else set()
    need = [(k, v) for k, v in todo.items() if k not in have]
    if progress is None:
        progress = sys.stderr.isatty()
    rows = []
    if need:
        tasks = [(k, nums, scd, tuple(sets)) for k, (nums, scd) in need]
        if n_jobs == 1:
            it = (_one(*t) for t in tasks)
        else:
            from joblib import Parallel, delayed

            it = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
                delayed(_one)(*t) for t in tasks)
        for i, row in enumerate(it, 1):
            rows.append(row)
            if progress:
                ratio = row["u_neg"] / max(row["u_pos"], 1e-12)
                what = ", ".join(f"{s} {row.get(s + '_status')}" for s in sets)
                print(f"bound {i}/{len(tasks)}: ratio {ratio:.4g} angle "
                      f"{row['angle_deg']:.1f}: {what}", file=sys.stderr, flush=True)
            if i % 20 == 0 or i == len(tasks):  # keep what is done
                tab = pd.concat([done, pd.DataFrame(rows)], ignore_index=True)
                tab.sort_values(["u_neg", "angle_deg", "key"]).to_csv(path, index=False)
    tab = pd.concat([done, pd.DataFrame(rows)], ignore_index=True) if rows else done
    tab = normalise_status(tab)
    if second_pass:
        tab = _second_pass(tab, todo, sets, path, progress)
    tab = tab[tab["key"].isin(set(todo))].sort_values(["u_neg", "angle_deg", "key"])
    return tab.reset_index(drop=True), index_key


def _second_pass(tab, todo: dict, sets: tuple, path: Path, progress: bool):
    """Recompute, with :data:`HARD_SETTINGS`, each set a first pass left undecided."""
    import sys

    import pandas as pd

    for s in sets:
        col = f"{s}_status"
        pcol = f"{s}_pass"
        if col not in tab:
            continue
        passed = tab[pcol] if pcol in tab else pd.Series(1, index=tab.index)
        redo = tab[(tab[col].isin(["undecided", "error"])) & (passed.fillna(1) < 2)
                   & tab["key"].isin(set(todo))]
        for n, (i, r) in enumerate(redo.iterrows(), 1):
            nums, scd = todo[r["key"]]
            new = _one(r["key"], nums, scd, (s,), hard=True)
            for k, v in new.items():
                if k.startswith(s + "_"):
                    if k not in tab:
                        tab[k] = None
                    tab[k] = tab[k].astype(object)
                    tab.at[i, k] = v
            if progress:
                print(f"bound second pass {s} {n}/{len(redo)}: {new[col]}", file=sys.stderr,
                      flush=True)
            tab.sort_values(["u_neg", "angle_deg", "key"]).to_csv(path, index=False)
    return tab


def bound_rows(out_dir: str | Path, compute: bool = False, n_jobs: int = 1):
    """The sweep's rows with their bound columns (None if there is no table and not computing).

    Parameters
    ----------
    out_dir : str or Path
        The sweep folder.
    compute : bool
        Compute missing bound rows (:func:`bound_table`); False: use ``bound.csv`` as it is
        (rows of sags it does not have get no bound).
    n_jobs : int
        Workers when computing.

    Returns
    -------
    pandas.DataFrame or None
    """
    from mmcsim.sweep.runner import load_results

    out = Path(out_dir)
    if not compute and not (out / BOUND_FILE).is_file():
        return None
    if compute:
        tab, index_key = bound_table(out, n_jobs=n_jobs)
    else:
        import pandas as pd

        tab = normalise_status(pd.read_csv(out / BOUND_FILE, dtype={"key": str}))
        index_key = _index_keys(out)
    df = load_results(out)
    df["bound_key"] = df["index"].map(index_key)
    cols = [c for c in tab.columns if c not in ("u_pos", "u_neg", "angle_deg", "i_s_re",
                                                 "i_s_im")]
    return df.merge(tab[cols], how="left", left_on="bound_key", right_on="key").drop(
        columns=["key"])


def _index_keys(out: Path) -> dict[int, str]:
    from mmcsim.studies.scenario import scenario_from_dict

    info = json.loads((out / "study.json").read_text(encoding="utf-8"))
    keys = {}
    for p in _study(info).iter_points():
        if p.scenario is not None:
            keys[p.index] = sag_key(scenario_from_dict(p.scenario))[0]
    return keys


def _clean(outcome) -> bool:
    return outcome == SURVIVES


def normalise_status(tab):
    """Statuses of tables written before "not survivable" was split (by their feasible flag).

    Parameters
    ----------
    tab : pandas.DataFrame
        A bound table (or rows joined with one).

    Returns
    -------
    pandas.DataFrame
        The same frame, ``"not survivable"`` replaced by ``"infeasible"`` (feasible false)
        or ``"no margin"`` (feasible true).
    """
    for b in BOUND_SETS:
        col, fcol = f"{b}_status", f"{b}_feasible"
        if col not in tab or fcol not in tab:
            continue
        old = tab[col] == "not survivable"
        feas = tab[fcol].astype(str).str.lower() == "true"
        tab.loc[old & feas, col] = "no margin"
        tab.loc[old & ~feas, col] = "infeasible"
    return tab


def method_fractions(df) -> list[dict]:
    """Per method: survivable points (each bound set) and the share the method ends clean.

    Parameters
    ----------
    df : pandas.DataFrame
        :func:`bound_rows` of a sweep (one method column ``control.method``).

    Returns
    -------
    list of dict
        One dict per method.
    """
    out = []
    meth = df["control.method"] if "control.method" in df else None
    groups = df.groupby(meth) if meth is not None else [("", df)]
    for m, s in groups:
        d = {"method": m, "points": len(s), "clean": int(s["outcome"].map(_clean).sum())}
        for b in BOUND_SETS:
            col = f"{b}_status"
            if col not in s:
                continue
            surv = s[col] == "survivable"
            clean = s["outcome"].map(_clean)
            d[f"{b}_survivable"] = int(surv.sum())
            d[f"{b}_infeasible"] = int((s[col] == "infeasible").sum())
            d[f"{b}_no_margin"] = int((s[col] == "no margin").sum())
            d[f"{b}_not"] = d[f"{b}_infeasible"] + d[f"{b}_no_margin"]
            d[f"{b}_undecided"] = int(s[col].isin(["undecided", "error"]).sum()
                                      + s[col].isna().sum())
            d[f"{b}_clean_of_survivable"] = int((surv & clean).sum())
            d[f"{b}_fraction"] = (d[f"{b}_clean_of_survivable"] / d[f"{b}_survivable"]
                                  if d[f"{b}_survivable"] else math.nan)
            d[f"{b}_clean_where_infeasible"] = int(((s[col] == "infeasible") & clean).sum())
            d[f"{b}_clean_where_no_margin"] = int(((s[col] == "no margin") & clean).sum())
        out.append(d)
    return out


def _markdown(piv) -> str:
    """A pivot table (two index levels) as a markdown table."""
    cols = [str(c) for c in piv.columns]
    lines = ["| controller | bound status | " + " | ".join(cols) + " |",
             "|---|---|" + "---|" * len(cols)]
    for (ctrl, st), r in piv.iterrows():
        lines.append(f"| {ctrl} | {st} | " + " | ".join(str(int(v)) for v in r.values) + " |")
    return "\n".join(lines)


def consistency_report(methods_dir: str | Path, vc_off_dir: str | Path | None = None) -> dict:
    """Counts of every class of map point: bound status x each run's outcome.

    At a point the bound calls infeasible (no balanced steady state within the limits) no run
    may end without sustained drift: a run that does is a counterexample (listed). A point
    with a balanced steady state but no correcting power in some direction ("no margin")
    can end clean when the fault leaves a small enough offset there; those are counted
    apart. Checked for the physical bound (all degrees of freedom) against every method and
    the vertical-off runs, for the bound over Methods 0-5's degrees of freedom against those
    methods, and for the DC-currents-only bound against the vertical-off runs.

    Parameters
    ----------
    methods_dir : str or Path
        Sweep folder of the methods (with ``bound.csv``).
    vc_off_dir : str or Path, optional
        Sweep folder of the same grid with the vertical loops off; its bound is read from
        ``methods_dir`` (same sags).

    Returns
    -------
    dict
        ``table`` (DataFrame: set, controller, status, outcome, count), ``counterexamples``
        (DataFrame), ``markdown`` (str).
    """
    import pandas as pd

    df = bound_rows(methods_dir)
    if df is None:
        raise FileNotFoundError(f"{Path(methods_dir) / BOUND_FILE} not found: run the bound "
                                "table first (mmcsim map --bound yes, or bound_table)")
    frames = [df.assign(controller="Method " + df["control.method"].astype(str))]
    if vc_off_dir is not None and Path(vc_off_dir, "results.csv").is_file():
        from mmcsim.sweep.runner import load_results

        off = load_results(vc_off_dir)
        keys = _index_keys(Path(vc_off_dir))
        tab = normalise_status(pd.read_csv(Path(methods_dir) / BOUND_FILE,
                                           dtype={"key": str}))
        off["bound_key"] = off["index"].map(keys)
        off = off.merge(tab, how="left", left_on="bound_key", right_on="key")
        frames.append(off.assign(controller="vertical off"))
    allr = pd.concat(frames, ignore_index=True)
    checks = [("all", None), ("methods", "Method"), ("none", "vertical off")]
    rows, bad = [], []
    for b, who in checks:
        col = f"{b}_status"
        if col not in allr:
            continue
        sel = allr if who is None else allr[allr["controller"].str.startswith(who)]
        for (ctrl, st, oc), n in sel.groupby(["controller", col, "outcome"]).size().items():
            rows.append({"bound": b, "controller": ctrl, "status": st, "outcome": oc,
                         "count": int(n)})
        ce = sel[(sel[col] == "infeasible") & (sel["outcome"] == SURVIVES)]
        if len(ce):
            bad.append(ce.assign(bound=b))
    table = pd.DataFrame(rows)
    cex = pd.concat(bad, ignore_index=True) if bad else pd.DataFrame()
    per = {b: int((cex["bound"] == b).sum()) if len(cex) else 0 for b, _ in checks}
    md = ["Map points per class (bound status x outcome). Runs that end without sustained "
          "drift where the bound proves that no balanced steady state exists (infeasible): "
          + ", ".join(f"{n} for the set '{b}'" for b, n in per.items()), ""]
    for b, _ in checks:
        t = table[table["bound"] == b] if len(table) else table
        if not len(t):
            continue
        piv = t.pivot_table(index=["controller", "status"], columns="outcome", values="count",
                            aggfunc="sum", fill_value=0)
        md += [f"bound over DOF set '{b}':", "", _markdown(piv), ""]
    return {"table": table, "counterexamples": cex, "markdown": "\n".join(md)}
