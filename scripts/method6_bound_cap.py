"""Where Method 6 drifts on the dense sequence map: does a balanced state exist within its U_z cap?

    PYTHONPATH=src python scripts/method6_bound_cap.py --out RUNS [--jobs 2] [--csv FILE]
        [--least-cap] [--margins] [--against M]

Runs the dense sequence map with Method 6 (``preset_study("sequence", "dense")`` with
``control.method = 6``; resumable in ``RUNS/seq_dense_m6``), takes every point where it keeps a
sustained drift, and asks the physical bound (``mmcsim.studies.bound.physical_bound``) over
Method 6's own degrees of freedom (``("I", "Idc", "U0", "Uz")``: no second-harmonic currents)
whether a balanced steady state exists with ``|U_z|`` within Method 6's cap (``U_Z_CAP_FRAC``
of ``U_ref``, from ``whole_params``; the bound's ``uz_cap``, a disk): ``within_cap`` is
``feasible`` (a certified state within the cap), ``infeasible`` (proven: none within it) or
``undecided``.

Also without a cap (``uncapped``), for reference; with ``--least-cap``, for each sag balanced
within the cap, ``least_cap_lo_kV`` and ``least_cap_hi_kV`` bracket the least cap that still
has a balanced state (:func:`least_cap`); ``cap_I_min_pu``, ``cap_I_max_pu`` and ``cap_U0_kV``
say how the state found within the cap uses the currents and U_diff^0DC (:func:`state_use`);
with ``--margins``, ``cap_status`` and ``cap_margin_v_MW`` are the bound's status and inner
vertical margin (MW) within the cap (``physical_bound(..., margins=True)``);
with ``--against M``, the bound status of the points
where method ``M`` ends without sustained drift and Method 6 does not (:func:`against`).
Then each distinct sag is run once more with
Method 6 and its full record, and the columns say what limited it over the fault (from 0.1 s
after inception to clearance; time fractions unless stated): ``uz_mean_rel`` (mean ``|U_z|``
over the cap), ``uz_at_cap``, ``u0_bound_zero`` (U_diff^0DC's bound is zero: some arm has no
voltage headroom), ``u0_at_bound`` (a positive bound reached), ``no_current`` (some phase's
allowed AC additive current ``I_max`` is at most 1 A), ``imax_min_max_A`` (the largest value
over time of the smallest phase's ``I_max``, A), ``bind_top`` / ``bind_bottom`` (a phase
allowed at most 1 A is bound by the arm voltage's top / bottom,
``refcalc.limiter.BIND_NAMES``), ``delivered`` (mean fraction of the vertical request
delivered) and ``drift_at_clear_rel``. Each row also has the sag (``u_pos``, ``u_neg``,
``angle_deg``, canonical, ``mmcsim.sweep.bound.sag_key``) and the status of the bound over
Methods 0-5's unknowns (``methods``). Prints the counts per map point and writes one row per
distinct sag to ``--csv`` (default ``docs/method6/seq_dense_cap_bound.csv``).
"""

from __future__ import annotations

import argparse
import collections
import csv
import math
from pathlib import Path

DOF_M6 = ("I", "Idc", "U0", "Uz")


def dense_map_study(method=6):
    """The dense sequence map with one method (Method 6 unless given)."""
    from mmcsim.sweep.study import preset_study, study_from_dict

    d = preset_study("sequence", "dense").to_dict()
    d["axes"] = {**d["axes"], "control.method": [method]}
    info = {"study": {"name": f"seq_dense_m{method}", "description": d.get("description", ""),
                      "metrics": d["metrics"]}, "base": d["base"], "axes": d["axes"]}
    return study_from_dict(info, allow_large=True)


def against(method, out: Path, jobs: int, m6: list, by_key: dict) -> collections.Counter:
    """Bound status of the map points where ``method`` ends clean and Method 6 does not.

    ``m6``: Method 6's outcome by run order; ``by_key``: the rows of the drifting sags.
    """
    from mmcsim.studies.scenario import scenario_from_dict
    from mmcsim.sweep import load_results, run_sweep
    from mmcsim.sweep.bound import sag_key

    study = dense_map_study(method)
    folder = out / study.name
    run_sweep(study, folder, backend="joblib", n_jobs=jobs, resume=True, progress=False)
    outcome = load_results(folder).drop_duplicates("run_id").set_index("run_id")["outcome"]
    c: collections.Counter = collections.Counter()
    for i, pt in enumerate(study.points()):
        if outcome[pt.run_id] == "survives" and m6[i] != "survives":
            key, _ = sag_key(scenario_from_dict(pt.scenario))
            r = by_key[key]
            c[(r["methods"], r["within_cap"])] += 1
    return c


