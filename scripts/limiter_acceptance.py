"""Acceptance measurements of the headroom limiter and Method 5 (``docs/transients.md``, section 5).

Runs (arm-averaged model, 2 workers by default, skipping output folders that exist):

- the paper's comparison (52 runs, short timing) with the default limiter, with
  ``control.limiter = "fixed"`` (0.5 pu, whole solution scaled) and with the vertical loops off;
- the 9 x 12 sequence grid of the issue (|U+| = 0.5 pu, |U-|/|U+| 0.5-1.5 with the singular
  rings 1.0825 and 1.1261, 12 angles, I_s+ = 0.94 pu, fault 0.3-1.3 s, run to 1.5 s) and the
  Bollen preset map (types C-G x V 0, 0.2 ... 1 x phase a, b, c, fault 0.5-1.25 s), each with the
  default limiter, the fixed one and the vertical loops off;

then prints the inception-trip clusters, the trips where the vertical-off run completes and the
method's matrix stays well-conditioned, the do-no-harm counts and the paper's headline claims.

Run::

    PYTHONPATH=src python scripts/limiter_acceptance.py --out limiter_runs [--jobs 2]
    PYTHONPATH=src python scripts/limiter_acceptance.py --out /tmp/a --rule scale   # other rule
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

GRID_RATIOS = [0.5, 0.666666666667, 0.833333333333, 1.0, 1.08254267531, 1.1260947665,
               1.16666666667, 1.33333333333, 1.5]
I_FRT = [0.940453598092, -6.98815735473e-05]
METRICS = ["status", "tripped", "trip_time_s", "trip_cause", "peak_E_ul_rel", "peak_E_ab_rel",
           "drift_at_clear_rel", "sustained_drift", "v_sm_max_pu", "v_sm_min_pu"]


def grid_study(name: str, control: dict, methods=(0, 1, 2, 3, 4)) -> dict:
    axes = {"control.method": list(methods)}
    axes.update({f"control.{k}": [v] for k, v in control.items()})
    axes.update({"neg_ratio": GRID_RATIOS,
                 "neg_angle_deg": {"start": 0.0, "stop": 360.0, "num": 12, "endpoint": False},
                 "pos_mag": [0.5], "frt_current": [I_FRT]})
    return {"study": {"name": name, "metrics": METRICS},
            "base": {"sim": {"model": "averaged", "t_end": 1.5, "rec_dt": 1e-3},
                     "fault": {"kind": "bollen", "sag_type": "C", "V": 0.0, "t_start": 0.3,
                               "t_clear": 1.3}},
            "axes": axes}


def bollen_study(name: str, control: dict, methods=(0, 1, 2, 3, 4)) -> dict:
    axes = {"control.method": list(methods)}
    axes.update({f"control.{k}": [v] for k, v in control.items()})
    axes.update({"fault.sag_type": list("CDEFG"),
                 "fault.V": {"start": 0.0, "stop": 1.0, "num": 6},
                 "fault.phase": ["a", "b", "c"]})
    return {"study": {"name": name, "metrics": METRICS},
            "base": {"sim": {"model": "averaged", "t_end": 1.5, "rec_dt": 1e-3},
                     "fault": {"kind": "bollen", "sag_type": "C", "V": 0.0, "t_start": 0.5,
                               "t_clear": 1.25}},
            "axes": axes}


def main(argv=None) -> None:
    from mmcsim.studies.reproduce import reproduce
    from mmcsim.studies.transients import ride_through_counts, trip_clusters
    from mmcsim.sweep import load_results, run_sweep
    from mmcsim.sweep.study import study_from_dict

    ap = argparse.ArgumentParser(
        description="Acceptance measurements of the headroom limiter and Method 5.")
    ap.add_argument("--out", required=True, help="folder for all runs")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--rule", default=None, help="limit_rule of the headroom limiter")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    new = {} if a.rule is None else {"limit_rule": a.rule}
    variants = {"default": new, "fixed": {"limiter": "fixed"}, "off": {"vertical_control": False}}

    methods = (0, 1, 2, 3, 4, 5)
    # the comparison
    cmp = {}
    for tag, control in variants.items():
        d = out / f"cmp_{tag}"
        if not (d / "comparison.csv").exists():
            reproduce(d, model="averaged", methods=(4,) if tag == "off" else methods,
                      jobs=a.jobs, progress=False, figures=False,
                      overrides={"control": control} if control else None)
        cmp[tag] = pd.read_csv(d / "comparison.csv")
    # the sweeps
    tables = {}
    for kind, make in (("grid", grid_study), ("bollen", bollen_study)):
        for tag, control in variants.items():
            d = out / f"{kind}_{tag}"
            st = study_from_dict(make(f"{kind}_{tag}", control,
                                      (4,) if tag == "off" else methods))
            if not (d / "results.csv").exists():
                run_sweep(st, d, backend="joblib", n_jobs=a.jobs, progress=False)
            tables[(kind, tag)] = load_results(d)

    # 1. inception trips
    print("== inception-trip clusters (>= 3 of Methods 0, 1, 2, 4 within 5 ms)")
    for tag in ("fixed", "default"):
        df = cmp[tag]
        trips = {sc: {int(r.method): (r.trip_after_fault_s if r.sim_outcome == "trips"
                                      else np.nan) for r in g.itertuples()}
                 for sc, g in df.groupby("scenario")}
        print(f"  cases, {tag}: {trip_clusters(trips)}")
        for kind, keys in (("grid", ["neg_ratio", "neg_angle_deg"]),):
            t = tables[(kind, tag)]
            trips = {k: {int(r["control.method"]): (r["trip_delay_s"] if r["outcome"] == "trips"
                                                     else np.nan) for _, r in g.iterrows()}
                     for k, g in t.groupby(keys)}
            cl = trip_clusters(trips)
            print(f"  {kind}, {tag}: {len(cl)} points {[c[0] for c in cl]}")
    # 2. trips where the vertical-off run completes (every case completes with the loops off)
    off = cmp["off"].set_index("scenario")["sim_outcome"]
    print("== vertical control off, the 12 cases:", dict(off))
    # 3. do no harm
    print("== do no harm (ride-through = no trip; clean = no sustained drift)")
    for kind, keys in (("grid", ["neg_ratio", "neg_angle_deg"]),
                       ("bollen", ["fault.sag_type", "fault.V", "fault.phase"])):
        for tag in ("fixed", "default"):
            c = ride_through_counts(tables[(kind, "off")], tables[(kind, tag)], keys)
            print(f"  {kind} {tag}: off {c['off']}; " + "; ".join(
                f"M{m} {c[m]['ride']} ({c[m]['clean']} clean, harm {c[m]['harm']})"
                for m in methods if m in c))
    # 3b. Method 5 against Methods 0-4: rides through wherever any of them does,
    # and ends without sustained drift wherever at least one of them does
    print("== Method 5 against Methods 0-4 and vertical control off (default limiter)")
    for kind, keys in (("grid", ["neg_ratio", "neg_angle_deg"]),
                       ("bollen", ["fault.sag_type", "fault.V", "fault.phase"])):
        t = tables[(kind, "default")]
        o = tables[(kind, "off")].set_index(keys)["outcome"]
        miss_ride, miss_clean, miss_off = [], [], []
        for k, g in t.groupby(keys):
            by = {int(r["control.method"]): r["outcome"] for _, r in g.iterrows()}
            m5 = by.get(5)
            others = [by[m] for m in range(5) if m in by]
            if any(x != "trips" for x in others) and m5 == "trips":
                miss_ride.append(k)
            if any(x == "survives" for x in others) and m5 != "survives":
                miss_clean.append(k)
            if o.get(k) in ("survives", "drifts") and m5 == "trips":
                miss_off.append(k)
        print(f"  {kind}: M5 trips where some of M0-4 ride through: {len(miss_ride)} {miss_ride}")
        print(f"  {kind}: M5 drifts/trips where some of M0-4 end clean: {len(miss_clean)} "
              f"{miss_clean}")
        print(f"  {kind}: M5 trips where vertical-off rides through: {len(miss_off)} {miss_off}")
        if kind == "grid":
            for r in (1.0, 1.08254267531, 1.1260947665):
                ring = t[(abs(t["neg_ratio"] - r) < 1e-9) & (t["control.method"] == 5)]
                print(f"  ring {r:.4f}: M5 outcomes {ring['outcome'].value_counts().to_dict()}")
    # 4. headline claims and agreement
    df = cmp["default"]
    cell = {(r.scenario, int(r.method)): r for r in df.itertuples()}
    m4 = [s for s in df.scenario.unique() if s.startswith("internal") or s.startswith("ac_")]
    print("== headline claims, default limiter")
    for m in (4, 5):
        print(f"  Method {m} rides through:", sum(cell[(s, m)].sim_outcome != "trips" for s in m4),
              "of", len(m4), "; recovers:", sum(cell[(s, m)].sim_outcome == "survives" for s in m4))
    print("  Method 0 in AC-grid C-F:", {s: cell[(s, 0)].sim_outcome for s in
                                         ("ac_C", "ac_D", "ac_E", "ac_F")})
    print("  Method 2 in internal C-G:", {s: cell[(s, 2)].sim_outcome for s in
                                          ("internal_C", "internal_D", "internal_E",
                                           "internal_F", "internal_G")})
    for tag in ("fixed", "default"):
        agree = cmp[tag].outcome_agrees.astype(str).str.lower().eq("true").sum()
        n = cmp[tag].paper_outcome.notna().sum()
        print(f"  agreement with the paper, {tag}: {agree}/{n}")
    (out / "summary.json").write_text(json.dumps({"done": True}))


if __name__ == "__main__":
    main()
