"""Why runs end clean where the bound proves that no balanced steady state exists.

    PYTHONPATH=src python scripts/physical_bound_counterexamples.py --out RUNS [--set methods]

Reads the map's sweep folder ``RUNS/seq_dense`` with its ``bound.csv``
(``scripts/physical_bound_maps.py``), takes every run that ends without sustained drift at a
point the bound over ``--set`` calls infeasible, re-simulates it (same scenario, records every
0.1 ms, up to clearance) and measures, over the last 0.2 s before clearance (the window of the
drift metric): the largest over-modulation of any arm, at the top (its reference above its
capacitor voltage sum: clipped at full insertion) and at the bottom (its reference below zero:
clipped at zero insertion, a half-bridge cannot make a negative voltage), the share of that
window in which some arm is clipped, the largest RMS arm current and the grid current error.
Prints a markdown table and its summary; writes ``RUNS/counterexamples_<set>.csv``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main() -> int:
    from mmcsim.sim.simulate import simulate
    from mmcsim.studies.scenario import scenario_from_dict
    from mmcsim.sweep.bound import _study, bound_rows

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--set", default="methods", choices=("all", "methods", "none"))
    a = p.parse_args()
    folder = Path(a.out) / "seq_dense"
    df = bound_rows(folder)
    col = f"{a.set}_status"
    cex = df[(df[col] == "infeasible") & (df["outcome"] == "survives")]
    print(f"{len(cex)} runs end clean where the bound over '{a.set}' proves infeasibility")
    if not len(cex):
        return 0
    info = json.loads((folder / "study.json").read_text())
    scen = {pt.index: pt.scenario for pt in _study(info).iter_points()
            if pt.index in set(cex["index"])}
    rows = []
    print("| method | ratio | angle | drift | top over-modulation kV | bottom over-modulation kV "
          "| clipped share | max RMS A | grid current error |")
    print("|---|---|---|---|---|---|---|---|---|")
    for _, r in cex.sort_values(["neg_ratio", "neg_angle_deg"]).iterrows():
        sc = scenario_from_dict(scen[int(r["index"])])
        sc = sc.with_(sim={"rec_dt": 1e-4, "t_end": sc.fault.t_clear})
        ds = simulate(sc.params, sc.op, sc.control, sc.sim, sc.grid()).to_xarray()
        t = ds["time"].values
        w = (t >= sc.fault.t_clear - 0.2) & (t < sc.fault.t_clear)
        ur, vs, ua, ia = (ds[k].values[w] for k in ("u_ref", "v_sum", "u_arm", "i_arm"))
        om = ur - vs
        ob = -ur
        clipped = np.any((om > 0.0) | (ob > 0.0), axis=1)
        Is = ds["I_s_pos_re"].values[w] + 1j * ds["I_s_pos_im"].values[w]
        Ir = ds["I_s_ref_re"].values[w] + 1j * ds["I_s_ref_im"].values[w]
        row = {"method": int(r["control.method"]), "ratio": float(r["neg_ratio"]),
               "angle": float(r["neg_angle_deg"]), "drift": float(r["drift_at_clear_rel"]),
               "top_overmod_kV": float(om.max()) / 1e3,
               "bottom_overmod_kV": float(ob.max()) / 1e3,
               "clipped_share": float(clipped.mean()),
               "min_arm_voltage_kV": float(ua.min()) / 1e3,
               "max_rms_A": float(np.sqrt((ia ** 2).mean(axis=0)).max()),
               "grid_current_error": float(np.max(np.abs(Is - Ir)) / np.max(np.abs(Ir)))}
        rows.append(row)
        print(f"| {row['method']} | {row['ratio']:.4f} | {row['angle']:.0f} | "
              f"{row['drift']:.3f} | {row['top_overmod_kV']:.1f} | "
              f"{row['bottom_overmod_kV']:.1f} | {row['clipped_share']:.2f} | "
              f"{row['max_rms_A']:.0f} | {row['grid_current_error']:.2e} |", flush=True)
    import pandas as pd

    t = pd.DataFrame(rows)
    t.to_csv(Path(a.out) / f"counterexamples_{a.set}.csv", index=False)
    worst = np.maximum(t.top_overmod_kV, t.bottom_overmod_kV)
    print(f"\nlargest over-modulation (top or bottom): min {worst.min():.1f} kV, median "
          f"{worst.median():.1f} kV, max {worst.max():.1f} kV; clipped share of the window: "
          f"min {t.clipped_share.min():.2f}, median {t.clipped_share.median():.2f}, max "
          f"{t.clipped_share.max():.2f}; runs without any clipping: {int((worst <= 0).sum())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