def cap_of(sc) -> float:
    """Method 6's |U_z| cap (V, RMS) for a scenario's parameters and controller."""
    from mmcsim.control.interface import method_params
    from mmcsim.methods.whole import WHOLE_METHOD

    return float(method_params(WHOLE_METHOD, sc.params, sc.op, sc.control)[-3])


def one(key: str, nums: dict, sc_dict: dict, least: bool = False,
        margins: bool = False) -> dict:
    from mmcsim.studies.bound import physical_bound
    from mmcsim.studies.scenario import scenario_from_dict

    sc = scenario_from_dict(sc_dict)
    cap = cap_of(sc)
    row = {"key": key, "u_pos": nums["u_pos"], "u_neg": nums["u_neg"],
           "angle_deg": nums["angle_deg"], "cap_kV": cap / 1e3}
    b = physical_bound(sc, dof="methods", margins=False)
    row["methods"] = {True: "feasible", False: "infeasible", None: "undecided"}[b.feasible]
    for name, c in (("within_cap", cap), ("uncapped", None)):
        # the margins (within the cap only) come after the same feasibility solve
        b = physical_bound(sc, dof=DOF_M6, margins=margins and c is not None, uz_cap=c)
        row[name] = {True: "feasible", False: "infeasible", None: "undecided"}[b.feasible]
        row[f"{name}_Uz_kV"] = abs(b.state.U_z) / 1e3 if b.state is not None else math.nan
        if name == "within_cap":
            row.update(state_use(b.state, sc.params.I_base))
            if margins and b.feasible:
                row["cap_status"] = b.status
                row["cap_margin_v_MW"] = b.margin_v[0] / 1e6
    if least and row["within_cap"] == "feasible":
        lo, hi = least_cap(sc, cap)
        row["least_cap_lo_kV"], row["least_cap_hi_kV"] = lo / 1e3, hi / 1e3
    return row


def state_use(state, I_base: float) -> dict:
    """How a certified state within the cap uses its unknowns (NaN without a state).

    The smallest and largest phase AC additive current (pu of I_base) and |U_diff^0DC| (kV).
    """
    from mmcsim.refcalc.sequences import phase_phasor

    if state is None:
        return {"cap_I_min_pu": math.nan, "cap_I_max_pu": math.nan, "cap_U0_kV": math.nan}
    i = [abs(phase_phasor(state.I_pos, state.I_neg, k)) / I_base for k in range(3)]
    return {"cap_I_min_pu": min(i), "cap_I_max_pu": max(i), "cap_U0_kV": abs(state.U0) / 1e3}


def least_cap(sc, cap: float, halvings: int = 7) -> tuple[float, float]:
    """Bracket (V) of the least |U_z| cap with a balanced state, for a sag feasible at ``cap``.

    Bisection on ``uz_cap``: the upper end is a cap with a certified state, the lower end one
    proven infeasible (0 when no smaller cap was proven; both 0 when U_z = 0 suffices); an
    undecided cap ends the bisection.
    """
    from mmcsim.studies.bound import physical_bound

    if physical_bound(sc, dof=DOF_M6, margins=False, uz_cap=0.0).feasible:
        return 0.0, 0.0
    lo, hi = 0.0, cap
    for _ in range(halvings):
        mid = 0.5 * (lo + hi)
        f = physical_bound(sc, dof=DOF_M6, margins=False, uz_cap=mid).feasible
        if f is None:
            break
        lo, hi = (lo, mid) if f else (mid, hi)
    return lo, hi


def limits_used(sc_dict: dict) -> dict:
    """What limited a Method 6 run over the fault (see the module docstring)."""
    import numpy as np

    from mmcsim.refcalc.limiter import BIND_VOLT_BOT, BIND_VOLT_TOP
    from mmcsim.results.metrics import run_metrics
    from mmcsim.studies.scenario import scenario_from_dict

    sc = scenario_from_dict(sc_dict)
    ds = sc.run(allow_large=True).to_xarray()
    t = ds.time.values
    w = (t >= sc.fault.t_start + 0.1) & (t < sc.fault.t_clear)
    cap = cap_of(sc)
    uz = np.abs(ds["U_z_re"].values + 1j * ds["U_z_im"].values)[w]
    u0 = np.abs(ds["U0dc"].values)[w]
    u0_max = ds["U0dc_max"].values[w]
    i_max = ds["I_max"].values[w]
    shut = i_max <= 1.0  # a phase allowed at most 1 A
    bind = ds["lim_bind"].values[w]
    return {"uz_mean_rel": float(np.mean(uz) / cap), "uz_at_cap": float(np.mean(uz >= 0.98 * cap)),
            "u0_bound_zero": float(np.mean(u0_max <= 0.0)),
            "u0_at_bound": float(np.mean((u0_max > 0.0) & (u0 >= 0.98 * u0_max))),
            "no_current": float(np.mean(shut.any(axis=1))),
            "imax_min_max_A": float(np.max(np.min(i_max, axis=1))),
            "bind_top": float(np.mean((shut & (bind == BIND_VOLT_TOP)).any(axis=1))),
            "bind_bottom": float(np.mean((shut & (bind == BIND_VOLT_BOT)).any(axis=1))),
            "delivered": float(np.mean(ds["lim_delivered"].values[w])),
            "drift_at_clear_rel": float(run_metrics(ds)["drift_at_clear_rel"])}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--csv", type=Path, default=Path("docs/method6/seq_dense_cap_bound.csv"))
    p.add_argument("--against", type=int, default=None, metavar="M",
                   help="also run the map with method M and give the bound status (Methods "
                        "0-5's unknowns, Method 6's within its cap) of the points where M "
                        "ends clean and Method 6 does not")
    p.add_argument("--margins", action="store_true",
                   help="also the bound's status and vertical margin within the cap (about "
                        "5 min)")
    p.add_argument("--least-cap", action="store_true",
                   help="also bracket the least |U_z| cap with a balanced state (bisection, "
                        "about 4 min)")
    a = p.parse_args()
    from joblib import Parallel, delayed

    from mmcsim.studies.scenario import scenario_from_dict
    from mmcsim.sweep import load_results, run_sweep
    from mmcsim.sweep.bound import sag_key

    study = dense_map_study()
    folder = a.out / study.name
    run_sweep(study, folder, backend="joblib", n_jobs=a.jobs, resume=True, progress=False)
    df = load_results(folder)
    by_id = {pt.run_id: pt for pt in study.points()}
    drifting = df[df["outcome"] == "drifts"]
    keys: dict[str, tuple] = {}
    point_key = []
    for rid in drifting["run_id"]:
        sc_dict = by_id[rid].scenario
        key, nums = sag_key(scenario_from_dict(sc_dict))
        keys.setdefault(key, (nums, sc_dict))
        point_key.append(key)
    print(f"Method 6 on the dense map: {len(df)} runs, {len(drifting)} drift "
          f"({len(keys)} distinct sags)", flush=True)
    rows = Parallel(n_jobs=a.jobs)(delayed(one)(k, n, d, a.least_cap, a.margins)
                                   for k, (n, d) in keys.items())
    used = Parallel(n_jobs=a.jobs)(delayed(limits_used)(d) for _, d in keys.values())
    for r, u in zip(rows, used, strict=True):
        r.update(u)
    by_key = {r["key"]: r for r in rows}
    if a.against is not None:
        out6 = df.drop_duplicates("run_id").set_index("run_id")["outcome"]
        m6 = [out6[pt.run_id] for pt in study.points()]
        c = against(a.against, a.out, a.jobs, m6, by_key)
        print(f"- Method {a.against} clean, Method 6 not: {sum(c.values())} points; "
              f"(methods' unknowns, within Method 6's cap): {dict(c)}")
    for name in ("within_cap", "uncapped"):
        c = collections.Counter(by_key[k][name] for k in point_key)
        print(f"- {name}: {dict(c)} (map points)")
    for col in ("uz_mean_rel", "uz_at_cap", "u0_bound_zero", "u0_at_bound", "no_current",
                "imax_min_max_A", "bind_top", "bind_bottom", "delivered"):
        v = sorted(r[col] for r in rows)
        print(f"- {col}: {v[0]:.3g} .. {v[-1]:.3g} (median {v[len(v) // 2]:.3g}) over the "
              f"{len(rows)} sags")
    a.csv.parent.mkdir(parents=True, exist_ok=True)
    cols = list(dict.fromkeys(c for r in rows for c in r))
    with open(a.csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in sorted(rows, key=lambda r: r["key"]):
            w.writerow(r)
    print(f"wrote {a.csv}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
